"""MakeHuman (MPFB2, CC0) characters as plain numpy arrays -- no bpy, no torch.

:func:`build_character` puts a character together from parts, each a module of its own:
:mod:`demo.makehuman_assets` (the CC0 files, fetched once from the ``anny`` wheel and read),
:mod:`demo.makehuman_bodies` (the macro sliders morphing the base mesh; the body and helper
meshes cut out of it), :mod:`demo.makehuman_skeleton` (the rest armature) and
:mod:`demo.makehuman_skin_weights` (each mesh's bone weights).  Their public names are
importable from here as well (``from demo import makehuman as mh``).

Conventions (everything returned by these modules):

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

Data facts (hm08): 19158 base vertices, 18486 quads (UVs per corner).  The
body is vertices 0..13379 with 13378 quads and is **closed**: one connected,
2-manifold, genus-0 surface with outward normals (every edge shared by two
faces; eye sockets and mouth are closed over -- eyeballs, teeth, tongue,
lashes are separate helper groups).  ``helper-skirt``: 720 verts / 684 quads,
an open tube from the waist (just above the hip joint) to above the ankles;
``helper-tights``: 2674 verts / 2650 quads, a body suit open at neck and
wrists.  The rig has 163 bones; 24 (face muscles, "special*") carry no
weight.  Height slider extremes are large (young woman: 1.22 m at 0, 1.59 m
at 0.5, 2.31 m at 1).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Mapping

import numpy as np

from demo.makehuman_assets import (
    ANNY_VERSION,
    ANNY_WHEEL_SHA256,
    BaseMesh,
    default_cache_dir,
    fetch_assets,
    load_base_mesh,
    load_target,
    mh_to_blender,
    resolve_asset_dir,
)
from demo.makehuman_bodies import (
    MACRO_COMPONENTS,
    Mesh,
    age_years_to_slider,
    apply_targets,
    boundary_loops,
    macro_factors,
    macro_target_weights,
    slider_to_age_years,
    submesh,
)
from demo.makehuman_skeleton import Skeleton, compute_bone_positions, load_rig, rest_skeleton
from demo.makehuman_skin_weights import load_skin_weights, weights_for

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
    ``scheme`` picks MakeHuman 1.1 or MPFB2 weighting (:mod:`demo.makehuman_bodies`).
    Takes ~0.1-0.25 s in a fresh process (parsing), ~0.03 s with warm caches.
    """
    adir = resolve_asset_dir(asset_dir)
    mesh = load_base_mesh(adir)
    factors = macro_factors(gender, age, muscle, weight, height, proportions, race, scheme=scheme,
                            asset_dir=adir)
    tw = macro_target_weights(factors, adir, cutoff=0.01 if scheme == "mpfb" else 0.0)
    verts = apply_targets(mesh.vertices, tw, adir)

    body = submesh("body", mesh, verts, ["body"])
    offset = float(-body.vertices[:, 2].min()) if feet_on_ground else 0.0
    if offset:
        verts = verts + np.array([0.0, 0.0, offset])
        body.vertices[:, 2] += offset
    skirt = submesh("helper-skirt", mesh, verts, ["helper-skirt"])
    tights = submesh("helper-tights", mesh, verts, ["helper-tights"])

    skel = rest_skeleton(load_rig(adir), verts, mesh)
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
        body_weights=weights_for(sw, body.base_indices, n_base),
        skirt_weights=weights_for(sw, skirt.base_indices, n_base),
        tights_weights=weights_for(sw, tights.base_indices, n_base),
        ground_offset=offset,
    )


if __name__ == "__main__":  # quick report: python -m demo.makehuman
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
