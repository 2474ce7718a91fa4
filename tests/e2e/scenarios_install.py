"""The e2e's first scenarios: the extension validated and built by ``make extension`` with the
Blender under test (each zip holds exactly what users need), then installed in an isolated HOME,
enabled and registered."""

from __future__ import annotations

from pathlib import Path

import extension_zip
import host_checks
from context import E2E, MODULE, REPO
from harness import Failure

#: The zips make extension builds: three platforms, three Blender Pythons each.
ZIPS = 9


def validate(e2e: E2E) -> Path:
    """The folder to build from: the checkout, once ``extension validate`` takes its manifest."""
    ran = e2e.blender_run("validate", "-b", "--factory-startup", "-c", "extension", "validate", REPO)
    if ran.returncode == 0 and "Success parsing TOML" in ran.log:
        e2e.ok(f"extension validate {REPO}")
        return REPO
    e2e.show_log(e2e.logs / "validate.log")
    e2e.checks.soft_fail(f"'extension validate {REPO}' refused the manifest (see above)")
    source = extension_zip.staged_source(e2e)
    e2e.must(e2e.blender_run("validate-staged", "-b", "--factory-startup", "-c", "extension", "validate",
                             source), "even the staged manifest is refused")
    e2e.say(f"building from the staged copy {source} instead (manifest strings cut to 64 characters)")
    return source


def build(e2e: E2E) -> None:
    """The extension validated and built: a zip per platform and Blender Python, each validated by
    Blender (make extension does) and holding exactly what users need."""
    zips = extension_zip.build(e2e, validate(e2e), e2e.out / "build")
    if len(zips) != ZIPS:
        e2e.show_log(e2e.logs / "build.log")
        raise Failure(f"expected a zip per platform and Python ({ZIPS}) in {e2e.out / 'build'}, "
                      f"found {len(zips)}")
    for path in zips:
        try:
            e2e.ok(host_checks.check_zip(str(path)))
        except Failure as failure:
            e2e.checks.soft_fail(str(failure))
    e2e.zip = extension_zip.pick(zips, e2e.blender.platform, e2e.blender.python)
    sizes = " ".join(f"{path.name} ({path.stat().st_size // 1048576} MiB)" for path in zips)
    e2e.ok(f"built {sizes}; installing {e2e.zip.name} ({e2e.blender.platform}, Python {e2e.blender.python})")


def install(e2e: E2E) -> None:
    """The zip of this Blender's platform installed in an isolated HOME: enabled and registered
    (in the preferences and with --factory-startup --addons), its command listed."""
    ran = e2e.must(e2e.blender_run("install", "-b", "-c", "extension", "install-file", "-r", "user_default",
                                   "-e", e2e.zip), "extension install-file failed")
    if 'Installed "cloth_retarget"' not in ran.log:
        e2e.show_log(e2e.logs / "install.log")
        raise Failure("install-file did not say Installed")
    e2e.assert_clean("install")
    extensions = e2e.home / ".config" / "blender"
    installed = sorted(extensions.glob("*/extensions/user_default/cloth_retarget/blender_manifest.toml"))
    if not installed:
        raise Failure(f"install-file said Installed but nothing is in "
                      f"{extensions}/*/extensions/user_default/")
    e2e.ok(f"installed into {installed[0].parent}")

    ran = e2e.must(e2e.script("registered", "check_registered.py", MODULE, "--in-prefs", "--toggle"),
                   "not enabled/registered in a fresh 'blender -b'")
    e2e.assert_clean("registered")
    e2e.say(" ".join(ran.lines("E2E-REGISTERED")))

    ran = e2e.must(e2e.blender_run("commands", "-b", "-c", "help"), "'blender -b -c help' failed")
    if "\tcloth_retarget" not in ran.log.splitlines():
        e2e.show_log(e2e.logs / "commands.log")
        raise Failure("'-c help' does not list the cloth_retarget command")
    e2e.assert_clean("commands")
    e2e.ok("'blender -b -c help' lists the cloth_retarget command")

    factory = ["-b", "--factory-startup", "--addons", MODULE]
    e2e.must(e2e.blender_run("registered-factory", *factory, "--python-exit-code", "1", "--python",
                             e2e.here / "check_registered.py", "--", MODULE),
             f"not registered with --factory-startup --addons {MODULE}")
    e2e.assert_clean("registered-factory")
    ran = e2e.must(e2e.blender_run("cli-help-factory", *factory, "-c", "cloth_retarget", "--help"),
                   "'-c cloth_retarget --help' failed with --factory-startup --addons")
    if "usage: cloth_retarget" not in ran.log:
        e2e.show_log(e2e.logs / "cli-help-factory.log")
        raise Failure("no usage from -c cloth_retarget --help")
    e2e.assert_clean("cli-help-factory")
    e2e.ok(f"--factory-startup --addons {MODULE}: registered, and '-c cloth_retarget --help' prints its "
           "usage")
