"""What every scenario of the e2e run gets (tests/e2e/run.py): where its files go, the Blender under
test, how to run a tool with its output in out/e2e/logs/, and the checks' lines."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

from harness import Checks, Failure, say
from provisioned_blender import BlenderUnderTest, binds

REPO = Path(__file__).resolve().parents[2]
HERE = REPO / "tests" / "e2e"
OUT = REPO / "out" / "e2e"
MODULE = "bl_ext.user_default.cloth_retarget"
#: Errors in a tool's output. Case-sensitive on purpose: "Error" and "error:" (Python exceptions,
#: argparse, Blender's "Error: ..." reports), ERROR/FATAL/CRITICAL (Blender's log levels).
PROBLEMS = re.compile(r"Traceback|Error|error:|ERROR|FATAL|CRITICAL|Segmentation fault")
#: Seconds a headless Blender may take (then it is killed); a GUI scenario may take five times that.
TIMEOUT = float(os.environ.get("E2E_TIMEOUT", "300"))


@dataclass(frozen=True)
class Ran:
    """A tool's run: its exit code and output (also in logs/NAME.out, .err and .log)."""

    name: str
    returncode: int
    out: str
    err: str

    @property
    def log(self) -> str:
        return self.out + self.err

    def lines(self, prefix: str) -> list[str]:
        return [line for line in self.log.splitlines() if line.startswith(prefix)]


class E2E:
    """The run's context, one for all its scenarios."""

    def __init__(self, checks: Checks, python: str):
        self.checks, self.python = checks, python
        self.out, self.logs, self.home, self.here = OUT, OUT / "logs", OUT / "home", HERE
        self.blender: BlenderUnderTest | None = None  #: set by the run before its first scenario
        self.zip: Path | None = None  #: the zip installed (the build scenario picks it)

    # --- running things -------------------------------------------------------------------

    def env(self, **extra: str) -> dict[str, str]:
        """The environment of Blender and the chroot's tools: the isolated HOME, the checkout seen."""
        return {**os.environ, "HOME": str(self.home), "CLOTH_RETARGET_BINDS": binds(REPO), **extra}

    def run(self, name: str, command: list[object], env: dict[str, str] | None = None,
            timeout: float = TIMEOUT, echo: bool = False) -> Ran:
        """``command`` from the checkout; its output logged (``echo``: also shown as it comes)."""
        log = self.logs / f"{name}.log"
        process = subprocess.Popen([str(part) for part in command], cwd=REPO, env=env, text=True,
                                   errors="replace", stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT if echo else subprocess.PIPE)
        killed: list[bool] = []
        killer = threading.Timer(timeout, lambda: (killed.append(True), process.kill()))
        killer.start()
        try:
            if echo:
                lines = []
                for line in process.stdout:
                    print(line, end="", flush=True)
                    lines.append(line)
                out, err = "".join(lines), ""
                process.wait()
            else:
                out, err = process.communicate()
        finally:
            killer.cancel()
        if killed:
            err += f"\ne2e: killed after {timeout:.0f} s\n"
        for suffix, text in ((".out", out), (".err", err), (".log", out + err)):
            log.with_suffix(suffix).write_text(text)
        return Ran(name, process.returncode, out, err)

    def blender_run(self, name: str, *args: object, **extra_env: str) -> Ran:
        """The Blender under test with ``args`` in the isolated HOME."""
        return self.run(name, [self.blender.path, *args], env=self.env(**extra_env))

    def command(self, name: str, blend: Path, *args: object, **extra_env: str) -> Ran:
        """``blender -b BLEND -c cloth_retarget ARGS``."""
        return self.blender_run(name, "-b", blend, "-c", "cloth_retarget", *args, **extra_env)

    def script(self, name: str, script: str, *args: object, blend: Path | None = None) -> Ran:
        """``blender -b [BLEND] --python tests/e2e/SCRIPT -- ARGS``, exit 1 on the script's error."""
        return self.blender_run(name, "-b", *([blend] if blend else []), "--python-exit-code", "1",
                                "--python", self.here / script, "--", *args)

    def python_run(self, name: str, *args: object, **extra_env: str) -> Ran:
        """bpy 5.0.1's Python ($PYTHON) with ``args``."""
        return self.run(name, [self.python, *args], env={**os.environ, **extra_env})

    def gui(self, driver: str, name: str, blend: str) -> Ran:
        """The GUI scenario ``name`` of tests/e2e/``driver`` on out/e2e/``blend`` under Xvfb in the
        chroot (its lines shown as they come, in logs/NAME-driver.log; Blender's in logs/NAME.log),
        both clean, or a Failure (out/e2e/failure.png shows the screen)."""
        xvfb = ["xvfb-run", "-a", "-s", "-screen 0 1280x1200x24 -nolisten tcp"]
        command = [self.blender.chroot_run, "env", "LIBGL_ALWAYS_SOFTWARE=1", *xvfb, "python3",
                   self.here / driver, name, self.out / blend, self.out]
        ran = self.run(f"{name}-driver", command, env=self.env(), timeout=5 * TIMEOUT, echo=True)
        blender_log = self.out / f"{name}.log"
        if blender_log.exists():
            (self.logs / f"{name}.log").write_text(blender_log.read_text(errors="replace"))
        if ran.returncode != 0:
            if blender_log.exists():
                self.show_log(self.logs / f"{name}.log")
            raise Failure(f"{driver} {name} failed (exit {ran.returncode}; {self.out}/failure.png shows the "
                          "screen)")
        self.assert_clean(name, self.logs / f"{name}.log")
        self.assert_clean(f"{name}-driver", self.logs / f"{name}-driver.log")
        return ran

    # --- looking at what ran --------------------------------------------------------------

    def must(self, ran: Ran, what: str) -> Ran:
        """``ran`` exited 0, else its log is shown and ``what`` failed."""
        if ran.returncode != 0:
            self.show_log(self.logs / f"{ran.name}.log")
            raise Failure(f"{what} (exit {ran.returncode}; logs/{ran.name}.log)")
        return ran

    def assert_clean(self, name: str, log: Path | None = None) -> None:
        """No error in the output of ``name`` (logs/NAME.log)."""
        log = log or self.logs / f"{name}.log"
        lines = log.read_text(errors="replace").splitlines()
        hits = [f"{number}:{line}" for number, line in enumerate(lines, 1) if PROBLEMS.search(line)]
        if hits:
            print("\n".join([f"--- {log}", *hits]), file=sys.stderr)
            self.checks.soft_fail(f"errors in the output of '{name}' (see {log})")

    def show_log(self, log: Path) -> None:
        for line in log.read_text(errors="replace").splitlines():
            print(f"    | {line}", file=sys.stderr)

    def check_mode(self, path: Path) -> None:
        """Files the add-on writes get the usual mode (0666 minus the umask), as Blender's own do."""
        umask = os.umask(0)
        os.umask(umask)
        mode, want = path.stat().st_mode & 0o777, 0o666 & ~umask
        if mode != want:
            self.checks.warn(f"{path.name} was written with mode {mode:o}, not {want:o} (umask {umask:03o})")

    def say(self, message: str) -> None:
        say(message)

    def ok(self, message: str) -> None:
        self.checks.ok(message)

    def warn(self, message: str) -> None:
        self.checks.warn(message)
