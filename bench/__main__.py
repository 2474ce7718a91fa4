"""``python -m bench`` (``make bench``): speed, measured side by side in one run.

For the demo skirt and a 4x and 16x denser one, on the child target:

- Blender's floor: a pass over the frames that only changes the frame and reads what the
  retarget reads (the lean evaluation, no compute);
- the marginal cost per frame of a headless retarget in this process (the product's
  ``runs.retarget``: every step, collision and quality passes included; Blender's start and
  the file load excluded), from two runs of different lengths; our compute is that less the
  floor, per vertex and frame; the binding and setting up, in seconds;
- the command (``python -m cloth_retarget``) with ``--jobs 1`` and ``--jobs 2`` on the same
  saved scene: wall seconds, their ratio, the PC2 files compared byte for byte, and the marginal
  cost per frame with two processes against Blender's cloth solver simulating the same garment
  on the target (the demo's settings);
- the body-oriented deformation (step 2) against Blender's Surface Deform modifier;
- the peak memory, all processes together, of 1000 frames of a 40k-vertex garment with
  ``--jobs 2``;
- the body-oriented shape-key cache of 250 and 1000 frames played against a Mesh Cache of the
  same frames (bench/shape_key_playback.py);
- a crowd of targets in one run and on a Dask cluster (bench/crowd.py);
- the live preview's latency on the demo skirt (bench/preview_latency.py);
- the one-time costs of Fit Target Cloth and the drape per target (bench/fit_drape.py);
- the compiled kernels: numba's import, their first compile and their load from numba's cache
  (bench/kernels.py); the peak memory above again on the numpy path (no kernels).

Every figure runs on the compiled kernels (core/compiled/) where numba imports, as the add-on does;
the first line says which path ran.

The dense garments are the demo skirt subdivided further; their source motion is the demo's
simulated skirt subdivided the same way, played as a point cache (a captured cloth).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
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
#: Frames of the numpy path's memory run: frames are streamed, so its peak is reached early (and
#: 1000 frames of it would take a quarter of an hour).
NUMPY_MEMORY_FRAMES = 250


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


def job_for(scene, names: dict, frames: int, out: Path):
    import bpy

    from cloth_retarget.blender.jobs import single_job
    from cloth_retarget.core.options import RetargetOptions

    # the per-frame work without the drape: its one-time cost per target is timed apart (fit_drape.py)
    return single_job(scene, {role: bpy.data.objects[name] for role, name in names.items()}, (1, frames), 1,
                      str(out), dataclasses.replace(RetargetOptions(), drape=False))


def retarget_seconds(scene, names: dict, frames: int, out: Path) -> tuple[float, dict]:
    """Wall seconds of one retarget of frames 1..``frames`` in this process (binding included),
    and its report."""
    from cloth_retarget.blender import runs
    from cloth_retarget.blender.stages import Task

    job = job_for(scene, names, frames, out)
    started = time.perf_counter()
    report = Task(runs.retarget(job, rebind=True)).run()
    return time.perf_counter() - started, report


def floor_seconds_per_frame(scene, names: dict, frames: int) -> float:
    """Blender's own work per frame: changing the frame and reading the inputs as the retarget
    does (the same lean evaluation and reads), with no compute."""
    from cloth_retarget.blender.inputs import Inputs

    job = job_for(scene, names, frames, Path("/nonexistent.pc2"))
    with Inputs(job, writes_output=False) as inputs:
        started = time.perf_counter()
        for frame in job.frames:
            inputs.read_frame(frame)
        return (time.perf_counter() - started) / frames


def command(blend: Path, names: dict, frames: int, jobs: int, out: Path, memory: bool = False,
            environment: dict | None = None) -> dict:
    """The headless command on ``blend`` in processes of its own (``environment`` added to
    theirs): wall seconds, and with ``memory`` the peak resident memory of all its processes
    added up (each one's peak)."""
    args = [sys.executable, "-m", "cloth_retarget", str(blend)]
    for role, name in names.items():
        args += [f"--{role.replace('_', '-')}", name]
    args += ["--frames", "1", str(frames), "--rest-frame", "1", "--output", str(out),
             "--report", str(out.with_suffix(".json")), "--jobs", str(jobs), "--no-drape"]
    started = time.perf_counter()
    process = subprocess.Popen(args, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                               env={**os.environ, **(environment or {})})
    peaks: dict[int, float] = {}
    while process.poll() is None:
        if memory:
            for pid in (process.pid, *descendants(process.pid)):
                peaks[pid] = max(peaks.get(pid, 0.0), resident_peak_mib(pid))
        time.sleep(0.05)
    seconds = time.perf_counter() - started
    if process.returncode != 0:
        raise RuntimeError(f"{' '.join(args)} failed: {process.stderr.read()}")
    report = json.loads(out.with_suffix(".json").read_text())
    return {"seconds": seconds, "processes": report["processes"], "peak_mib": sum(peaks.values()),
            "pc2": out}


def descendants(pid: int) -> list[int]:
    children = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            if int(stat.read_text().rsplit(")", 1)[1].split()[1]) == pid:
                children.append(int(stat.parent.name))
        except (OSError, ValueError, IndexError):
            continue
    return children + [grandchild for child in children for grandchild in descendants(child)]


def resident_peak_mib(pid: int) -> float:
    """A process's peak resident memory so far (VmHWM), 0 once it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return 0.0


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
    theirs = surface_deform_seconds_per_frame(scene, names["target_cloth"], names["target_body"], (1, frames),
                                              1)
    return ours, theirs


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=REPO / "out" / "bench")
    parser.add_argument("--levels", type=int, nargs="+", default=[0, 1, 2],
                        help="extra subdivisions of the demo skirt: 0 = demo, 1 = 4x, 2 = 16x")
    parser.add_argument("--rows-only", action="store_true",
                        help="only the table's rows (a quick subset: no memory, playback, crowd, preview, "
                        "fit)")
    args = parser.parse_args(argv)
    from bench.throughput import parallel_throughput

    throughput = parallel_throughput()
    print(f"bench: this machine does {throughput:.2f}x the work of one process with two side by side",
          flush=True)
    from bench import kernels as kernel_bench

    compiling = kernel_bench.measure()
    print(f"bench: {compiling['status']}", flush=True)

    import bpy

    import cloth_retarget
    from bench import crowd, fit_drape, preview_latency, shape_key_playback
    from cloth_retarget.blender import kernels

    for _ in kernels.compile_kernels():  # once per process, as every run does first: not a frame's cost
        pass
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
    bodies = {"source_body": facts["characters"][SOURCE]["body"],
              "target_body": facts["characters"][TARGET]["body"]}
    cases = []
    for level in args.levels:
        case = dense_case(scene, facts, level, None, source_motion, LONG_FRAMES, out,
                          {0: 24, 1: 8}.get(level, 3))
        cases.append({**case, "level": level, "names": {**bodies, "source_cloth": case["source_cloth"],
                                                         "target_cloth": case["target_cloth"]}})
    columns = grid_shape(bpy.data.objects[facts["characters"][TARGET]["skirt"]])[1] * 4
    memory_case = dense_case(scene, facts, 2, int(np.ceil(MEMORY_VERTICES / columns)), source_motion,
                             LONG_FRAMES, out, 0)
    saved = out / "bench.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(saved))  # what the commands open

    rows = []
    for case in cases:
        names, level = case["names"], case["level"]
        floor = floor_seconds_per_frame(scene, names, 97)
        short, _ = retarget_seconds(scene, names, 25, out / f"short_L{level}.pc2")
        long, report = retarget_seconds(scene, names, 97, out / f"long_L{level}.pc2")
        marginal = (long - short) / (97 - 25)
        ours, surface_deform = body_oriented_and_surface_deform(scene, names, 25)
        runs = {(jobs, frames): command(saved, names, frames, jobs, out / f"jobs{jobs}_{frames}_L{level}.pc2")
                for jobs in (1, 2) for frames in ((25, 97, LONG_FRAMES) if level == 0 else (25, 97))}
        longest = max(frames for _, frames in runs)
        same = all(runs[(1, frames)]["pc2"].read_bytes() == runs[(2, frames)]["pc2"].read_bytes()
                   for frames in {frames for _, frames in runs})
        two = runs[(2, longest)]
        two_marginal = (two["seconds"] - runs[(2, 25)]["seconds"]) / (longest - 25)
        row = {"garment": ["demo", "4x", "16x"][level] if level < 3 else f"{4 ** level}x",
               "vertices": case["vertices"], "simulation_ms": 1000 * case["simulation_seconds_per_frame"],
               "floor_ms": 1000 * floor, "retarget_ms": 1000 * marginal,
               "compute_us_per_vertex_frame": 1e6 * (marginal - floor) / case["vertices"],
               "setup_s": report.seconds["setup"], "body_oriented_ms": 1000 * ours,
               "surface_deform_ms": 1000 * surface_deform,
               "stages_ms": {k: 1000 * v / 97 for k, v in report.seconds.items()},
               "queries_per_vertex_frame": report.rows[0].counts["nearest_queries"] / 97 / case["vertices"],
               "commands": {f"jobs {jobs}, {frames} frames": {"seconds": run["seconds"],
                                                              "processes": run["processes"]}
                            for (jobs, frames), run in runs.items()},
               "jobs_2_speedup": {frames: runs[(1, frames)]["seconds"] / runs[(2, frames)]["seconds"]
                                  for _, frames in runs if _ == 2},
               "jobs_2_marginal_ms": 1000 * two_marginal, "same_pc2": same}
        rows.append(row)
        print(json.dumps(row), flush=True)
    if args.rows_only:
        print_table(throughput, rows, None, [])
        return 0
    memory = command(saved, {**bodies, "source_cloth": memory_case["source_cloth"],
                             "target_cloth": memory_case["target_cloth"]}, LONG_FRAMES, 2, out / "memory.pc2",
                     memory=True)
    numpy_memory = command(saved, {**bodies, "source_cloth": memory_case["source_cloth"],
                                   "target_cloth": memory_case["target_cloth"]}, NUMPY_MEMORY_FRAMES, 2,
                           out / "memory_numpy.pc2", memory=True,
                           environment={"CLOTH_RETARGET_KERNELS": "numpy"})
    memory = {"vertices": memory_case["vertices"], "frames": LONG_FRAMES, "processes": memory["processes"],
              "peak_mib": memory["peak_mib"], "seconds": memory["seconds"],
              "numpy_frames": NUMPY_MEMORY_FRAMES, "numpy_peak_mib": numpy_memory["peak_mib"]}
    playback = [shape_key_playback.measure(frames, shape_key_playback.VERTICES)
                for frames in (250, LONG_FRAMES)]
    crowd_figures = crowd.measure(out / "crowd")
    preview = preview_latency.measure()
    fits = [row for garment in ("top", "skirt") for row in fit_drape.measure(garment)]
    (out
     / "bench.json").write_text(json.dumps({"parallel_throughput": throughput, "rows": rows, "memory": memory,
                                                "playback": playback, "crowd": crowd_figures,
                                                "preview": preview,
                                                "fit_drape": fits, "kernels": compiling}, indent=2,
                                               default=str))
    print_table(throughput, rows, memory, playback)
    kernel_bench.print_figures(compiling)
    crowd.print_figures(crowd_figures)
    preview_latency.print_figures(preview)
    fit_drape.print_rows(fits)
    cloth_retarget.unregister()
    return 0


def print_table(throughput: float, rows: list[dict], memory: dict | None, playback: list[dict]) -> None:
    print()
    print(f"Two processes side by side do {throughput:.2f}x the work of one on this machine (a busy loop, no "
          "memory traffic): what any speed-up from --jobs 2 or two Dask workers is bounded by.")
    print("| garment | vertices | floor ms/frame | retarget ms/frame (goal <= 2.5x floor at the demo's size) "
          "| compute us per vertex-frame (goal <= 5) | bind + setup s | cloth sim ms/frame | --jobs 2 "
          "ms/frame | sim / --jobs 2 (goal >= 30 demo, 60 16x) | --jobs 2 speedup, 97 frames (goal >= 1.7) | "
          "same PC2 |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |")
    for row in rows:
        print(f"| {row['garment']} | {row['vertices']} | {row['floor_ms']:.1f} | {row['retarget_ms']:.1f} "
              f"({row['retarget_ms'] / row['floor_ms']:.1f}x) | {row['compute_us_per_vertex_frame']:.2f} "
              f"| {row['setup_s']:.2f} | {row['simulation_ms']:.0f} | {row['jobs_2_marginal_ms']:.1f} "
              f"| {row['simulation_ms'] / row['jobs_2_marginal_ms']:.1f} | {row['jobs_2_speedup'][97]:.2f} "
              f"| {'yes' if row['same_pc2'] else 'NO'} |")
    print()
    demo = rows[0]
    if LONG_FRAMES in demo["jobs_2_speedup"]:
        print(f"{LONG_FRAMES} frames of the demo garment: --jobs 2 is "
              f"{demo['jobs_2_speedup'][LONG_FRAMES]:.2f}x as fast as --jobs 1 "
              f"({demo['commands'][f'jobs 1, {LONG_FRAMES} frames']['seconds']:.1f} s and "
              f"{demo['commands'][f'jobs 2, {LONG_FRAMES} frames']['seconds']:.1f} s, Blender's start "
              "included)")
    print("Where a demo frame goes (ms, this process): " + ", ".join(
        f"{name} {ms:.2f}" for name, ms in sorted(demo["stages_ms"].items(), key=lambda kv: -kv[1])
        if name not in ("total", "setup", "finish")) + f"; nearest-point queries per vertex and frame "
        f"{demo['queries_per_vertex_frame']:.2f}")
    print("Body-oriented step against Surface Deform (ms/frame): " + ", ".join(
        f"{row['garment']} {row['body_oriented_ms']:.3f} vs {row['surface_deform_ms']:.3f}" for row in rows))
    if memory is None:
        return
    print(f"{memory['frames']} frames of a {memory['vertices']}-vertex garment with --jobs 2 "
          f"({memory['processes']} processes): peak memory {memory['peak_mib']:.0f} MiB, all processes "
          f"together (goal < 2048), {memory['seconds']:.0f} s; on the numpy path ({memory['numpy_frames']} "
          f"frames) {memory['numpy_peak_mib']:.0f} MiB (goal: the kernels' no more)")
    for row in playback:
        print(f"Shape-key cache of {row['frames']} frames ({row['vertices']} vertices): "
              f"{row['shape_keys_ms']:.3f} ms/frame, a Mesh Cache of the same {row['mesh_cache_ms']:.3f} "
              f"({row['ratio']:.2f}x; goal <= 2x)")


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
