"""The per-figure measurements of ``make bench`` (bench/__main__.py) on a dense garment of
bench/dense_garments.py: a retarget in this process (Blender's floor, the marginal cost per frame,
the binding and setting up), the command in processes of its own (``--processes 1``,
``--processes 2`` and the default, the PC2 files compared, the peak memory of all its processes),
and the body-oriented step against Blender's Surface Deform.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from bench.dense_garments import LONG_FRAMES, world_frames

REPO = Path(__file__).resolve().parents[1]

#: Frames of the numpy path's memory run: frames are streamed, so its peak is reached early (and
#: 1000 frames of it would take a quarter of an hour).
NUMPY_MEMORY_FRAMES = 250


def job_for(scene, names: dict, frames: int, out: Path, dynamics: bool = False):
    import bpy

    from cloth_retarget.blender.jobs import single_job
    from cloth_retarget.core.options import RetargetOptions

    # the per-frame work without the drape: its one-time cost per target is timed apart (fit_drape.py)
    return single_job(scene, {role: bpy.data.objects[name] for role, name in names.items()}, (1, frames), 1,
                      str(out), dataclasses.replace(RetargetOptions(), drape=False, dynamics=dynamics))


def retarget_seconds(scene, names: dict, frames: int, out: Path, dynamics: bool = False
                     ) -> tuple[float, dict]:
    """Wall seconds of one retarget of frames 1..``frames`` in this process (binding included),
    with the dynamics pass or without, and its report."""
    from cloth_retarget.blender import runs
    from cloth_retarget.blender.stages import Driver

    job = job_for(scene, names, frames, out, dynamics)
    started = time.perf_counter()
    report = Driver(runs.retarget(job, rebind=True)).run()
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


def command(blend: Path, names: dict, frames: int, count: int, out: Path, memory: bool = False,
            environment: dict | None = None) -> dict:
    """The headless command on ``blend`` in processes of its own (``environment`` added to
    theirs): wall seconds, and with ``memory`` the peak resident memory of all its processes
    added up (each one's peak)."""
    args = [sys.executable, "-m", "cloth_retarget", str(blend)]
    for role, name in names.items():
        args += [f"--{role.replace('_', '-')}", name]
    args += ["--frames", "1", str(frames), "--rest-frame", "1", "--output", str(out),
             "--report", str(out.with_suffix(".json")), "--processes", str(count), "--no-drape"]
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


def garment_row(scene, saved: Path, case: dict, out: Path) -> dict:
    """The table's row of one garment (a case of bench/dense_garments.py): this process's
    retarget and Blender's floor, the body-oriented step against Surface Deform, and the command
    on ``saved`` with ``--processes 1``, ``--processes 2`` and the default processes
    (``--processes 0``) over 97 frames and the longest run (their PC2 files compared)."""
    names, level = case["names"], case["level"]
    floor = floor_seconds_per_frame(scene, names, 97)
    short, _ = retarget_seconds(scene, names, 25, out / f"short_L{level}.pc2")
    long, report = retarget_seconds(scene, names, 97, out / f"long_L{level}.pc2")
    marginal = (long - short) / (97 - 25)
    # with the pass: its segments' warm-ups make the frames of a short run cost more than a long one's
    short_pass, _ = retarget_seconds(scene, names, 25, out / f"short_pass_L{level}.pc2", dynamics=True)
    long_pass, _ = retarget_seconds(scene, names, 97, out / f"long_pass_L{level}.pc2", dynamics=True)
    marginal_pass = (long_pass - short_pass) / (97 - 25)
    ours, surface_deform = body_oriented_and_surface_deform(scene, names, 25)
    lengths = (25, 97, LONG_FRAMES) if level == 0 else (25, 97)
    longest = max(lengths)
    # --processes 0: the default, as many processes as the job's size pays for (cli/processes.py)
    pairs = dict.fromkeys([*((count, frames) for count in (1, 2) for frames in lengths), (0, 97),
                           (0, longest)])
    runs = {(count, frames): command(saved, names, frames, count,
                                     out / f"processes{count}_{frames}_L{level}.pc2")
            for count, frames in pairs}
    same = all(runs[(1, frames)]["pc2"].read_bytes() == runs[(count, frames)]["pc2"].read_bytes()
               for count, frames in runs if count != 1)
    two = runs[(2, longest)]
    two_marginal = (two["seconds"] - runs[(2, 25)]["seconds"]) / (longest - 25)
    return {"garment": ["demo", "4x", "16x"][level] if level < 3 else f"{4 ** level}x",
            "vertices": case["vertices"], "simulation_ms": 1000 * case["simulation_seconds_per_frame"],
            "floor_ms": 1000 * floor, "retarget_ms": 1000 * marginal,
            "with_pass_ms": 1000 * marginal_pass,
            "compute_us_per_vertex_frame": 1e6 * (marginal - floor) / case["vertices"],
            "setup_s": report.seconds["setup"], "body_oriented_ms": 1000 * ours,
            "surface_deform_ms": 1000 * surface_deform,
            "stages_ms": {k: 1000 * v / 97 for k, v in report.seconds.items()},
            "queries_per_vertex_frame": report.rows[0].counts["nearest_queries"] / 97 / case["vertices"],
            "commands": {f"processes {count}, {frames} frames": {"seconds": run["seconds"],
                                                           "processes": run["processes"]}
                         for (count, frames), run in runs.items()},
            "processes_2_speedup": {frames: runs[(1, frames)]["seconds"] / runs[(2, frames)]["seconds"]
                               for _, frames in runs if _ == 2},
            "default_vs_one": {frames: {"ratio": runs[(0, frames)]["seconds"] / runs[(1, frames)]["seconds"],
                                        "processes": runs[(0, frames)]["processes"]}
                               for count, frames in runs if count == 0},
            "processes_2_marginal_ms": 1000 * two_marginal, "same_pc2": same}


def memory_figures(saved: Path, bodies: dict, memory_case: dict, out: Path) -> dict:
    """The peak memory, all processes together, of the command with ``--processes 2`` on the memory
    figure's garment: ``LONG_FRAMES`` frames on the compiled kernels, ``NUMPY_MEMORY_FRAMES`` on
    the numpy path."""
    names = {**bodies, "source_cloth": memory_case["source_cloth"],
             "target_cloth": memory_case["target_cloth"]}
    memory = command(saved, names, LONG_FRAMES, 2, out / "memory.pc2", memory=True)
    numpy_memory = command(saved, names, NUMPY_MEMORY_FRAMES, 2, out / "memory_numpy.pc2", memory=True,
                           environment={"CLOTH_RETARGET_KERNELS": "numpy"})
    return {"vertices": memory_case["vertices"], "frames": LONG_FRAMES, "processes": memory["processes"],
            "peak_mib": memory["peak_mib"], "seconds": memory["seconds"],
            "numpy_frames": NUMPY_MEMORY_FRAMES, "numpy_peak_mib": numpy_memory["peak_mib"]}
