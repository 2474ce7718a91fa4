"""The e2e's scenarios of what a headless run leaves, read back in the Blender under test: the saved
.blend playing its PC2, the Alembic and USD files through Blender's own importers (or refused in
one line where this Blender lacks an exporter), and the quality on a scene made elsewhere."""

from __future__ import annotations

from context import E2E
from harness import Failure
from scenarios_command import CLI, files


def playback(e2e: E2E) -> None:
    """result.blend plays skirt.pc2 through its Mesh Cache modifier."""
    ran = e2e.must(e2e.script("playback", "check_playback.py", "Skirt.child", e2e.out / "skirt.pc2",
                              1, 2, 6, 12, blend=e2e.out / "result.blend"),
                   "result.blend does not play skirt.pc2 (see above)")
    e2e.assert_clean("playback")
    e2e.say(" ".join(ran.lines("E2E-PLAYBACK")))


def exports(e2e: E2E) -> None:
    """The formats this Blender was built with are written and read back by its own importers
    (the PC2 placed as the target cloth stands); one it lacks is refused in one line, with nothing
    written (Debian's 5.2 has neither)."""
    folder, refused = e2e.out / "exports", e2e.out / "exports" / "refused"
    refused.mkdir(parents=True)
    scene = e2e.out / "scene.blend"
    formats = {"alembic": (e2e.blender.alembic, "skirt.abc"), "usd": (e2e.blender.usd, "skirt.usd")}
    missing = [flag for flag, (has, _) in formats.items() if not has]
    built = [flag for flag, (has, _) in formats.items() if has]
    if missing:
        asked = [arg for flag in missing for arg in (f"--{flag}", refused / formats[flag][1])]
        ran = e2e.command("cli-export-refused", scene, *CLI, *files(refused), *asked)
        lines = [line for line in ran.err.splitlines() if "cloth_retarget" in line]
        if ran.returncode != 2 or len(lines) != 1 or "this Blender was built without" not in lines[0]:
            e2e.show_log(e2e.logs / "cli-export-refused.log")
            raise Failure(f"--{missing[0]} in a Blender without it: exit {ran.returncode}, not one line "
                          "saying so")
        if any(refused.iterdir()):
            written = sorted(path.name for path in refused.iterdir())
            raise Failure(f"--{missing[0]} refused but wrote {written}")
        e2e.ok(f"{' '.join('--' + flag for flag in missing)} refused: exit 2, '{lines[0]}', nothing written")
        e2e.warn(f"this Blender ({e2e.blender.version}) has no {' and no '.join(missing)} exporter: their "
                 "round trip is checked with bpy from PyPI (tests/blender/test_export.py)")
    if built:
        written = [folder / formats[flag][1] for flag in built]
        asked = [arg for flag, path in zip(built, written) for arg in (f"--{flag}", path)]
        e2e.must(e2e.command("cli-export", scene, *CLI, *files(folder, save="result.blend"), *asked),
                 f"the command with {' and '.join(built)} failed")
        e2e.assert_clean("cli-export")
        ran = e2e.must(e2e.script("exports", "check_exports.py", folder / "result.blend", "Skirt.child",
                                  folder / "skirt.pc2", *written),
                       "the exported files do not give the PC2 back (see above)")
        e2e.say(" ".join(ran.lines("E2E-EXPORTS")))


def foreign_scene(e2e: E2E) -> None:
    """MakeHuman characters as point caches, made elsewhere: the paper's quality (at most 0.05 % of
    vertex-frames more than 1 mm inside), the rest frame exact."""
    foreign = e2e.out / "foreign"
    e2e.must(e2e.python_run("make-foreign", e2e.here / "make_foreign_scene.py", foreign),
             "make_foreign_scene.py failed")
    e2e.must(e2e.command("cli-foreign", foreign / "foreign.blend", "--source-body", "Dancer",
                         "--source-cloth", "Dancer Dress", "--target-body", "Kid",
                         "--target-cloth", "Kid Dress",
                         "--frames", "1", "25", "--rest-frame", "1", *files(foreign, "kid.pc2")),
             "the command failed on the scene made elsewhere")
    e2e.assert_clean("cli-foreign")
    ran = e2e.python_run("foreign-check", e2e.here / "check_foreign.py", foreign / "report.json",
                         foreign / "kid.pc2", foreign / "foreign.blend", "Kid Dress")
    if ran.returncode != 0:
        e2e.show_log(e2e.logs / "foreign-check.log")
        raise Failure(f"scene made elsewhere: {' '.join(ran.lines('E2E-FOREIGN'))}")
    e2e.say(" ".join(ran.lines("E2E-FOREIGN")))
