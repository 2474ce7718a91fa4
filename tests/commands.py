"""The headless command run as a new process (``python -m cloth_retarget SCENE.blend ...``) on
the test scenes (blender_scene.py): the arguments, and the run."""

import subprocess
import sys
from pathlib import Path

from blender_scene import FRAMES

REPO = Path(__file__).resolve().parents[1]
#: The crowd scene's frames: long enough to share among processes.
LONG = (1, 60)


def command(scene, *flags, cwd=REPO):
    """Run the command on ``scene`` with ``flags`` (each made a string)."""
    args = [sys.executable, "-m", "cloth_retarget", str(scene), *map(str, flags)]
    return subprocess.run(args, cwd=cwd, capture_output=True, text=True, timeout=600)


def crowd_flags(pairs, out: Path, frames=LONG):
    flags = ["--source-body", "Woman", "--source-cloth", "Skirt", "--frames", *frames, "--rest-frame",
             frames[0], "--output", out, "--report", out / "report.json"]
    for body, cloth in pairs:
        flags += ["--target-body", body, "--target-cloth", cloth]
    return flags


def skirt_command(scene, out, *extra, frames=FRAMES, rest=FRAMES[0], dry=False, **overrides):
    """Run the command on ``scene`` writing into ``out`` (``dry``: only return its arguments)."""
    flags = {"source-body": "Woman", "source-cloth": "Skirt", "target-body": "Child",
             "target-cloth": "Skirt.child", **overrides}
    args = [sys.executable, "-m", "cloth_retarget", str(scene)]
    for flag, value in flags.items():
        args += [f"--{flag}", value]
    args += ["--frames", str(frames[0]), str(frames[1]), "--rest-frame", str(rest),
             "--output", str(out / "skirt.pc2"), "--report", str(out / "report.json"), *extra]
    return args if dry else subprocess.run(args, cwd=REPO, capture_output=True, text=True, timeout=300)
