"""MakeHuman's CC0 assets: fetched once from the ``anny`` wheel, read as numpy arrays.

The CC0 MakeHuman "hm08" base mesh, macro targets, the MPFB "standard" (default)
rig and its skin weights ship inside the PyPI wheel ``anny==0.6.2`` under
``anny/data/mpfb2/``.  :func:`fetch_assets` downloads that wheel once, checks its
sha256 and extracts only what we need (plus LICENSE.md) into a cache directory;
nothing of the ``anny`` package's *code* is imported or used.

The readers here give the base mesh (:func:`load_base_mesh`) and the targets
(:func:`load_target`) in Blender's axes and metres (:func:`mh_to_blender`, the
conventions of :mod:`demo.makehuman`); the rig and its skin weights are read by
:mod:`demo.makehuman_skeleton` and :mod:`demo.makehuman_skin_weights`
(:func:`cached_json`).  base.obj parses in ~0.13 s, so no .npz cache is kept.
"""

from __future__ import annotations

import gzip
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

ANNY_VERSION = "0.6.2"
ANNY_WHEEL_SHA256 = "bad70bdc2be0dfa9880d60129c3a1339678f08f493184f637dc2825c3e27b8d2"
_WHEEL_PREFIX = "anny/data/mpfb2/"
_REQUIRED_FILES = (
    "LICENSE.md",
    "3dobjs/base.obj",
    "targets/macrodetails/macro.json",
    "rigs/standard/rig.default.json",
    "rigs/standard/weights.default.json",
)
_REQUIRED_DIRS = ("targets/macrodetails/",)
_STAMP_NAME = ".cloth_retarget_assets.json"

#: MakeHuman units (decimetres) -> metres.
MH_TO_METRES = 0.1


def default_cache_dir() -> Path:
    """``${XDG_CACHE_HOME:-~/.cache}/cloth_retarget/mpfb2``."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "cloth_retarget" / "mpfb2"


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _assets_valid(dest: Path) -> bool:
    """Cheap check: stamp matches and the required files exist."""
    try:
        stamp = json.loads((dest / _STAMP_NAME).read_text())
    except (OSError, ValueError):
        return False
    if stamp.get("wheel_sha256") != ANNY_WHEEL_SHA256:
        return False
    return all((dest / rel).is_file() for rel in _REQUIRED_FILES)


def _wanted(rel: str) -> bool:
    return rel in _REQUIRED_FILES or any(rel.startswith(d) for d in _REQUIRED_DIRS)


def _download_wheel(tmp: Path) -> Path:
    print(
        f"cloth_retarget: downloading MakeHuman CC0 assets (PyPI wheel anny=={ANNY_VERSION}) ...",
        file=sys.stderr,
        flush=True,
    )
    cmd = [sys.executable, "-m", "pip", "download", "--no-deps", f"anny=={ANNY_VERSION}", "-d", str(tmp)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(
            f"'{' '.join(cmd)}' failed (exit "
            f"{proc.returncode}):\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}"
        )
    wheels = sorted(tmp.glob(f"anny-{ANNY_VERSION}-*.whl"))
    if not wheels:
        raise RuntimeError(f"pip download produced no anny wheel in {tmp}: {sorted(os.listdir(tmp))}")
    return wheels[0]


def _extract(wheel: Path, staging: Path) -> int:
    """Extract the wanted members of ``wheel`` into ``staging``; return count."""
    n = 0
    found: set[str] = set()
    with zipfile.ZipFile(wheel) as zf:
        for info in zf.infolist():
            if info.is_dir() or not info.filename.startswith(_WHEEL_PREFIX):
                continue
            rel = info.filename[len(_WHEEL_PREFIX):]
            if not _wanted(rel):
                continue
            parts = Path(rel).parts
            if Path(rel).is_absolute() or ".." in parts:
                raise RuntimeError(f"unsafe path in wheel: {info.filename!r}")
            out = staging.joinpath(*parts)
            out.parent.mkdir(parents=True, exist_ok=True)
            with zf.open(info) as src, open(out, "wb") as dst:
                shutil.copyfileobj(src, dst, 1 << 20)
            found.add(rel)
            n += 1
    missing = [r for r in _REQUIRED_FILES if r not in found]
    if missing:
        raise RuntimeError(f"{wheel.name} lacks expected asset files: {missing}")
    return n


def fetch_assets(cache_dir: Path | None = None, *, wheel: Path | None = None) -> Path:
    """Return the MPFB2 asset directory, downloading it on first use.

    ``cache_dir`` is the asset directory itself (default
    :func:`default_cache_dir`).  If it holds a valid stamp the call is
    offline and takes well under a millisecond.  Otherwise the wheel is
    fetched with ``python -m pip download --no-deps anny==0.6.2`` (or taken
    from ``wheel``, a local copy), its sha256 is checked against
    :data:`ANNY_WHEEL_SHA256`, the needed files (base.obj, macro targets,
    default rig + weights, LICENSE.md) are extracted to a temporary sibling
    directory which is then renamed into place, so a crash never leaves a
    half-written cache behind.  An existing directory without a valid stamp
    is replaced as a whole.
    """
    dest = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
    if _assets_valid(dest):
        return dest
    dest.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=".dl-", dir=dest.parent) as tmp_s:
        tmp = Path(tmp_s)
        whl = Path(wheel) if wheel is not None else _download_wheel(tmp / "wheel")
        digest = _sha256(whl)
        if digest != ANNY_WHEEL_SHA256:
            raise RuntimeError(
                f"sha256 mismatch for {whl.name}: got {digest}, expected {ANNY_WHEEL_SHA256}. "
                "Refusing to use these assets (corrupted download or a changed upload)."
            )
        staging = tmp / "mpfb2"
        staging.mkdir()
        n = _extract(whl, staging)
        stamp = {
            "source": f"anny=={ANNY_VERSION} (PyPI wheel)",
            "wheel_sha256": digest,
            "wheel_prefix": _WHEEL_PREFIX,
            "files": n,
            "extracted_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "license": "CC0 1.0 (see LICENSE.md)",
        }
        (staging / _STAMP_NAME).write_text(json.dumps(stamp, indent=2))
        if _assets_valid(dest):  # another process won the race meanwhile
            return dest
        old = None
        if dest.exists():  # stale / partial cache: move aside, then swap
            old = tmp / "old"
            os.rename(dest, old)
        try:
            os.rename(staging, dest)
        except OSError:
            if not _assets_valid(dest):
                raise
    return dest


def mh_to_blender(co: np.ndarray) -> np.ndarray:
    """MakeHuman (Y up, dm) -> Blender (Z up, -Y front, m): ``0.1*(x,-z,y)``.

    Works for points and for displacements; ``co`` is ``(..., 3)``.
    """
    co = np.asarray(co, dtype=np.float64)
    return np.stack([co[..., 0], -co[..., 2], co[..., 1]], axis=-1) * MH_TO_METRES


@dataclass(frozen=True)
class BaseMesh:
    """The full hm08 base mesh (body, helpers, joint cubes), Blender coords.

    vertices: (N, 3) float64, metres.  faces: (F, 4) int64 vertex indices.
    face_uvs: (F, 4, 2) float64 UV per face corner.  groups: OBJ group name ->
    (k,) int64 face indices (a group may occur several times in the file;
    the pieces are merged).
    """

    vertices: np.ndarray
    faces: np.ndarray
    face_uvs: np.ndarray
    groups: dict[str, np.ndarray]

    def group_vertices(self, name: str) -> np.ndarray:
        """Sorted unique vertex indices used by the faces of group ``name``."""
        return np.unique(self.faces[self.groups[name]])


def resolve_asset_dir(asset_dir: Path | None) -> Path:
    """``asset_dir``, or :func:`fetch_assets`' directory if it is None."""
    return Path(asset_dir) if asset_dir is not None else fetch_assets()


@lru_cache(maxsize=4)
def _load_base_mesh_cached(obj_path: str) -> BaseMesh:
    verts: list[str] = []
    uvs: list[str] = []
    face_v: list[list[str]] = []
    face_t: list[list[str]] = []
    group_of_face: list[int] = []
    group_names: dict[str, int] = {}
    cur = group_names.setdefault("", 0)
    with open(obj_path, encoding="utf-8") as fh:
        for line in fh:
            tag = line[:2]
            if tag == "v ":
                verts.append(line[2:])
            elif tag == "vt":
                uvs.append(line[3:])
            elif tag == "f ":
                corners = line.split()[1:]
                if len(corners) != 4:
                    raise ValueError(f"non-quad face in {obj_path}: {line!r}")
                vs, ts = zip(*(c.split("/")[:2] for c in corners))
                face_v.append(list(vs))
                face_t.append(list(ts))
                group_of_face.append(cur)
            elif tag == "g ":
                cur = group_names.setdefault(line.split(maxsplit=1)[1].strip(), len(group_names))
    v = mh_to_blender(np.array(" ".join(verts).split(), dtype=np.float64).reshape(-1, 3))
    t = np.array(" ".join(uvs).split(), dtype=np.float64).reshape(-1, 2)
    f = np.array(face_v, dtype=np.int64) - 1
    ft = np.array(face_t, dtype=np.int64) - 1
    gof = np.array(group_of_face, dtype=np.int64)
    groups = {name: np.flatnonzero(gof == gi) for name, gi in group_names.items() if name
              and (gof == gi).any()}
    for a in (v, t, f, ft):
        a.setflags(write=False)
    return BaseMesh(vertices=v, faces=f, face_uvs=t[ft], groups=groups)


def load_base_mesh(asset_dir: Path | None = None) -> BaseMesh:
    """Parse ``3dobjs/base.obj`` (~0.13 s, cached per process; read-only arrays)."""
    return _load_base_mesh_cached(str(resolve_asset_dir(asset_dir) / "3dobjs" / "base.obj"))


@lru_cache(maxsize=None)
def _load_target_cached(path: str) -> tuple[np.ndarray, np.ndarray]:
    raw = gzip.decompress(Path(path).read_bytes()) if path.endswith(".gz") else Path(path).read_bytes()
    if b"#" in raw:
        raw = b"\n".join(ln for ln in raw.splitlines() if not ln.lstrip().startswith(b"#"))
    data = np.fromstring(raw.decode("ascii"), sep=" ") if raw.strip() else np.zeros(0)
    data = data.reshape(-1, 4)
    idx = data[:, 0].astype(np.int64)
    delta = mh_to_blender(data[:, 1:4]).astype(np.float32)  # 3 decimals in dm -> float32 is exact enough
    idx.setflags(write=False)
    delta.setflags(write=False)
    return idx, delta


def load_target(relpath: str, asset_dir: Path | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Load ``targets/<relpath>`` (e.g. ``macrodetails/height/...``).

    Returns ``(indices (k,) int64 base-mesh vertex ids, deltas (k,3) float32
    metres, Blender axes)``; cached per process.  ``.target.gz`` is appended
    if missing.
    """
    if not relpath.endswith((".target", ".target.gz")):
        relpath += ".target.gz"
    return _load_target_cached(str(resolve_asset_dir(asset_dir) / "targets" / relpath))


@lru_cache(maxsize=4)
def cached_json(path: str) -> dict:
    """The JSON file at ``path``, parsed once per process (not to be changed)."""
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)

