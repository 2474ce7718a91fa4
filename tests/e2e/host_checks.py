"""Checks of what the e2e run wrote, made on the host with numpy (tests/e2e/run.py's scenarios):

- check_zip: the built extension holds exactly what users need;
- check_report: the command's report names the scene it ran on, and has its quality;
- check_pc2: a PC2 file's header and size;
- check_kernels: the compiled kernels' PC2 files are the numpy path's, in real Blender and with
  bpy from PyPI.

Each returns its line (what it found), or raises a Failure saying what is wrong.
"""

from __future__ import annotations

import json
import os
import re
import struct
import zipfile

import numpy as np
from harness import Failure

# What users need, nothing else. README.md is optional (allowed, not required).
ALLOWED = [
    r"blender_manifest\.toml",
    r"__init__\.py",
    r"LICENSE",
    r"README\.md",
    r"wheels/trimesh-5\.2\.4-py3-none-any\.whl",
    r"wheels/tomli_w-1\.2\.0-py3-none-any\.whl",
    r"wheels/(?:numba-0\.68\.1|llvmlite-0\.50\.0)-cp3\d+-cp3\d+-[A-Za-z0-9_.]+\.whl",
    r"cloth_retarget/(?:[A-Za-z0-9_]+/)*[A-Za-z0-9_]+\.py",
]
REQUIRED = [
    "blender_manifest.toml",
    "__init__.py",
    "LICENSE",
    "wheels/trimesh-5.2.4-py3-none-any.whl",
    "wheels/tomli_w-1.2.0-py3-none-any.whl",
    "cloth_retarget/__init__.py",
    "cloth_retarget/addon.py",
    "cloth_retarget/cli/command.py",
    "cloth_retarget/ui/panel.py",
    "cloth_retarget/ui/operators.py",
    "cloth_retarget/ui/properties.py",
    "cloth_retarget/core/pc2.py",
    "cloth_retarget/blender/runs.py",
]
NUMBA_PYTHONS = ("cp311", "cp313", "cp314")
QUALITY_KEYS = ["penetration_rate", "worst_depth", "detail_ratio", "stretch", "source_stretch",
                "jitter", "source_jitter"]
HEADER = struct.Struct("<12siiffi")


def check_zip(path: str) -> str:
    with zipfile.ZipFile(path) as archive:
        names = [info.filename for info in archive.infolist()]
        bad_crc = archive.testzip()
    if bad_crc is not None:
        raise Failure(f"{path}: corrupt member {bad_crc}")
    allowed = re.compile("|".join(f"(?:{p})" for p in ALLOWED))
    files = [n for n in names if not n.endswith("/")]
    unexpected = [n for n in files if not allowed.fullmatch(n)]
    missing = [n for n in REQUIRED if n not in files]
    duplicates = sorted({n for n in files if files.count(n) > 1})
    problems = []
    if unexpected:
        tops = sorted({n.split("/")[0] + ("/" if "/" in n else "") for n in unexpected})
        problems.append(f"{len(unexpected)} file(s) outside the allow-list, under {tops}: "
                        + ", ".join(unexpected[:12]) + (" ..." if len(unexpected) > 12 else ""))
    if missing:
        problems.append("missing: " + ", ".join(missing))
    if duplicates:
        problems.append("duplicated: " + ", ".join(duplicates))
    problems += numba_wheel_problems(files, os.path.basename(path))
    if problems:
        raise Failure(f"the zip's contents are wrong (allow-list in tests/e2e/host_checks.py): "
                      f"{os.path.basename(path)}: " + "; ".join(problems))
    readme = "with" if "README.md" in files else "without"
    return (f"{os.path.basename(path)} holds exactly the allow-list: {len(files)} files, "
            f"{sum(n.startswith('cloth_retarget/') for n in files)} under cloth_retarget/, {readme} "
            "README.md")


def numba_wheel_problems(files: list[str], zip_name: str) -> list[str]:
    """A zip of one platform and Blender Python (make extension: ``...-linux_x64_py314.zip``) holds
    numba and llvmlite for that Python only, of one platform."""
    wheels = [re.match(r"wheels/(numba|llvmlite)-[^-]+-(cp3\d+)-cp3\d+-(.+)\.whl$", n) for n in files]
    found = {(m.group(1), m.group(2)) for m in wheels if m}
    platforms = {m.group(3) for m in wheels if m}
    named = re.search(r"_py(3\d+)\.zip$", zip_name)
    if named is None or f"cp{named.group(1)}" not in NUMBA_PYTHONS:
        return [f"the zip's name says no Python of {NUMBA_PYTHONS}"]
    wanted = {(package, f"cp{named.group(1)}") for package in ("numba", "llvmlite")}
    problems = []
    if found != wanted:
        problems.append(f"numba wheels for {sorted(found)}, not {sorted(wanted)}")
    if len(platforms) != 1:
        problems.append(f"numba wheels of {len(platforms)} platforms, not one: {sorted(platforms)}")
    return problems


def check_report(path: str, scene: str, pc2: str) -> str:
    with open(path) as file:
        whole = json.load(file)
    report = {**whole, **whole["rows"][0]}  # the one row of a one-cloth run, beside the run's own facts
    quality = report.get("quality") or {}
    missing = [k for k in QUALITY_KEYS if not isinstance(quality.get(k), (int, float))]
    if missing:
        raise Failure(f"{path}: quality lacks numbers for {missing} (has {sorted(quality)})")
    if quality["penetration_rate"] > 0.01:
        raise Failure(f"{path}: penetration_rate {quality['penetration_rate']} > 1 %")
    if os.path.abspath(report.get("scene", "")) != os.path.abspath(scene):
        raise Failure(f"{path}: the command ran on scene {report.get('scene')!r}, not {scene!r}: "
                      "Blender did not load the .blend before running -c")
    if os.path.abspath(report.get("output", "")) != os.path.abspath(pc2):
        raise Failure(f"{path}: output {report.get('output')!r}, expected {pc2!r}")
    for key in ("frames", "seconds", "bind", "blender_version", "objects"):
        if key not in report:
            raise Failure(f"{path}: no '{key}'")
    if report["frames"] != [1, 12]:
        raise Failure(f"{path}: frames {report['frames']}, expected [1, 12]")
    return (f"report ran on {report['scene']} with {report['blender_version']}, "
            f"{report['vertices']} vertices, penetration_rate {quality['penetration_rate']}, "
            f"stretch {quality['stretch']:.4f}, total {report['seconds']['total']:.2f} s")


def check_pc2(path: str, points: int, samples: int, start: float) -> str:
    with open(path, "rb") as file:
        data = file.read()
    if len(data) < HEADER.size:
        raise Failure(f"{path}: {len(data)} bytes, shorter than a PC2 header")
    signature, version, n_points, start_frame, sampling, n_samples = HEADER.unpack_from(data)
    if signature != b"POINTCACHE2\0" or version != 1:
        raise Failure(f"{path}: not a PC2 file (signature {signature!r}, version {version})")
    expected = HEADER.size + n_points * n_samples * 12
    if len(data) != expected:
        raise Failure(f"{path}: {len(data)} bytes, the header promises {expected}")
    if (n_points, n_samples, start_frame, sampling) != (points, samples, start, 1.0):
        raise Failure(f"{path}: {n_points} points x {n_samples} samples from frame {start_frame} "
                      f"every {sampling}, expected {points} x {samples} from {start} every 1.0")
    if not np.isfinite(np.frombuffer(data, "<f4", offset=HEADER.size)).all():
        raise Failure(f"{path}: non-finite coordinates")
    return f"{os.path.basename(path)}: {n_points} points x {n_samples} samples from frame {start_frame:g}"


def pc2_samples(path: str) -> np.ndarray:
    with open(path, "rb") as file:
        data = file.read()
    _, _, points, _, _, count = HEADER.unpack_from(data)
    return np.frombuffer(data, "<f4", count=count * points * 3, offset=HEADER.size).reshape(count, points, 3)


def check_kernels(blender: str, numpy_path: str, pypi: str, pypi_numpy: str) -> str:
    """Within 1e-5 m of the numpy path in each Blender; and Blender 5.2 against bpy from PyPI no
    further apart with the kernels than on the numpy path (plus 1e-6 m)."""
    samples = {path: pc2_samples(path).astype(np.float64) for path in (blender, numpy_path, pypi, pypi_numpy)}
    if len({array.shape for array in samples.values()}) != 1:
        raise Failure(f"the PC2 files hold different shapes: {[array.shape for array in samples.values()]}")
    apart = {pair: float(np.abs(samples[pair[0]] - samples[pair[1]]).max())
             for pair in ((blender, numpy_path), (pypi, pypi_numpy), (blender, pypi),
                          (numpy_path, pypi_numpy))}
    names = {path: os.path.basename(path) for path in samples}
    problems = [f"{names[a]} and {names[b]} differ by {d:.2e} (> 1e-5)"
                for (a, b), d in list(apart.items())[:2] if d > 1e-5]
    if apart[(blender, pypi)] > apart[(numpy_path, pypi_numpy)] + 1e-6:
        problems.append(f"Blender and bpy from PyPI are {apart[(blender, pypi)]:.2e} apart with the kernels, "
                        f"{apart[(numpy_path, pypi_numpy)]:.2e} on the numpy path")
    if problems:
        raise Failure("the compiled kernels: " + "; ".join(problems))
    return (f"the kernels' PC2 is the numpy path's within {apart[(blender, numpy_path)]:.1e} in Blender and "
            f"{apart[(pypi, pypi_numpy)]:.1e} with bpy from PyPI; Blender and bpy from PyPI are "
            f"{apart[(blender, pypi)]:.1e} apart with the kernels, {apart[(numpy_path, pypi_numpy)]:.1e} on "
            "the numpy path")
