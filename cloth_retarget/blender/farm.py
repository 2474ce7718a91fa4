"""Frames shared among processes: a run cut into tasks (core/chunks.py), computed apart, joined.

- ``--processes N`` on one machine (:func:`retarget_shared`): this process and N - 1 worker processes
  of the same kind claim the tasks from a chunk folder beside the output; what a worker that
  stopped left, this process computes; then it joins.
- A farm (:func:`work` on one task, :func:`join_run`): each task is a plain command line (``--task``), the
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
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

from ..core.chunks import ChunkFolder, Plan, Task
from ..core.files import Outputs
from ..core.mesh import to_local
from ..core.pc2 import PC2Writer, read_pc2
from ..core.quality import Records, join
from .checks import job_objects
from .errors import RetargetError
from .evaluation import unbaked_simulation_start
from .jobs import Job
from .kernels import compile_kernels
from .reports import RunReport
from .run import Run, opened, written
from .runs import play_and_export, retarget
from .stages import Progress, Steps


@dataclass(frozen=True)
class Workers:
    """Other processes to share a run's frames with. ``start(folder)`` starts one process running
    :func:`work` on the chunk folder."""

    processes: int  #: processes in all, this one included
    start: Callable[[Path], subprocess.Popen]


def compute_tasks(run: Run, folder: ChunkFolder, tasks: list[Task], bake_caches: bool, claim: bool = True
                  ) -> Steps[None]:
    """Compute each of ``tasks`` into ``folder`` (``claim``: only those no other process claimed
    first) until any process failed; yields after each frame."""
    cells = run.inputs.cells
    for task in tasks:
        if folder.failure() is not None:
            return
        if folder.done(task) or (claim and not folder.claim(task)):
            continue
        chunk, indices = task.chunk, run.cell_indices(task.targets)
        seconds = dict(run.timings)
        counts = [dict(run.counts[index]) for index in indices]
        with Outputs() as outputs:
            def writer(index: int, kind: str) -> PC2Writer:
                vertices = cells[index].meshes["source_cloth"].topology.num_vertices
                return PC2Writer(outputs.open(folder.pc2(index, chunk, kind)), vertices, chunk.first)

            kinds = ("", *(("bo_target",) if bake_caches else ()))
            writers = {(index, kind): writer(index, kind) for index in indices for kind in kinds}
            if bake_caches:  # each garment's source side, written by the task of the first target
                writers.update({(index, "bo_source"): writer(index, "bo_source") for index in indices
                                if cells[index].cell.target == 0})
            qualities = run.qualities(indices)
            for meshes, results in run.chunk(chunk.first, chunk.last, indices, qualities):
                for index, result in zip(indices, results):
                    cell = cells[index].cell
                    writers[(index, "")].write(
                        to_local(result.cloth, meshes.targets[cell.target].cloth_matrices[cell.garment])
                    )
                    if bake_caches:
                        writers[(index, "bo_target")].write(result.body_oriented_target)
                    if (index, "bo_source") in writers:
                        writers[(index, "bo_source")].write(result.body_oriented_source)
                yield
            for pc2 in writers.values():
                pc2.finish()
            run.collect()
            spent = {name: value - seconds.get(name, 0.0) for name, value in run.timings.items()}
            for position, (index, quality) in enumerate(zip(indices, qualities)):
                folder.write(
                    index,
                    chunk,
                    quality.finish(),
                    {
                        # the task's shared seconds go with its first cell, so that they add up once
                        "seconds": spent if position == 0 else {},
                        "counts": {
                            name: value - counts[position].get(name, 0)
                            for name, value in run.counts[index].items()
                        },
                    },
                    outputs,
                )
            folder.mark_done(task, outputs)


def _frames_done(folder: ChunkFolder, tasks: list[Task], garments: int) -> int:
    """Cell-frames of the tasks done so far, by any process."""
    return sum(len(task.chunk.frames) * len(task.targets) * garments for task in tasks if folder.done(task))


def join_tasks(run: Run, folder: ChunkFolder, outputs: Outputs) -> list[Records]:
    """The tasks' cloths as one PC2 per cell (into ``outputs``), their body-oriented cloths into
    the run's caches, their records joined per cell, their seconds and counts added to the
    run's. A chunk missing or of the wrong size is refused by name."""
    plan, cells = folder.plan, run.inputs.cells
    indices = run.cell_indices()
    writers = run.pc2_writers(outputs)
    parts: list[list[Records]] = [[] for _ in cells]
    try:
        for chunk in plan.chunks:
            for index in indices:
                records, info = folder.read(index, chunk)
                writers[index].append(folder.pc2(index, chunk), chunk.first, len(chunk.frames))
                parts[index].append(records)
                for name, seconds in info["seconds"].items():
                    run.timings[name] += seconds
                for name, count in info["counts"].items():
                    run.counts[index][name] += count
            if plan.bake_caches and run.caches:
                targets = [read_pc2(folder.pc2(index, chunk, "bo_target"))[0] for index in indices]
                on_first = {
                    cells[index].cell.garment: index for index in indices if cells[index].cell.target == 0
                }
                garment_sources = {
                    garment: read_pc2(folder.pc2(index, chunk, "bo_source"))[0]
                    for garment, index in on_first.items()
                }
                sources = [garment_sources[cells[index].cell.garment] for index in indices]
                for offset, frame in enumerate(chunk.frames):
                    run.add_to_caches(
                        frame,
                        indices,
                        [source[offset] for source in sources],
                        [target[offset] for target in targets],
                    )
        for writer in writers:
            writer.finish()
        return [join(cell_parts) for cell_parts in parts]
    except ValueError as error:
        raise RetargetError(str(error)) from None


def plan_for(job: Job, processes: int, bake_caches: bool = False) -> Plan:
    """The tasks of ``job`` shared among ``processes`` (chunks.Plan.make), cut at the dynamics
    pass's segments where a target has the pass."""
    return Plan.make(job.frame_start, job.frame_end, len(job.targets), processes, bake_caches,
                     dynamics=any(target.options.dynamics for target in job.targets))


def retarget_shared(
    job: Job,
    workers: Workers,
    rebind: bool = False,
    bake_caches: bool = False,
    outputs: Outputs | None = None,
) -> Steps[RunReport]:
    """:func:`runs.retarget`, its frames shared with ``workers.processes - 1`` other processes
    when that is worth it (enough frames, every simulation baked); else in order here. The
    workers start first, so that their start goes on while this process reads its inputs and
    binds. Yields after each frame of this process, with the cell-frames done by all."""
    yield from compile_kernels()  # before the other processes start: they load what this compiled
    plan = plan_for(job, workers.processes, bake_caches)
    processes = min(workers.processes, len(plan.tasks))
    objects = [obj for _, obj in job_objects(job)]
    if processes < 2 or unbaked_simulation_start(objects) is not None:  # an unbaked one: in order, here
        return (yield from retarget(job, rebind, bake_caches, outputs))
    with written(outputs) as files, _chunk_folder(job, plan) as folder, \
            _started(workers, folder, processes - 1) as running:
        run = yield from opened(job, "retarget", rebind, writes_output=True)
        with run:
            records = yield from _computed_apart(run, folder, running, bake_caches, files)
        notes = play_and_export(job, files)
    return run.finish(records, processes, notes=notes)


@contextmanager
def _chunk_folder(job: Job, plan: Plan) -> Iterator[ChunkFolder]:
    """A chunk folder with ``plan`` beside the job's first output, removed on leaving."""
    output = Path(job.output(job.cells[0]))
    folder = ChunkFolder(tempfile.mkdtemp(prefix=f".{output.name}.", suffix=".chunks", dir=output.parent))
    try:
        folder.write_plan(plan)
        yield folder
    finally:
        shutil.rmtree(folder.path, ignore_errors=True)


@contextmanager
def _started(workers: Workers, folder: ChunkFolder, count: int) -> Iterator[list[subprocess.Popen]]:
    """``count`` workers started on ``folder``; on leaving, those still running are stopped."""
    running: list[subprocess.Popen] = []
    try:
        running += [workers.start(folder.path) for _ in range(count)]
        yield running
    finally:
        for process in running:
            if process.poll() is None:
                process.terminate()
                process.wait()


def _computed_apart(
    run: Run, folder: ChunkFolder, running: list[subprocess.Popen], bake_caches: bool, files: Outputs
) -> Steps[list[Records]]:
    """``run``'s tasks computed by this process and the ``running`` workers in ``folder``, then
    joined into ``files``; yields after each frame of this process, with the cell-frames done by
    all. Once this process finds no task left to claim, it waits for the tasks the workers have
    claimed, not for a worker still starting (it is stopped: there is nothing left for it)."""
    job, plan = run.inputs.job, folder.plan
    if bake_caches:
        run.start_caches()
    run.timings["setup"] = time.perf_counter() - run.started
    garments = len(job.garments)
    total = sum(len(task.chunk.frames) * len(task.targets) * garments for task in plan.tasks)
    for _ in compute_tasks(run, folder, plan.tasks, bake_caches):
        yield Progress("retarget", _frames_done(folder, plan.tasks, garments), total)
    done = _frames_done(folder, plan.tasks, garments)
    while folder.unfinished(plan.tasks) and any(process.poll() is None for process in running):
        time.sleep(0.05)
        if _frames_done(folder, plan.tasks, garments) != done:
            done = _frames_done(folder, plan.tasks, garments)
            yield Progress("retarget", done, total)
    for _ in compute_tasks(run, folder, folder.unfinished(plan.tasks), bake_caches, claim=False):
        yield Progress("retarget", _frames_done(folder, plan.tasks, garments), total)  # a stopped worker's
    failure = folder.failure()
    if failure is not None:
        raise RetargetError(failure)
    return join_tasks(run, folder, files)


def work(job: Job, folder: ChunkFolder, only: Task | None = None) -> Steps[int]:
    """A worker process of a shared run: the tasks of ``folder``'s plan that no other process
    has claimed (or exactly ``only``, a farm's task), until none is left or any process failed.
    Binds anew (every worker binds alike). Yields after each frame; returns the frames computed.
    A problem with the input is recorded in the folder too, so the other workers stop and the
    joining process says it."""
    plan = folder.plan
    computed = 0
    try:
        run = yield from opened(job, "retarget", rebind=True, writes_output=False)
        with run:
            tasks = [only] if only is not None else plan.tasks
            total = sum(len(task.chunk.frames) for task in tasks)
            for _ in compute_tasks(run, folder, tasks, plan.bake_caches, claim=only is None):
                computed += 1
                yield Progress("retarget", computed, total)
    except RetargetError as error:
        folder.fail(str(error))
        raise
    return computed


def join_run(job: Job, folder: ChunkFolder, outputs: Outputs) -> Steps[RunReport]:
    """A farm's join step: every task of ``folder``'s plan must be done; their cloths joined
    into each cell's PC2 (into ``outputs``), played on the target cloths, with the report."""
    failure = folder.failure()
    if failure is not None:
        raise RetargetError(failure)
    missing = folder.unfinished(folder.plan.tasks)
    if missing:
        raise RetargetError(
            f"task {missing[0].name} of {folder.path} is not done ({len(missing)} of "
            f"{len(folder.plan.tasks)} are not)"
        )
    run = yield from opened(job, "retarget", rebind=True, writes_output=True)
    with run:
        if folder.plan.bake_caches:
            run.start_caches()
        records = join_tasks(run, folder, outputs)
        yield Progress("join", 1, 1)
    return run.finish(records, processes=0, notes=play_and_export(job, outputs))
