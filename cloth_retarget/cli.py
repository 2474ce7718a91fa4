"""The headless command, the same flags both ways:

    blender -b SCENE.blend -c cloth_retarget --source-body B ... --output OUT.pc2 --report OUT.json
    python -m cloth_retarget SCENE.blend --source-body B ...        (bpy from PyPI)

``--target-body`` and ``--target-cloth`` may repeat (paired in order): a crowd, one source worn by
many targets, whose ``--output`` is a folder receiving ``<target cloth name>.pc2`` for each; or
give the whole job as a file, ``--job crowd.toml`` (see :func:`read_job_file`). The frames are
shared among ``--jobs`` processes; ``--plan TASKS.json`` writes the run out as tasks any farm can
run (command lines, and the command that joins them), ``--dask ADDRESS`` runs them on a Dask
cluster.

Exit 0 on success. On bad input: exit 2 with one line naming the problem, and nothing written.
Stopped by SIGINT or SIGTERM: exit 130 or 143 with one line, and the PC2 files, report and saved
.blend at the given paths left as they were (all are renamed into place together at the end).
The option flags are made from ``core.options`` (see :func:`option_list_markdown`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from enum import Enum
from pathlib import Path
from typing import Callable

import bpy

from .blender import farm, pipeline, worst_frames_store
from .blender.pipeline import RetargetError, Task
from .core.chunks import ChunkFolder, Plan
from .core.files import Outputs
from .core.options import ROLES, BindOptions, OptionError, OptionSpec, as_plain, option_specs, options_from

PROG = "cloth_retarget"


class Stopped(BaseException):
    """SIGINT or SIGTERM arrived: the run stops where it is (a BaseException, so nothing on the
    way catches it as an error)."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


class _OneLineParser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse prints usage over several lines: we say one
        raise RetargetError(message)


def _option_help(spec: OptionSpec) -> str:
    default = spec.default.value.lower() if isinstance(spec.default, Enum) else spec.default
    if spec.kind is bool:
        return f"{spec.description} (default: {'on' if default else 'off'})"
    allowed = f"; {spec.range_text()}" if spec.minimum is not None or spec.maximum is not None else ""
    return f"{spec.description} (default: {default}{allowed})"


def _add_option(parser: argparse.ArgumentParser, spec: OptionSpec) -> None:
    """One option's flag; ``None`` when not given (the option's default then)."""
    if spec.kind is bool:
        parser.add_argument(spec.flag, dest=spec.name, action=argparse.BooleanOptionalAction, default=None,
                            help=_option_help(spec))
    elif isinstance(spec.kind, type) and issubclass(spec.kind, Enum):
        parser.add_argument(spec.flag, dest=spec.name, choices=[value.lower() for value, _, _ in spec.choices],
                            help=_option_help(spec))
    else:
        parser.add_argument(spec.flag, dest=spec.name, type=spec.kind, metavar="N" if spec.kind is int else "D",
                            help=_option_help(spec))


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(prog=PROG, description="Retarget a cloth animation to other bodies.")
    for role in ROLES:
        crowd = role.name.startswith("target")
        parser.add_argument(role.flag, action="append" if crowd else "store", metavar="OBJECT",
                            help=f"{role.description} (object name{'; repeat for a crowd' if crowd else ''})")
    parser.add_argument("--job", metavar="JOB.toml", help="the job as a file: source, targets, frames, options")
    parser.add_argument("--frames", nargs=2, type=int, metavar=("START", "END"), help="frame range, inclusive")
    parser.add_argument("--rest-frame", type=int, metavar="F",
                        help="frame where source and target cloth correspond (within the range)")
    parser.add_argument("--output", metavar="OUT.pc2",
                        help="PC2 file to write (a folder for a crowd: <target cloth name>.pc2 in it)")
    parser.add_argument("--report", metavar="OUT.json", help="quality and timing report (a row per target)")
    parser.add_argument("--save", metavar="OUT.blend", help="save the scene with the result here")
    for spec in option_specs():
        _add_option(parser, spec)
    parser.add_argument("--pin-group", metavar="GROUP",
                        help="vertex group of the source cloth kept where the binding puts it")
    parser.add_argument("--bake-body-oriented", action="store_true",
                        help="also bake the body-oriented shape-key caches (for --save)")
    parser.add_argument("--fit", action="store_true",
                        help="make each target cloth first: a new object named by --target-cloth, fitted from "
                             "the source cloth and both bodies at the rest frame")
    parser.add_argument("--plan", metavar="TASKS.json",
                        help="write the run as tasks for a farm (command lines, and the one joining them); "
                        "compute nothing")
    parser.add_argument("--dask", metavar="ADDRESS", help="run the tasks on the Dask scheduler at ADDRESS "
                        "(tcp://HOST:PORT; needs the dask and distributed packages), then join them")
    # the processes a shared run starts: the worker of --jobs, a farm's task and its join step
    parser.add_argument("--worker", metavar="FOLDER", help=argparse.SUPPRESS)
    parser.add_argument("--task", nargs=2, metavar=("FOLDER", "INDEX"), help=argparse.SUPPRESS)
    parser.add_argument("--join", metavar="FOLDER", help=argparse.SUPPRESS)
    return parser


def option_list_markdown() -> str:
    """The README's list of option flags, made from the option definitions."""
    lines = []
    for spec in option_specs():
        if spec.kind is bool:
            name = f"`--[no-]{spec.flag[2:]}`"
        elif spec.choices:
            name = f"`{spec.flag} {'|'.join(value.lower() for value, _, _ in spec.choices)}`"
        else:
            name = f"`{spec.flag} {'N' if spec.kind is int else 'D'}`"
        lines.append(f"- {name}: {_option_help(spec)}")
    return "\n".join(lines)


def flags_for(work: pipeline.Job | pipeline.Crowd, report: str) -> list[str]:
    """The flags of this command that run ``work`` (the panel's "Retarget in Background"): made
    from the roles and option definitions, as the parser reads them."""
    crowd = pipeline.crowd_of(work)
    first = crowd.first
    flags = ["--source-body", first.objects["source_body"].name, "--source-cloth", first.objects["source_cloth"].name]
    for job in crowd.jobs:
        flags += ["--target-body", job.objects["target_body"].name, "--target-cloth", job.objects["target_cloth"].name]
    output = first.output_path if len(crowd.jobs) == 1 else os.path.dirname(first.output_path)
    flags += ["--frames", str(first.frame_start), str(first.frame_end), "--rest-frame", str(first.rest_frame),
              "--output", output, "--report", report]
    values = {**as_plain(first.bind_options), **as_plain(first.options), **as_plain(first.run_options)}
    for spec in option_specs():
        value = values[spec.name]
        if spec.kind is bool:
            flags.append(spec.flag if value else f"--no-{spec.flag[2:]}")
        else:
            flags += [spec.flag, str(value).lower() if spec.choices else repr(value)]
    if first.pin_group:
        flags += ["--pin-group", first.pin_group]
    return flags


def read_job_file(path: str) -> dict:
    """A job file (TOML)::

        source_body = "Woman"
        source_cloth = "Woman Skirt"
        frames = [1, 97]
        rest_frame = 1
        output = "crowd"            # a folder for a crowd (relative to the file)
        report = "crowd.json"
        [options]                   # any option by name, for every target
        strain_passes = 20
        [[target]]
        body = "Man"
        cloth = "Man Skirt"
        [target.options]            # optional, this target's own
        collision_offset = 0.005

    Returns the flags' values it gives (targets as lists, paths absolute), and per-target options.
    """
    import tomllib

    try:
        with open(path, "rb") as file:
            data = tomllib.load(file)
    except (OSError, tomllib.TOMLDecodeError) as error:
        raise RetargetError(f"--job: cannot read '{path}': {error}") from None
    folder = os.path.dirname(os.path.abspath(path))
    targets = data.get("target", [])
    if not isinstance(targets, list) or not targets or not all(isinstance(t, dict) for t in targets):
        raise RetargetError(f"--job: '{path}' has no [[target]] tables")
    known = {"source_body", "source_cloth", "frames", "rest_frame", "output", "report", "save", "pin_group",
             "options", "target"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise RetargetError(f"--job: '{path}' has unknown keys: {', '.join(unknown)}")
    values = {key: data[key] for key in ("source_body", "source_cloth", "frames", "rest_frame", "pin_group")
              if key in data}
    values.update({key: os.path.join(folder, data[key]) for key in ("output", "report", "save") if key in data})
    values["target_body"] = [target.get("body") for target in targets]
    values["target_cloth"] = [target.get("cloth") for target in targets]
    values["options"] = data.get("options", {})
    values["target_options"] = [target.get("options", {}) for target in targets]
    values["target_output"] = [os.path.join(folder, target["output"]) if "output" in target else None
                               for target in targets]
    return values


def _object(flag: str, name: str | None) -> bpy.types.Object:
    if not name:
        raise RetargetError(f"{flag}: no object named")
    obj = bpy.data.objects.get(name)
    if obj is None:
        raise RetargetError(f"{flag}: no object named '{name}' in the scene")
    if obj.type != "MESH":
        raise RetargetError(f"{flag}: '{obj.name}' is not a mesh (it is a {obj.type.lower()})")
    return obj


def configure(scene: bpy.types.Scene, args: argparse.Namespace
              ) -> tuple[pipeline.Job | pipeline.Crowd, list[dict]]:
    """Check the flags (and the job file), make each target cloth first with --fit, put them into
    the scene's settings (saved with --save; a crowd's first target); return the job, or the
    crowd, and what each fit did (for the report)."""
    if args.fit and args.job:
        raise RetargetError("--fit takes its objects from the flags, not from a --job file")
    from_file = read_job_file(args.job) if args.job else {"options": {}, "target_options": []}
    value = {name: getattr(args, name) if getattr(args, name) is not None else from_file.get(name)
             for name in ("source_body", "source_cloth", "target_body", "target_cloth", "frames", "rest_frame",
                          "output", "report", "pin_group")}
    for name, flag in (("frames", "--frames"), ("rest_frame", "--rest-frame"), ("output", "--output"),
                       ("report", "--report")):
        if value[name] is None:
            raise RetargetError(f"{flag} is required (or in the --job file)")
    bodies, cloths = value["target_body"] or [], value["target_cloth"] or []
    if len(bodies) != len(cloths) or not bodies:
        raise RetargetError(f"--target-body and --target-cloth go in pairs: {len(bodies)} bodies, {len(cloths)} cloths")
    given = {**from_file["options"],
             **{spec.name: getattr(args, spec.name) for spec in option_specs() if getattr(args, spec.name) is not None}}
    flags = {spec.name: spec.flag for spec in option_specs()}
    try:
        bind_options, options, run_options = options_from(given, who=flags)
        per_target = [options_from({**given, **own}, who={name: f"target {i + 1} option {name}" for name in
                                                            flags})[1]
                      for i, own in enumerate(from_file["target_options"] or [{}] * len(bodies))]
    except OptionError as error:
        raise RetargetError(str(error)) from None
    source = {"source_body": _object("--source-body", value["source_body"]),
              "source_cloth": _object("--source-cloth", value["source_cloth"])}
    fits = [fit_target(scene, source, _object("--target-body", body), cloth, value["rest_frame"],  # made first
                       value["pin_group"] or "", bind_options)
            for body, cloth in zip(bodies, cloths)] if args.fit else []
    targets = [(_object("--target-body", body), _object("--target-cloth", cloth)) for body, cloth in zip(bodies, cloths)]
    output = os.path.abspath(value["output"])
    if len(targets) > 1 and not os.path.isdir(output):
        raise RetargetError(f"--output: a crowd's output is a folder, and '{output}' is none")
    outputs = [own or (os.path.join(output, f"{cloth.name}.pc2") if len(targets) > 1 else output)
               for own, (_, cloth) in zip(from_file.get("target_output") or [None] * len(targets), targets)]
    settings = scene.cloth_retarget
    settings.source_body, settings.source_cloth = source["source_body"], source["source_cloth"]
    settings.target_body, settings.target_cloth = targets[0]
    settings.frame_start, settings.frame_end = value["frames"]
    settings.rest_frame = value["rest_frame"]
    for option_set in (bind_options, per_target[0], run_options):
        for name, plain in as_plain(option_set).items():
            setattr(settings, name, plain)
    settings.pin_group = value["pin_group"] or ""
    settings.output_path = outputs[0]
    args.report = os.path.abspath(value["report"])
    first = pipeline.job_from_scene(scene)
    jobs = tuple(dataclasses.replace(first, objects={**source, "target_body": body, "target_cloth": cloth},
                                     options=target_options, output_path=path)
                 for (body, cloth), target_options, path in zip(targets, per_target, outputs))
    return (jobs[0] if len(jobs) == 1 else pipeline.Crowd(jobs)), fits


def fit_target(scene: bpy.types.Scene, source: dict[str, bpy.types.Object], body: bpy.types.Object, name: str,
               rest_frame: int, pin_group: str, bind_options: BindOptions) -> dict:
    """--fit: make the target cloth ``name`` on ``body`` (see blender/fitting.py); what the fit
    did. Every process of a shared run fits alike (the same result)."""
    from .blender import fitting

    _, report = fitting.fit_target_cloth(scene, {**source, "target_body": body}, rest_frame, name, pin_group,
                                         bind_options)
    return report.as_dict()


def main(argv: list[str]) -> int:
    """Run the command; returns the exit code."""
    def stop(signum: int, _frame) -> None:
        raise Stopped(signum)

    previous = {signum: signal.signal(signum, stop) for signum in (signal.SIGINT, signal.SIGTERM)}
    try:
        return _run(argv)
    except RetargetError as error:
        print(f"{PROG}: error: {error}", file=sys.stderr, flush=True)
        return 2
    except Stopped as stopped:
        name = signal.Signals(stopped.signum).name
        print(f"{PROG}: stopped by {name}: nothing was written", file=sys.stderr, flush=True)
        return 128 + stopped.signum
    finally:
        for signum, handler in previous.items():
            if handler is not None:  # None: Blender's own C handler, which Python cannot put back
                signal.signal(signum, handler)


def _run(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    work, fitted = configure(bpy.context.scene, args)
    if args.worker:  # one of the processes of a --jobs run: its share of the tasks
        Task(farm.work(work, ChunkFolder(args.worker))).run()
        return 0
    if args.task:  # one task of a farm's run
        folder = ChunkFolder(args.task[0])
        Task(farm.work(work, folder, only=folder.plan.tasks[int(args.task[1])])).run()
        return 0
    report_path = args.report
    save_path = os.path.abspath(args.save) if args.save else None
    pipeline.check_writable(report_path, "report")
    if save_path:
        pipeline.check_writable(save_path, "save")
    if args.plan:
        return _write_plan(work, argv, os.path.abspath(args.plan), args.bake_body_oriented)
    with Outputs() as outputs:  # PC2 files, report and .blend replace what was there together, or none
        if args.join:
            steps = farm.join_run(work, ChunkFolder(args.join), outputs)
        elif args.dask:
            steps = _on_dask(work, argv, args.dask, args.bake_body_oriented, outputs)
        else:
            processes = work_jobs(work)
            workers = farm.Workers(processes, lambda folder: _start_worker(argv, ["--worker", str(folder)], folder))
            steps = farm.retarget_shared(work, workers, rebind=True, bake_caches=args.bake_body_oriented,
                                         outputs=outputs)
        report = Task(steps).run(_progress_printer())
        data = report.as_dict()
        data["blender_version"] = bpy.app.version_string
        data["scene"] = bpy.data.filepath
        if fitted:
            data["fit"] = fitted  #: one per target
        outputs.write(report_path, json.dumps(data, indent=2).encode())
        worst_frames_store.remember(pipeline.crowd_of(work).first.scene, data)  # for the panel, in --save's file
        if save_path:
            blend = outputs.reserve(save_path, suffix=".blend")
            bpy.ops.wm.save_as_mainfile(filepath=str(blend), copy=True, relative_remap=True)
    reports = report.targets if isinstance(report, pipeline.CrowdReport) else [report]
    for warning in report.warnings:
        print(f"{PROG}: warning: {warning}", file=sys.stderr, flush=True)
    for fit in fitted:
        print(f"{PROG}: fitted '{fit['object']}' ({fit['vertices']} vertices, {fit['correspondence']}) "
              f"in {fit['seconds']:.2f} s", flush=True)
    for target in reports:
        print(f"{PROG}: wrote {target.output} ({target.frames[1] - target.frames[0] + 1} frames), "
              f"penetration {100 * target.quality['penetration_rate']:.4f} %", flush=True)
    print(f"{PROG}: done in {report.seconds['total']:.2f} s", flush=True)
    return 0


def work_jobs(work: pipeline.Job | pipeline.Crowd) -> int:
    """The processes a run's frames are shared among: its ``jobs`` option, 0 for each core."""
    jobs = pipeline.crowd_of(work).first.run_options.jobs
    return jobs or os.cpu_count() or 1


def _command(argv: list[str], extra: list[str]) -> list[str]:
    """This command again, on the same scene, in a new process of the same kind as this one:
    ``blender -b`` for a Blender binary, ``python -m cloth_retarget`` for bpy as a module; with
    the flags of ``argv`` less those that share the run out, and ``extra``."""
    flags, skip = [], {"--plan": 1, "--dask": 1, "--jobs": 1, "--worker": 1, "--task": 2, "--join": 1}
    position = 0
    while position < len(argv):
        name = argv[position].split("=", 1)[0]
        if name in skip:
            position += 1 + (skip[name] if "=" not in argv[position] else 0)
            continue
        flags.append(argv[position])
        position += 1
    flags += extra
    if bpy.app.binary_path:  # sys.argv is Blender's: [blender, ..., -c, cloth_retarget, flags...]
        command = next(i for i, arg in enumerate(sys.argv) if arg in ("-c", "--command"))
        return [bpy.app.binary_path, *sys.argv[1:command], "-c", PROG, *flags]
    return [sys.executable, "-m", PROG, bpy.data.filepath, *flags]


def _start_worker(argv: list[str], extra: list[str], folder: Path) -> subprocess.Popen:
    """A worker process of a --jobs run. Its output goes to a log in the chunk folder: the one
    line of a failure reaches the user through this process (see farm.work)."""
    log = open(folder / f"worker-{os.getpid()}-{time.monotonic_ns()}.log", "wb")
    with log:
        return subprocess.Popen(_command(argv, [*extra, "--jobs", "1"]), stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL)


def _write_plan(work: pipeline.Job | pipeline.Crowd, argv: list[str], path: str, bake_caches: bool) -> int:
    """The run as tasks: a chunk folder beside ``path`` with the plan, and ``path`` listing each
    task's command line and the join's (which writes the outputs, report and --save)."""
    folder = _new_folder(work, bake_caches, work_jobs(work), Path(path).with_suffix(".chunks"))
    tasks = [{"name": task.name, "frames": [task.chunk.first, task.chunk.last], "targets": list(task.targets),
              "command": _command(argv, ["--task", str(folder.path), str(index)])}
             for index, task in enumerate(folder.plan.tasks)]
    plan = {"folder": str(folder.path), "cwd": os.getcwd(), "tasks": tasks,
            "join": {"command": _command(argv, ["--join", str(folder.path)])}}
    with Outputs() as outputs:
        outputs.write(path, json.dumps(plan, indent=2).encode())
    print(f"{PROG}: wrote {len(tasks)} tasks and the join to {path}", flush=True)
    return 0


def _new_folder(work: pipeline.Job | pipeline.Crowd, bake_caches: bool, processes: int, path: Path) -> ChunkFolder:
    crowd = pipeline.crowd_of(work)
    if path.exists():
        raise RetargetError(f"chunk folder '{path}' is there already: remove it, or plan elsewhere")
    path.mkdir()
    folder = ChunkFolder(path)
    folder.write_plan(Plan.make(crowd.first.frame_start, crowd.first.frame_end, len(crowd.jobs), processes,
                                bake_caches))
    return folder


def _on_dask(work: pipeline.Job | pipeline.Crowd, argv: list[str], address: str, bake_caches: bool,
             outputs: Outputs):
    """The run's tasks on the Dask scheduler at ``address``, each a command run by a worker in a
    process of its own; then the join here. A worker lost in the middle of a task: the scheduler
    runs the task again elsewhere (the same files). A task that fails: the run fails with its
    line, and nothing is written."""
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise RetargetError("--dask needs the dask and distributed packages (pip install dask distributed)") from None
    output = Path(pipeline.crowd_of(work).first.output_path)
    folder = _new_folder(work, bake_caches, 4, Path(tempfile.mkdtemp(prefix=f".{output.name}.", dir=output.parent))
                         / "chunks")
    try:
        try:
            client = Client(address, timeout="20s")
        except OSError as error:
            raise RetargetError(f"--dask: no scheduler at {address}: {error}") from None
        with client:
            commands = [_command(argv, ["--task", str(folder.path), str(index)])
                        for index in range(len(folder.plan.tasks))]
            futures = [client.submit(subprocess.run, command, cwd=os.getcwd(), capture_output=True, text=True,
                                     pure=False, key=f"cloth-retarget-{folder.path.parent.name}-{index}")
                       for index, command in enumerate(commands)]
            for future in as_completed(futures):
                done = future.result()
                if done.returncode != 0:
                    for other in futures:
                        other.cancel()
                    lines = [line for line in done.stderr.splitlines() if line.startswith(f"{PROG}: error: ")]
                    raise RetargetError(lines[-1].split(": error: ", 1)[1] if lines else
                                        f"a task failed on the cluster (exit {done.returncode}): "
                                        f"{done.stderr.strip().splitlines()[-1:] or ''}")
        return (yield from farm.join_run(work, folder, outputs))
    finally:
        shutil.rmtree(folder.path.parent, ignore_errors=True)


def _progress_printer() -> Callable[[pipeline.Progress], None]:
    """Prints a line each time another tenth of the frames is done."""
    printed: dict[str, int] = {}

    def print_progress(progress: pipeline.Progress) -> None:
        tenth = 10 * progress.done // max(progress.total, 1)
        if tenth != printed.get(progress.stage):
            printed[progress.stage] = tenth
            print(f"{PROG}: {progress.stage} {progress.done}/{progress.total} {progress.unit}s", flush=True)

    return print_progress
