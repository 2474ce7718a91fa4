"""``python -m bench`` (``make bench``): speed, measured side by side in one run.

For the demo skirt and a 4x and 16x denser one, on the child target:

- the marginal cost per frame of a headless retarget (the product's ``pipeline.retarget``: every step,
  collision and quality passes included; Blender's start and the file load excluded), from two
  runs of different lengths, against the cost per frame of simulating the same garment on the
  target with Blender's cloth solver (same settings as the demo's re-simulation);
- the body-oriented deformation (step 2) against Blender's Surface Deform modifier on the same
  garment and body (the modifier's own evaluation time);
- the cost per vertex and frame, also over 1000 frames;
- the peak memory of 1000 frames of a 40k-vertex garment (a separate process, so the figure is
  the retarget's alone).

The dense garments are the demo skirt subdivided further; their source motion is the demo's
simulated skirt subdivided the same way, played as a point cache (a captured cloth).
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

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


def retarget_seconds(scene, names: dict, frames: int, out: Path) -> tuple[float, dict]:
    """Wall seconds of one headless retarget of frames 1..``frames``, and its report."""
    import bpy

    from cloth_retarget.blender import pipeline
    from cloth_retarget.core.options import BindOptions, RetargetOptions

    job = pipeline.Job(scene=scene, objects={role: bpy.data.objects[name] for role, name in names.items()},
                       frame_start=1, frame_end=frames, rest_frame=1, bind_options=BindOptions(),
                       options=RetargetOptions(), pin_group="", output_path=str(out))
    pipeline.bind(job)
    started = time.perf_counter()
    report = pipeline.Task(pipeline.retarget(job)).run()
    return time.perf_counter() - started, report


def body_oriented_and_surface_deform(scene, names: dict, frames: int) -> tuple[float, float]:
    """Seconds per frame: our step 2 on the target body alone, and Surface Deform's evaluation."""
    import bpy

    from cloth_retarget.blender import binding_store
    from cloth_retarget.blender.mesh_io import evaluated_mesh, read_topology
    from cloth_retarget.core.body_oriented import body_oriented_cloth
    from demo.evaluate import surface_deform_seconds_per_frame

    stored = binding_store.load(scene)
    body = bpy.data.objects[names["target_body"]]
    scene.frame_set(1)
    triangles = read_topology(evaluated_mesh(body, bpy.context.evaluated_depsgraph_get())).triangles
    positions = world_frames(body, range(1, frames + 1))
    started = time.perf_counter()
    for frame_positions in positions:
        body_oriented_cloth(stored.target, frame_positions, triangles)
    ours = (time.perf_counter() - started) / frames
    theirs = surface_deform_seconds_per_frame(scene, names["target_cloth"], names["target_body"], (1, frames), 1)
    return ours, theirs


def peak_resident_mib() -> float:
    """This process's peak resident memory (VmHWM: unlike ru_maxrss, not inherited from the
    parent that started it)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def memory_child(blend: str, names: str, frames: int, out: str) -> None:
    """In a process of its own: one retarget; prints the peak resident memory as JSON."""
    import bpy

    import cloth_retarget

    bpy.ops.wm.open_mainfile(filepath=blend)
    cloth_retarget.register()
    before = peak_resident_mib()
    seconds, report = retarget_seconds(bpy.context.scene, json.loads(names), frames, Path(out))
    print(json.dumps({"peak_mib": peak_resident_mib(), "after_load_mib": before, "seconds": seconds,
                      "frames": report.quality["frames"], "vertices": report.vertices}))
    cloth_retarget.unregister()


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=REPO / "out" / "bench")
    parser.add_argument("--levels", type=int, nargs="+", default=[0, 1, 2],
                        help="extra subdivisions of the demo skirt: 0 = demo, 1 = 4x, 2 = 16x")
    parser.add_argument("--memory-child", nargs=4, metavar=("BLEND", "NAMES", "FRAMES", "OUT"),
                        help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.memory_child:
        blend, names, frames, out = args.memory_child
        memory_child(blend, names, int(frames), out)
        return 0

    import bpy

    import cloth_retarget
    from demo.__main__ import cached_scene
    from demo.makehuman import default_cache_dir

    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    blend, facts = cached_scene(default_cache_dir().parent, print, frames=97, subdivisions=1,
                                targets=("Man", "Child"), quality=10, garment="skirt")
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    cloth_retarget.register()
    scene = bpy.context.scene
    scene.frame_end = LONG_FRAMES
    for info in facts["characters"].values():
        make_cyclic(bpy.data.objects[info["rig"]])
    source_motion = world_frames(bpy.data.objects[facts["characters"][SOURCE]["skirt"]], range(1, 98))
    bodies = {"source_body": facts["characters"][SOURCE]["body"], "target_body": facts["characters"][TARGET]["body"]}
    rows = []
    for level in args.levels:
        simulate = {0: 24, 1: 8}.get(level, 3)
        case = dense_case(scene, facts, level, None, source_motion, LONG_FRAMES, out, simulate)
        names = {**bodies, "source_cloth": case["source_cloth"], "target_cloth": case["target_cloth"]}
        # files per garment: each garment's Mesh Cache keeps a file of its own vertex count
        short, _ = retarget_seconds(scene, names, 25, out / f"short_L{level}.pc2")
        long, report = retarget_seconds(scene, names, 97, out / f"long_L{level}.pc2")
        marginal = (long - short) / (97 - 25)
        ours, surface_deform = body_oriented_and_surface_deform(scene, names, 25)
        row = {"garment": ["demo", "4x", "16x"][level] if level < 3 else f"{4 ** level}x",
               "vertices": case["vertices"], "simulation_ms": 1000 * case["simulation_seconds_per_frame"],
               "retarget_ms": 1000 * marginal, "body_oriented_ms": 1000 * ours,
               "surface_deform_ms": 1000 * surface_deform,
               "stages_ms": {k: 1000 * v / 97 for k, v in report.seconds.items()}}
        if level == 0:
            thousand, _ = retarget_seconds(scene, names, LONG_FRAMES, out / "thousand.pc2")
            row["retarget_1000_frames_ms"] = 1000 * thousand / LONG_FRAMES
        rows.append(row)
        print(json.dumps(row), flush=True)
    # 40k vertices, 1000 frames, in a process of its own
    columns = grid_shape(bpy.data.objects[facts["characters"][TARGET]["skirt"]])[1] * 4
    grid_rows = int(np.ceil(MEMORY_VERTICES / columns))
    case = dense_case(scene, facts, 2, grid_rows, source_motion, LONG_FRAMES, out, 0)
    names = {**bodies, "source_cloth": case["source_cloth"], "target_cloth": case["target_cloth"]}
    memory_blend = out / "memory.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(memory_blend))
    done = subprocess.run([sys.executable, "-m", "bench", "--memory-child", str(memory_blend),
                           json.dumps(names), str(LONG_FRAMES), str(out / "memory.pc2")],
                          cwd=REPO, capture_output=True, text=True, check=True)
    memory = json.loads(done.stdout.strip().splitlines()[-1])
    (out / "bench.json").write_text(json.dumps({"rows": rows, "memory": memory}, indent=2))
    print_table(rows, memory)
    cloth_retarget.unregister()
    return 0


def print_table(rows: list[dict], memory: dict) -> None:
    print()
    print("| garment | vertices | cloth sim ms/frame | retarget ms/frame | sim / retarget (goal >= 100) "
          "| body-oriented ms | Surface Deform ms | ours / Surface Deform (goal <= 1) | us per vertex-frame |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for row in rows:
        print(f"| {row['garment']} | {row['vertices']} | {row['simulation_ms']:.0f} | {row['retarget_ms']:.1f} "
              f"| {row['simulation_ms'] / row['retarget_ms']:.1f} | {row['body_oriented_ms']:.3f} "
              f"| {row['surface_deform_ms']:.3f} | {row['body_oriented_ms'] / row['surface_deform_ms']:.2f} "
              f"| {1000 * row['retarget_ms'] / row['vertices']:.2f} |")
    demo = rows[0]
    if "retarget_1000_frames_ms" in demo:
        print(f"\n1000 frames of the demo garment: {demo['retarget_1000_frames_ms']:.1f} ms/frame "
              f"({1000 * demo['retarget_1000_frames_ms'] / demo['vertices']:.2f} us per vertex-frame)")
    print(f"1000 frames of a {memory['vertices']}-vertex garment: peak memory {memory['peak_mib']:.0f} MiB "
          f"({memory['after_load_mib']:.0f} MiB after loading Blender and the scene; goal < 2048), "
          f"{1000 * memory['seconds'] / memory['frames']:.0f} ms/frame")


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
