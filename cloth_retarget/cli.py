"""The headless command, the same flags both ways:

    blender -b SCENE.blend -c cloth_retarget --source-body B ... --output OUT.pc2 --report OUT.json
    python -m cloth_retarget SCENE.blend --source-body B ...        (bpy from PyPI)

Exit 0 on success. On bad input: exit 2 with one line naming the problem, and nothing written.
Stopped by SIGINT or SIGTERM: exit 130 or 143 with one line, and the PC2, report and saved .blend
at the given paths left as they were (all three are renamed into place together at the end).
The option flags are made from ``core.options`` (see :func:`option_list_markdown`).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from enum import Enum
from pathlib import Path
from typing import Callable

import bpy

from .blender import pipeline
from .blender.pipeline import RetargetError, Task
from .core.chunks import ChunkFolder
from .core.files import Outputs
from .core.options import ROLES, OptionError, OptionSpec, as_plain, option_specs, options_from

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
    parser = _OneLineParser(prog=PROG, description="Retarget a cloth animation to another body.")
    for role in ROLES:
        parser.add_argument(role.flag, required=True, metavar="OBJECT", help=f"{role.description} (object name)")
    parser.add_argument("--frames", nargs=2, type=int, required=True, metavar=("START", "END"),
                        help="frame range, inclusive")
    parser.add_argument("--rest-frame", type=int, required=True, metavar="F",
                        help="frame where source and target cloth correspond (within the range)")
    parser.add_argument("--output", required=True, metavar="OUT.pc2", help="PC2 file to write")
    parser.add_argument("--report", required=True, metavar="OUT.json", help="quality and timing report")
    parser.add_argument("--save", metavar="OUT.blend", help="save the scene with the result here")
    for spec in option_specs():
        _add_option(parser, spec)
    parser.add_argument("--pin-group", default="", metavar="GROUP",
                        help="vertex group of the source cloth kept where the binding puts it")
    parser.add_argument("--bake-body-oriented", action="store_true",
                        help="also bake the body-oriented shape-key caches (for --save)")
    parser.add_argument("--fit", action="store_true",
                        help="make the target cloth first: a new object named by --target-cloth, fitted from "
                             "the source cloth and both bodies at the rest frame")
    parser.add_argument("--worker", metavar="FOLDER", help=argparse.SUPPRESS)  # a process started by --jobs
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


def configure(scene: bpy.types.Scene, args: argparse.Namespace) -> pipeline.Job:
    """Check the flags, put them into the scene's settings (saved with --save), return the job."""
    given = {spec.name: getattr(args, spec.name) for spec in option_specs() if getattr(args, spec.name) is not None}
    try:
        option_sets = options_from(given, who={spec.name: spec.flag for spec in option_specs()})
    except OptionError as error:
        raise RetargetError(str(error)) from None
    settings = scene.cloth_retarget
    for role in ROLES:
        name = getattr(args, role.name)
        obj = bpy.data.objects.get(name)
        if obj is None:
            raise RetargetError(f"{role.flag}: no object named '{name}' in the scene")
        if obj.type != "MESH":
            raise RetargetError(f"{role.flag}: '{obj.name}' is not a mesh (it is a {obj.type.lower()})")
        setattr(settings, role.name, obj)
    settings.frame_start, settings.frame_end = args.frames
    settings.rest_frame = args.rest_frame
    for option_set in option_sets:
        for name, value in as_plain(option_set).items():
            setattr(settings, name, value)
    settings.pin_group = args.pin_group
    settings.output_path = os.path.abspath(args.output)
    return pipeline.job_from_scene(scene)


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


def fit_first(scene: bpy.types.Scene, args: argparse.Namespace) -> dict:
    """--fit: make the target cloth named by --target-cloth (see blender/fitting.py); what the
    fit did, for the report. A worker of --jobs fits alike (the same result)."""
    from .blender import fitting

    objects = {}
    for role in ROLES:
        if role.name in fitting.FIT_ROLES:
            obj = bpy.data.objects.get(getattr(args, role.name))
            if obj is None:
                raise RetargetError(f"{role.flag}: no object named '{getattr(args, role.name)}' in the scene")
            objects[role.name] = obj
    given = {spec.name: getattr(args, spec.name) for spec in option_specs() if getattr(args, spec.name) is not None}
    try:
        bind_options = options_from(given, who={spec.name: spec.flag for spec in option_specs()})[0]
    except OptionError as error:
        raise RetargetError(str(error)) from None
    _, report = fitting.fit_target_cloth(scene, objects, args.rest_frame, args.target_cloth, args.pin_group,
                                         bind_options)
    return report.as_dict()


def _run(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    fitted = fit_first(bpy.context.scene, args) if args.fit else None
    job = configure(bpy.context.scene, args)
    if args.worker:  # one of the processes a --jobs run started: its chunks, nothing else
        folder = ChunkFolder(args.worker, Path(job.output_path).stem)
        Task(pipeline.retarget_chunks(job, folder)).run()
        return 0
    report_path = os.path.abspath(args.report)
    save_path = os.path.abspath(args.save) if args.save else None
    pipeline.check_writable(report_path, "report")
    if save_path:
        pipeline.check_writable(save_path, "save")
    processes = job.run_options.jobs or os.cpu_count() or 1
    workers = pipeline.Workers(processes, lambda folder: _start_worker(argv, folder)) if processes > 1 else None
    with Outputs() as outputs:  # PC2, report and .blend replace what was there together, or none
        report = Task(pipeline.retarget(job, rebind=True, bake_caches=args.bake_body_oriented,
                                        outputs=outputs, workers=workers)).run(_progress_printer())
        data = report.as_dict()
        data["blender_version"] = bpy.app.version_string
        data["scene"] = bpy.data.filepath
        data["objects"] = {role: obj.name for role, obj in job.objects.items()}
        if fitted is not None:
            data["fit"] = fitted
        outputs.write(report_path, json.dumps(data, indent=2).encode())
        if save_path:
            blend = outputs.reserve(save_path, suffix=".blend")
            bpy.ops.wm.save_as_mainfile(filepath=str(blend), copy=True, relative_remap=True)
    for warning in report.warnings:
        print(f"{PROG}: warning: {warning}", file=sys.stderr, flush=True)
    if fitted is not None:
        print(f"{PROG}: fitted '{fitted['object']}' ({fitted['vertices']} vertices, {fitted['correspondence']}) "
              f"in {fitted['seconds']:.2f} s", flush=True)
    quality = report.quality
    print(f"{PROG}: wrote {report.output} ({len(job.frames)} frames), "
          f"penetration {100 * quality['penetration_rate']:.4f} %, "
          f"{report.seconds['total']:.2f} s", flush=True)
    return 0


def _start_worker(argv: list[str], folder: Path) -> subprocess.Popen:
    """This command again, on the same scene, in a new process of the same kind as this one
    (``blender -b`` for a Blender binary, ``python -m cloth_retarget`` for bpy as a module),
    working on the chunks in ``folder``. Its output goes to a log there: the one line of a
    failure reaches the user through this process (see pipeline.retarget_chunks)."""
    flags = [*argv, "--worker", str(folder)]
    if bpy.app.binary_path:  # sys.argv is Blender's: [blender, ..., -c, cloth_retarget, flags...]
        command = next(i for i, arg in enumerate(sys.argv) if arg in ("-c", "--command"))
        args = [bpy.app.binary_path, *sys.argv[1:command], "-c", PROG, *flags]
    else:
        args = [sys.executable, "-m", PROG, bpy.data.filepath, *flags]
    log = open(folder / f"worker-{os.getpid()}-{time.monotonic_ns()}.log", "wb")
    with log:
        return subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)


def _progress_printer() -> Callable[[pipeline.Progress], None]:
    """Prints a line each time another tenth of the frames is done."""
    printed: dict[str, int] = {}

    def print_progress(progress: pipeline.Progress) -> None:
        tenth = 10 * progress.done // max(progress.total, 1)
        if tenth != printed.get(progress.stage):
            printed[progress.stage] = tenth
            print(f"{PROG}: {progress.stage} {progress.done}/{progress.total} frames", flush=True)

    return print_progress
