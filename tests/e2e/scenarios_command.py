"""The e2e's headless scenarios of the ``-c cloth_retarget`` command in the Blender under test, on
the scenes make_scenes.py writes with bpy from PyPI: a run (its PC2, report and saved .blend; the
bundled numba's kernels against the numpy path and bpy from PyPI), a bad input, a stop by
SIGTERM, ``--processes 2``, ``--fit --drape`` and an outfit."""

from __future__ import annotations

import hashlib
import json
import re
import signal
import subprocess
import time
from pathlib import Path

import host_checks
from context import E2E
from harness import Failure

#: The skirt of scene.blend and long.blend retargeted from the woman to the child.
SKIRT = ["--source-body", "Woman", "--source-cloth", "Skirt", "--target-body", "Child", "--rest-frame", "1"]
#: The run on scene.blend the headless scenarios start from.
CLI = [*SKIRT, "--target-cloth", "Skirt.child", "--frames", "1", "12"]


def files(folder: Path, pc2: str = "skirt.pc2", report: str = "report.json",
          save: str | None = None) -> list[str]:
    """``--output``, ``--report`` (and ``--save``) in ``folder``."""
    written = ["--output", str(folder / pc2), "--report", str(folder / report)]
    return written + (["--save", str(folder / save)] if save else [])


def scenes(e2e: E2E) -> None:
    """The scenes (make_scenes.py, with bpy from PyPI)."""
    ran = e2e.must(e2e.python_run("make-scenes", e2e.here / "make_scenes.py", e2e.out),
                   "make_scenes.py failed")
    e2e.assert_clean("make-scenes")
    e2e.ok(" ".join(ran.lines("make_scenes:")))


def headless_command(e2e: E2E) -> None:
    """A run on scene.blend: its PC2, report and saved .blend; the kernels it ran."""
    scene, out = e2e.out / "scene.blend", e2e.out
    ran = e2e.must(e2e.command("cli", scene, *CLI, *files(out, save="result.blend")),
                   "blender -b SCENE -c cloth_retarget ... exited non-zero")
    e2e.assert_clean("cli")
    for name in ("skirt.pc2", "report.json", "result.blend"):
        if not (out / name).is_file() or not (out / name).stat().st_size:
            e2e.show_log(e2e.logs / "cli.log")
            raise Failure(f"the command exited 0 but did not write {out / name}")
    for line in ran.lines("cloth_retarget: wrote"):
        e2e.say(f"  {line}")
    # report.scene is bpy.data.filepath when the command ran: the scene if Blender loaded it before -c
    e2e.ok(host_checks.check_report(str(out / "report.json"), str(scene), str(out / "skirt.pc2")))
    e2e.ok(f"Blender loaded {scene} before running the -c command (the report's scene is that file)")
    e2e.ok(host_checks.check_pc2(str(out / "skirt.pc2"), 192, 12, 1))
    e2e.check_mode(out / "skirt.pc2")
    e2e.check_mode(out / "report.json")
    kernels(e2e, scene)


def kernels(e2e: E2E, scene: Path) -> None:
    """The bundled numba's kernels ran (no "Slower path" warning) and give the numpy path's PC2 in
    this Blender; with bpy from PyPI (its venv's numba) too, and what Blender and bpy from PyPI
    give apart (their evaluations differ) is no more with the kernels than on the numpy path."""
    out = e2e.out
    warnings = json.loads((out / "report.json").read_text())["warnings"]
    slower = [warning for warning in warnings if warning.startswith("Slower path")]
    if slower:
        raise Failure(f"no compiled kernels in the command: the run took the slower path: {slower}")
    ran = e2e.must(e2e.command("cli-numpy", scene, *CLI, *files(out, "skirt_numpy.pc2", "report_numpy.json"),
                               CLOTH_RETARGET_KERNELS="numpy"), "the command on the numpy path failed")
    if "Slower path (no compiled kernels): switched off" not in ran.log:
        e2e.show_log(e2e.logs / "cli-numpy.log")
        raise Failure("the numpy path's run did not say it ran the slower path")
    for name, env in (("pypi", {}), ("pypi_numpy", {"CLOTH_RETARGET_KERNELS": "numpy"})):
        e2e.must(e2e.python_run(f"cli-{name}", "-m", "cloth_retarget", scene, *CLI,
                                *files(out, f"skirt_{name}.pc2", f"report_{name}.json"), **env),
                 f"the command with bpy from PyPI failed ({name})")
    pc2s = (str(out / f"skirt{kind}.pc2") for kind in ("", "_numpy", "_pypi", "_pypi_numpy"))
    e2e.ok(host_checks.check_kernels(*pc2s))


def bad_input(e2e: E2E) -> None:
    """A target body that is not there: non-zero exit, one line naming it, nothing written."""
    bad = e2e.out / "bad"
    bad.mkdir()
    args = [arg if arg != "Child" else "Nobody" for arg in CLI]
    ran = e2e.command("cli-bad", e2e.out / "scene.blend", *args, *files(bad, save="result.blend"))
    if ran.returncode == 0:
        e2e.show_log(e2e.logs / "cli-bad.log")
        raise Failure("--target-body Nobody exited 0")
    errors = [line for line in ran.err.splitlines() if line.strip()]
    outs = [line for line in ran.out.splitlines() if line.strip() and not re.match(r"Blender [0-9]", line)]
    if len(errors) != 1 or outs or "'Nobody'" not in errors[0]:
        e2e.show_log(e2e.logs / "cli-bad.log")
        raise Failure(f"--target-body Nobody: expected exactly one line naming 'Nobody' "
                      f"(exit {ran.returncode})")
    written = sorted(path.name for path in bad.iterdir())
    if written:
        raise Failure(f"--target-body Nobody still wrote: {written}")
    e2e.ok(f"--target-body Nobody: exit {ran.returncode}, one line: {errors[0]}")


def folder_digest(folder: Path) -> dict[str, str]:
    return {path.name: hashlib.sha256(path.read_bytes()).hexdigest() for path in sorted(folder.iterdir())}


def stopped_by_sigterm(e2e: E2E) -> None:
    """SIGTERM in the middle of a long run: exit 143, one line, the earlier PC2, report and .blend
    byte for byte, no temporary file."""
    stopped, long_blend = e2e.out / "stopped", e2e.out / "long.blend"
    stopped.mkdir()
    args = [*SKIRT, "--target-cloth", "Skirt.child", *files(stopped, save="result.blend")]
    e2e.must(e2e.command("cli-before-stop", long_blend, *args, "--frames", "1", "12"),
             "the run before the stopped one failed")
    before = folder_digest(stopped)
    out, err = e2e.logs / "cli-stopped.out", e2e.logs / "cli-stopped.err"
    with out.open("w") as stdout, err.open("w") as stderr:
        command = [e2e.blender.path, "-b", long_blend, "-c", "cloth_retarget", *args, "--frames", "1", "400"]
        process = subprocess.Popen(command, stdout=stdout, stderr=stderr, env=e2e.env())  # the wrappers exec
        past_80 = re.compile(r"retarget ([89][0-9]|[12][0-9][0-9])/400")  # 80 to 299 frames done
        deadline = time.monotonic() + 60
        while not past_80.search(out.read_text(errors="replace")):
            if time.monotonic() > deadline or process.poll() is not None:
                process.kill()
                process.wait()
                raise Failure("the long run was not seen between frames 80 and 299")
            time.sleep(0.1)
        process.send_signal(signal.SIGTERM)
        code = process.wait()
    lines = [line for line in err.read_text().splitlines() if "cloth_retarget" in line]
    if code != 143 or len(lines) != 1 or "stopped by SIGTERM" not in lines[0]:
        e2e.show_log(err)
        raise Failure(f"SIGTERM in the middle: exit {code} (want 143), stderr above")
    after = folder_digest(stopped)
    if after != before:
        raise Failure(f"SIGTERM in the middle changed {stopped}: {sorted(after)} against {sorted(before)}")
    e2e.ok(f"SIGTERM past frame 80 of 400: exit 143, '{lines[0]}', the earlier PC2, report and .blend "
           "unchanged, no temporary file")


def shared_among_processes(e2e: E2E) -> None:
    """Two Blender processes share the frames (--processes 2): the same PC2, byte for byte, as one."""
    shared = e2e.out / "shared"
    shared.mkdir()
    for count in (1, 2):
        e2e.must(e2e.command(f"cli-processes{count}", e2e.out / "long.blend", *SKIRT, "--target-cloth",
                             "Skirt.child", "--frames", "1", "120",
                             *files(shared, f"processes{count}.pc2", f"processes{count}.json"),
                             "--processes", count),
                 f"--processes {count} failed")
        e2e.assert_clean(f"cli-processes{count}")
    if (shared / "processes1.pc2").read_bytes() != (shared / "processes2.pc2").read_bytes():
        raise Failure("--processes 2 wrote another PC2 than --processes 1")
    processes = json.loads((shared / "processes2.json").read_text())["processes"]
    if processes != 2:
        raise Failure(f"--processes 2 ran in {processes} processes")
    e2e.ok(f"--processes 2 in real Blender: 2 processes, the same PC2 as --processes 1, byte for byte "
           f"({(shared / 'processes2.pc2').stat().st_size} bytes)")


def fit_drape(e2e: E2E) -> None:
    """The target cloth made by Fit Target Cloth (--fit), both cloths settled by Blender's own cloth
    solver at the rest pose (--drape), then the retarget; the fitted object saved with the result."""
    fitted = e2e.out / "fitted"
    fitted.mkdir()
    flags = ["--fit", "--drape", "--drape-frames", "5", "--pin-group", "pin"]
    e2e.must(e2e.command("cli-fit", e2e.out / "scene.blend", *SKIRT, "--target-cloth", "Fitted Skirt", *flags,
                         "--frames", "1", "12", *files(fitted, save="result.blend")), "--fit --drape failed")
    e2e.assert_clean("cli-fit")
    whole = json.loads((fitted / "report.json").read_text())
    report, fit = whole["rows"][0], whole["fit"][0]
    drape = report["drape"]
    if fit["object"] != "Fitted Skirt" or report["objects"]["target_cloth"] != "Fitted Skirt":
        raise Failure(f"--fit --drape report: the fitted object {fit['object']}, the run's target cloth "
                      f"{report['objects']['target_cloth']}, not 'Fitted Skirt'")
    if not (fit["min_distance"] > 0 and drape["frames"] == 5 and drape["target_moved_mean"] > 0):
        raise Failure(f"--fit --drape report: fit {fit}, drape {drape}")
    if report["quality"]["penetration_rate"] != 0.0:
        raise Failure(f"--fit --drape report: penetration {report['quality']}")
    has_it = 'import bpy, sys; sys.exit(0 if "Fitted Skirt" in bpy.data.objects else 1)'
    e2e.must(e2e.blender_run("fit-saved", "-b", fitted / "result.blend", "--python-exit-code", "1",
                             "--python-expr", has_it), "the saved .blend has no 'Fitted Skirt'")
    e2e.ok(f"--fit --drape in real Blender: fitted {fit['vertices']} vertices ({fit['correspondence']}) "
           f"{1000 * fit['min_distance']:.1f} mm off the body in {fit['seconds']:.2f} s; draped 5 frames "
           f"(the target moved {1000 * drape['target_moved_mean']:.2f} mm on average) in "
           f"{drape['seconds']:.2f} s; penetration 0; the saved .blend has the fitted object")


def outfit(e2e: E2E) -> None:
    """The overskirt over the skirt in one run, a PC2 and a Mesh Cache per target cloth, the
    overskirt kept outside the skirt."""
    folder = e2e.out / "outfit"
    folder.mkdir()
    garments = ["--garment", "Ada Skirt", "Bo Skirt", "pin",
                "--garment", "Ada Overskirt", "Bo Overskirt", "pin"]
    e2e.must(e2e.command("cli-outfit", e2e.out / "outfit.blend", "--source-body", "Ada",
                         "--target-body", "Bo", *garments, "--frames", "1", "16", "--rest-frame", "1",
                         "--output", folder, "--report", folder / "report.json",
                         "--save", folder / "result.blend"),
             "the outfit's run failed")
    e2e.assert_clean("cli-outfit")
    rows = json.loads((folder / "report.json").read_text())["rows"]
    cloths = [row["objects"]["target_cloth"] for row in rows]
    if cloths != ["Bo Skirt", "Bo Overskirt"]:
        raise Failure(f"the outfit's report: rows of {cloths}")
    if any(row["quality"]["penetration_rate"] != 0.0 for row in rows):
        raise Failure(f"the outfit's report: inside the body {[row['quality'] for row in rows]}")
    layered = rows[1]["quality"]
    if "layer_penetration_rate" in rows[0]["quality"] or layered.get("layer_penetration_rate") != 0.0:
        raise Failure(f"the outfit's report: the overskirt inside the skirt {layered}")
    for cloth in cloths:
        e2e.must(e2e.script("outfit-playback", "check_playback.py", cloth, folder / f"{cloth}.pc2", 1, 8, 16,
                            blend=folder / "result.blend"),
                 f"the outfit's result.blend does not play {cloth}.pc2")
    e2e.ok(f"an outfit in real Blender: 2 rows, the overskirt inside the skirt in "
           f"{layered['layer_penetration_rate']} of its vertex-frames (deepest "
           f"{1000 * layered['layer_worst_depth']:.2f} mm), both outside the body; each target cloth plays "
           "its PC2")
