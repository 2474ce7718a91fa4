"""The headless command, the same flags both ways:

    blender -b SCENE.blend -c cloth_retarget --source-body B ... --output OUT.pc2 --report OUT.json
    python -m cloth_retarget SCENE.blend --source-body B ...        (bpy from PyPI)

Exit 0 on success. On bad input: exit 2 with one line naming the problem, and nothing written.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import bpy

from .blender import pipeline
from .blender.pipeline import RetargetError, Task
from .core.detail import DetailMode
from .core.files import write_atomically
from .core.retarget import RetargetOptions

PROG = "cloth_retarget"
_DEFAULTS = RetargetOptions()


class _OneLineParser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse prints usage over several lines: we say one
        raise RetargetError(message)


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(prog=PROG, description="Retarget a cloth animation to another body.")
    for role in ("source-body", "source-cloth", "target-body", "target-cloth"):
        parser.add_argument(f"--{role}", required=True, metavar="OBJECT",
                            help=f"name of the {role.replace('-', ' ')} mesh object")
    parser.add_argument("--frames", nargs=2, type=int, required=True, metavar=("START", "END"),
                        help="frame range, inclusive")
    parser.add_argument("--rest-frame", type=int, required=True, metavar="F",
                        help="frame where source and target cloth correspond (within the range)")
    parser.add_argument("--output", required=True, metavar="OUT.pc2", help="PC2 file to write")
    parser.add_argument("--report", required=True, metavar="OUT.json", help="quality and timing report")
    parser.add_argument("--save", metavar="OUT.blend", help="save the scene with the result here")
    parser.add_argument("--control-faces", type=int, default=6, metavar="K")
    parser.add_argument("--max-distance", type=float, default=0.1, metavar="D")
    parser.add_argument("--offset", type=float, default=_DEFAULTS.collision_offset, metavar="D",
                        help="collision offset kept from the target body (scene units)")
    parser.add_argument("--detail-mode", choices=[m.value.lower() for m in DetailMode],
                        default=_DEFAULTS.detail_mode.value.lower())
    parser.add_argument("--scale-details", action=argparse.BooleanOptionalAction,
                        default=_DEFAULTS.scale_details)
    parser.add_argument("--self-collision", action=argparse.BooleanOptionalAction,
                        default=_DEFAULTS.self_collision)
    parser.add_argument("--body-oriented-smoothing", type=int, default=_DEFAULTS.body_oriented_smoothing,
                        metavar="N")
    parser.add_argument("--smoothing-passes", type=int, default=_DEFAULTS.smoothing_passes, metavar="N")
    parser.add_argument("--strain-passes", type=int, default=_DEFAULTS.strain_passes, metavar="N")
    parser.add_argument("--pin-group", default="", metavar="GROUP",
                        help="vertex group of the source cloth kept where the binding puts it")
    parser.add_argument("--bake-body-oriented", action="store_true",
                        help="also bake the body-oriented shape-key caches (for --save)")
    return parser


def _object(name: str, flag: str) -> bpy.types.Object:
    obj = bpy.data.objects.get(name)
    if obj is None:
        raise RetargetError(f"--{flag}: no object named '{name}' in the scene")
    return obj


def configure(scene: bpy.types.Scene, args: argparse.Namespace) -> pipeline.Job:
    """Put the flags into the scene's settings (saved with --save) and return the job."""
    settings = scene.cloth_retarget
    for flag in ("source_body", "source_cloth", "target_body", "target_cloth"):
        obj = _object(getattr(args, flag), flag.replace("_", "-"))
        if obj.type != "MESH":
            raise RetargetError(f"--{flag.replace('_', '-')}: '{obj.name}' is not a mesh (it is a {obj.type.lower()})")
        setattr(settings, flag, obj)
    settings.frame_start, settings.frame_end = args.frames
    settings.rest_frame = args.rest_frame
    settings.control_faces = args.control_faces
    settings.max_distance = args.max_distance
    settings.collision_offset = args.offset
    settings.detail_mode = args.detail_mode.upper()
    settings.scale_details = args.scale_details
    settings.self_collision = args.self_collision
    settings.body_oriented_smoothing = args.body_oriented_smoothing
    settings.smoothing_passes = args.smoothing_passes
    settings.strain_passes = args.strain_passes
    settings.pin_group = args.pin_group
    settings.output_path = os.path.abspath(args.output)
    return pipeline.job_from_scene(scene)


def main(argv: list[str]) -> int:
    """Run the command; returns the exit code."""
    try:
        args = build_parser().parse_args(argv)
        scene = bpy.context.scene
        job = configure(scene, args)
        pipeline.validate(job)
        pipeline.check_writable(os.path.abspath(args.report), "report")
        if args.save:
            pipeline.check_writable(os.path.abspath(args.save), "save")
        summary = pipeline.bind(job)
        print(f"{PROG}: bound {summary.vertices} cloth vertices at frame {summary.rest_frame} "
              f"({summary.seconds:.2f} s)", flush=True)
        report = Task(pipeline.run(job, bake_caches=args.bake_body_oriented)).run(_print_progress)
    except RetargetError as error:
        print(f"{PROG}: error: {error}", file=sys.stderr, flush=True)
        return 2
    data = report.as_dict()
    data["bind"] = {"seconds": summary.seconds, "out_of_reach": summary.out_of_reach,
                    "open_body_edges": summary.open_body_edges,
                    "corresponding_faces": summary.corresponding_faces}
    data["blender_version"] = bpy.app.version_string
    data["scene"] = bpy.data.filepath
    data["objects"] = {role: obj.name for role, obj in job.objects.items()}
    write_atomically(args.report, json.dumps(data, indent=2).encode())
    if args.save:
        bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(args.save), relative_remap=True)
    quality = report.quality
    print(f"{PROG}: wrote {report.output} ({len(job.frames)} frames), "
          f"penetration {100 * quality['penetration_rate']:.4f} %, "
          f"{report.seconds['total']:.2f} s", flush=True)
    return 0


def _print_progress(progress: pipeline.Progress) -> None:
    step = max(1, progress.total // 10)
    if progress.done % step == 0 or progress.done == progress.total:
        print(f"{PROG}: {progress.stage} {progress.done}/{progress.total} frames", flush=True)
