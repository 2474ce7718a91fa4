"""The command's other processes: the workers of ``--processes``, a farm's tasks (``--plan``) and the
Dask cluster's (``--dask``). Each is this command again, on the same scene file, reading the run's
job from a job file written into its chunk folder (job_file.py): every process reads the same job
the same way, whatever flags the first was given."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import bpy

from ..blender import farm
from ..blender.errors import RetargetError
from ..blender.jobs import Job
from ..blender.reports import RunReport
from ..blender.stages import Steps
from ..core.chunks import ChunkFolder, Plan
from ..core.files import Outputs
from ..core.job_file import JobSpec, write_job_file
from ..core.segments import Segments
from . import PROG

#: The job file every process of a shared run reads, in its chunk folder.
JOB_FILE = "job.toml"


def command(folder: Path, extra: list[str]) -> list[str]:
    """This command again, in a new process of the same kind as this one (``blender -b`` for a
    Blender binary, ``python -m cloth_retarget`` for bpy as a module), on the same scene, with
    the job of ``folder``'s job file and ``extra`` flags."""
    flags = ["--job", str(folder / JOB_FILE), *extra]
    if bpy.app.binary_path:  # sys.argv is Blender's: [blender, ..., -c, cloth_retarget, flags...]
        position = next(i for i, arg in enumerate(sys.argv) if arg in ("-c", "--command"))
        return [bpy.app.binary_path, *sys.argv[1:position], "-c", PROG, *flags]
    return [sys.executable, "-m", PROG, bpy.data.filepath, *flags]


#: What a process costs before its first frame and what a frame costs, in seconds as ``make
#: bench`` measured them on the project's machine (docs/measurements.md, Speed): only their
#: ratios choose the processes, and a faster or slower machine changes both alike.
#: Blender's start, the scene's load, the kernels' load and the inputs read:
START_SECONDS = 2.5
#: The binding, per cloth vertex of each cell (each process binds anew):
BIND_SECONDS_PER_VERTEX = 40e-6
#: A frame's evaluation and the body's surface, per vertex of the source body and of each target
#: body:
FRAME_SECONDS_PER_BODY_VERTEX = 0.4e-6
#: The retarget of a frame, per cloth vertex of each cell; the dynamics pass's on top:
FRAME_SECONDS_PER_VERTEX = 3.5e-6
PASS_SECONDS_PER_VERTEX = 8e-6
#: A process more pays when each process's share of the frames is at least this many of its starts:
#: starting one takes what the machine had to give from the others for that long, and a second core
#: busy with other work gives nothing back.
STARTS_PER_SHARE = 2.0


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except AttributeError:  # not on macOS and Windows
        return os.cpu_count() or 1


def load() -> float:
    """The processes running or waiting to run, averaged over the last minute (0 where the system
    does not say)."""
    try:
        return os.getloadavg()[0]
    except (AttributeError, OSError):  # not on Windows
        return 0.0


def idle_cores() -> int:
    """The cores of :func:`cores` that other work leaves free: less one for each whole process of
    the :func:`load`, at least one. A core that another run keeps busy gives a process more
    nothing but its start to pay for (on a 2-core machine with other runs on both, two processes
    took 1.2 times as long as one over 1000 frames)."""
    return max(1, cores() - int(load()))


@dataclass(frozen=True)
class JobSize:
    """What a run's cost is estimated from: its frames, the vertices of the source body and of
    each target's body, and each cell's target and cloth vertices, with whether its target has
    the dynamics pass."""

    frame_start: int
    frame_end: int
    source_body: int
    target_bodies: tuple[int, ...]
    cells: tuple[tuple[int, int, bool], ...]  #: (target, cloth vertices, the pass on)

    @classmethod
    def of(cls, job: Job) -> JobSize:
        def vertices(obj: bpy.types.Object) -> int:
            return len(getattr(obj.data, "vertices", ()))

        cells = tuple((cell.target, vertices(job.objects(cell)["target_cloth"]), job.options(cell).dynamics)
                      for cell in job.cells)
        return cls(job.frame_start, job.frame_end, vertices(job.source_body),
                   tuple(vertices(target.body) for target in job.targets), cells)

    @property
    def dynamics(self) -> bool:
        return any(on for _, _, on in self.cells)

    def start_seconds(self) -> float:
        """A process's estimated start, up to its first frame."""
        return START_SECONDS + BIND_SECONDS_PER_VERTEX * sum(cloth for _, cloth, _ in self.cells)

    def frame_seconds(self) -> float:
        """A frame's estimated cost, every cell's."""
        seconds = FRAME_SECONDS_PER_BODY_VERTEX * (self.source_body + sum(self.target_bodies))
        for _, cloth, on in self.cells:
            seconds += cloth * (FRAME_SECONDS_PER_VERTEX + (PASS_SECONDS_PER_VERTEX if on else 0.0))
        return seconds

    def work_seconds(self, plan: Plan) -> float:
        """The frames' estimated cost in all, computed as ``plan`` cuts them: with the pass, each
        chunk from the warm-up of its first segment on (core/segments.py), as the chunk before
        computes those frames too."""
        segments = Segments(self.frame_start, self.frame_end)
        frames = sum(chunk.last + 1 - (segments.first_needed(chunk.first) if self.dynamics else chunk.first)
                     for chunk in plan.chunks)
        return frames * self.frame_seconds()


def worthwhile_processes(size: JobSize, most: int) -> int:
    """The most processes, up to ``most``, of which each one's share of the frames (as their plan
    cuts them: chunks.Plan.make) costs at least ``STARTS_PER_SHARE`` of its starts; 1 for a job too
    small to pay for a second."""
    start = size.start_seconds()
    for processes in range(most, 1, -1):
        plan = Plan.make(size.frame_start, size.frame_end, len(size.target_bodies), processes,
                         dynamics=size.dynamics)
        shared = min(processes, len(plan.tasks))
        if shared == processes and size.work_seconds(plan) / processes >= STARTS_PER_SHARE * start:
            return processes
    return 1


def processes_of(job: Job) -> int:
    """The processes a run's frames are shared among: its ``processes`` option; 0 for as many as pay
    for their start (:func:`worthwhile_processes`), at most one per idle core."""
    return job.run_options.processes or worthwhile_processes(JobSize.of(job), idle_cores())


def workers_for(job: Job, spec: JobSpec) -> farm.Workers:
    """The worker processes of a ``--processes`` run: each writes its log into the chunk folder (the
    one line of a failure reaches the user through this process: farm.work)."""
    def start(folder: Path) -> subprocess.Popen:
        if not (folder / JOB_FILE).exists():
            write_job_file(spec, str(folder / JOB_FILE))
        log = open(folder / f"worker-{os.getpid()}-{time.monotonic_ns()}.log", "wb")
        with log:
            return subprocess.Popen(command(folder, ["--worker", str(folder)]), stdout=log,
                                    stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    return farm.Workers(processes_of(job), start)


def _new_folder(job: Job, spec: JobSpec, bake_caches: bool, processes: int, path: Path) -> ChunkFolder:
    if path.exists():
        raise RetargetError(f"chunk folder '{path}' is there already: remove it, or plan elsewhere")
    path.mkdir()
    folder = ChunkFolder(path)
    folder.write_plan(farm.plan_for(job, processes, bake_caches))
    write_job_file(spec, str(path / JOB_FILE))
    return folder


def write_plan(job: Job, spec: JobSpec, path: str, bake_caches: bool) -> int:
    """The run as tasks: a chunk folder beside ``path`` with the plan and the job, and ``path``
    listing each task's command line and the join's (which writes the outputs, report and
    --save); the number of tasks."""
    # a farm's tasks are cut for its ``processes`` option, or one per core here
    folder = _new_folder(job, spec, bake_caches, job.run_options.processes or cores(),
                         Path(path).with_suffix(".chunks"))
    tasks = [{"name": task.name, "frames": [task.chunk.first, task.chunk.last], "targets": list(task.targets),
              "command": command(folder.path, ["--task", str(folder.path), str(index)])}
             for index, task in enumerate(folder.plan.tasks)]
    plan = {"folder": str(folder.path), "cwd": os.getcwd(), "tasks": tasks,
            "join": {"command": command(folder.path, ["--join", str(folder.path)])}}
    with Outputs() as outputs:
        outputs.write(path, json.dumps(plan, indent=2).encode())
    return len(tasks)


def on_dask(job: Job, spec: JobSpec, address: str, bake_caches: bool, outputs: Outputs) -> Steps[RunReport]:
    """The run's tasks on the Dask scheduler at ``address``, each a command run by a worker in a
    process of its own; then the join here. A worker lost in the middle of a task: the scheduler
    runs the task again elsewhere (the same files). A task that fails: the run fails with its
    line, and nothing is written."""
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise RetargetError("--dask needs the dask and distributed packages "
                            "(pip install dask distributed)") from None
    output = Path(job.output(job.cells[0]))
    folder = _new_folder(job, spec, bake_caches, 4,
                         Path(tempfile.mkdtemp(prefix=f".{output.name}.", dir=output.parent)) / "chunks")
    try:
        try:
            client = Client(address, timeout="20s")
        except OSError as error:
            raise RetargetError(f"--dask: no scheduler at {address}: {error}") from None
        with client:
            commands = [command(folder.path, ["--task", str(folder.path), str(index)])
                        for index in range(len(folder.plan.tasks))]
            futures = [client.submit(subprocess.run, line, cwd=os.getcwd(), capture_output=True, text=True,
                                     pure=False, key=f"cloth-retarget-{folder.path.parent.name}-{index}")
                       for index, line in enumerate(commands)]
            for future in as_completed(futures):
                done = future.result()
                if done.returncode != 0:
                    for other in futures:
                        other.cancel()
                    lines = [line for line in done.stderr.splitlines() if line.startswith(f"{PROG}: error: ")]
                    raise RetargetError(lines[-1].split(": error: ", 1)[1] if lines else
                                        f"a task failed on the cluster (exit {done.returncode}): "
                                        f"{done.stderr.strip().splitlines()[-1:] or ''}")
        return (yield from farm.join_run(job, folder, outputs))
    finally:
        shutil.rmtree(folder.path.parent, ignore_errors=True)
