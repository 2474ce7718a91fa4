"""The command's other processes: the workers of ``--jobs``, a farm's tasks (``--plan``) and the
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


def processes_of(job: Job) -> int:
    """The processes a run's frames are shared among: its ``jobs`` option, 0 for each core."""
    return job.run_options.jobs or os.cpu_count() or 1


def workers_for(job: Job, spec: JobSpec) -> farm.Workers:
    """The worker processes of a ``--jobs`` run: each writes its log into the chunk folder (the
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
    folder.write_plan(Plan.make(job.frame_start, job.frame_end, len(job.targets), processes, bake_caches))
    write_job_file(spec, str(path / JOB_FILE))
    return folder


def write_plan(job: Job, spec: JobSpec, path: str, bake_caches: bool) -> int:
    """The run as tasks: a chunk folder beside ``path`` with the plan and the job, and ``path``
    listing each task's command line and the join's (which writes the outputs, report and
    --save); the number of tasks."""
    folder = _new_folder(job, spec, bake_caches, processes_of(job), Path(path).with_suffix(".chunks"))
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
