"""The scene of ``make bench`` (bench/__main__.py): the demo's (cached), and in it the demo skirt
and denser ones on the child target, each played from a PC2 on the source as a captured cloth.

The dense garments are the demo skirt subdivided further (:class:`Garments`); their source
motion is the demo's simulated skirt subdivided the same way, repeated up to ``LONG_FRAMES``
(:func:`dense_case`, the dance made cyclic by :func:`make_cyclic`). With ``simulate``, Blender's
cloth solver simulates each on the target with the demo's settings
(:func:`simulation_seconds_per_frame`). :func:`add_garments` adds every garment of a run and the
garment of the memory figure, and saves the file the commands open.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

SOURCE, TARGET = "Woman", "Child"
LONG_FRAMES = 1000
MEMORY_VERTICES = 40_000


def resample_rows(grid: np.ndarray, rows: int) -> np.ndarray:
    """Grid (R, M, C) resampled to ``rows`` rows, linearly along the open direction."""
    old = np.linspace(0.0, 1.0, grid.shape[0])
    new = np.linspace(0.0, 1.0, rows)
    flat = grid.reshape(grid.shape[0], -1)
    return np.stack([np.interp(new, old, column) for column in flat.T], axis=1).reshape(rows, *grid.shape[1:])


class Garments:
    """Denser versions of the demo skirt: ``make(level)`` gives a dense grid of any (R, M, C) grid."""

    def __init__(self, rows: int, cols: int):
        self.shape = (rows, cols)

    def make(self, values: np.ndarray, levels: int, rows: int | None = None) -> np.ndarray:
        from demo.skirt import subdivide

        grid = subdivide(values.reshape(*self.shape, -1), levels)
        if rows is not None:
            grid = resample_rows(grid, rows)
        return grid

    @staticmethod
    def faces(grid: np.ndarray) -> np.ndarray:
        from demo.skirt import grid_faces

        return grid_faces(grid.shape[0], grid.shape[1])


def new_mesh_object(scene, name: str, vertices: np.ndarray, faces: np.ndarray):
    from demo.blender_objects import new_mesh, new_object

    return new_object(name, new_mesh(name, vertices, faces), scene.collection)


def vertex_group_weights(obj) -> dict[str, np.ndarray]:
    weights = {group.name: np.zeros(len(obj.data.vertices)) for group in obj.vertex_groups}
    names = [group.name for group in obj.vertex_groups]
    for vertex in obj.data.vertices:
        for element in vertex.groups:
            weights[names[element.group]][vertex.index] = element.weight
    return weights


def set_vertex_groups(obj, weights: dict[str, np.ndarray]) -> None:
    """Dense weights (N,) per group; those above 1e-4 become the group."""
    from demo.blender_objects import add_vertex_groups

    add_vertex_groups(obj, {name: (np.flatnonzero(values > 1e-4), values[values > 1e-4])
                            for name, values in weights.items()})


def world_frames(obj, frames: range) -> np.ndarray:
    """Evaluated world positions (F, N, 3) of ``obj`` over ``frames``."""
    import bpy

    from cloth_retarget.blender.mesh_io import MeshSample

    scene = bpy.context.scene
    out = []
    for frame in frames:
        scene.frame_set(frame)
        out.append(MeshSample.read(obj, bpy.context.evaluated_depsgraph_get()).world)
    return np.array(out)


def make_cyclic(rig) -> None:
    """The dance repeats (for the 1000-frame runs)."""
    from bpy_extras import anim_utils

    animation = rig.animation_data
    channelbag = anim_utils.action_get_channelbag_for_slot(animation.action, animation.action_slot)
    for curve in channelbag.fcurves:
        if not any(m.type == "CYCLES" for m in curve.modifiers):
            curve.modifiers.new("CYCLES")


def dense_case(scene, facts: dict, level: int, rows: int | None, source_motion: np.ndarray,
               frames: int, out: Path, simulate: int) -> dict:
    """Add a garment ``level`` subdivisions denser (and resampled to ``rows``) to the scene:
    source cloth played from a PC2, target cloth at rest, and a cloth simulation on the target.
    Returns the names and the simulation's seconds per frame."""
    import bpy

    from cloth_retarget.core.files import Outputs
    from cloth_retarget.core.pc2 import PC2Writer
    from demo.blender_objects import add_cloth

    target = facts["characters"][TARGET]
    garments = Garments(*grid_shape(bpy.data.objects[target["skirt"]]))
    tag = f"L{level}" + (f"r{rows}" if rows else "")
    motion = np.array([garments.make(frame, level, rows) for frame in source_motion])
    faces = garments.faces(motion[0])
    flat = motion.reshape(len(motion), -1, 3)
    source_cloth = new_mesh_object(scene, f"{SOURCE} Skirt {tag}", flat[0], faces)
    pc2 = out / f"source_{tag}.pc2"
    with Outputs() as outputs:  # the dance repeats; streamed, not tiled in memory
        writer = PC2Writer(outputs.open(pc2), flat.shape[1], 1)
        for frame in range(frames):
            writer.write(flat[frame % len(flat)])
        writer.finish()
    modifier = source_cloth.modifiers.new("Captured", "MESH_CACHE")
    modifier.cache_format, modifier.filepath, modifier.frame_start = "PC2", str(pc2), 1
    target_skirt = bpy.data.objects[target["skirt"]]
    rest = world_frames(target_skirt, range(1, 2))[0]
    target_grid = garments.make(rest, level, rows).reshape(-1, 3)
    target_cloth = new_mesh_object(scene, f"{TARGET} Skirt {tag}", target_grid, faces)
    seconds = float("nan")
    if simulate:
        simulated = bpy.data.objects[target["skirt_simulated"]]
        sim = new_mesh_object(scene, f"{TARGET} Skirt {tag} (simulated)", target_grid, faces)
        sim.parent = simulated.parent
        sim.matrix_parent_inverse = sim.parent.matrix_world.inverted()
        weights = {name: garments.make(values, level, rows).ravel()
                   for name, values in vertex_group_weights(simulated).items()}
        set_vertex_groups(sim, weights)
        sim.modifiers.new("Armature", "ARMATURE").object = simulated.parent
        add_cloth(sim, bpy.data.collections[target["collection"]], simulate + 1, 10)
        seconds = simulation_seconds_per_frame(sim, simulate)
        bpy.data.objects.remove(sim)
    return {"source_cloth": source_cloth.name, "target_cloth": target_cloth.name,
            "vertices": len(target_grid), "simulation_seconds_per_frame": seconds}


def grid_shape(skirt) -> tuple[int, int]:
    """(rows, columns) of the skirt's periodic grid: its two boundary rings are a row each."""
    edges = np.array([e.vertices[:] for e in skirt.data.edges])
    faces_per_edge = {}
    for polygon in skirt.data.polygons:
        for key in polygon.edge_keys:
            faces_per_edge[key] = faces_per_edge.get(key, 0) + 1
    columns = sum(1 for count in faces_per_edge.values() if count == 1) // 2
    assert len(edges) and len(skirt.data.vertices) % columns == 0
    return len(skirt.data.vertices) // columns, columns


def simulation_seconds_per_frame(cloth, frames: int) -> float:
    """Blender's cloth solver on ``cloth`` in a scene of its own (its body comes along as the
    collider it depends on): wall seconds per simulated frame, frames 2..frames+1."""
    import bpy

    scene = bpy.data.scenes.new("bench simulation")
    try:
        scene.frame_start, scene.frame_end = 1, frames + 1
        scene.collection.objects.link(cloth)
        scene.frame_set(1)
        started = time.perf_counter()
        for frame in range(2, frames + 2):
            scene.frame_set(frame)
        return (time.perf_counter() - started) / frames
    finally:
        bpy.data.scenes.remove(scene)


def demo_scene() -> tuple[Path, dict]:
    """The demo scene the bench starts from (built once and cached, demo/__main__.py) and its
    facts."""
    from demo.__main__ import cached_scene
    from demo.makehuman import default_cache_dir

    return cached_scene(default_cache_dir().parent, print, frames=97, subdivisions=1,
                        targets=("Man", "Child"), quality=10, garment="skirt")


@dataclass
class DenseGarments:
    """What :func:`add_garments` added: the bodies' names by role, a case per level (its names
    by role, ``level``, ``vertices``, the simulation's seconds per frame), the memory figure's
    garment and the saved .blend."""

    bodies: dict
    cases: list[dict]
    memory_case: dict
    saved: Path


def add_garments(scene, facts: dict, levels: list[int], out: Path) -> DenseGarments:
    """Into the open demo ``scene`` (its ``facts``): the garment of each of ``levels`` with its
    simulation timed, and the memory figure's of about ``MEMORY_VERTICES``; the scene played
    over ``LONG_FRAMES`` and saved to ``out``/bench.blend (what the commands open)."""
    import bpy

    scene.frame_end = LONG_FRAMES
    for info in facts["characters"].values():
        make_cyclic(bpy.data.objects[info["rig"]])
    source_motion = world_frames(bpy.data.objects[facts["characters"][SOURCE]["skirt"]], range(1, 98))
    bodies = {"source_body": facts["characters"][SOURCE]["body"],
              "target_body": facts["characters"][TARGET]["body"]}
    cases = []
    for level in levels:
        case = dense_case(scene, facts, level, None, source_motion, LONG_FRAMES, out,
                          {0: 24, 1: 8}.get(level, 3))
        cases.append({**case, "level": level, "names": {**bodies, "source_cloth": case["source_cloth"],
                                                         "target_cloth": case["target_cloth"]}})
    columns = grid_shape(bpy.data.objects[facts["characters"][TARGET]["skirt"]])[1] * 4
    memory_case = dense_case(scene, facts, 2, int(np.ceil(MEMORY_VERTICES / columns)), source_motion,
                             LONG_FRAMES, out, 0)
    saved = out / "bench.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(saved))  # what the commands open
    return DenseGarments(bodies, cases, memory_case, saved)
