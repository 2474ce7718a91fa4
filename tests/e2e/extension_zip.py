"""The extension's zips, built by ``make extension`` with the Blender under test (a zip per platform
and Blender Python, each built and validated by Blender: tools/build_extension.py), and the one a
Blender installs: its platform's and Python's (``cloth_retarget-0.2.0-linux_x64_py314.zip``)."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

from context import E2E, REPO
from harness import Failure


def build(e2e: E2E, source: Path, folder: Path, name: str = "build") -> list[Path]:
    """The zips ``make extension`` makes of ``source`` in ``folder``, built clean."""
    ran = e2e.run(name, ["make", "-s", "-C", REPO, "extension", f"DIST={folder}",
                         f"EXTENSION_SOURCE={source}"], env=e2e.env(BLENDER=e2e.blender.path))
    e2e.must(ran, "'make extension' failed")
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
