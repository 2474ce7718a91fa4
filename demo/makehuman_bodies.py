"""MakeHuman bodies: the macro sliders morph the base mesh; the body and helper meshes are cut
out of it.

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

Meshes (:class:`Mesh`, cut out by :func:`submesh`) are all-quad; :func:`boundary_loops` tells
an open helper's rims.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from itertools import product
from pathlib import Path
from typing import Iterable, Literal, Mapping

import numpy as np

from demo.makehuman_assets import BaseMesh, load_target, resolve_asset_dir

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
        cfg = _macro_config(str(resolve_asset_dir(asset_dir) / "targets" / "macrodetails" / "macro.json"))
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
    root = resolve_asset_dir(asset_dir) / "targets"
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


def submesh(name: str, mesh: BaseMesh, vertices: np.ndarray, groups: Iterable[str]) -> Mesh:
    """The faces of the OBJ ``groups`` of ``mesh``, on the (N,3) morphed base ``vertices``."""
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
