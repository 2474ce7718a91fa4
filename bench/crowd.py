"""``python -m bench.crowd``: the demo's crowd (the skirt on eight characters), side by side in
one run: one target alone, the crowd in one run in this process (the source's side of each frame
computed once), and the crowd's tasks on a Dask cluster of one and of two workers (a scheduler and
workers started here on 127.0.0.1, each task a ``python -m cloth_retarget`` process).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def crowd_scene(frames: int = 97):
    """The demo's crowd scene (cached), opened."""
    import bpy

    from demo.__main__ import cached_scene
    from demo.crowd import CROWD
    from demo.makehuman import default_cache_dir

    blend, facts = cached_scene(default_cache_dir().parent, print, frames=frames, subdivisions=1,
                                targets=CROWD, quality=10, garment="skirt", simulate_targets=False)
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    return blend, facts


def in_process(facts: dict, names: tuple[str, ...], out: Path) -> float:
    """Wall seconds of one retarget run of ``names`` (a crowd, or one target) in this process, with
    the default options."""
    import bpy

    from cloth_retarget.blender import runs
    from cloth_retarget.blender.stages import Driver
    from demo.crowd import job_for

    out.mkdir(parents=True, exist_ok=True)
    job = job_for(bpy.context.scene, facts, names, (facts["frame_start"], facts["frame_end"]), out)
    started = time.perf_counter()
    Driver(runs.retarget(job, rebind=True)).run()
    return time.perf_counter() - started


class Cluster:
    """A Dask scheduler and ``workers`` workers (one thread each) on 127.0.0.1, as processes."""

    def __init__(self, workers: int, folder: Path):
        dask = Path(sys.executable).with_name("dask")
        scheduler_file = folder / f"scheduler-{workers}.json"
        self.processes = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", "0",
                                            "--no-dashboard", "--scheduler-file", scheduler_file],
                                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
        deadline = time.monotonic() + 60
        while not scheduler_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        self.address = json.loads(scheduler_file.read_text())["address"]
        self.processes += [subprocess.Popen([dask, "worker", self.address, "--nthreads", "1",
                                             "--no-dashboard",
                                             "--local-directory", folder / f"w{workers}-{i}"],
                                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                           for i in range(workers)]
        from distributed import Client

        with Client(self.address, timeout="30s") as client:
            client.wait_for_workers(workers, timeout=60)

    def close(self) -> None:
        for process in reversed(self.processes):
            process.terminate()
        for process in self.processes:
            process.wait(30)


def on_dask(blend: Path, facts: dict, names: tuple[str, ...], address: str, out: Path) -> float:
    """Wall seconds of the crowd's command on the Dask cluster at ``address`` (tasks and join)."""
    out.mkdir(parents=True, exist_ok=True)
    source = facts["characters"][facts["source"]]
    args = [sys.executable, "-m", "cloth_retarget", str(blend), "--source-body", source["body"],
            "--source-cloth", source["skirt"], "--frames", str(facts["frame_start"]), str(facts["frame_end"]),
            "--rest-frame", str(facts["frame_start"]), "--output", str(out), "--report",
            str(out / "report.json"),
            "--dask", address]  # the default options, as the crowd in one process
    for name in names:
        info = facts["characters"][name]
        args += ["--target-body", info["body"], "--target-cloth", info["skirt"]]
    started = time.perf_counter()
    subprocess.run(args, cwd=REPO, check=True, capture_output=True)
    return time.perf_counter() - started


def measure(out: Path) -> dict:
    """The figures: ms per target-frame alone and in the crowd, the marginal cost of a target,
    and the crowd's seconds on one and two Dask workers."""
    from demo.crowd import CROWD

    blend, facts = crowd_scene()
    frames = facts["frame_end"] - facts["frame_start"] + 1
    alone = in_process(facts, CROWD[:1], out / "alone")
    two = in_process(facts, CROWD[:2], out / "two")
    crowd = in_process(facts, CROWD, out / "crowd")
    clusters = {}
    with tempfile.TemporaryDirectory() as folder:
        for workers in (1, 2):
            cluster = Cluster(workers, Path(folder))
            try:
                clusters[workers] = on_dask(blend, facts, CROWD, cluster.address, out / f"dask{workers}")
            finally:
                cluster.close()
    same = all((out / f"dask2/{facts['characters'][name]['skirt']}.pc2").read_bytes()
               == (out / f"crowd/{name}.pc2").read_bytes() for name in CROWD)
    per_frame = 1000 * alone / frames
    return {
        "targets": len(CROWD), "frames": frames, "alone_ms_per_frame": per_frame,
        "crowd_ms_per_target_frame": 1000 * crowd / frames / len(CROWD),
        "extra_target_ms_per_frame": 1000 * (crowd - two) / frames / (len(CROWD) - 2),
        "dask_seconds": clusters, "dask_speedup": clusters[1] / clusters[2], "dask_same_pc2": same,
    }


def print_figures(figures: dict) -> None:
    alone = figures["alone_ms_per_frame"]
    print(f"A crowd of {figures['targets']} targets, {figures['frames']} frames: one target alone "
          f"{alone:.1f} ms/frame; in the crowd {figures['crowd_ms_per_target_frame']:.1f} ms per "
          f"target-frame ({figures['crowd_ms_per_target_frame'] / alone:.2f}x); each target more "
          f"{figures['extra_target_ms_per_frame']:.1f} ms/frame "
          f"({figures['extra_target_ms_per_frame'] / alone:.2f}x; goal <= 0.5, the default options). On "
          f"Dask: one worker {figures['dask_seconds'][1]:.1f} s, two workers "
          f"{figures['dask_seconds'][2]:.1f} s ({figures['dask_speedup']:.2f}x; goal >= 1.6), "
          f"{'the same PC2 files' if figures['dask_same_pc2'] else 'DIFFERENT PC2 files'} as in one process")


if __name__ == "__main__":
    import cloth_retarget

    cloth_retarget.register()
    try:
        print_figures(measure(REPO / "out" / "bench_crowd"))
    finally:
        cloth_retarget.unregister()
