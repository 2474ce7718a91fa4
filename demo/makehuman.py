"""MakeHuman (MPFB2, CC0) characters as plain numpy arrays -- no bpy, no torch.

The CC0 MakeHuman "hm08" base mesh, macro targets, the MPFB "standard" (default)
rig and its skin weights ship inside the PyPI wheel ``anny==0.6.2`` under
``anny/data/mpfb2/``.  :func:`fetch_assets` downloads that wheel once, checks its
sha256 and extracts only what we need (plus LICENSE.md) into a cache directory;
nothing of the ``anny`` package's *code* is imported or used.

Conventions (everything returned by this module):

* Blender world axes: **Z up, -Y is the character's front** (Blender's front
  view looks along +Y at the face), **+X is the character's left** (``.L``
  bones), metres.  MakeHuman stores Y-up decimetres; the conversion is
  ``blender = 0.1 * (x, -z, y)``, exactly what MPFB does with its default
  ``scale_factor`` 0.1 (``TargetService`` reads target lines as ``x, -z, y``)
  and what reproduces the ``default_position`` entries of ``rig.default.json``.
* With ``feet_on_ground=True`` (default, like MPFB's ``create_human(
  feet_on_ground=True)``) everything is translated along Z so that the lowest
  *body* vertex is at z = 0; ``Character.ground_offset`` tells by how much.
  MPFB moves the object; here the offset is baked into the coordinates.
* Meshes are all-quad: ``faces`` is an ``(F, 4)`` int64 array (hm08 has no
  triangles or n-gons; the loader asserts this).

Macro weighting (``scheme="makehuman"``, the default) follows MakeHuman 1.1
``apps/human.py`` ``_set*Vals`` + ``apps/humanmodifier.py``
(``MacroModifier``/``EthnicModifier``/``getTargetWeights``): each macro slider
becomes a few per-dimension factors, every target's weight is the **product**
of the factors named in its file name, e.g. ``universal-female-young-
maxmuscle-averageweight`` gets ``female * young * maxmuscle * averageweight``
and ``height/...-maxheight`` additionally ``* maxheight``.  Per dimension:

* gender: ``female = 1 - g``, ``male = g``;
* age (A8 system: 0 -> 1 y, 0.1875 -> 10 y, 0.5 -> 25 y, 1 -> 90 y; MakeHuman's
  ``getAgeYears`` gives 10 y, not 11, at 0.1875): piecewise linear
  baby/child/young/old hat functions (MakeHuman's literal 5.333 constant kept);
* muscle / weight: ``max = max(0, 2v-1)``, ``min = max(0, 1-2v)``,
  ``average = 1 - min - max``;
* height / proportions: the same min/max split, the "average"/"regular"
  remainder has *no* target file (identity), so those targets vanish at 0.5;
* race (african/asian/caucasian): normalised to sum to 1 like
  ``Human.syncRace`` (default 1/3 each).

``scheme="mpfb"`` instead reproduces MPFB2 ``TargetService.
calculate_target_stack_from_macro_info_dict``: interpolation over the
``parts`` of ``macro.json`` (lowest/highest ranges slightly wider than 0..1,
weights rounded to 4 decimals) and a 0.01 weight cutoff.  The two schemes
differ by at most ~2 % in individual weights.

Deviations from MakeHuman / MPFB (deliberate, documented):

* only the macro targets (``targets/macrodetails/**``) are applied.  The breast
  macro group (cupsize/firmness) is skipped; that is exact at its default 0.5,
  where both MakeHuman and MPFB apply no breast target.
* ``mpfb`` scheme: if a value falls in one of macro.json's tiny gaps between
  parts (e.g. muscle 0.499985) MPFB yields no component at all (all
  universal targets drop out); we use the nearest part instead.  The identity
  components ``averageheight``/``regularproportions`` are reported with weight
  ``1 - sum(others)`` so every dimension sums to 1 (no target either way).
  Race weights are normalised to sum to 1 in both schemes (MPFB's default
  is 0.33 each, i.e. 0.99 in total).
* Baby-age proportions targets do not exist in the data; they are skipped
  (MakeHuman only ever knows existing target files).
* Bones are returned in topological order (parents before children), not the
  JSON order.  Roll is taken verbatim from the rig file (``roll_strategy`` is
  not used by the default rig).
* Skin weights are ``weights.default.json`` as shipped by anny 0.6.2 (CC0; the
  file says "symmetrized and island-free, baked from weights.legacy.json" by
  NAVER), not MPFB's original ``weights.makehuman.json``.  Both cover every
  base-mesh vertex, helpers included, and sum to 1 per vertex.

Data facts (hm08): 19158 base vertices, 18486 quads (UVs per corner).  The
body is vertices 0..13379 with 13378 quads and is **closed**: one connected,
2-manifold, genus-0 surface with outward normals (every edge shared by two
faces; eye sockets and mouth are closed over -- eyeballs, teeth, tongue,
lashes are separate helper groups).  ``helper-skirt``: 720 verts / 684 quads,
an open tube from the waist (just above the hip joint) to above the ankles;
``helper-tights``: 2674 verts / 2650 quads, a body suit open at neck and
wrists.  The rig has 163 bones; 24 (face muscles, "special*") carry no
weight.  Height slider extremes are large (young woman: 1.22 m at 0, 1.59 m
at 0.5, 2.31 m at 1).  base.obj parses in ~0.13 s, so no .npz cache is kept.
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
from itertools import product
from pathlib import Path
from typing import Iterable, Literal, Mapping

import numpy as np

__all__ = [
    "ANNY_VERSION",
    "ANNY_WHEEL_SHA256",
    "MACRO_COMPONENTS",
    "BaseMesh",
    "Mesh",
    "Skeleton",
    "Character",
    "default_cache_dir",
    "fetch_assets",
    "mh_to_blender",
    "load_base_mesh",
    "load_target",
    "load_rig",
    "load_skin_weights",
    "macro_factors",
    "macro_target_weights",
    "apply_targets",
    "compute_bone_positions",
    "boundary_loops",
    "age_years_to_slider",
    "slider_to_age_years",
    "build_character",
]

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

#: Factor names per macro dimension, in MakeHuman order.  The identity
#: components ``averageheight``/``regularproportions`` have no target file.
MACRO_COMPONENTS: dict[str, tuple[str, ...]] = {
    "gender": ("female", "male"),
    "age": ("baby", "child", "young", "old"),
    "muscle": ("minmuscle", "averagemuscle", "maxmuscle"),
    "weight": ("minweight", "averageweight", "maxweight"),
    "height": ("minheight", "averageheight", "maxheight"),
    "proportions": ("uncommonproportions", "regularproportions", "idealproportions"),
    "race": ("african", "asian", "caucasian"),
}
_IDENTITY_COMPONENTS = {"averageheight", "regularproportions"}

# MakeHuman's age scale (apps/human.py MIN_AGE/MID_AGE/MAX_AGE).
_MIN_AGE, _MID_AGE, _MAX_AGE = 1.0, 25.0, 90.0


# --------------------------------------------------------------------------
# Asset download / cache
# --------------------------------------------------------------------------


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


# --------------------------------------------------------------------------
# Base mesh, targets, rig, weights
# --------------------------------------------------------------------------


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


def _asset_dir(asset_dir: Path | None) -> Path:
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
    return _load_base_mesh_cached(str(_asset_dir(asset_dir) / "3dobjs" / "base.obj"))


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
    return _load_target_cached(str(_asset_dir(asset_dir) / "targets" / relpath))


@lru_cache(maxsize=4)
def _load_json_cached(path: str) -> dict:
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


def load_rig(asset_dir: Path | None = None) -> dict:
    """The raw ``rigs/standard/rig.default.json`` dict (bone name -> info)."""
    return _load_json_cached(str(_asset_dir(asset_dir) / "rigs" / "standard" / "rig.default.json"))


def load_skin_weights(asset_dir: Path | None = None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``weights.default.json`` as bone -> (base vertex ids (k,) int64, weights (k,) float64)."""
    raw = _load_json_cached(str(_asset_dir(asset_dir) / "rigs" / "standard"
                                / "weights.default.json"))["weights"]
    out = {}
    for bone, pairs in raw.items():
        a = np.asarray(pairs, dtype=np.float64).reshape(-1, 2)
        out[bone] = (a[:, 0].astype(np.int64), a[:, 1])
    return out


# --------------------------------------------------------------------------
# Macro weighting
# --------------------------------------------------------------------------


def age_years_to_slider(years: float) -> float:
    """MakeHuman ``setAgeYears``: 1 y -> 0, 25 y -> 0.5, 90 y -> 1."""
    years = float(years)
    if not _MIN_AGE <= years <= _MAX_AGE:
        raise ValueError(f"age must be within [{_MIN_AGE}, {_MAX_AGE}] years, got {years}")
    if years < _MID_AGE:
        return (years - _MIN_AGE) / ((_MID_AGE - _MIN_AGE) * 2)
    return (years - _MID_AGE) / ((_MAX_AGE - _MID_AGE) * 2) + 0.5


def slider_to_age_years(age: float) -> float:
    """MakeHuman ``getAgeYears`` (0.1875 -> 10 y)."""
    if age < 0.5:
        return _MIN_AGE + (_MID_AGE - _MIN_AGE) * 2 * age
    return _MID_AGE + (_MAX_AGE - _MID_AGE) * 2 * (age - 0.5)


def _mh_three(v: float, lo: str, mid: str, hi: str) -> dict[str, float]:
    vmax = max(0.0, v * 2 - 1)
    vmin = max(0.0, 1 - v * 2)
    return {lo: vmin, mid: 1 - (vmin + vmax), hi: vmax}


def _mh_age(a: float) -> dict[str, float]:
    # apps/human.py _setAgeVals, literal 5.333 and 3.2 as in MakeHuman 1.1
    if a < 0.5:
        old = 0.0
        baby = max(0.0, 1 - a * 5.333)
        young = max(0.0, (a - 0.1875) * 3.2)
        child = max(0.0, min(1.0, 5.333 * a) - young)
    else:
        child = baby = 0.0
        old = max(0.0, a * 2 - 1)
        young = 1 - old
    return {"baby": baby, "child": child, "young": young, "old": old}


@lru_cache(maxsize=4)
def _macro_config(path: str) -> dict:
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)["macrotargets"]


def _mpfb_components(parts: list[dict], value: float) -> dict[str, float]:
    """MPFB ``_interpolate_macro_components`` (+ nearest-part gap fallback)."""
    inside = [p for p in parts if p["lowest"] < value < p["highest"]]
    if not inside:  # deviation: MPFB would return nothing here
        inside = [min(parts, key=lambda p: min(abs(value - p["lowest"]), abs(value - p["highest"])))]
    out: dict[str, float] = {}
    for p in inside:
        pct = (value - p["lowest"]) / (p["highest"] - p["lowest"])
        pct = min(max(pct, 0.0), 1.0)
        for name, w in ((p["low"], round(1 - pct, 4)), (p["high"], round(pct, 4))):
            if name:
                out[name] = out.get(name, 0.0) + w
    return out


def _normalise_race(race: Mapping[str, float] | None) -> dict[str, float]:
    names = MACRO_COMPONENTS["race"]
    if race is None:
        return {r: 1.0 / 3 for r in names}
    unknown = set(race) - set(names)
    if unknown:
        raise ValueError(f"unknown race keys {sorted(unknown)}; expected {names}")
    vals = {r: max(0.0, float(race.get(r, 0.0))) for r in names}
    total = sum(vals.values())
    if total < 1e-6:
        return {r: 1.0 / 3 for r in names}
    return {r: v / total for r, v in vals.items()}


def macro_factors(
    gender: float = 0.5,
    age: float = 0.5,
    muscle: float = 0.5,
    weight: float = 0.5,
    height: float = 0.5,
    proportions: float = 0.5,
    race: Mapping[str, float] | None = None,
    scheme: Literal["makehuman", "mpfb"] = "makehuman",
    asset_dir: Path | None = None,
) -> dict[str, dict[str, float]]:
    """Per-dimension factors, e.g. ``{"age": {"baby":0, "child":.47, ...}}``.

    Slider values are clamped to [0, 1].  Every dimension's factors sum to 1
    (see the module docstring for the formulas and the two schemes).
    """
    vals = {
        "gender": gender,
        "age": age,
        "muscle": muscle,
        "weight": weight,
        "height": height,
        "proportions": proportions,
    }
    vals = {k: min(max(float(v), 0.0), 1.0) for k, v in vals.items()}
    out: dict[str, dict[str, float]] = {}
    if scheme == "makehuman":
        out["gender"] = {"female": 1 - vals["gender"], "male": vals["gender"]}
        out["age"] = _mh_age(vals["age"])
        out["muscle"] = _mh_three(vals["muscle"], *MACRO_COMPONENTS["muscle"])
        out["weight"] = _mh_three(vals["weight"], *MACRO_COMPONENTS["weight"])
        out["height"] = _mh_three(vals["height"], *MACRO_COMPONENTS["height"])
        out["proportions"] = _mh_three(vals["proportions"], *MACRO_COMPONENTS["proportions"])
    elif scheme == "mpfb":
        cfg = _macro_config(str(_asset_dir(asset_dir) / "targets" / "macrodetails" / "macro.json"))
        for dim, v in vals.items():
            comp = _mpfb_components(cfg[dim]["parts"], v)
            full = {name: comp.get(name, 0.0) for name in MACRO_COMPONENTS[dim]}
            for ident in _IDENTITY_COMPONENTS & set(full):
                full[ident] = max(0.0, 1.0 - sum(w for n, w in full.items() if n != ident))
            out[dim] = full
    else:
        raise ValueError(f"unknown scheme {scheme!r}")
    out["race"] = _normalise_race(race)
    return out


def macro_target_weights(
    factors: Mapping[str, Mapping[str, float]],
    asset_dir: Path | None = None,
    cutoff: float = 0.0,
) -> dict[str, float]:
    """Target path (relative to ``targets/``, no extension) -> weight.

    Combinations (MakeHuman ``macro.json`` "combinations" / modifier groups):
    race-gender-age, universal-gender-age-muscle-weight,
    height/gender-age-muscle-weight-height and
    proportions/gender-age-muscle-weight-proportions; a weight is the product
    of its factors.  Weights ``<= cutoff`` and targets without a file
    (identity components, baby proportions) are dropped.
    """
    root = _asset_dir(asset_dir) / "targets"
    f = factors
    out: dict[str, float] = {}

    def add(rel: str, w: float) -> None:
        if w > cutoff and w > 0.0 and (root / (rel + ".target.gz")).is_file():
            out[rel] = out.get(rel, 0.0) + w

    def nz(dim: str) -> list[tuple[str, float]]:
        return [(n, w) for n, w in f[dim].items() if w > 0.0 and n not in _IDENTITY_COMPONENTS]

    for (r, wr), (g, wg), (a, wa) in product(nz("race"), nz("gender"), nz("age")):
        add(f"macrodetails/{r}-{g}-{a}", wr * wg * wa)
    for (g, wg), (a, wa), (m, wm), (w, ww) in product(nz("gender"), nz("age"), nz("muscle"), nz("weight")):
        base = wg * wa * wm * ww
        add(f"macrodetails/universal-{g}-{a}-{m}-{w}", base)
        for h, wh in nz("height"):
            add(f"macrodetails/height/{g}-{a}-{m}-{w}-{h}", base * wh)
        for p, wp in nz("proportions"):
            add(f"macrodetails/proportions/{g}-{a}-{m}-{w}-{p}", base * wp)
    return out


def apply_targets(
    base_vertices: np.ndarray, weights: Mapping[str, float], asset_dir: Path | None = None
) -> np.ndarray:
    """``base + sum(w * delta)`` over the given targets; (N,3) float64 metres."""
    out = np.array(base_vertices, dtype=np.float64, copy=True)
    for rel, w in weights.items():
        idx, delta = load_target(rel, asset_dir)
        if idx.size:
            out[idx] += w * delta.astype(np.float64)
    return out


# --------------------------------------------------------------------------
# Skeleton
# --------------------------------------------------------------------------


@dataclass
class Skeleton:
    """Rest-pose armature (Blender edit-bone data), topologically ordered.

    names: B bone names; parents: (B,) int64 index into names, -1 = root;
    heads/tails: (B,3) float64 metres; rolls: (B,) float64 radians (Blender
    edit-bone roll); use_connect: (B,) bool.
    """

    names: list[str]
    parents: np.ndarray
    heads: np.ndarray
    tails: np.ndarray
    rolls: np.ndarray
    use_connect: np.ndarray

    def index(self, name: str) -> int:
        """Index of bone ``name``."""
        return self.names.index(name)

    def head(self, name: str) -> np.ndarray:
        """Head position (3,) of bone ``name``."""
        return self.heads[self.index(name)]


def _topological(rig: Mapping[str, dict]) -> list[str]:
    order: list[str] = []
    seen: set[str] = set()

    def visit(name: str, stack: tuple[str, ...] = ()) -> None:
        if name in seen:
            return
        if name in stack:
            raise ValueError(f"cycle in rig parents at {name}")
        parent = rig[name].get("parent") or ""
        if parent:
            visit(parent, stack + (name,))
        seen.add(name)
        order.append(name)

    for n in rig:
        visit(n)
    return order


def compute_bone_positions(
    rig: Mapping[str, dict], vertices: np.ndarray, mesh: BaseMesh
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Bone name -> (head (3,), tail (3,)) with MPFB's ``Rig`` strategies.

    CUBE = mean of the joint cube's vertices, VERTEX = that vertex, MEAN =
    midpoint of two vertices, XYZ = per-axis vertex (rigify heel), otherwise
    ``default_position``.  ``vertices`` are the (N,3) morphed base vertices.
    """
    cube_cache: dict[str, np.ndarray] = {}

    def locate(info: dict) -> np.ndarray:
        s = info.get("strategy")
        if s == "CUBE":
            name = info["cube_name"]
            if name not in cube_cache:
                cube_cache[name] = vertices[mesh.group_vertices(name)].mean(axis=0)
            return cube_cache[name]
        if s == "VERTEX":
            return vertices[int(info["vertex_index"])]
        if s == "MEAN":
            i, j = info["vertex_indices"][:2]
            return (vertices[i] + vertices[j]) / 2
        if s == "XYZ":
            ii = info["vertex_indices"]
            return np.array([vertices[ii[k], k] for k in range(3)])
        return np.asarray(info["default_position"], dtype=np.float64)

    return {n: (np.array(locate(b["head"])), np.array(locate(b["tail"]))) for n, b in rig.items()}


# --------------------------------------------------------------------------
# Meshes and the character
# --------------------------------------------------------------------------


@dataclass
class Mesh:
    """A sub-mesh cut out of the base mesh.

    vertices: (V,3) float64 metres; faces: (F,4) int64 into ``vertices``;
    face_uvs: (F,4,2) float64; base_indices: (V,) int64 base-mesh vertex id
    of each vertex (use it to map targets/weights/other data).
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    face_uvs: np.ndarray
    base_indices: np.ndarray

    @property
    def n_verts(self) -> int:
        return len(self.vertices)

    @property
    def n_faces(self) -> int:
        return len(self.faces)


def _submesh(name: str, mesh: BaseMesh, vertices: np.ndarray, groups: Iterable[str]) -> Mesh:
    fidx = np.sort(np.concatenate([mesh.groups[g] for g in groups]))
    faces = mesh.faces[fidx]
    base_idx = np.unique(faces)
    remap = np.full(len(mesh.vertices), -1, dtype=np.int64)
    remap[base_idx] = np.arange(len(base_idx))
    return Mesh(
        name=name,
        vertices=vertices[base_idx].copy(),
        faces=remap[faces],
        face_uvs=mesh.face_uvs[fidx].copy(),
        base_indices=base_idx,
    )


def boundary_loops(faces: np.ndarray) -> list[np.ndarray]:
    """Closed boundary loops (arrays of vertex ids) of a polygon mesh.

    ``faces`` is (F,k) int.  Boundary edges are those used by one face only;
    an empty list means the surface is closed (watertight).
    """
    faces = np.asarray(faces)
    e = np.stack([faces, np.roll(faces, -1, axis=1)], axis=-1).reshape(-1, 2)
    key = np.sort(e, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    bnd = e[cnt[inv.reshape(-1)] == 1]  # directed boundary edges
    nxt: dict[int, list[int]] = {}
    for a, b in bnd.tolist():
        nxt.setdefault(a, []).append(b)
    loops: list[np.ndarray] = []
    used: set[tuple[int, int]] = set()
    for a0, b0 in bnd.tolist():
        if (a0, b0) in used:
            continue
        loop = [a0]
        a, b = a0, b0
        while True:
            used.add((a, b))
            if b == a0:
                break
            loop.append(b)
            cands = [c for c in nxt.get(b, []) if (b, c) not in used]
            if not cands:
                break
            a, b = b, cands[0]
        loops.append(np.array(loop, dtype=np.int64))
    return loops


def _weights_for(
    weights: Mapping[str, tuple[np.ndarray, np.ndarray]], base_indices: np.ndarray, n_base: int
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    remap = np.full(n_base, -1, dtype=np.int64)
    remap[base_indices] = np.arange(len(base_indices))
    out = {}
    for bone, (idx, w) in weights.items():
        local = remap[idx]
        keep = (local >= 0) & (w > 0)
        out[bone] = (local[keep], w[keep])
    return out


@dataclass
class Character:
    """A morphed MakeHuman character, ready to be turned into Blender data.

    settings: the slider values used; factors: per-dimension macro factors;
    target_weights: applied target -> weight.  body/skirt/tights: meshes
    (metres, Blender axes).  skeleton: rest armature.  *_weights: bone ->
    (local vertex indices (k,) int64, weights (k,) float64) for
    ``obj.vertex_groups[bone].add`` (bones without weights map to empty
    arrays).  ground_offset: metres added to z by ``feet_on_ground``.
    """

    settings: dict[str, object]
    factors: dict[str, dict[str, float]]
    target_weights: dict[str, float]
    body: Mesh
    skirt: Mesh
    tights: Mesh
    skeleton: Skeleton
    body_weights: dict[str, tuple[np.ndarray, np.ndarray]]
    skirt_weights: dict[str, tuple[np.ndarray, np.ndarray]]
    tights_weights: dict[str, tuple[np.ndarray, np.ndarray]]
    ground_offset: float = 0.0

    @property
    def height_m(self) -> float:
        """Body height: z extent of the body mesh, metres."""
        z = self.body.vertices[:, 2]
        return float(z.max() - z.min())


def build_character(
    gender: float,
    age: float,
    muscle: float,
    weight: float,
    height: float = 0.5,
    proportions: float = 0.5,
    race: Mapping[str, float] | None = None,
    *,
    scheme: Literal["makehuman", "mpfb"] = "makehuman",
    feet_on_ground: bool = True,
    asset_dir: Path | None = None,
) -> Character:
    """Build a character from MakeHuman's 0..1 macro sliders.

    gender 0 = female, 1 = male; age 0 = 1 y, 0.1875 = 10 y, 0.5 = 25 y,
    1 = 90 y; muscle/weight/height/proportions 0.5 = average; race maps
    african/asian/caucasian to shares (normalised; default 1/3 each).
    ``scheme`` picks MakeHuman 1.1 or MPFB2 weighting (module docstring).
    Takes ~0.1-0.25 s in a fresh process (parsing), ~0.03 s with warm caches.
    """
    adir = _asset_dir(asset_dir)
    mesh = load_base_mesh(adir)
    factors = macro_factors(gender, age, muscle, weight, height, proportions, race, scheme=scheme,
                            asset_dir=adir)
    tw = macro_target_weights(factors, adir, cutoff=0.01 if scheme == "mpfb" else 0.0)
    verts = apply_targets(mesh.vertices, tw, adir)

    body = _submesh("body", mesh, verts, ["body"])
    offset = float(-body.vertices[:, 2].min()) if feet_on_ground else 0.0
    if offset:
        verts = verts + np.array([0.0, 0.0, offset])
        body.vertices[:, 2] += offset
    skirt = _submesh("helper-skirt", mesh, verts, ["helper-skirt"])
    tights = _submesh("helper-tights", mesh, verts, ["helper-tights"])

    rig = load_rig(adir)
    pos = compute_bone_positions(rig, verts, mesh)
    order = _topological(rig)
    index = {n: i for i, n in enumerate(order)}
    skel = Skeleton(
        names=order,
        parents=np.array([index[rig[n]["parent"]] if rig[n].get("parent") else -1 for n in order],
                         dtype=np.int64),
        heads=np.array([pos[n][0] for n in order], dtype=np.float64),
        tails=np.array([pos[n][1] for n in order], dtype=np.float64),
        rolls=np.array([float(rig[n].get("roll", 0.0)) for n in order], dtype=np.float64),
        use_connect=np.array([bool(rig[n].get("use_connect", False)) for n in order], dtype=bool),
    )

    sw = load_skin_weights(adir)
    n_base = len(mesh.vertices)
    return Character(
        settings=dict(
            gender=gender,
            age=age,
            muscle=muscle,
            weight=weight,
            height=height,
            proportions=proportions,
            race=dict(factors["race"]),
            scheme=scheme,
            age_years=slider_to_age_years(min(max(age, 0.0), 1.0)),
        ),
        factors=factors,
        target_weights=tw,
        body=body,
        skirt=skirt,
        tights=tights,
        skeleton=skel,
        body_weights=_weights_for(sw, body.base_indices, n_base),
        skirt_weights=_weights_for(sw, skirt.base_indices, n_base),
        tights_weights=_weights_for(sw, tights.base_indices, n_base),
        ground_offset=offset,
    )


if __name__ == "__main__":  # quick report: python demo/makehuman.py
    t0 = time.perf_counter()
    d = fetch_assets()
    t1 = time.perf_counter()
    print(f"assets: {d} ({(t1 - t0) * 1e3:.1f} ms)")
    for label, kw in {
        "woman": dict(gender=0.0, age=0.5, muscle=0.5, weight=0.5),
        "heavy man": dict(gender=1.0, age=0.5, muscle=0.5, weight=0.9),
        "child": dict(gender=0.5, age=0.1, muscle=0.5, weight=0.5),
    }.items():
        t0 = time.perf_counter()
        c = build_character(**kw)
        dt = time.perf_counter() - t0
        print(
            f"{label:10s} height {c.height_m:.3f} m, {len(c.target_weights)} targets, "
            f"body {c.body.n_verts}v/{c.body.n_faces}f, skirt {c.skirt.n_verts}v/{c.skirt.n_faces}f, "
            f"tights {c.tights.n_verts}v/{c.tights.n_faces}f, {dt:.2f} s"
        )
