"""Frames shared among processes: a run cut into tasks (core/chunks.py), computed apart, joined.

- ``--jobs N`` on one machine (:func:`retarget_shared`): this process and N - 1 worker processes
  of the same kind claim the tasks from a chunk folder beside the output; what a worker that
  stopped left, this process computes; then it joins.
- A farm (:func:`run_task`, :func:`join_run`): each task is a plain command line (``--task``), the
  join another (``--join``); ``--plan`` writes them out, ``--dask`` submits them to a Dask
  scheduler and joins.

The joined PC2 and report are bit for bit those of one process, whatever computed the tasks, when
every simulation among the inputs is baked (an unbaked one is stepped in order, in one process).
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Generator

from ..core.chunks import ChunkFolder, Plan, Task
from ..core.files import Outputs
from ..core.mesh import to_local
from ..core.pc2 import PC2Writer, read_pc2
from ..core.quality import Records, join
from .pipeline import (Crowd, CrowdReport, Inputs, Job, Progress, RetargetError, Run, RunReport, bindings_for,
                       compile_kernels, crowd_of, play_results)
from . import pipeline
from .evaluation import unbaked_simulation_start


@dataclass(frozen=True)
class Workers:
    """Other processes to share a run's frames with. ``start(folder)`` starts one process running
    :func:`work` on the chunk folder."""

    processes: int  #: processes in all, this one included
    start: Callable[[Path], subprocess.Popen]


def compute_tasks(run: Run, folder: ChunkFolder, tasks: list[Task], bake_caches: bool, claim: bool = True
                  ) -> Generator[None, None, None]:
    """Compute each of ``tasks`` into ``folder`` (``claim``: only those no other process claimed
    first) until any process failed; yields after each frame."""
    for task in tasks:
        if folder.failure() is not None:
            return
        if folder.done(task) or (claim and not folder.claim(task)):
            continue
        chunk, targets = task.chunk, task.targets
        seconds = dict(run.timings)
        counts = [dict(run.counts[index]) for index in targets]
        with Outputs() as outputs:
            writers = {(index, kind): PC2Writer(outputs.open(folder.pc2(index, chunk, kind)), run.vertices, chunk.first)
                       for index in targets for kind in ("", *(("bo_target",) if bake_caches else ()))}
            if bake_caches and 0 in targets:
                writers[(0, "bo_source")] = PC2Writer(outputs.open(folder.pc2(0, chunk, "bo_source")), run.vertices,
                                                      chunk.first)
            qualities = run.qualities(targets)
            for frame in chunk.frames:
                meshes, results = run.compute(frame, qualities, targets)
                for index, result in zip(targets, results):
                    writers[(index, "")].write(to_local(result.cloth, meshes.targets[index].cloth_matrix))
                    if bake_caches:
                        writers[(index, "bo_target")].write(result.body_oriented_target)
                if (0, "bo_source") in writers:
                    writers[(0, "bo_source")].write(results[0].body_oriented_source)
                yield
            for writer in writers.values():
                writer.finish()
            run.collect()
            spent = {name: value - seconds.get(name, 0.0) for name, value in run.timings.items()}
            for position, (index, quality) in enumerate(zip(targets, qualities)):
                folder.write(index, chunk, quality.finish(), {
                    # the task's shared seconds go with its first target, so that they add up once
                    "seconds": spent if position == 0 else {},
                    "counts": {name: value - counts[position].get(name, 0) for name, value in run.counts[index].items()},
                }, outputs)
            folder.mark_done(task, outputs)


def _frames_done(folder: ChunkFolder, tasks: list[Task]) -> int:
    """Target-frames of the tasks done so far, by any process."""
    return sum(len(task.chunk.frames) * len(task.targets) for task in tasks if folder.done(task))


def join_tasks(run: Run, folder: ChunkFolder, outputs: Outputs) -> list[Records]:
    """The tasks' cloths as one PC2 per target (into ``outputs``), their body-oriented cloths
    into the run's caches, their records joined per target, their seconds and counts added to
    the run's. A chunk missing or of the wrong size is refused by name."""
    plan = folder.plan
    targets = run.inputs.targets
    writers = [PC2Writer(outputs.open(target.job.output_path), run.vertices, target.job.frame_start)
               for target in targets]
    parts: list[list[Records]] = [[] for _ in targets]
    try:
        for chunk in plan.chunks:
            for index in range(len(targets)):
                records, info = folder.read(index, chunk)
                writers[index].append(folder.pc2(index, chunk), chunk.first, len(chunk.frames))
                parts[index].append(records)
                for name, seconds in info["seconds"].items():
                    run.timings[name] += seconds
                for name, count in info["counts"].items():
                    run.counts[index][name] += count
            if plan.bake_caches and run.caches:
                cloths = [read_pc2(folder.pc2(0, chunk, "bo_source"))[0]]
                cloths += [read_pc2(folder.pc2(index, chunk, "bo_target"))[0] for index in range(len(targets))]
                for offset, frame in enumerate(chunk.frames):
                    run.add_to_caches(frame, cloths[0][offset], [cloth[offset] for cloth in cloths[1:]])
        for writer in writers:
            writer.finish()
        return [join(target_parts) for target_parts in parts]
    except ValueError as error:
        raise RetargetError(str(error)) from None


def retarget_shared(job_or_crowd: Job | Crowd, workers: Workers, rebind: bool = False, bake_caches: bool = False,
                    outputs: Outputs | None = None) -> Generator[Progress, None, RunReport | CrowdReport]:
    """:func:`pipeline.retarget`, its frames shared with ``workers.processes - 1`` other
    processes when that is worth it (enough frames, every simulation baked); else in order here.
    Yields after each frame of this process, with the target-frames done by all."""
    yield from compile_kernels()  # before the other processes start: they load what this compiled
    crowd = crowd_of(job_or_crowd)
    plan = Plan.make(crowd.first.frame_start, crowd.first.frame_end, len(crowd.jobs), workers.processes, bake_caches)
    processes = min(workers.processes, len(plan.tasks))
    objects = [obj for job in crowd.jobs for obj in job.objects.values() if obj is not None]
    if processes < 2 or unbaked_simulation_start(objects) is not None:  # an unbaked one: in order, here
        return (yield from pipeline.retarget(job_or_crowd, rebind, bake_caches, outputs))
    started = time.perf_counter()
    own_outputs = outputs is None
    outputs = Outputs() if own_outputs else outputs
    with Inputs(crowd, writes_output=True) as inputs:
        bindings, is_new = bindings_for(inputs, rebind)
        run = Run("retarget", inputs, bindings, started)
        output = Path(crowd.first.output_path)
        folder = ChunkFolder(tempfile.mkdtemp(prefix=f".{output.name}.", suffix=".chunks", dir=output.parent))
        running: list[subprocess.Popen] = []
        try:
            if bake_caches:
                run.start_caches()
            folder.write_plan(plan)
            run.timings["setup"] = time.perf_counter() - started
            running = [workers.start(folder.path) for _ in range(processes - 1)]
            total = sum(len(task.chunk.frames) * len(task.targets) for task in plan.tasks)
            for _ in compute_tasks(run, folder, plan.tasks, bake_caches):
                yield Progress("retarget", _frames_done(folder, plan.tasks), total)
            for process in running:
                process.wait()
            for _ in compute_tasks(run, folder, folder.unfinished(plan.tasks), bake_caches, claim=False):
                yield Progress("retarget", _frames_done(folder, plan.tasks), total)  # what a stopped worker left
            failure = folder.failure()
            if failure is not None:
                raise RetargetError(failure)
            records = join_tasks(run, folder, outputs)
        except BaseException:
            run.discard()
            if own_outputs:
                outputs.discard()
            raise
        finally:
            for process in running:
                if process.poll() is None:
                    process.terminate()
                    process.wait()
            shutil.rmtree(folder.path, ignore_errors=True)
    if own_outputs:
        outputs.commit()
    play_results(crowd)
    return run.finish(records, is_new, processes)


def work(job_or_crowd: Job | Crowd, folder: ChunkFolder, only: Task | None = None) -> Generator[Progress, None, int]:
    """A worker process of a shared run: the tasks of ``folder``'s plan that no other process
    has claimed (or exactly ``only``, a farm's task), until none is left or any process failed.
    Binds anew (every worker binds alike). Yields after each frame; returns the frames computed.
    A problem with the input is recorded in the folder too, so the other workers stop and the
    joining process says it."""
    plan = folder.plan
    computed = 0
    try:
        with Inputs(job_or_crowd, writes_output=False) as inputs:
            bindings, _ = bindings_for(inputs, rebind=True)
            run = Run("retarget", inputs, bindings, time.perf_counter())
            tasks = [only] if only is not None else plan.tasks
            total = sum(len(task.chunk.frames) for task in tasks)
            for _ in compute_tasks(run, folder, tasks, plan.bake_caches, claim=only is None):
                computed += 1
                yield Progress("retarget", computed, total)
    except RetargetError as error:
        folder.fail(str(error))
        raise
    return computed


def join_run(job_or_crowd: Job | Crowd, folder: ChunkFolder, outputs: Outputs
             ) -> Generator[Progress, None, RunReport | CrowdReport]:
    """A farm's join step: every task of ``folder``'s plan must be done; their cloths joined
    into each target's PC2 (into ``outputs``), played on the target cloths, with the report."""
    started = time.perf_counter()
    failure = folder.failure()
    if failure is not None:
        raise RetargetError(failure)
    missing = folder.unfinished(folder.plan.tasks)
    if missing:
        raise RetargetError(f"task {missing[0].name} of {folder.path} is not done ({len(missing)} of "
                            f"{len(folder.plan.tasks)} are not)")
    crowd = crowd_of(job_or_crowd)
    with Inputs(crowd, writes_output=True) as inputs:
        bindings, is_new = bindings_for(inputs, rebind=True)
        run = Run("retarget", inputs, bindings, started)
        try:
            if folder.plan.bake_caches:
                run.start_caches()
            records = join_tasks(run, folder, outputs)
        except BaseException:
            run.discard()
            raise
        yield Progress("join", 1, 1)
    play_results(crowd)
    return run.finish(records, is_new, processes=0)
