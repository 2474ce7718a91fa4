"""Which characters a selection (or a collection) names: each object resolved to a character's
body, or skipped with the reason; never guessed.

- A mesh is a body, unless it is a cloth: it has a Cloth modifier, it is one of ours (fitted by
  Fit Target Cloth, the live preview, a shape-key cache, or it plays our Mesh Cache), the
  settings list it as a target cloth, or it has a source cloth's mesh (the same vertices and
  faces: that garment dressed on someone).
- An armature names the mesh it deforms (by an Armature modifier, or as its parent with armature
  deform) when exactly one of them is no cloth; with none, or several, it is skipped, naming
  them (the user then selects the body).
- The source body and cloths are no targets; anything else (an empty, a light) is skipped.

Characters come in their bodies' name order, whatever order the objects came in.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import bpy
import numpy as np

from . import mesh_cache
from .drape_scene import cloth_modifier
from .errors import RetargetError
from .fitting import FITTED_KEY
from .preview_display import MARKER as PREVIEW_KEY
from .shape_key_cache import ROLE_KEY as CACHE_KEY


@dataclass(frozen=True)
class Character:
    """A target character: its body, and the object that named it (the body or its armature)."""

    body: bpy.types.Object
    picked: bpy.types.Object


@dataclass(frozen=True)
class Skipped:
    """An object that names no character, and why."""

    name: str
    reason: str

    @property
    def line(self) -> str:
        return f"skipped '{self.name}': {self.reason}"

    def as_dict(self) -> dict:
        return {"object": self.name, "reason": self.reason}


@dataclass(frozen=True)
class Resolution:
    characters: tuple[Character, ...]
    skipped: tuple[Skipped, ...]


@dataclass(frozen=True)
class Source:
    """What no selection may make a target: the source body and its cloths, and the cloths the
    settings already give targets."""

    body: bpy.types.Object | None
    cloths: tuple[bpy.types.Object, ...]
    target_cloths: frozenset[bpy.types.Object] = frozenset()


def _faces(mesh: bpy.types.Mesh) -> tuple[int, int, int, np.ndarray]:
    """What makes two meshes one mesh: their counts and each loop's vertex."""
    loops = np.empty(len(mesh.loops), np.int32)
    mesh.loops.foreach_get("vertex_index", loops)
    return len(mesh.vertices), len(mesh.polygons), len(mesh.loops), loops


class _Classifier:
    """Tells bodies from cloths and our own objects (see the module's notes)."""

    def __init__(self, source: Source):
        self.source = source
        self._cloth_faces = [(cloth, _faces(cloth.data)) for cloth in source.cloths if cloth.type == "MESH"]

    def _same_mesh_as(self, obj: bpy.types.Object) -> bpy.types.Object | None:
        mesh = obj.data
        for cloth, (vertices, polygons, loops, indices) in self._cloth_faces:
            if (len(mesh.vertices), len(mesh.polygons), len(mesh.loops)) == (vertices, polygons, loops) \
                    and np.array_equal(_faces(mesh)[3], indices):  # counts first: most meshes stop there
                return cloth
        return None

    def not_a_body(self, obj: bpy.types.Object) -> str | None:
        """Why the mesh ``obj`` is no body, or None."""
        if obj == self.source.body:
            return "it is the source body"
        if obj in self.source.cloths:
            return "it is a source cloth"
        ours = (FITTED_KEY, "a cloth made by Fit Target Cloth"), (PREVIEW_KEY, "the live preview's object"), \
            (CACHE_KEY, "a body-oriented shape-key cache")
        for key, what in ours:
            if key in obj.keys():
                return f"it is {what}: select its body or armature"
        if mesh_cache.find_modifier(obj) is not None:
            return "it is a retargeted cloth (it plays our Mesh Cache): select its body or armature"
        if cloth_modifier(obj) is not None:
            return "it is a cloth (it has a Cloth modifier): select its body or armature"
        if obj in self.source.target_cloths:
            return "it is a target cloth in the Cloth Retarget settings: select its body or armature"
        cloth = self._same_mesh_as(obj)
        if cloth is not None:
            return f"it is a cloth (the mesh of source cloth '{cloth.name}'): select its body or armature"
        return None


def deformed_meshes(scene: bpy.types.Scene) -> dict[bpy.types.Object, list[bpy.types.Object]]:
    """The meshes of ``scene`` each armature deforms (an Armature modifier shown in the viewport
    whose object it is, or a parent with armature deform), in name order."""
    deformed: dict[bpy.types.Object, set[bpy.types.Object]] = {}
    for obj in scene.objects:
        if obj.type != "MESH":
            continue
        rigs = {modifier.object for modifier in obj.modifiers
                if modifier.type == "ARMATURE" and modifier.show_viewport and modifier.object is not None}
        if obj.parent is not None and obj.parent.type == "ARMATURE" and obj.parent_type == "ARMATURE":
            rigs.add(obj.parent)
        for rig in rigs:
            deformed.setdefault(rig, set()).add(obj)
    return {rig: sorted(meshes, key=lambda mesh: mesh.name) for rig, meshes in deformed.items()}


def _names(objects: Iterable[bpy.types.Object]) -> str:
    return ", ".join(obj.name for obj in objects)


def resolve(objects: Iterable[bpy.types.Object], scene: bpy.types.Scene, source: Source) -> Resolution:
    """The characters ``objects`` name in ``scene`` and the objects skipped (see the module's
    notes), each once; an object naming a character already named is neither."""
    objects = sorted(set(objects), key=lambda obj: obj.name)
    classifier = _Classifier(source)
    bodies: dict[bpy.types.Object, Character] = {}
    skipped: list[Skipped] = []
    for obj in objects:
        if obj.type == "MESH":
            reason = classifier.not_a_body(obj)
            if reason is None:
                bodies[obj] = Character(obj, obj)
            else:
                skipped.append(Skipped(obj.name, reason))
    deformed = deformed_meshes(scene) if any(obj.type == "ARMATURE" for obj in objects) else {}
    for rig in (obj for obj in objects if obj.type == "ARMATURE"):
        meshes = deformed.get(rig, [])
        candidates = [mesh for mesh in meshes if classifier.not_a_body(mesh) is None]
        if any(mesh in bodies for mesh in candidates):
            continue  # its body is selected too
        if len(candidates) == 1:
            bodies[candidates[0]] = Character(candidates[0], rig)
        elif candidates:
            skipped.append(Skipped(rig.name,
                                   f"the armature deforms {len(candidates)} meshes ({_names(candidates)}): "
                                             "select the body"))
        elif source.body in meshes:
            skipped.append(Skipped(rig.name, "the armature deforms the source body"))
        elif meshes:
            skipped.append(Skipped(rig.name, f"the armature deforms only cloths ({_names(meshes)})"))
        else:
            skipped.append(Skipped(rig.name, "the armature deforms no mesh"))
    for obj in objects:
        if obj.type not in ("MESH", "ARMATURE"):
            skipped.append(Skipped(obj.name, f"it is {_kind(obj)}, not a body mesh or an armature"))
    characters = sorted(bodies.values(), key=lambda character: character.body.name)
    return Resolution(tuple(characters), tuple(sorted(skipped, key=lambda skip: skip.name)))


def _kind(obj: bpy.types.Object) -> str:
    kind = obj.type.lower().replace("_", " ")
    return f"an {kind}" if kind[0] in "aeiou" else f"a {kind}"


def in_collection(scene: bpy.types.Scene, name: str) -> list[bpy.types.Object]:
    """Every object of the collection ``name`` and the collections in it, which must be in
    ``scene``; :class:`RetargetError` names what is wrong."""
    collection = bpy.data.collections.get(name)
    if collection is None:
        raise RetargetError(f"no collection named '{name}'")
    if collection not in scene.collection.children_recursive:
        raise RetargetError(f"collection '{name}' is not in scene '{scene.name}'")
    return list(collection.all_objects)
