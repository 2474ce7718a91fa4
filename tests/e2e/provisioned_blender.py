"""The Blender the e2e drives: provisioned (provision_blender.sh, unless $BLENDER names one), how its
chroot is entered (the GUI tools run there: $CHROOT_RUN, else chroot-run beside the wrapper, else
the host), what the chroot must see of the checkout, and what this Blender is: its version,
platform, Python and the exporters it was built with."""

from __future__ import annotations

import json
import os
import subprocess
from dataclasses import dataclass
from pathlib import Path

from harness import Failure

#: (sys.platform, platform.machine()) in Blender: the platform tag of an extension's zip.
PLATFORMS = {("linux", "x86_64"): "linux_x64", ("linux", "aarch64"): "linux_arm64",
             ("darwin", "arm64"): "macos_arm64", ("darwin", "x86_64"): "macos_x64",
             ("win32", "AMD64"): "windows_x64", ("win32", "ARM64"): "windows_arm64"}
FACTS = ("import bpy, json, platform, sys; print('E2E-BLENDER', json.dumps({"
         "'version': bpy.app.version_string, 'system': [sys.platform, platform.machine()], "
         "'python': '%d.%d' % sys.version_info[:2], 'alembic': bpy.app.build_options.alembic, "
         "'usd': bpy.app.build_options.usd}))")


@dataclass(frozen=True)
class BlenderUnderTest:
    path: str  #: runs Blender (the chroot's wrapper)
    chroot_run: str  #: runs a command where that Blender runs ("env": the host)
    version: str  #: "Blender 5.2.2 LTS"
    platform: str  #: "linux_x64"
    python: str  #: "3.14"
    alembic: bool
    usd: bool


def binds(repo: Path) -> str:
    """CLOTH_RETARGET_BINDS for the chroot: the checkout, what the symlinks at its top lead to
    outside it (a worktree's wheels/), and what the caller binds: whichever checkout wrote the
    shared wrappers last, this one's files are seen inside."""
    folders = [str(repo)]
    for entry in sorted(repo.iterdir()):
        target = entry.resolve()
        if entry.is_symlink() and target.is_dir() and repo not in target.parents:
            folders.append(str(target))
    extra = os.environ.get("CLOTH_RETARGET_BINDS", "")
    return ":".join(folders + ([extra] if extra else []))


def provision(repo: Path) -> tuple[str, str]:
    """The Blender wrapper and the chroot runner (see the module's notes)."""
    path = os.environ.get("BLENDER", "")
    if not path:
        script = repo / "tests" / "e2e" / "provision_blender.sh"
        done = subprocess.run([str(script)], stdout=subprocess.PIPE, text=True)  # its log: stderr
        lines = done.stdout.splitlines()
        if done.returncode != 0 or not lines:
            raise Failure(f"provision_blender.sh failed (exit {done.returncode}; its lines above)")
        path = lines[-1]
    if not os.access(path, os.X_OK):
        raise Failure(f"the Blender to test, '{path}', is not an executable")
    runner = os.environ.get("CHROOT_RUN") or str(Path(path).parent / "chroot-run")
    return path, runner if os.access(runner, os.X_OK) else "env"  # a host Blender: GUI tools on the host


def ask(path: str, runner: str, env: dict[str, str]) -> BlenderUnderTest:
    """What the Blender at ``path`` is (one headless start)."""
    done = subprocess.run([path, "-b", "--factory-startup", "--python-expr", FACTS], capture_output=True,
                          text=True, errors="replace", env=env, timeout=120)
    line = next((line for line in done.stdout.splitlines() if line.startswith("E2E-BLENDER ")), None)
    if line is None:
        output = (done.stdout + done.stderr)[-2000:]
        raise Failure(f"{path} does not start (exit {done.returncode}): {output}")
    facts = json.loads(line.split(" ", 1)[1])
    system = tuple(facts["system"])
    if system not in PLATFORMS:
        raise Failure(f"{path} runs on {system}, a platform no extension zip is built for "
                      f"({sorted(PLATFORMS)})")
    return BlenderUnderTest(path, runner, f"Blender {facts['version']}", PLATFORMS[system], facts["python"],
                            facts["alembic"], facts["usd"])
