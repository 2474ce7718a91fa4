"""Blender data of the demo scene: meshes, objects, vertex groups, armatures and skinning, the
cloth and collision modifiers, and baking a cloth's cache (its per-frame output silenced)."""

from __future__ import annotations

import os
import sys
import time
from contextlib import contextmanager
from typing import Iterator, Mapping

import bpy
import numpy as np

from demo import makehuman as mh

#: Cloth "distance" and body collision "outer thickness" (m); Blender adds the two.
CLOTH_DISTANCE = 0.004
BODY_THICKNESS = 0.001


def new_mesh(name: str, vertices: np.ndarray, faces: np.ndarray) -> bpy.types.Mesh:
    """A mesh of ``vertices`` (N,3) and polygons ``faces`` (F,k), validated, shaded smooth."""
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(vertices))
    mesh.vertices.foreach_set("co", np.ascontiguousarray(vertices, dtype=np.float32).ravel())
    mesh.loops.add(faces.size)
    mesh.loops.foreach_set("vertex_index", np.ascontiguousarray(faces, dtype=np.int32).ravel())
    mesh.polygons.add(len(faces))
    mesh.polygons.foreach_set("loop_start", np.arange(0, faces.size, faces.shape[1], dtype=np.int32))
    mesh.update(calc_edges=True)
    if mesh.validate(verbose=False):
        raise RuntimeError(f"mesh {name} was invalid")
    mesh.shade_smooth()
    return mesh


def new_object(name: str, data: bpy.types.ID | None, collection: bpy.types.Collection) -> bpy.types.Object:
    """An object of ``data`` (None: an empty) linked into ``collection``."""
    obj = bpy.data.objects.new(name, data)
    collection.objects.link(obj)
    return obj


def add_vertex_groups(obj: bpy.types.Object, weights: Mapping[str, tuple[np.ndarray, np.ndarray]]) -> None:
    """One ``VertexGroup.add`` per distinct weight of each group (there is no bulk setter)."""
    for name, (idx, w) in weights.items():
        if not len(idx):
            continue
        group = obj.vertex_groups.new(name=name)
        order = np.argsort(w, kind="stable")
        ws = w[order]
        breaks = np.flatnonzero(np.diff(ws)) + 1
        for chunk, value in zip(np.split(idx[order], breaks), ws[np.r_[0, breaks]]):
            group.add(chunk.tolist(), float(value), "REPLACE")


def new_armature(name: str, skeleton: mh.Skeleton, collection: bpy.types.Collection) -> bpy.types.Object:
    """An armature object with ``skeleton``'s bones (made in edit mode, which needs it active)."""
    rig = new_object(name, bpy.data.armatures.new(name), collection)
    rig.data.display_type = "STICK"
    rig.show_in_front = True
    view_layer = bpy.context.view_layer
    view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    bones = []
    for i, bone_name in enumerate(skeleton.names):
        bone = rig.data.edit_bones.new(bone_name)
        bone.head = skeleton.heads[i].tolist()
        bone.tail = skeleton.tails[i].tolist()
        bone.roll = float(skeleton.rolls[i])
        bones.append(bone)
    for i, bone in enumerate(bones):
        if skeleton.parents[i] >= 0:
            bone.parent = bones[skeleton.parents[i]]
            bone.use_connect = bool(skeleton.use_connect[i])
    bpy.ops.object.mode_set(mode="OBJECT")
    return rig


def add_skinning(obj: bpy.types.Object, rig: bpy.types.Object,
                 weights: Mapping[str, tuple[np.ndarray, np.ndarray]]) -> None:
    """``obj`` parented to ``rig`` and deformed by it: one vertex group per bone, an Armature modifier."""
    obj.parent = rig
    add_vertex_groups(obj, weights)
    modifier = obj.modifiers.new("Armature", "ARMATURE")
    modifier.object = rig


def add_pin_group(obj: bpy.types.Object, pin: np.ndarray) -> None:
    """The vertex group "pin" the cloth holds in place: weight 1 where ``pin`` (N,) > 0."""
    obj.vertex_groups.new(name="pin").add(np.flatnonzero(pin > 0).tolist(), 1.0, "REPLACE")


def add_cloth(obj: bpy.types.Object, colliders: bpy.types.Collection, frames: int, quality: int) -> None:
    """Cotton-like cloth, pinned by "pin", colliding with the ``colliders`` collection only."""
    cloth = obj.modifiers.new("Cloth", "CLOTH")
    s = cloth.settings
    s.quality = quality
    s.mass = 0.3
    s.air_damping = 1.0
    s.tension_stiffness = s.compression_stiffness = s.shear_stiffness = 15.0
    s.bending_stiffness = 0.5
    s.vertex_group_mass = "pin"
    c = cloth.collision_settings
    c.use_collision = True
    c.distance_min = CLOTH_DISTANCE
    c.use_self_collision = False
    c.collection = colliders
    cloth.point_cache.frame_start = 1
    cloth.point_cache.frame_end = frames


def add_collision(body: bpy.types.Object) -> None:
    """A Collision modifier on ``body`` for the cloth: ``BODY_THICKNESS`` outer thickness, friction 5."""
    body.modifiers.new("Collision", "COLLISION")
    body.collision.thickness_outer = BODY_THICKNESS
    body.collision.cloth_friction = 5.0


@contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence Blender's C-level stdout (the bake prints a line per frame)."""
    sys.stdout.flush()
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # a captured stdout: nothing to silence
        yield
        return
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
            yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, fd)
        os.close(saved)


def bake(scene: bpy.types.Scene, obj: bpy.types.Object) -> float:
    """Bake the cloth cache of ``obj`` alone (other modifiers as they are); wall seconds."""
    cache = obj.modifiers["Cloth"].point_cache
    t0 = time.perf_counter()
    override = dict(scene=scene, active_object=obj, object=obj, point_cache=cache)
    with _quiet_stdout(), bpy.context.temp_override(**override):
        bpy.ops.ptcache.bake(bake=True)
    seconds = time.perf_counter() - t0
    if not cache.is_baked:
        raise RuntimeError(f"baking {obj.name} failed: {cache.info}")
    return seconds
