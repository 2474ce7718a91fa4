"""The headless command, the same flags both ways:

    blender -b SCENE.blend -c cloth_retarget --source-body B ... --output OUT.pc2 [--report OUT.json]
    python -m cloth_retarget SCENE.blend --source-body B ...        (bpy from PyPI)

``--target-body`` and ``--target-cloth`` may repeat (paired in order): a crowd, one source worn by
many targets, whose ``--output`` is a folder receiving ``<target cloth name>.pc2`` for each; or
give the whole job as a file, ``--job JOB.toml`` (job_file.py). The frames are shared among
``--processes``; ``--plan TASKS.json`` writes the run out as tasks any farm can run, ``--dask
ADDRESS`` runs them on a Dask cluster (processes.py).

``--help`` (``-h``) and ``--version`` print to stdout and exit 0, with or without a scene. The
report (``--report``, a JSON file of the run's quality measures, options and timings) is written
only where it is asked for; the panel's worst frames come from its own runs.

Exit 0 on success. On bad input: exit 2 with one line naming the problem, and nothing written.
Stopped by SIGINT or SIGTERM: exit 130 or 143 with one line, and the PC2 files, report and saved
.blend at the given paths left as they were (all are renamed into place together at the end).
``--progress json`` prints progress, warnings and the error as JSON lines (the panel's
Retarget in Background reads them). The option flags are made from ``core.options``.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
from dataclasses import replace
from enum import Enum
from typing import Callable

import bpy

from .. import __version__
from ..blender import export, farm, worst_frames_store
from ..blender.checks import check_writable
from ..blender.errors import RetargetError
from ..blender.reports import RunReport
from ..blender.stages import Driver, Progress
from ..core.chunks import ChunkFolder
from ..core.files import Outputs
from ..core.job_file import JobFileError, JobSpec, TargetSpec, read_job_file
from ..core.options import ROLES, OptionError, OptionSpec, option_specs, under_current_names
from . import PROG, processes
from .job_file import job_of


class Stopped(BaseException):
    """SIGINT or SIGTERM arrived: the run stops where it is (a BaseException, so nothing on the
    way catches it as an error)."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


class _Exit(Exception):
    """--help or --version printed what was asked: the command ends with ``code``."""

    def __init__(self, code: int):
        super().__init__(code)
        self.code = code


class _OneLineParser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse prints usage over several lines: we say one
        raise RetargetError(message)

    def exit(self, status: int = 0, message: str | None = None):  # after --help or --version
        if message:
            print(message, file=sys.stderr, end="")
        raise _Exit(status)


#: How the command is run: Blender's registered command, or bpy from PyPI (``__main__.py``).
BLENDER_PROG = PROG
MODULE_PROG = f"python -m {PROG} SCENE.blend"
USAGE = ("%(prog)s --source-body OBJECT --source-cloth OBJECT\n"
         "       --target-body OBJECT --target-cloth OBJECT --frames START END --rest-frame F\n"
         "       --output OUT.pc2 [--report OUT.json] [more flags, below; or --job JOB.toml]")
EPILOG = (f"Run as 'blender -b SCENE.blend -c {PROG} FLAGS' or, with bpy from PyPI, "
          f"'python -m {PROG} SCENE.blend FLAGS'. Exit status: 0 done, 2 bad input (one line naming it, "
          "nothing written), 130 or 143 stopped by SIGINT or SIGTERM.")


def _option_help(spec: OptionSpec) -> str:
    default = spec.default.value.lower() if isinstance(spec.default, Enum) else spec.default
    if spec.kind is bool:
        return f"{spec.description} (default: {'on' if default else 'off'})"
    allowed = f"; {spec.range_text()}" if spec.minimum is not None or spec.maximum is not None else ""
    return f"{spec.description} (default: {default}{allowed})"


def _add_option(parser: argparse.ArgumentParser, spec: OptionSpec) -> None:
    """One option's flag and its old ones, still accepted but not in the help; ``None`` when not
    given (the option's default then). An old flag keeps its old name as ``dest``, so that it and
    the new one both given are refused (:func:`spec_from`)."""
    _add_flag(parser, spec, spec.flag, spec.name, _option_help(spec))
    for flag, name in zip(spec.old_flags, spec.old_names):
        _add_flag(parser, spec, flag, name, argparse.SUPPRESS)


def _add_flag(parser: argparse.ArgumentParser, spec: OptionSpec, flag: str, dest: str,
              help_text: str) -> None:
    if spec.kind is bool:
        parser.add_argument(flag, dest=dest, action=argparse.BooleanOptionalAction, default=None,
                            help=help_text)
    elif isinstance(spec.kind, type) and issubclass(spec.kind, Enum):
        parser.add_argument(flag, dest=dest, choices=[value.lower() for value, _, _ in spec.choices],
                            help=help_text)
    else:
        parser.add_argument(flag, dest=dest, type=spec.kind, metavar="N" if spec.kind is int else "D",
                            help=help_text)


def build_parser(prog: str = BLENDER_PROG) -> argparse.ArgumentParser:
    """The command's flags; ``prog`` names the command in the usage line."""
    # allow_abbrev off: a flag is exactly one of these, never a prefix of one
    parser = _OneLineParser(prog=prog, usage=USAGE, description="Retarget a cloth animation to other bodies.",
                            epilog=EPILOG, allow_abbrev=False)
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    for role in ROLES:
        crowd = role.name.startswith("target")
        parser.add_argument(role.flag, action="append" if crowd else "store", metavar="OBJECT",
                            help=f"{role.description} (object name{'; repeat for a crowd' if crowd else ''})")
    parser.add_argument("--job", metavar="JOB.toml",
                        help="the job as a file: source, targets, frames, options")
    parser.add_argument("--frames", nargs=2, type=int, metavar=("START", "END"),
                        help="frame range, inclusive")
    parser.add_argument("--rest-frame", type=int, metavar="F",
                        help="frame where source and target cloth correspond (within the range)")
    parser.add_argument("--output", metavar="OUT.pc2",
                        help="PC2 file to write (a folder for a crowd: <target cloth name>.pc2 in it)")
    parser.add_argument("--report", metavar="OUT.json",
                        help="also write the run's report: quality measures, options and timings, a row per "
                        "target cloth (default: none)")
    parser.add_argument("--save", metavar="OUT.blend", help="save the scene with the result here")
    parser.add_argument("--alembic", metavar="OUT.abc", help="also write every target cloth, as it plays the "
                        "result, over the frames to this Alembic file (one file for all)")
    parser.add_argument("--usd", metavar="OUT.usd", help="the same to this USD file (.usd, .usda or .usdc)")
    for spec in option_specs():
        _add_option(parser, spec)
    parser.add_argument("--pin-group", metavar="GROUP",
                        help="vertex group of the source cloth kept where the binding puts it")
    parser.add_argument("--garment", nargs="+", action="append", metavar="CLOTH",
                        help="an outfit on the target body: repeat, inner to outer, with SOURCE_CLOTH "
                        "TARGET_CLOTH [PIN_GROUP] each (instead of --source-cloth and --target-cloth)")
    parser.add_argument("--bake-body-oriented", action="store_true",
                        help="also bake the body-oriented shape-key caches (for --save)")
    parser.add_argument("--target-collection", metavar="COLLECTION",
                        help="every character in this collection (and the ones in it) a target: each body, "
                        "or the mesh its armature deforms; a target cloth fitted to each that has none")
    parser.add_argument("--fit", action="store_true",
                        help="make each target cloth first: a new object named by --target-cloth, fitted "
                             "from the source cloth and both bodies at the rest frame")
    parser.add_argument("--plan", metavar="TASKS.json",
                        help="write the run as tasks for a farm (command lines, and the one joining them); "
                        "compute nothing")
    parser.add_argument("--dask", metavar="ADDRESS", help="run the tasks on the Dask scheduler at ADDRESS "
                        "(tcp://HOST:PORT; needs the dask and distributed packages), then join them")
    parser.add_argument("--progress", choices=("lines", "json"), default="lines",
                        help="progress as a line per tenth of each stage (default: the kernels' compile, "
                        "each fit, each drape, the frames), or as JSON lines")
    # the processes a shared run starts: the worker of --processes, a farm's task and its join step
    parser.add_argument("--worker", metavar="FOLDER", help=argparse.SUPPRESS)
    parser.add_argument("--task", nargs=2, metavar=("FOLDER", "INDEX"), help=argparse.SUPPRESS)
    parser.add_argument("--join", metavar="FOLDER", help=argparse.SUPPRESS)
    return parser


def option_list_markdown() -> str:
    """The user's guide's list of option flags (docs/user-guide.md), made from the option definitions."""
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


def flag_path(path: str) -> str:
    """A path given on the command line, absolute: ``//`` is next to the open .blend, as in
    Blender (an unsaved .blend keeps it, to be refused by name), else from the working folder."""
    if path.startswith("//") and bpy.data.filepath:
        path = bpy.path.abspath(path)
    return path if path.startswith("//") else os.path.abspath(path)


def spec_from(args: argparse.Namespace) -> JobSpec:
    """The job the flags name, over what the job file (``--job``) gives: flags win."""
    try:
        given = read_job_file(args.job) if args.job else {"options": {}, "targets": ()}
    except JobFileError as error:
        raise RetargetError(str(error)) from None
    for name, flag in (("frames", "--frames"), ("rest_frame", "--rest-frame"), ("output", "--output")):
        if getattr(args, name) is None and name not in given:
            raise RetargetError(f"{flag} is required (or in the --job file)")
    targets, garments = given["targets"], given.get("garments", ((None, ""),))
    collection = args.target_collection or given.get("target_collection", "")
    if args.garment:
        if args.source_cloth or args.target_cloth or len(args.target_body or []) != 1:
            raise RetargetError("--garment dresses one --target-body, without --source-cloth and "
                                "--target-cloth (an outfit on --target-collection: its garments in a --job "
                                "file)")
        if any(len(garment) not in (2, 3) for garment in args.garment):
            raise RetargetError("--garment takes SOURCE_CLOTH TARGET_CLOTH [PIN_GROUP]")
        garments = tuple((garment[0], garment[2] if len(garment) == 3 else "") for garment in args.garment)
        targets = (TargetSpec(args.target_body[0], tuple(garment[1] for garment in args.garment)),)
    elif args.target_body is not None or args.target_cloth is not None:
        bodies, cloths = args.target_body or [], args.target_cloth or []
        if len(bodies) != len(cloths):
            raise RetargetError(f"--target-body and --target-cloth go in pairs: {len(bodies)} bodies, "
                                f"{len(cloths)} cloths")
        targets = tuple(TargetSpec(body, (cloth,)) for body, cloth in zip(bodies, cloths))
    if not targets and not collection:
        raise RetargetError("--target-body and --target-cloth go in pairs: 0 bodies, 0 cloths")
    if not args.garment and (args.source_cloth is not None or args.pin_group is not None):
        garments = ((args.source_cloth or garments[0][0], args.pin_group or garments[0][1]),)
    flags = {name: flag for spec in option_specs()
             for name, flag in ((spec.name, spec.flag), *zip(spec.old_names, spec.old_flags))}
    try:  # an option's old flag is its flag; both given are refused
        options = {**given["options"], **under_current_names(
            {name: getattr(args, name) for name in flags if getattr(args, name) is not None}, flags)}
    except OptionError as error:
        raise RetargetError(str(error)) from None
    return JobSpec(
        source_body=args.source_body or given.get("source_body"), garments=garments, targets=targets,
        frames=tuple(args.frames or given["frames"]),
        rest_frame=args.rest_frame if args.rest_frame is not None else given["rest_frame"],
        output=flag_path(args.output or given["output"]),
        report=flag_path(args.report) if args.report else given.get("report", ""),
        options=options, save=flag_path(args.save) if args.save else given.get("save", ""),
        fit=args.fit or given.get("fit", False), target_collection=collection,
        alembic=flag_path(args.alembic) if args.alembic else given.get("alembic", ""),
        usd=flag_path(args.usd) if args.usd else given.get("usd", ""),
    )


def main(argv: list[str], prog: str = BLENDER_PROG) -> int:
    """Run the command; returns the exit code. ``prog``: how it was run, for the usage line."""
    def stop(signum: int, _frame) -> None:
        raise Stopped(signum)

    previous = {signum: signal.signal(signum, stop) for signum in (signal.SIGINT, signal.SIGTERM)}
    outputs = Outputs()  # PC2 files, report and .blend replace what was there together, or none
    say = _Say()
    try:
        return _run(argv, outputs, say, prog)
    except _Exit as done:
        return done.code
    except RetargetError as error:
        say.error(str(error))
        return 2
    except Stopped as stopped:
        return _say_stopped(stopped, outputs, say)
    except Exception as error:
        stopped = _stop_behind(error)
        if stopped is None:
            raise
        return _say_stopped(stopped, outputs, say)
    finally:
        for signum, handler in previous.items():
            if handler is not None:  # None: Blender's own C handler, which Python cannot put back
                signal.signal(signum, handler)


def _stop_behind(error: BaseException) -> Stopped | None:
    """The stop behind ``error``: a signal handled while compiled code (numba's dispatcher) was
    calling back into Python reaches us wrapped in the SystemError that code raises."""
    seen: set[int] = set()
    cause: BaseException | None = error
    while cause is not None and id(cause) not in seen:
        if isinstance(cause, Stopped):
            return cause
        seen.add(id(cause))
        cause = cause.__cause__ or cause.__context__
    return None


def _say_stopped(stopped: Stopped, outputs: Outputs, say: _Say) -> int:
    name = signal.Signals(stopped.signum).name
    written = (f"after writing {', '.join(map(str, outputs.committed))}" if outputs.committed
               else "nothing was written")
    say.error(f"stopped by {name}: {written}", plain_prefix="")
    return 128 + stopped.signum


def _run(argv: list[str], outputs: Outputs, say: _Say, prog: str = BLENDER_PROG) -> int:
    args = build_parser(prog).parse_args(argv)
    say.json_lines = args.progress == "json"
    spec = spec_from(args)
    built = Driver(job_of(bpy.context.scene, spec)).run(say.progress_printer())
    job = built.job
    if args.worker:  # one of the processes of a --processes run: its share of the tasks
        Driver(farm.work(job, ChunkFolder(args.worker))).run()
        return 0
    if args.task:  # one task of a farm's run
        folder = ChunkFolder(args.task[0])
        Driver(farm.work(job, folder, only=folder.plan.tasks[int(args.task[1])])).run()
        return 0
    if spec.report:
        check_writable(spec.report, "report")
    if spec.save:
        check_writable(spec.save, "save")
    if args.plan:
        export.check(job)  # the join writes them: refused now, not on the farm
        path = os.path.abspath(args.plan)
        tasks = processes.write_plan(job, spec, path, args.bake_body_oriented)
        say.line(f"wrote {tasks} tasks and the join to {path}")
        return 0
    with outputs:
        if args.join:
            steps = farm.join_run(job, ChunkFolder(args.join), outputs)
        elif args.dask:
            steps = processes.on_dask(job, spec, args.dask, args.bake_body_oriented, outputs)
        else:
            steps = farm.retarget_shared(job, processes.workers_for(job, spec), rebind=True,
                                         bake_caches=args.bake_body_oriented, outputs=outputs)
        report: RunReport = Driver(steps).run(say.progress_printer())
        report = replace(report, characters=list(built.characters),
                         skipped=[skip.as_dict() for skip in built.skipped])
        data = report.as_dict()
        data["blender_version"] = bpy.app.version_string
        data["scene"] = bpy.data.filepath
        if built.fits:
            data["fit"] = list(built.fits)  #: one per target cloth fitted
        if job.exports.items():
            data["exports"] = dict(job.exports.items())
        if spec.report:
            outputs.write(spec.report, json.dumps(data, indent=2).encode())
        worst_frames_store.remember(job.scene, data)  # for the panel, in --save's file
        if spec.save:  # saved once the PC2 files are in place: the Mesh Cache modifiers read them
            outputs.at_commit(spec.save, lambda blend: bpy.ops.wm.save_as_mainfile(
                filepath=str(blend), copy=True, relative_remap=True), suffix=".blend")
    for warning in [*(skip.line for skip in built.skipped),
                    *(w for fit in built.fits for w in fit["warnings"]), *report.warnings]:
        say.warning(warning)
    for fit in built.fits:
        say.line(f"fitted '{fit['object']}' ({fit['vertices']} vertices, {fit['correspondence']}) "
                 f"in {fit['seconds']:.2f} s")
    for character in built.characters:
        say.line(f"character '{character['body']}' (from '{character['picked']}'): " + ", ".join(
            f"'{worn['cloth']}' {worn['how']}" for worn in character["cloths"]))
    for row in report.rows:
        say.line(f"wrote {row.output} ({row.frames[1] - row.frames[0] + 1} frames), "
                 f"penetration {100 * row.quality['penetration_rate']:.4f} %")
    for _, path in job.exports.items():
        say.line(f"wrote {path} ({len(job.cells)} target cloth{'s' if len(job.cells) > 1 else ''}, "
                 f"{len(job.frames)} frames)")
    say.line(f"done in {report.seconds['total']:.2f} s")
    return 0


class _Say:
    """What the command prints: lines (``cloth_retarget: ...``), or JSON lines (``--progress json``)."""

    json_lines = False

    def _json(self, kind: str, value) -> None:
        print(json.dumps({kind: value}), flush=True)

    def line(self, text: str) -> None:
        if self.json_lines:
            self._json("message", text)
        else:
            print(f"{PROG}: {text}", flush=True)

    def warning(self, text: str) -> None:
        if self.json_lines:
            self._json("warning", text)
        else:
            print(f"{PROG}: warning: {text}", file=sys.stderr, flush=True)

    def error(self, text: str, plain_prefix: str = "error: ") -> None:
        if self.json_lines:
            self._json("error", text)
        print(f"{PROG}: {plain_prefix}{text}", file=sys.stderr, flush=True)

    def progress_printer(self) -> Callable[[Progress], None]:
        """Each progress as a JSON line, or a line each time another tenth of a stage (of each
        of its subjects: each cloth's drape, each fit) is done."""
        printed: dict[tuple[str, str], int] = {}

        def print_progress(progress: Progress) -> None:
            if self.json_lines:
                self._json("progress", progress.as_dict())
                return
            tenth = 10 * progress.done // max(progress.total, 1)
            if tenth != printed.get((progress.stage, progress.subject)):
                printed[(progress.stage, progress.subject)] = tenth
                print(f"{PROG}: {progress.line()}", flush=True)

        return print_progress
