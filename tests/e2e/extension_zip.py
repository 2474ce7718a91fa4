"""The extension's zips, built by the Blender under test (``extension build --split-platforms``), and
the one a Blender installs: its platform's, or its platform's and Python's where the build made
one per Python (``cloth_retarget-0.1.0-linux_x64_py314.zip``)."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

from context import E2E, REPO
from harness import Failure


def build(e2e: E2E, source: Path, folder: Path, name: str = "build") -> list[Path]:
    """The zips ``extension build --split-platforms`` makes of ``source`` in ``folder``, built clean."""
    folder.mkdir(parents=True, exist_ok=True)  # the build refuses an output folder that is not there
    ran = e2e.blender_run(name, "-b", "--factory-startup", "-c", "extension", "build", "--split-platforms",
                          "--source-dir", str(source), "--output-dir", str(folder))
    e2e.must(ran, "'extension build' failed")
    e2e.assert_clean(name)
    return sorted(folder.glob("*.zip"))


def pick(zips: list[Path], platform: str, python: str) -> Path:
    """The zip for a Blender on ``platform`` ("linux_x64") running Python ``python`` ("3.14")."""
    tag = "py" + python.replace(".", "")
    for ending in (f"-{platform}_{tag}.zip", f"-{platform}.zip"):  # this Python's own first
        found = [path for path in zips if path.name.endswith(ending)]
        if len(found) == 1:
            return found[0]
    raise Failure(f"no zip for {platform} and Python {python} among {[path.name for path in zips]}")


def staged_source(e2e: E2E) -> Path:
    """A copy of the checkout in out/e2e/staged/src whose manifest strings are cut to 64 characters
    (E2E_KEEP_GOING, after the repo's manifest was refused: the build goes on)."""
    source = e2e.out / "staged" / "src"
    shutil.copytree(REPO, source, symlinks=False, ignore=shutil.ignore_patterns(".git", ".venv", "out"))
    manifest = source / "blender_manifest.toml"

    def cut(match: re.Match) -> str:
        key, value = match.group(1), match.group(2)
        return f'{key}"{value[:64].rstrip()}"' if len(value) > 64 else match.group(0)
    manifest.write_text(re.sub(r'^(\w+ = )"([^"\n]*)"', cut, manifest.read_text(), flags=re.M))
    return source
