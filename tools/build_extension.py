"""Build the extension's zips: one per platform and Blender Python, each holding only the numba and
llvmlite wheels of that platform and Python (a zip with every Python's was 124-182 MiB).

    python tools/build_extension.py BLENDER OUTPUT_DIR [SOURCE_DIR]

For each (platform, Python) it stages the add-on in ``out/extension/<platform>_<python>/`` with a
manifest of its own (``platforms``, ``wheels`` and the Blender versions that Python comes with), has
Blender build it (``blender -c extension build``) into ``OUTPUT_DIR/<id>-<version>-<platform>_<python>.zip``
and validate the zip (``blender -c extension validate``). Prints each zip's name and size; exits 1
when Blender refuses one or a zip is over MAX_MIB.

What a manifest can say of the Blender it is for: ``blender_version_min`` (inclusive) and
``blender_version_max`` (exclusive), three numbers each; nothing about the Python. Blender itself
reads the Python from the bundled wheels' tags (cp311...) and refuses a zip built for another one as
incompatible, so the ranges below follow the official builds (Python 3.11 up to 5.0, 3.13 from 5.1)
and leave distributions' builds, whose Python is their own, to that check.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
#: What a zip holds besides the manifest and its wheels (Blender's build applies the manifest's
#: [build] exclusions to it as well).
CONTENTS = ("__init__.py", "LICENSE", "cloth_retarget")
#: Blender's platform name -> the wheel platform tag it takes.
PLATFORMS = {"linux-x64": "manylinux", "macos-arm64": "macosx", "windows-x64": "win_amd64"}
#: Python (wheel tag) -> (blender_version_min, blender_version_max or ""): the Blender versions
#: whose builds run it. 3.14: no official build; distributions' (Debian's 5.2), of any version.
PYTHONS = {"cp311": ("4.2.0", "5.1.0"), "cp313": ("5.1.0", ""), "cp314": ("4.2.0", "")}
MAX_MIB = 80


def wheel_python(wheel: str) -> str | None:
    """The CPython tag of a wheel built for one Python (``cp311``), None for a pure one."""
    match = re.search(r"-(cp3\d+)-cp3\d+-[^-]+\.whl$", wheel)
    return match.group(1) if match else None


def wheels_for(wheels: list[str], platform: str, python: str) -> list[str]:
    """The manifest's wheels a (platform, Python) zip bundles: the pure ones, and the compiled ones
    of that platform and Python."""
    tag = PLATFORMS[platform]
    return [wheel for wheel in wheels if wheel_python(wheel) is None
            or (wheel_python(wheel) == python and tag in wheel.rsplit("-", 1)[1])]


def staged_manifest(text: str, platform: str, python: str, wheels: list[str]) -> str:
    """The source manifest for one zip: its platform, its wheels, its Blender versions."""
    low, high = PYTHONS[python]
    versions = f'blender_version_min = "{low}"' + (f'\nblender_version_max = "{high}"' if high else "")
    text, found = re.subn(r'^blender_version_min = "[^"]*"$', versions, text, flags=re.M)
    assert found == 1, "the manifest has one blender_version_min"
    text, found = re.subn(r"^platforms = \[[^\]]*\]$", f'platforms = ["{platform}"]', text, flags=re.M)
    assert found == 1, "the manifest has one platforms line"
    listed = "".join(f'  "{wheel}",\n' for wheel in wheels)
    text, found = re.subn(r"^wheels = \[\n(?:.*\n)*?\]$", f"wheels = [\n{listed}]", text, flags=re.M)
    assert found == 1, "the manifest has one wheels list"
    return (f"# Made by tools/build_extension.py from the checkout's manifest: {platform}, "
            f"Python {python[2]}.{python[3:]}.\n" + text)


def stage(source: Path, manifest: dict, text: str, platform: str, python: str, folder: Path) -> list[str]:
    """The add-on of ``source`` (the checkout), its manifest and its wheels (a link to the
    checkout's) in ``folder``."""
    wheels = wheels_for(manifest["wheels"], platform, python)
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    for name in CONTENTS:
        path = source / name
        if path.is_dir():
            shutil.copytree(path, folder / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(path, folder / name)
    (folder / "wheels").symlink_to(source / "wheels", target_is_directory=True)
    (folder / "blender_manifest.toml").write_text(staged_manifest(text, platform, python, wheels))
    return wheels


def main(blender: str, output: Path, source: Path = REPO) -> int:
    text = (source / "blender_manifest.toml").read_text()
    manifest = tomllib.loads(text)
    pythons = sorted({python for wheel in manifest["wheels"] if (python := wheel_python(wheel))})
    assert set(pythons) <= set(PYTHONS), f"no Blender versions known for {set(pythons) - set(PYTHONS)}"
    output.mkdir(parents=True, exist_ok=True)
    failed = []
    for platform in manifest["platforms"]:
        for python in pythons:
            name = f"{manifest['id']}-{manifest['version']}-{platform.replace('-', '_')}_py{python[2:]}.zip"
            folder = REPO / "out" / "extension" / f"{platform.replace('-', '_')}_py{python[2:]}"
            stage(source, manifest, text, platform, python, folder)
            zip_path = output / name
            zip_path.unlink(missing_ok=True)
            for args in (["build", "--source-dir", str(folder), "--output-filepath", str(zip_path)],
                         ["validate", str(zip_path)]):
                done = subprocess.run([blender, "-b", "--factory-startup", "-c", "extension", *args],
                                      capture_output=True, text=True)
                if done.returncode != 0:
                    print(done.stdout + done.stderr, file=sys.stderr)
                    failed.append(f"{name}: 'extension {args[0]}' exited {done.returncode}")
                    break
            else:
                mib = zip_path.stat().st_size / 2**20
                print(f"{zip_path}: {mib:.1f} MiB, validated")
                if mib > MAX_MIB:
                    failed.append(f"{name} is {mib:.1f} MiB, over {MAX_MIB}")
    for line in failed:
        print(f"build_extension: error: {line}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    if len(sys.argv) not in (3, 4):
        sys.exit("usage: python tools/build_extension.py BLENDER OUTPUT_DIR [SOURCE_DIR]")
    source = Path(sys.argv[3]).resolve() if len(sys.argv) == 4 else REPO
    sys.exit(main(sys.argv[1], Path(sys.argv[2]).resolve(), source))
