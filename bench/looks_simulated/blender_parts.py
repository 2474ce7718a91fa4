"""Blender data of the evaluation scenes: meshes, objects, weights, the cloth and collision
modifiers, bakes, and evaluated positions."""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import bpy
import numpy as np


@dataclass(frozen=True)
class ClothSettings:
    """Blender cloth settings of a garment (cotton-like; the same for a garment's source,
    re-simulation and noisy re-simulation)."""

    quality: int = 6
    mass: float = 0.3
    stiffness: float = 15.0  #: tension, compression and shear
    bending: float = 0.5
    air_damping: float = 1.0
    distance: float = 0.004  #: the cloth's collision distance (m)
    body_thickness: float = 0.002  #: a collider's outer thickness (m)
    self_collision: bool = False  #: for garments whose parts meet (sleeves and torso, two legs)
    self_distance: float = 0.004  #: the distance self-collision keeps (m)
    collision_quality: int = 2  #: collision passes per step (more keep a fast limb from passing through)


def new_object(name: str, data: bpy.types.ID | None, collection: bpy.types.Collection) -> bpy.types.Object:
    obj = bpy.data.objects.new(name, data)
    collection.objects.link(obj)
    return obj


def new_mesh(name: str, vertices: np.ndarray, faces: np.ndarray) -> bpy.types.Mesh:
    """A mesh of ``vertices`` (N, 3) and quads or triangles ``faces`` (F, k), validated."""
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(np.asarray(vertices, dtype=float).tolist(), [], np.asarray(faces).tolist())
    if mesh.validate(verbose=False):
        raise RuntimeError(f"mesh {name} was invalid")
    mesh.shade_smooth()
    return mesh


def set_weights(obj: bpy.types.Object, name: str, weights: np.ndarray) -> None:
    """Vertex group ``name`` with ``weights`` (N,), where they are not 0 (one call per value)."""
    group = obj.vertex_groups.get(name) or obj.vertex_groups.new(name=name)
    for value in np.unique(weights[weights > 0]):
        group.add(np.flatnonzero(weights == value).tolist(), float(value), "REPLACE")


def add_cloth(obj: bpy.types.Object, colliders: bpy.types.Collection, frames: tuple[int, int],
              settings: ClothSettings) -> None:
    """A Cloth modifier pinned by the vertex group "pin", colliding with ``colliders`` only,
    simulating ``frames`` (first, last)."""
    cloth = obj.modifiers.new("Cloth", "CLOTH")
    s = cloth.settings
    s.quality = settings.quality
    s.mass = settings.mass
    s.air_damping = settings.air_damping
    s.tension_stiffness = s.compression_stiffness = s.shear_stiffness = settings.stiffness
    s.bending_stiffness = settings.bending
    s.vertex_group_mass = "pin"
    c = cloth.collision_settings
    c.use_collision = True
    c.distance_min = settings.distance
    c.collision_quality = settings.collision_quality
    c.use_self_collision = settings.self_collision
    c.self_distance_min = settings.self_distance
    c.collection = colliders
    cloth.point_cache.frame_start, cloth.point_cache.frame_end = frames


def add_collision(obj: bpy.types.Object, settings: ClothSettings) -> None:
    obj.modifiers.new("Collision", "COLLISION")
    obj.collision.thickness_outer = settings.body_thickness
    obj.collision.cloth_friction = 5.0


def copy_cloth(source: bpy.types.Modifier, target: bpy.types.Modifier) -> None:
    """Every writable setting of the Cloth modifier ``source`` (settings, collision settings,
    the point cache's frames) onto ``target``."""
    for a, b in ((source.settings, target.settings), (source.collision_settings, target.collision_settings)):
        for prop in a.bl_rna.properties:
            if not prop.is_readonly and prop.identifier != "rna_type":
                setattr(b, prop.identifier, getattr(a, prop.identifier))
    target.point_cache.frame_start = source.point_cache.frame_start
    target.point_cache.frame_end = source.point_cache.frame_end


@contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence Blender's C-level stdout (a bake prints a line per frame)."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def bake(scene: bpy.types.Scene, obj: bpy.types.Object) -> float:
    """Bake the cloth cache of ``obj``; wall seconds."""
    cache = obj.modifiers["Cloth"].point_cache
    started = time.perf_counter()
    override = {"scene": scene, "active_object": obj, "object": obj, "point_cache": cache}
    with _quiet_stdout(), bpy.context.temp_override(**override):
        bpy.ops.ptcache.bake(bake=True)
    if not cache.is_baked:
        raise RuntimeError(f"baking {obj.name} failed: {cache.info}")
    return time.perf_counter() - started


def bake_in_order(scene: bpy.types.Scene, cloths: list[bpy.types.Object], progress) -> dict[str, float]:
    """Bake ``cloths`` one after another (a garment after those it collides with), each with
    the Cloth modifiers of those not baked yet switched off (they would simulate along);
    seconds per cloth."""
    seconds = {}
    for i, obj in enumerate(cloths):
        for later in cloths[i + 1:]:
            later.modifiers["Cloth"].show_viewport = later.modifiers["Cloth"].show_render = False
        obj.modifiers["Cloth"].show_viewport = obj.modifiers["Cloth"].show_render = True
        seconds[obj.name] = bake(scene, obj)
        progress(f"  simulated {obj.name}: {seconds[obj.name]:.1f} s")
    return seconds


def world_positions(obj: bpy.types.Object, depsgraph: bpy.types.Depsgraph) -> np.ndarray:
    """The evaluated mesh's vertices in world space (V, 3)."""
    mesh = obj.evaluated_get(depsgraph).data
    local = np.empty(3 * len(mesh.vertices))
    mesh.vertices.foreach_get("co", local)
    matrix = np.array(obj.matrix_world)
    return local.reshape(-1, 3) @ matrix[:3, :3].T + matrix[:3, 3]


def mesh_positions(obj: bpy.types.Object) -> np.ndarray:
    """The object's own mesh (no modifiers) in world space (V, 3)."""
    local = np.empty(3 * len(obj.data.vertices))
    obj.data.vertices.foreach_get("co", local)
    matrix = np.array(obj.matrix_world)
    return local.reshape(-1, 3) @ matrix[:3, :3].T + matrix[:3, 3]


def triangles(mesh: bpy.types.Mesh) -> np.ndarray:
    """The mesh's triangles (T, 3) as Blender splits its polygons."""
    mesh.calc_loop_triangles()
    out = np.empty(3 * len(mesh.loop_triangles), dtype=np.int64)
    mesh.loop_triangles.foreach_get("vertices", out)
    return out.reshape(-1, 3)


def edges(mesh: bpy.types.Mesh) -> np.ndarray:
    out = np.empty(2 * len(mesh.edges), dtype=np.int64)
    mesh.edges.foreach_get("vertices", out)
    return out.reshape(-1, 2)
