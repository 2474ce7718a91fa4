"""Scenes the drape was not chosen on (users' scenes, not the demo's): other characters, garment cuts,
motions, rest frames and ways of dressing the target than the demo's.

Each scene has a source character wearing a garment simulated with Blender's cloth solver and
baked, and one target character wearing the same garment (the same mesh, vertex for vertex)
dressed at the rest frame as the scene's ``dressing`` says (:data:`DRESSINGS`), beside the
garment re-simulated directly on the target from that shape with the same settings (the
reference, "<cloth> (simulated)"). A two-layer scene has an inner skirt and an outer one 1 cm
outside it (its upper part), on both characters: the inner with a Collision modifier after its
Cloth, so that the outer collides with it, and the inner baked first (the Collision modifier is
removed once both are baked: the product's evaluation, a fit's or a retarget's, reads a baked
cloth that has one through a copy of the object that simulates again without its bake, and so
not as the scene plays it).

The parts are the demo's: characters (:mod:`demo.makehuman`), garments (:mod:`demo.skirt`,
:mod:`demo.top`, fitted by :mod:`demo.fitting`), the dance (:mod:`demo.dance`), the Blender
objects (:mod:`demo.blender_objects`); Fit Target Cloth is the product's, at the scene's rest
frame (the source's cloths are baked first). The re-simulation starts at the rest frame from the
dressed shape, but for a settled one, which is its own simulation from the first frame. Built
scenes are kept in ``~/.cache/cloth_retarget/drape_scenes`` by a hash of this module's sources
(and everything of the repository it imports), its parameters and Blender's version, as the
demo's are.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import bpy
import numpy as np

from cloth_retarget.blender.fitting import fit_target_cloth
from cloth_retarget.blender.stages import Driver
from cloth_retarget.core.mesh import vertex_normals
from demo import makehuman as mh
from demo import skirt
from demo.blender_objects import (
    add_cloth,
    add_collision,
    add_pin_group,
    add_skinning,
    bake,
    new_armature,
    new_mesh,
    new_object,
)
from demo.dance import animate, dance_keys
from demo.fitting import BodyDistance, FittedGarment, fit_skirt, fit_top
from demo.scene import CHARACTERS, FPS, GAP, CharacterSpec
from demo.top import top_topology

#: How a scene's target garment is dressed at the rest frame: "hand" the garment's own shape
#: fitted onto the target at rest (demo/fitting.py; not settled); "settled" that fit simulated on
#: the target standing still until the rest frame, and its shape there (a user who settles the
#: cloth they dressed); "addon" Cloth Retarget's Fit Target Cloth.
DRESSINGS = ("hand", "settled", "addon")
#: Characters of these scenes beyond the demo's.
EXTRA_CHARACTERS = {"Heavy Tall Woman": CharacterSpec(gender=0.2, age=0.5, muscle=0.5, weight=1.0,
                                                      height=0.85)}
#: The outer skirt of two layers: this far outside the inner (m), over this share of its rows.
LAYER_GAP = 0.01
LAYER_SHARE = 0.8


@dataclass(frozen=True)
class DrapeScene:
    """One scene: its characters, garment, motion, rest frame and how the target is dressed."""

    name: str
    source: str  #: a name of demo.scene.CHARACTERS or EXTRA_CHARACTERS
    target: str
    garment: str = "skirt"  #: "skirt" or "top"
    dressing: str = "hand"  #: one of DRESSINGS
    frames: int = 60
    hold: int = 0  #: frames the characters stand still at rest before the dance starts
    rest_frame: int = 1
    tempo: float = 1.0  #: frames of this scene per frame of the demo's dance (1.5: slower)
    hem: float = 0.5  #: the skirt's hem along the leg: 0 the hip, 0.5 the knee (the demo's), 1 the ankle
    flare: float = skirt.FLARE
    layers: bool = False  #: an inner and an outer skirt
    target_y: float = 0.0  #: the target placed this far behind the source (m)
    subdivisions: int = 1
    quality: int = 10  #: the cloth solver's steps per frame

    @property
    def kind(self) -> str:
        """The kind of target cloth: made by the add-on, or dressed by the user."""
        return "fitted" if self.dressing == "addon" else "user-dressed"


#: The scenes of the drape's table (bench/drape_effect.py), none of them the demo's (the woman to
#: the man and the child, knee-length skirt and top fitted by Fit Target Cloth, rest frame 1).
SCENES = (
    DrapeScene("first frame, hand-dressed skirt", "Teen", "Slim Man"),
    DrapeScene("settled at 30, settled skirt", "Old Woman", "Strong Man", dressing="settled", frames=72,
               hold=30, rest_frame=30, hem=0.4, flare=1.3),
    DrapeScene("hand-dressed, heavy tall body", "Petite Woman", "Heavy Tall Woman", hem=0.62, flare=1.5,
               tempo=1.5, target_y=0.8),
    DrapeScene("two layers, hand-dressed", "Tall Woman", "Heavy Woman", frames=48, flare=1.3, layers=True),
    DrapeScene("hand-dressed top", "Teen", "Strong Man", garment="top", frames=48, quality=6),
    DrapeScene("fitted skirt", "Heavy Woman", "Boy", dressing="addon"),
    DrapeScene("fitted skirt, tall target", "Petite Woman", "Tall Woman", dressing="addon", hem=0.62,
               flare=1.2),
    DrapeScene("fitted top", "Old Woman", "Slim Man", garment="top", dressing="addon", frames=48, quality=6),
    DrapeScene("fitted at settled 30", "Heavy Woman", "Teen", dressing="addon", frames=72, hold=30,
               rest_frame=30, hem=0.45),
    DrapeScene("two layers, fitted", "Petite Woman", "Strong Man", dressing="addon", frames=48, flare=1.3,
               layers=True),
)


def character_spec(name: str) -> CharacterSpec:
    return EXTRA_CHARACTERS.get(name) or CHARACTERS[name]


def cache_folder() -> Path:
    return mh.default_cache_dir().parent / "drape_scenes"


def cached_scene(spec: DrapeScene, progress=print) -> tuple[Path, dict]:
    """The scene's .blend and facts, built once per builder version and parameters."""
    from demo.__main__ import scene_cache_key

    folder = cache_folder() / scene_cache_key(Path(__file__), **asdict(spec))
    blend, facts = folder / "scene.blend", folder / "scene.json"
    if blend.exists() and facts.exists():
        progress(f"{spec.name}: reusing {blend}")
        return blend, json.loads(facts.read_text())
    mh.fetch_assets()
    folder.mkdir(parents=True, exist_ok=True)
    built = build_scene(spec, blend, progress)
    facts.write_text(json.dumps(built, indent=2))
    return blend, built


def dance(skeleton: mh.Skeleton, rest: dict, spec: DrapeScene) -> list:
    """The demo's dance, after ``spec.hold`` frames standing still at rest and at ``spec.tempo``
    frames per frame of it."""
    length = int(np.ceil((spec.frames - 1 - spec.hold) / spec.tempo)) + 1
    keys = dance_keys(skeleton, rest, length)
    return [(1 if frame == 1 else 1 + spec.hold + round((frame - 1) * spec.tempo), rotations, offset)
            for frame, rotations, offset in keys]


def hem_height(character: mh.Character, along: float) -> float:
    """The height of ``along`` the leg (0 the hip joint, 0.5 the knee, 1 the ankle), both legs' mean."""
    joints = [[character.skeleton.head(f"{bone}.{side}")[2] for side in "LR"]
              for bone in ("upperleg01", "lowerleg01", "foot")]
    return float(np.interp(along, [0.0, 0.5, 1.0], np.mean(joints, axis=1)))


def quad_triangles(faces: np.ndarray) -> np.ndarray:
    """Quads (F, 4) split into triangles (2F, 3)."""
    return np.concatenate([faces[:, [0, 1, 2]], faces[:, [0, 2, 3]]])


def outer_layer(inner: FittedGarment) -> FittedGarment:
    """The outer skirt: the upper :data:`LAYER_SHARE` of the inner's rows moved
    :data:`LAYER_GAP` out along its normals, with its skin weights and pins."""
    rows, cols = inner.grid_shape
    keep = round(LAYER_SHARE * rows)
    count = keep * cols  # the grid is row by row
    normals = vertex_normals(inner.vertices, quad_triangles(inner.faces))[:count]
    axis = inner.vertices[:cols].mean(axis=0)
    outward = np.einsum("ij,ij->i", normals[:, :2], inner.vertices[:count, :2] - axis[:2])
    if np.mean(outward) <= 0:
        raise RuntimeError("the skirt's normals point inwards")
    weights = {bone: (idx[idx < count], w[idx < count]) for bone, (idx, w) in inner.weights.items()}
    return FittedGarment(inner.vertices[:count] + LAYER_GAP * normals, skirt.grid_faces(keep, cols),
                         (keep, cols),
                         {bone: part for bone, part in weights.items() if len(part[0])}, inner.pin[:count],
                         inner.clearance[:count] + LAYER_GAP)


def hand_fits(spec: DrapeScene, character: mh.Character, shape) -> dict[str, FittedGarment]:
    """The garments fitted on ``character`` at rest by hand (demo/fitting.py), by label."""
    body = BodyDistance(character.body.vertices, character.body.faces)
    if spec.garment == "top":
        return {"top": fit_top(character, shape, spec.subdivisions, body)}
    fitted = fit_skirt(character, shape, spec.subdivisions, body, flare=spec.flare)
    return {"inner": fitted, "outer": outer_layer(fitted)} if spec.layers else {"skirt": fitted}


def garment_object(name: str, fitted: FittedGarment, collection: bpy.types.Collection,
                   rig: bpy.types.Object) -> bpy.types.Object:
    """A garment object of ``fitted``, parented to ``rig``, with its pin group."""
    obj = new_object(name, new_mesh(name, fitted.vertices, fitted.faces), collection)
    obj.parent = rig
    add_pin_group(obj, fitted.pin)
    return obj


def simulated(obj: bpy.types.Object, name: str, collection: bpy.types.Collection, rig: bpy.types.Object,
              weights: dict, spec: DrapeScene, collides: bool) -> bpy.types.Object:
    """A cloth of ``obj``'s mesh (a copy, when ``name`` differs), skinned to ``rig``, colliding
    with ``collection``; with a Collision modifier after its Cloth where ``collides``."""
    if obj.name != name:
        obj = new_object(name, obj.data.copy(), collection)
        obj.data.name = name
    add_skinning(obj, rig, weights)  # a copied mesh brings its pin group and (a fit's) skin weights
    add_cloth(obj, collection, spec.frames, spec.quality)
    if collides:
        add_collision(obj)
    return obj


def bake_in_order(scene: bpy.types.Scene, order: list[tuple[bpy.types.Object, list[bpy.types.Object]]],
                  bodies: list[bpy.types.Object], progress) -> dict[str, float]:
    """Bake each cloth of ``order`` with only its own body's collision and the cloths beneath it
    (baked before it) switched on; seconds per cloth."""
    switchable = [m for obj, _ in order for m in obj.modifiers if m.type in ("CLOTH", "COLLISION")]
    switchable += [m for body in bodies for m in body.modifiers if m.type == "COLLISION"]
    seconds = {}
    for obj, beneath in order:
        on = {obj, obj.parent, *beneath}
        for m in switchable:
            owner = m.id_data
            m.show_viewport = m.show_render = owner in on or (owner in bodies and owner.parent in on)
        seconds[obj.name] = bake(scene, obj)
        progress(f"  simulated {obj.name}: {seconds[obj.name]:.1f} s")
    for m in switchable:
        m.show_viewport = m.show_render = True
    return seconds


def build_scene(spec: DrapeScene, path: Path, progress=print) -> dict:
    """Reset the file, build ``spec``'s scene, bake its cloths, save it to ``path``; its facts
    (the objects of each garment's run by role, its reference, frames, seconds)."""
    if spec.dressing not in DRESSINGS:
        raise ValueError(f"unknown dressing {spec.dressing!r}; one of {DRESSINGS}")
    if spec.layers and spec.garment != "skirt":
        raise ValueError("two layers are skirts")
    started = time.perf_counter()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, spec.frames
    scene.render.fps, scene.render.fps_base = FPS, 1.0
    scene.frame_set(1)
    chars = {role: mh.build_character(**vars(character_spec(name)))
             for role, name in (("source", spec.source), ("target", spec.target))}
    src = chars["source"]
    shape = (top_topology(src) if spec.garment == "top"
             else skirt.skirt_topology(src.skirt, hem_height(src, spec.hem)))
    half = {role: float(np.abs(c.body.vertices[:, 0]).max()) for role, c in chars.items()}
    places = {"source": (0.0, 0.0), "target": (half["source"] + GAP + half["target"], spec.target_y)}

    keys = to_local = None
    garments: dict[str, dict[str, str]] = {}
    bodies, source_cloths, dressed, seconds = {}, {}, {}, {}
    for role, name in (("source", spec.source), ("target", spec.target)):
        c = chars[role]
        coll = bpy.data.collections.new(name)
        scene.collection.children.link(coll)
        rig = new_armature(f"{name} Rig", c.skeleton, coll)
        rig.location = (*places[role], 0.0)
        body = bodies[role] = new_object(name, new_mesh(name, c.body.vertices, c.body.faces), coll)
        add_skinning(body, rig, c.body_weights)
        add_collision(body)
        if keys is None:  # the dance is made on the source rig and played on every rig
            keys = dance(c.skeleton, {b.name: b.matrix_local.to_quaternion() for b in rig.data.bones}, spec)
            to_local = rig.data.bones["root"].matrix_local.to_3x3().inverted()
        animate(rig, keys, c.height_m / src.height_m, to_local)
        if role == "target" and spec.dressing == "addon":
            fits = {label: None for label in source_cloths}
        else:
            fits = hand_fits(spec, c, shape)
        order: list[tuple[bpy.types.Object, list[bpy.types.Object]]] = []
        for label, fitted in fits.items():
            cloth_name = f"{name} {label.capitalize()}"
            if fitted is None:  # Fit Target Cloth: the source's garment carried onto this body at rest
                objects = {"source_body": bodies["source"], "source_cloth": source_cloths[label],
                           "target_body": body}
                obj = Driver(fit_target_cloth(scene, objects, spec.rest_frame, cloth_name, "pin")).run()[0]
            else:
                obj = garment_object(cloth_name, fitted, coll, rig)
            weights = fitted.weights if fitted is not None else {}
            collides = label == "inner"
            if role == "source":
                source_cloths[label] = sim = simulated(obj, cloth_name, coll, rig, weights, spec, collides)
            else:
                dressed[label] = obj
                sim = simulated(obj, f"{cloth_name} (simulated)", coll, rig, weights, spec, collides)
                if spec.dressing != "settled":  # from the dressed shape at the rest frame
                    sim.modifiers["Cloth"].point_cache.frame_start = spec.rest_frame
                garments[label] = {"source_body": bodies["source"].name,
                                   "source_cloth": source_cloths[label].name,
                                   "target_body": body.name, "target_cloth": obj.name, "resim": sim.name}
            order.append((sim, [beneath for beneath, _ in order]))
        progress(f"{spec.name}: {name}, {c.height_m:.2f} m, {role}, {len(fits)} garment(s) of "
                 f"{len(obj.data.vertices)} vertices")
        # baked before the target is dressed (a fit reads the source's cloths at the rest frame);
        # the bakes stay without the inner layers' Collision modifiers, which neither a fit nor a
        # retarget must meet (see the module's docstring)
        seconds |= bake_in_order(scene, order, list(bodies.values()), progress)
        for cloth, _ in order:
            for modifier in [m for m in cloth.modifiers if m.type == "COLLISION"]:
                cloth.modifiers.remove(modifier)
    if spec.dressing == "settled":  # the dressed cloth is its own simulation at the rest frame
        scene.frame_set(spec.rest_frame)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        for label, obj in dressed.items():
            settled = bpy.data.objects[garments[label]["resim"]].evaluated_get(depsgraph).data
            buffer = np.empty(len(settled.vertices) * 3, dtype=np.float32)
            settled.vertices.foreach_get("co", buffer)  # both objects parented to the rig alike
            obj.data.vertices.foreach_set("co", buffer)
            obj.data.update()
    scene.frame_set(1)
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    total = time.perf_counter() - started
    progress(f"{spec.name}: built in {total:.1f} s, saved {path}")
    return {"path": str(path), "scene": asdict(spec), "kind": spec.kind, "garments": garments,
            "frames": [spec.rest_frame, spec.frames], "rest_frame": spec.rest_frame,
            "heights": {role: c.height_m for role, c in chars.items()},
            "simulation_seconds": seconds, "build_seconds": total}
