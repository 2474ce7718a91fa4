"""A shared run's workers start before this process reads its inputs and binds, and a worker
still starting once every task is done is stopped, not waited for: the run's result is the one
of a run in one process."""

import signal
import subprocess
import time

import bpy

from cloth_retarget.blender import farm, run, runs
from cloth_retarget.blender.jobs import single_job
from cloth_retarget.blender.stages import Driver

import blender_scene

FRAMES = (1, 48)  # six chunks: two processes share them


def test_a_worker_still_starting_when_all_is_done_is_stopped(addon, tmp_path, monkeypatch):
    objects = blender_scene.build(simulated=False, cache_dir=str(tmp_path), frames=FRAMES)
    alone = single_job(bpy.context.scene, objects, FRAMES, 1, str(tmp_path / "alone.pc2"))
    Driver(runs.retarget(alone, rebind=True)).run()

    events, workers = [], []

    def start(folder):  # a worker that never gets to claim a task
        events.append("worker started")
        workers.append(subprocess.Popen(["sleep", "120"]))
        return workers[-1]

    def opened(*args, **kwargs):
        events.append("inputs opened")
        return (yield from run.opened(*args, **kwargs))

    monkeypatch.setattr(farm, "opened", opened)
    shared = single_job(bpy.context.scene, objects, FRAMES, 1, str(tmp_path / "shared.pc2"))
    began = time.monotonic()
    report = Driver(farm.retarget_shared(shared, farm.Workers(2, start), rebind=True)).run()
    assert time.monotonic() - began < 60, "waited for the worker"
    assert events == ["worker started", "inputs opened"]
    assert workers[0].returncode == -signal.SIGTERM
    assert report.processes == 2
    assert (tmp_path / "shared.pc2").read_bytes() == (tmp_path / "alone.pc2").read_bytes()
