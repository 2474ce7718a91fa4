"""A crowd on a real Dask cluster: a scheduler and two workers as processes of their own on
127.0.0.1; one worker is killed in the middle of a task, its task runs again elsewhere, and every
target's cloth is bit for bit the one-process result."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from commands import LONG, command, crowd_flags
from processes import arguments, parent, running

DASK = Path(sys.executable).with_name("dask")


def task_processes() -> list[tuple[int, int]]:
    """(task process, its parent) of every retarget task running now."""
    return [(pid, parent(pid)) for pid in running() if "--task" in arguments(pid) and parent(pid)]


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    tmp_path = tmp_path_factory.mktemp("cluster")
    scheduler_file = tmp_path / "scheduler.json"
    processes = [subprocess.Popen([DASK, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                   "--scheduler-file", scheduler_file], stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 60
        while not scheduler_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(scheduler_file.read_text())["address"]
        for name in ("one", "two"):
            processes.append(subprocess.Popen(
                [DASK, "worker", address, "--nthreads", "1", "--no-dashboard", "--name", name,
                 "--local-directory", tmp_path / name], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for process in reversed(processes):
            process.terminate()
        for process in processes:
            process.wait(30)


def test_a_crowd_on_dask_survives_a_killed_worker(crowd_file, alone, cluster, tmp_path):  # noqa: F811
    scene, pairs = crowd_file
    out = tmp_path / "out"
    out.mkdir()
    args = [sys.executable, "-m", "cloth_retarget", str(scene),
            *map(str, crowd_flags(pairs, out)), "--dask", cluster]
    run = subprocess.Popen(args, cwd=Path(__file__).resolve().parents[2], stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    killed = None
    deadline = time.monotonic() + 300
    while run.poll() is None and time.monotonic() < deadline:
        running = task_processes()
        if running and killed is None:
            time.sleep(1.0)  # in the middle of the task
            killed = running[0][1]  # the worker process running it
            os.kill(killed, signal.SIGKILL)
        time.sleep(0.1)
    stdout, stderr = run.communicate(timeout=60)
    assert killed is not None, "a task was seen running"
    assert run.returncode == 0, stderr
    for _, cloth in pairs:
        assert (out / f"{cloth}.pc2").read_bytes() == alone[cloth][0], cloth
    assert len(json.loads((out / "report.json").read_text())["rows"]) == len(pairs) >= 3
    assert sorted(p.name
                  for p in out.iterdir()) == sorted([f"{cloth}.pc2" for _, cloth in pairs] + ["report.json"])


def test_a_task_failing_on_bad_input_fails_the_run_in_one_line(addon, cluster, tmp_path):
    import bpy
    import numpy as np

    from cloth_retarget.core.pc2 import read_pc2

    import blender_scene

    pairs = blender_scene.crowd(str(tmp_path), frames=LONG)
    cloth = bpy.data.objects["Skirt"]
    path = bpy.path.abspath(cloth.modifiers["Captured"].filepath)
    samples, start, _ = read_pc2(path)
    samples = samples.copy()
    samples[40 - int(start), 3, 1] = np.inf
    blender_scene.write_foreign_pc2(path, samples, start)
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "broken.blend"))
    out = tmp_path / "out"
    out.mkdir()
    done = command(tmp_path / "broken.blend", *crowd_flags([(b.name, c.name) for b, c in pairs], out),
                   "--dask", cluster)
    errors = [line for line in done.stderr.splitlines() if "cloth_retarget" in line]
    assert done.returncode == 2 and len(errors) == 1, done.stderr
    assert ("source cloth 'Skirt' has a coordinate that is not a finite number at frame 40 (vertex 3)"
            in errors[0])
    assert list(out.iterdir()) == []
