"""How many processes a run's frames are shared among by default (``--processes 0``): as many as pay
for their start, from the job's size (its frames, cells and vertices, and the dynamics pass's
warm-ups), at most one per core that other work leaves idle. The choice, not its speed (make
bench measures that)."""

from dataclasses import replace

import bpy
import pytest

from cloth_retarget.blender.jobs import single_job
from cloth_retarget.cli import processes
from cloth_retarget.cli.processes import JobSize, worthwhile_processes
from cloth_retarget.core.chunks import Plan
from cloth_retarget.core.options import RetargetOptions, RunOptions
from cloth_retarget.core.segments import WARM_UP_FRAMES

import blender_scene

#: The demo's skirt on the child (make bench): bodies of 13380 vertices, a cloth of 1944, or of
#: 30240 (16 times denser).
BODY, DEMO, DENSE = 13380, 1944, 30240


def size(frames: int, cloth: int = DEMO, dynamics: bool = False, targets: int = 1) -> JobSize:
    return JobSize(1, frames, BODY, (BODY,) * targets,
                   tuple((target, cloth, dynamics) for target in range(targets)))


def test_a_short_job_runs_in_one_process_however_many_cores():
    for cores in (2, 8, 64):
        assert worthwhile_processes(size(96), cores) == 1
        assert worthwhile_processes(size(97, DENSE), cores) == 1


def test_a_long_job_takes_the_cores_each_of_them_pays_for():
    assert worthwhile_processes(size(1000), 2) == 2
    assert worthwhile_processes(size(1000), 1) == 1, "never more than the cores"
    on_many = worthwhile_processes(size(1000), 64)
    assert 2 < on_many < 64, "a process more only while its share still pays for its start"
    assert worthwhile_processes(size(10_000), 64) > on_many
    assert worthwhile_processes(size(1000, targets=8), 64) > on_many, "a crowd's cells count"


def test_the_dynamics_pass_makes_a_job_worth_sharing_sooner():
    assert worthwhile_processes(size(97, DENSE), 2) == 1
    assert worthwhile_processes(size(97, DENSE, dynamics=True), 2) == 2
    assert worthwhile_processes(size(97, dynamics=True), 2) == 1


def test_the_warm_ups_of_the_pass_count_against_its_processes():
    # each chunk after the first computes the frame before its first segment's warm-up on again
    job = size(1000, dynamics=True)
    one = Plan.make(1, 1000, 1, 1, dynamics=True)
    two = Plan.make(1, 1000, 1, 2, dynamics=True)
    extra = (len(two.chunks) - len(one.chunks)) * (WARM_UP_FRAMES + 1) * job.frame_seconds()
    assert job.work_seconds(two) == pytest.approx(job.work_seconds(one) + extra)
    assert size(1000).work_seconds(two) == pytest.approx(1000 * size(1000).frame_seconds())


def test_the_processes_option_is_the_processes_and_0_is_the_estimate(addon, tmp_path, monkeypatch):
    objects = blender_scene.build(simulated=False, cache_dir=str(tmp_path), frames=(1, 400))
    job = single_job(bpy.context.scene, objects, (1, 400), 1, str(tmp_path / "skirt.pc2"))
    vertices = {role: len(obj.data.vertices) for role, obj in objects.items()}
    assert JobSize.of(job) == JobSize(1, 400, vertices["source_body"], (vertices["target_body"],),
                                      ((0, vertices["target_cloth"], False),))
    monkeypatch.setattr(processes, "cores", lambda: 16)
    monkeypatch.setattr(processes, "load", lambda: 0.0)
    assert processes.processes_of(replace(job, run_options=RunOptions(processes=3))) == 3
    assert processes.processes_of(job) == 1, "a few hundred frames of a small skirt: one process"
    assert JobSize.of(job.with_options(replace(RetargetOptions(), dynamics=True))).dynamics
    endless = replace(job, frame_end=200_000)
    assert processes.processes_of(endless) == 16, "a long one: every core"
    monkeypatch.setattr(processes, "cores", lambda: 1)
    assert processes.processes_of(endless) == 1


def test_the_default_takes_only_the_cores_other_work_leaves_idle(monkeypatch):
    monkeypatch.setattr(processes, "cores", lambda: 16)
    for load, idle in ((0.0, 16), (0.9, 16), (1.0, 15), (6.5, 10), (15.99, 1), (40.0, 1)):
        monkeypatch.setattr(processes, "load", lambda load=load: load)
        assert processes.idle_cores() == idle, load
    monkeypatch.setattr(processes, "cores", lambda: 2)
    monkeypatch.setattr(processes, "load", lambda: 8.7)  # other runs on both cores
    assert processes.idle_cores() == 1
    assert worthwhile_processes(size(1000), processes.idle_cores()) == 1
