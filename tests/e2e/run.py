"""End-to-end test of the Cloth Retarget extension in a real Blender (5.2 LTS, see NOTES.md), run by
``make e2e`` as root (``PYTHON=/abs/python-with-bpy-5.0.1 tests/e2e/run.py``). Its scenarios, in
order (harness.py runs them; each stops at its first failed check):

- build, install: the extension validated and built (a zip per platform, holding exactly what
  users need; ``make extension`` builds the same), installed in an isolated HOME, enabled and
  registered (prefs and --factory-startup --addons);
- headless: the ``-c cloth_retarget`` command on generated scenes (PC2, report, saved .blend; the
  kernels), a bad input, a stop by SIGTERM, --processes 2, --fit --drape, an outfit; the saved .blend
  playing the PC2; Alembic and USD read back (or refused in one line); a scene made elsewhere;
- GUI under Xvfb, real clicks and keys: the sidebar tab and a click on Retarget (and in the Outfit
  scene); the live preview; ctrl+s and ctrl+z during a long run; Retarget to Selected on three
  characters selected by clicks; Retarget in Background while its file is replaced (File > Open)
  and Blender quits.

Outputs in out/e2e/ (cleaned first): logs/, build/*.zip, home/ (the isolated HOME), the scenes,
their results (skirt.pc2, report.json, result.blend, gui.pc2, ...), the screenshots (panel.png,
panel_click.png, after.png, outfit.png, progress.png (best effort), preview_frame{3,7,11}.png,
preview_{scale,stretch,push,worst_frame}.png, preview_readme.png (the README's picture),
selected_{panel,after,progress}.png, background_{running,opened}.png) and each GUI scenario's
NAME_result.json. Exit 0 only if every check passed; otherwise "e2e: FAIL: ..." and exit 1.

Environment:
  BLENDER          a Blender to use instead of provisioning one (tests/e2e/provision_blender.sh)
  CHROOT_RUN       how to run the GUI tools (default: chroot-run beside $BLENDER, else the host)
  E2E_KEEP_GOING=1 record failures and go on (a refused manifest: build from a copy in
                   out/e2e/staged/ whose too-long strings are cut to 64 characters; after a failed
                   scenario, the next ones that do not need it), to see every problem in one run
  E2E_TIMEOUT      seconds a headless Blender may take (default 300)
"""

from __future__ import annotations

import os
import shutil
import sys
from functools import partial
from typing import Callable

import provisioned_blender
import scenarios_command as command
import scenarios_gui as gui
import scenarios_install as install
import scenarios_results as results
from context import E2E, OUT, REPO
from harness import Checks, Scenario, run_all, say


def the_blender(e2e: E2E) -> None:
    """The Blender under test, provisioned, and what it is."""
    path, runner = provisioned_blender.provision(REPO)
    e2e.blender = provisioned_blender.ask(path, runner, e2e.env())
    blender = e2e.blender
    e2e.ok(f"{blender.version} ({blender.platform}, Python {blender.python}) at {path}; GUI tools via "
           f"{runner}; bpy module: {e2e.python}")


def scenarios(e2e: E2E) -> list[Scenario]:
    def of(name: str, run: Callable[[E2E], None], *needs: str) -> Scenario:
        return Scenario(name, partial(run, e2e), needs or ("blender",))
    return [
        Scenario("blender", partial(the_blender, e2e)),
        of("build", install.build),
        of("install", install.install, "build"),
        of("scenes", command.scenes, "install"),
        of("headless command", command.headless_command, "scenes"),
        of("bad input", command.bad_input, "scenes"),
        of("stopped by SIGTERM", command.stopped_by_sigterm, "scenes"),
        of("--processes 2", command.shared_among_processes, "scenes"),
        of("--fit --drape", command.fit_drape, "scenes"),
        of("outfit", command.outfit, "scenes"),
        of("playback of the saved .blend", results.playback, "headless command"),
        of("exports", results.exports, "scenes"),
        of("foreign scene quality", results.foreign_scene, "install"),
        of("GUI panel and click", gui.panel_and_click, "scenes"),
        of("GUI preview", gui.preview, "scenes"),
        of("GUI save during run", gui.save_during_run, "scenes"),
        of("GUI undo during run", gui.undo_during_run, "scenes"),
        of("GUI retarget to selected", gui.retarget_to_selected, "scenes"),
        of("GUI background run lifecycle", gui.background_lifecycle, "scenes"),
    ]


def main() -> int:
    python = os.environ.get("PYTHON", str(REPO / ".venv" / "bpy-5.0.1" / "bin" / "python"))
    if not os.access(python, os.X_OK):
        say(f"FAIL: PYTHON={python} is not an executable Python with bpy (run make e2e)")
        return 1
    shutil.rmtree(OUT, ignore_errors=True)
    e2e = E2E(Checks(keep_going=os.environ.get("E2E_KEEP_GOING") == "1"), python)
    for folder in (e2e.logs, e2e.out / "build", e2e.home):
        folder.mkdir(parents=True)
    return run_all(scenarios(e2e), e2e.checks, str(OUT), str(e2e.logs))


if __name__ == "__main__":
    sys.exit(main())
