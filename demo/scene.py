"""The demo scene: MakeHuman characters dancing in a flared skirt (or a loose top), built with Blender
as a module.

A source woman wears a knee-length flared skirt simulated with Blender's cloth solver and baked into
the .blend. Each target (a heavier man, a child) gets the same garment, vertex for vertex, fitted
to its own body at rest ("Man Skirt", no modifiers: what the retarget writes onto), and the same
garment simulated directly on its body with identical settings ("Man Skirt (simulated)", hidden
in renders: the reference a retarget is compared with). All rigs are the MakeHuman default
skeleton and play the same pose-bone rotations; root translations scale with body height.

    cd /work/main && .venv/bpy-5.0.1/bin/python -c "from pathlib import Path; \\
        from demo.scene import build_demo_scene; build_demo_scene(Path('out/demo.blend'))"

Garment (:func:`garment_topology`, :func:`fit_garment`): MakeHuman's ``helper-skirt`` is a
20 x 36 quad tube. Its rings are found by topology on the source (top boundary loop, then one
ring per edge step down), cut at the first ring at or below the source's knee joint (14 rings),
flared (radial push from the waist axis growing linearly from the hips down, the hem's mean
radius ``FLARE`` x the hips' half-width, nearly round), then subdivided with
Catmull-Clark (on this regular periodic grid it is exactly tensor-product cubic B-spline
subdivision, so it is two small matrices), then pushed out of the body where closer than
``REST_CLEARANCE``. Counts: subdivisions 0 / 1 / 2 give 504 / 1944 / 7632 vertices.

Top (``garment="top"``: :func:`top_topology`, :func:`fit_top`; objects "Woman Top", "Man Top",
"Man Top (simulated)", ...): MakeHuman's ``helper-tights`` (a body suit open at neck and wrists,
2674 vertices) cut on the source, by topology, below its 4th neck ring (a crew neck), above the
torso edge loop nearest ``HEM`` x the height (the hip crest) and at the arm ring nearest the elbow
(``SLEEVE``): 1049 vertices, reused by index on every character. Each character's cut is moved out
along its body's normals by ``TOP_OFFSET`` (1.5 cm at the shoulders to 2.5 cm at the hem, the
move smoothed over the mesh; the same centimetres on every body), subdivided with general
Catmull-Clark (:func:`catmull_clark`, the skirt's scheme on a grid), pushed out of the body like
the skirt. Pinned: the two neckline rings and the shoulder tops; sleeves and hem are free.
Counts: subdivisions 0 / 1 give 1049 / 4116 vertices; rest distance to the body ~1.5-2.8 cm.

Frame 1 is the rest pose (and the cloth's rest state); the dance eases in from frame 2.
"""

from __future__ import annotations

import math
import os
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator, Mapping

import bpy
import numpy as np
from mathutils import Matrix, Quaternion, Vector
from mathutils.bvhtree import BVHTree

from cloth_retarget.core.mesh import unique_edges
from cloth_retarget.core.strain import NeighborMean
from demo import makehuman as mh

__all__ = [
    "CharacterSpec",
    "CHARACTERS",
    "SOURCE",
    "GarmentTopology",
    "Garment",
    "BodyDistance",
    "CharacterInfo",
    "DemoScene",
    "garment_topology",
    "subdivision_matrix",
    "fit_garment",
    "GARMENTS",
    "TopTopology",
    "top_topology",
    "catmull_clark",
    "fit_top",
    "dance_keys",
    "build_demo_scene",
]


@dataclass(frozen=True)
class CharacterSpec:
    """MakeHuman macro sliders (0..1) of one character."""

    gender: float
    age: float
    muscle: float
    weight: float
    height: float = 0.5


#: Source first; the targets are shaped with macro targets only.
CHARACTERS: dict[str, CharacterSpec] = {
    "Woman": CharacterSpec(gender=0.0, age=0.5, muscle=0.5, weight=0.5, height=0.55),
    "Man": CharacterSpec(gender=1.0, age=0.5, muscle=0.6, weight=0.85),
    "Child": CharacterSpec(gender=0.5, age=0.1, muscle=0.5, weight=0.5),
}
SOURCE = "Woman"

FPS = 24
#: Hem mean radius / hip half-width.
FLARE = 1.4
#: Minimum rest distance garment -> body after fitting (m); above the collision distance below.
REST_CLEARANCE = 0.006
#: Cloth "distance" and body collision "outer thickness" (m); Blender adds the two.
CLOTH_DISTANCE = 0.004
BODY_THICKNESS = 0.001
#: Gap between neighbouring characters' bounding boxes (m).
GAP = 0.3
#: Original skirt rings (from the waist) in the pinned waistband: rings 0 and 1.
PIN_RINGS = 1.0
#: The garments :func:`build_demo_scene` makes -> the object name's word.
GARMENTS = {"skirt": "Skirt", "top": "Top"}
#: The top's sleeves end this fraction of the forearm's length above the wrist joint.
SLEEVE = 1.0
#: The top's neckline: this many rings of the tights helper's neck cut off (its ring spacing is ~1 cm).
COLLAR = 4
#: The top's hem: the torso edge loop of the tights helper nearest this fraction of the height
#: (about the hip crest).
HEM = 0.57
#: The top's offset out of the tights helper along the body normals (m): shoulders, hem.
TOP_OFFSET = (0.015, 0.025)

Progress = Callable[[str], object]


# --------------------------------------------------------------------------------------------
# Garment: topology, flare, subdivision, fit (numpy)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GarmentTopology:
    """The garment's rows of helper-skirt vertices, decided once on the source.

    rings: (R, M) indices into ``Character.skirt.vertices``, waist first; each row runs
    counter-clockwise seen from above, starting at the front (-Y).
    """

    rings: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.rings.shape[0], self.rings.shape[1]


@dataclass
class Garment:
    """A fitted garment: vertices (N,3) on a (rows, cols) periodic grid (the skirt; None for the
    top), quads (F,4), the skin weights (bone -> (indices, weights)), the pin weights (N,) and
    the rest distances to the body (N,)."""

    vertices: np.ndarray
    faces: np.ndarray
    grid_shape: tuple[int, int] | None
    weights: dict[str, tuple[np.ndarray, np.ndarray]]
    pin: np.ndarray
    clearance: np.ndarray


def garment_topology(skirt: mh.Mesh, hem_z: float) -> GarmentTopology:
    """Rows of the skirt helper from the waist down to the first ring at or below ``hem_z``."""
    loops = mh.boundary_loops(skirt.faces)
    top = max(loops, key=lambda loop: skirt.vertices[loop, 2].mean())
    xy = skirt.vertices[top, :2] - skirt.vertices[top, :2].mean(axis=0)
    area = np.sum(xy[:, 0] * np.roll(xy[:, 1], -1) - np.roll(xy[:, 0], -1) * xy[:, 1])
    if area < 0:
        top = top[::-1]
        xy = xy[::-1]
    angle = np.arctan2(xy[:, 1], xy[:, 0])
    top = np.roll(top, -int(np.argmin(np.abs(np.angle(np.exp(1j * (angle + np.pi / 2)))))))
    edges = unique_edges(skirt.faces)
    edges = np.concatenate([edges, edges[:, ::-1]])
    depth = np.full(skirt.n_verts, -1)
    depth[top] = 0
    rings = [top]
    while True:
        r = len(rings) - 1
        step = edges[(depth[edges[:, 0]] == r) & (depth[edges[:, 1]] < 0)]
        if not len(step):
            break
        down = np.full(skirt.n_verts, -1)
        down[step[:, 0]] = step[:, 1]
        nxt = down[rings[-1]]
        if (nxt < 0).any() or len(np.unique(nxt)) != len(nxt):
            raise ValueError("the skirt helper is not a regular quad tube")
        depth[nxt] = r + 1
        rings.append(nxt)
    grid = np.array(rings)
    if (depth < 0).any():
        raise ValueError("the skirt helper has vertices outside its ring grid")
    mean_z = skirt.vertices[grid, 2].mean(axis=1)
    below = np.flatnonzero(mean_z <= hem_z)
    last = int(below[0]) if len(below) else len(grid) - 1
    return GarmentTopology(rings=grid[: last + 1])


def subdivision_matrix(n: int, periodic: bool) -> np.ndarray:
    """One step of cubic B-spline curve subdivision, (2n or 2n-1, n).

    Periodic: vertices (1,6,1)/8, edges (1,1)/2. Open: the same, with the end points kept
    (Catmull-Clark's boundary rule)."""
    rows = 2 * n if periodic else 2 * n - 1
    s = np.zeros((rows, n))
    i = np.arange(n)
    s[2 * i, i] = 0.75
    s[2 * i, (i - 1) % n] += 0.125
    s[2 * i, (i + 1) % n] += 0.125
    j = np.arange(n if periodic else n - 1)
    s[2 * j + 1, j] = 0.5
    s[2 * j + 1, (j + 1) % n] = 0.5
    if not periodic:
        s[0] = 0.0
        s[0, 0] = 1.0
        s[-1] = 0.0
        s[-1, -1] = 1.0
    return s


def _subdivide(grid: np.ndarray, levels: int) -> np.ndarray:
    """Catmull-Clark of an (R, M, C) grid, periodic along M, open along R (any channels)."""
    for _ in range(levels):
        sv = subdivision_matrix(grid.shape[0], periodic=False)
        su = subdivision_matrix(grid.shape[1], periodic=True)
        grid = np.einsum("ar,rmc,bm->abc", sv, grid, su)
    return grid


def grid_faces(rows: int, cols: int) -> np.ndarray:
    """Quads (F,4) of a grid periodic along cols; outward normals for counter-clockwise rows."""
    r, m = np.meshgrid(np.arange(rows - 1), np.arange(cols), indexing="ij")
    r, m = r.ravel(), m.ravel()
    m1 = (m + 1) % cols
    return np.stack([r * cols + m, (r + 1) * cols + m, (r + 1) * cols + m1, r * cols + m1], axis=1)


def _flare(grid: np.ndarray, factor: float) -> np.ndarray:
    """Flare an (R, M, 3) tube: rows pushed radially out of the waist's vertical axis, linearly
    more from the hips (the widest of the upper rows) to the hem, whose mean radius becomes
    ``factor`` x the hip half-width, in a shape nearly round (the legs' ellipse to the 1/4)."""
    axis = grid[0, :, :2].mean(axis=0)
    rel = grid[..., :2] - axis
    radius = np.linalg.norm(rel, axis=-1)
    rows = grid.shape[0]
    t = np.arange(rows) / (rows - 1)
    upper = np.flatnonzero(t <= 0.6)
    hip_row = upper[np.argmax(radius[upper].max(axis=1))]
    hem = radius[-1]
    shape = (hem / hem.mean()) ** 0.25
    target = factor * radius[hip_row].max() * shape / shape.mean()
    w = np.clip((t - t[hip_row]) / (1.0 - t[hip_row]), 0.0, 1.0)
    scale = 1.0 + w[:, None] * (np.maximum(target / hem, 1.0) - 1.0)[None, :]
    out = grid.copy()
    out[..., :2] = axis + rel * scale[..., None]
    return out


def _smooth_grid(field: np.ndarray, passes: int) -> np.ndarray:
    """(1,2,1)/4 smoothing along both grid directions (periodic along columns)."""
    for _ in range(passes):
        field = 0.5 * field + 0.25 * (np.roll(field, 1, axis=1) + np.roll(field, -1, axis=1))
        up = np.concatenate([field[:1], field[:-1]])
        down = np.concatenate([field[1:], field[-1:]])
        field = 0.5 * field + 0.25 * (up + down)
    return field


class BodyDistance:
    """Signed distance to a closed body mesh (positive outside) with Blender's BVH tree."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray) -> None:
        self.tree = BVHTree.FromPolygons(vertices.tolist(), faces.tolist(), all_triangles=False)

    def signed_distance(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N,) signed distances and (N,3) outward normals at the nearest surface points."""
        near = np.empty((len(points), 3))
        normal = np.empty((len(points), 3))
        find = self.tree.find_nearest
        for i, p in enumerate(points.tolist()):  # one BVH query per point; there is no bulk call
            hit = find(p)
            near[i] = hit[0]
            normal[i] = hit[1]
        offset = points - near
        dist = np.linalg.norm(offset, axis=1)
        sign = np.where(np.einsum("ij,ij->i", offset, normal) < 0.0, -1.0, 1.0)
        return sign * dist, normal


def fit_garment(
    character: mh.Character,
    topology: GarmentTopology,
    subdivisions: int,
    body: BodyDistance | None = None,
    *,
    flare: float = FLARE,
    clearance: float = REST_CLEARANCE,
) -> Garment:
    """The garment on ``character`` at rest: cut, flared, subdivided, pushed out of its body."""
    rows, cols = topology.shape
    grid = _flare(character.skirt.vertices[topology.rings], flare)
    bones, dense = _dense_weights(character.skirt_weights, character.skirt.n_verts)
    # positions, skin weights and the pin ring parameter all follow the same subdivision
    pin_row = np.broadcast_to((np.arange(rows, dtype=float))[:, None, None], (rows, cols, 1))
    fine = _subdivide(np.concatenate([grid, dense[topology.rings], pin_row], axis=-1), subdivisions)
    shape = fine.shape[:2]
    verts = fine[..., :3].reshape(-1, 3)
    weights = fine[..., 3:-1].reshape(len(verts), -1)
    pin = (fine[..., -1].ravel() <= PIN_RINGS + 1e-9).astype(float)

    if body is None:
        body = BodyDistance(character.body.vertices, character.body.faces)
    verts, dist = _pushed_out(verts, body, clearance,
                              lambda push: _smooth_grid(push.reshape(*shape, 3), 2).reshape(-1, 3), "garment")
    return Garment(verts, grid_faces(*shape), shape, _skin(weights, bones), pin, dist)


def _dense_weights(weights: Mapping[str, tuple[np.ndarray, np.ndarray]], count: int
                   ) -> tuple[list[str], np.ndarray]:
    """The bones with any weight, and their weights as a dense (count, bones) array."""
    bones = [b for b, (idx, _) in weights.items() if len(idx)]
    dense = np.zeros((count, len(bones)))
    for k, bone in enumerate(bones):
        idx, w = weights[bone]
        dense[idx, k] = w
    return bones, dense


def _skin(weights: np.ndarray, bones: list[str]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Dense (N, bones) weights, tiny ones dropped and renormalised, back to per-bone groups."""
    weights = np.where(weights > 1e-4, weights, 0.0)
    weights /= weights.sum(axis=1, keepdims=True)
    skin = {}
    for k, bone in enumerate(bones):
        idx = np.flatnonzero(weights[:, k] > 0)
        if len(idx):
            skin[bone] = (idx, weights[idx, k])
    return skin


def _pushed_out(verts: np.ndarray, body: BodyDistance, clearance: float,
                smooth: Callable[[np.ndarray], np.ndarray], what: str) -> tuple[np.ndarray, np.ndarray]:
    """``verts`` (N, 3) pushed out of the body to ``clearance``: exactly where too close, by the
    ``smooth``-ed push around; the vertices and their signed distances (N,)."""
    dist, normal = body.signed_distance(verts)
    for _ in range(50):
        need = clearance + 5e-4 - dist
        if (dist >= clearance).all():
            break
        push = np.maximum(need, 0.0)[:, None] * normal
        verts = verts + np.where((need > 0)[:, None], push, smooth(push))
        dist, normal = body.signed_distance(verts)
    if dist.min() < clearance - 1e-4:
        raise RuntimeError(f"could not push the {what} out of the body (min clearance {dist.min():.4f} m)")
    return verts, dist


# --------------------------------------------------------------------------------------------
# The top: MakeHuman's tights helper cut to a long-sleeved top, loosened (numpy)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TopTopology:
    """The top's part of the tights helper, decided once on the source.

    vertices: (N,) indices into ``Character.tights.vertices``; faces: (F,4) quads into
    ``vertices`` (the helper's orientation, normals out); pin: (N,) 1 at the neckline and the
    shoulder tops; looseness: (N,) 0 at the shoulders to 1 at the hem (how far out it is fitted).
    """

    vertices: np.ndarray
    faces: np.ndarray
    pin: np.ndarray
    looseness: np.ndarray


def _neighbours(faces: np.ndarray, n: int) -> list[set[int]]:
    nbr: list[set[int]] = [set() for _ in range(n)]
    for a, b in unique_edges(faces).tolist():
        nbr[a].add(b)
        nbr[b].add(a)
    return nbr


def _edge_loop(faces: np.ndarray, nbr: list[set[int]], a: int, b: int) -> np.ndarray | None:
    """The edge loop through edge (a, b) of a quad mesh, straight on through valence-4 vertices;
    None unless it closes without meeting another kind of vertex."""
    corners = [set(f) for f in faces.tolist()]
    by_vertex: dict[int, list[int]] = {}
    for fi, f in enumerate(faces.tolist()):
        for v in f:
            by_vertex.setdefault(v, []).append(fi)
    loop = [a, b]
    while len(loop) <= len(nbr):
        prev, cur = loop[-2], loop[-1]
        if len(nbr[cur]) != 4:
            return None
        beside = set().union(*(corners[fi] for fi in by_vertex[cur] if prev in corners[fi]))
        ahead = [v for v in nbr[cur] if v not in beside]
        if len(ahead) != 1:
            return None
        if ahead[0] == loop[0]:
            return np.array(loop)
        loop.append(ahead[0])
    return None


def _rings_from(loop: np.ndarray, nbr: list[set[int]], n: int, count: int) -> list[np.ndarray]:
    """``loop`` and the ``count`` rings of vertices one more edge step away each."""
    depth = np.full(n, -1)
    depth[loop] = 0
    rings = [np.asarray(loop)]
    for d in range(1, count + 1):
        nxt = np.array(sorted({v for u in rings[-1].tolist() for v in nbr[u] if depth[v] < 0}), dtype=np.int64)
        depth[nxt] = d
        rings.append(nxt)
    return rings


def _vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    v = vertices[faces]
    fn = np.cross(v[:, 2] - v[:, 0], v[:, 3] - v[:, 1])
    vn = np.zeros_like(vertices)
    np.add.at(vn, faces.ravel(), np.repeat(fn, faces.shape[1], axis=0))
    return vn / np.linalg.norm(vn, axis=1, keepdims=True)


def top_topology(
    character: mh.Character, *, sleeve: float = SLEEVE, collar: int = COLLAR, hem: float = HEM
) -> TopTopology:
    """The source's top: the tights helper below its ``collar``-th ring from the neck opening
    (a crew neck), above the torso edge loop whose mean height is nearest ``hem`` x the body's,
    with sleeves cut at the arm ring nearest ``sleeve`` x the forearm's length above the wrist
    joint (1: at the elbow). Pinned: the two neckline rings and the shoulder tops (facing up,
    above the clavicles, inside the shoulder joints)."""
    tights, sk = character.tights, character.skeleton
    verts, faces, n = tights.vertices, tights.faces, tights.n_verts
    nbr = _neighbours(faces, n)
    loops = mh.boundary_loops(faces)
    opening = max(loops, key=lambda loop: verts[loop, 2].mean())
    wrists = [loop for loop in loops if loop is not opening]
    if len(wrists) != 2:
        raise ValueError(f"the tights helper has {len(loops)} openings, not neck and two wrists")

    # hem: horizontal edge loops through the front midline; the one whose mean height is nearest
    hem_z = hem * character.height_m
    front = np.flatnonzero((np.abs(verts[:, 0]) < 0.025) & (verts[:, 1] < 0) & (np.abs(verts[:, 2] - hem_z) < 0.1))
    candidates = []
    for a in front.tolist():
        b = max(nbr[a], key=lambda v: abs(verts[v, 0] - verts[a, 0]) - abs(verts[v, 2] - verts[a, 2]))
        loop = _edge_loop(faces, nbr, a, b)
        if loop is not None and np.ptp(verts[loop, 2]) < 0.1:
            candidates.append(loop)
    if not candidates:
        raise ValueError("no horizontal torso edge loop in the tights helper")
    hem_loop = min(candidates, key=lambda loop: abs(verts[loop, 2].mean() - hem_z))

    # neckline: a ring down the neck from its opening
    neck_rings = _rings_from(opening, nbr, n, collar + 1)
    if any(len(r) != len(opening) for r in neck_rings):
        raise ValueError("the tights helper's neck is not a regular tube")
    neck = neck_rings[collar]
    cuts = [neck, hem_loop]
    # cuffs: rings up each arm from the wrist opening
    for wrist in wrists:
        side = "L" if verts[wrist, 0].mean() > 0 else "R"
        joint, elbow = sk.head(f"wrist.{side}"), sk.head(f"lowerarm01.{side}")
        reach = sleeve * float(np.linalg.norm(joint - elbow))
        rings = _rings_from(wrist, nbr, n, 12)
        k = int(np.argmin([abs(np.linalg.norm(verts[r].mean(axis=0) - joint) - reach) for r in rings]))
        if any(len(r) != len(wrist) for r in rings[: k + 1]) or k == len(rings) - 1:
            raise ValueError("the tights helper's sleeve is not a regular tube")
        cuts.append(rings[k])

    # keep what the ring below the neckline reaches without crossing a cut
    blocked = np.zeros(n, dtype=bool)
    blocked[np.concatenate(cuts)] = True
    kept = np.zeros(n, dtype=bool)
    kept[neck_rings[collar + 1]] = True
    stack = list(neck_rings[collar + 1].tolist())
    while stack:
        u = stack.pop()
        if blocked[u]:
            continue
        for v in nbr[u]:
            if not kept[v]:
                kept[v] = True
                stack.append(v)
    if kept[np.concatenate([opening, *wrists])].any() or kept.sum() > n * 0.8:
        raise ValueError("the hem and cuffs do not cut the tights helper apart")
    keep = np.flatnonzero(kept)
    remap = np.full(n, -1)
    remap[keep] = np.arange(len(keep))
    top_faces = remap[faces[kept[faces].all(axis=1)]]
    if len(mh.boundary_loops(top_faces)) != 4:
        raise ValueError("the top is not a tube open at neck, hem and cuffs")

    # pin: neckline rings and shoulder tops; looseness: down from the clavicles to the hem
    normal = _vertex_normals(verts, faces)
    collar_z = float(np.mean([sk.head(f"clavicle.{s}")[2] for s in "LR"]))
    joint_x = float(np.mean([abs(sk.head(f"upperarm01.{s}")[0]) for s in "LR"]))
    pin = np.zeros(n)
    pin[np.concatenate(_rings_from(neck, nbr, n, 1))] = 1.0
    pin[(normal[:, 2] > 0.5) & (verts[:, 2] > collar_z - 0.03) & (np.abs(verts[:, 0]) < joint_x + 0.01)] = 1.0
    z = verts[keep, 2]
    looseness = np.clip((collar_z - z) / (collar_z - verts[hem_loop, 2].mean()), 0.0, 1.0)
    return TopTopology(vertices=keep, faces=top_faces, pin=pin[keep], looseness=looseness)


def catmull_clark(values: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One Catmull-Clark step of a quad mesh with boundary loops, applied to per-vertex
    ``values`` (N,C) of any channels (positions, weights, ...): the new values (N+E+F, C),
    vertices first, then one per edge, then one per face, and the new quads (4F,4), same
    orientation. Boundary: edges split at the middle, vertices (1,6,1)/8 along the boundary.
    On a regular periodic grid this is exactly :func:`_subdivide`."""
    n, nf = len(values), len(faces)
    half = np.stack([faces, np.roll(faces, -1, axis=1)], axis=-1).reshape(-1, 2)
    edges, inv = np.unique(np.sort(half, axis=1), axis=0, return_inverse=True)
    inv = inv.reshape(nf, 4)
    ne = len(edges)
    face_pt = values[faces].mean(axis=1)
    shared = np.bincount(inv.ravel(), minlength=ne)
    if shared.max() > 2:
        raise ValueError("non-manifold edge")
    boundary = shared == 1
    mid = 0.5 * (values[edges[:, 0]] + values[edges[:, 1]])
    around = np.zeros((ne, values.shape[1]))
    np.add.at(around, inv.ravel(), np.repeat(face_pt, 4, axis=0))
    edge_pt = np.where(boundary[:, None], mid, 0.5 * mid + 0.25 * around)

    valence = np.bincount(edges.ravel(), minlength=n).astype(float)
    n_faces = np.bincount(faces.ravel(), minlength=n).astype(float)
    q = np.zeros_like(values, dtype=float)
    np.add.at(q, faces.ravel(), np.repeat(face_pt, 4, axis=0))
    q /= n_faces[:, None]
    r = np.zeros_like(values, dtype=float)
    np.add.at(r, edges[:, 0], mid)
    np.add.at(r, edges[:, 1], mid)
    r /= valence[:, None]
    vert_pt = (q + 2.0 * r + (valence - 3.0)[:, None] * values) / valence[:, None]
    on_boundary = np.zeros(n, dtype=bool)
    on_boundary[edges[boundary].ravel()] = True
    ends = np.zeros_like(values, dtype=float)
    np.add.at(ends, edges[boundary, 0], values[edges[boundary, 1]])
    np.add.at(ends, edges[boundary, 1], values[edges[boundary, 0]])
    if (np.bincount(edges[boundary].ravel(), minlength=n)[on_boundary] != 2).any():
        raise ValueError("boundary vertex without exactly two boundary edges")
    vert_pt[on_boundary] = 0.75 * values[on_boundary] + 0.125 * ends[on_boundary]

    e = n + inv
    f = (n + ne + np.arange(nf))[:, None].repeat(4, axis=1)
    quads = np.stack([faces, e, f, np.roll(e, 1, axis=1)], axis=-1).reshape(-1, 4)
    return np.concatenate([vert_pt, edge_pt, face_pt]), quads


def _smooth_mesh(field: np.ndarray, edges: np.ndarray, passes: int) -> np.ndarray:
    """Umbrella smoothing (half the value, half the neighbours' mean) along mesh edges."""
    neighbour_mean = NeighborMean(edges, len(field))
    for _ in range(passes):
        field = 0.5 * (field + neighbour_mean(field))
    return field


def fit_top(
    character: mh.Character,
    topology: TopTopology,
    subdivisions: int,
    body: BodyDistance | None = None,
    *,
    scale: float = 1.0,
    offset: tuple[float, float] = TOP_OFFSET,
    clearance: float = REST_CLEARANCE,
) -> Garment:
    """The top on ``character`` at rest: its tights vertices moved out along the body normals by
    ``offset`` (shoulders, hem) x ``scale``, interpolated by looseness, the move smoothed over
    the mesh; subdivided; pushed out of the body where closer than ``clearance``."""
    if body is None:
        body = BodyDistance(character.body.vertices, character.body.faces)
    verts = character.tights.vertices[topology.vertices]
    faces = topology.faces
    edges = unique_edges(faces)
    _, normal = body.signed_distance(verts)
    amount = scale * (offset[0] + (offset[1] - offset[0]) * topology.looseness)
    verts = verts + _smooth_mesh(amount[:, None] * normal, edges, 8)

    bones, dense = _dense_weights(character.tights_weights, character.tights.n_verts)
    values = np.concatenate([verts, dense[topology.vertices], topology.pin[:, None]], axis=1)
    for _ in range(subdivisions):
        values, faces = catmull_clark(values, faces)
    verts = values[:, :3]
    weights_fine = values[:, 3:-1]
    pin = (values[:, -1] >= 0.5).astype(float)
    edges = unique_edges(faces)

    verts, dist = _pushed_out(verts, body, clearance, lambda push: _smooth_mesh(push, edges, 2), "top")
    return Garment(verts, faces, None, _skin(weights_fine, bones), pin, dist)


# --------------------------------------------------------------------------------------------
# Blender data
# --------------------------------------------------------------------------------------------


def _new_mesh(name: str, vertices: np.ndarray, faces: np.ndarray) -> bpy.types.Mesh:
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(vertices))
    mesh.vertices.foreach_set("co", np.ascontiguousarray(vertices, dtype=np.float32).ravel())
    mesh.loops.add(faces.size)
    mesh.loops.foreach_set("vertex_index", np.ascontiguousarray(faces, dtype=np.int32).ravel())
    mesh.polygons.add(len(faces))
    mesh.polygons.foreach_set("loop_start", np.arange(0, faces.size, faces.shape[1], dtype=np.int32))
    mesh.update(calc_edges=True)
    if mesh.validate(verbose=False):
        raise RuntimeError(f"mesh {name} was invalid")
    mesh.shade_smooth()
    return mesh


def _new_object(name: str, data: bpy.types.ID | None, collection: bpy.types.Collection) -> bpy.types.Object:
    obj = bpy.data.objects.new(name, data)
    collection.objects.link(obj)
    return obj


def _add_vertex_groups(obj: bpy.types.Object, weights: Mapping[str, tuple[np.ndarray, np.ndarray]]) -> None:
    """One ``VertexGroup.add`` per distinct weight of each group (there is no bulk setter)."""
    for name, (idx, w) in weights.items():
        if not len(idx):
            continue
        group = obj.vertex_groups.new(name=name)
        order = np.argsort(w, kind="stable")
        ws = w[order]
        breaks = np.flatnonzero(np.diff(ws)) + 1
        for chunk, value in zip(np.split(idx[order], breaks), ws[np.r_[0, breaks]]):
            group.add(chunk.tolist(), float(value), "REPLACE")


def _armature(name: str, skeleton: mh.Skeleton, collection: bpy.types.Collection) -> bpy.types.Object:
    rig = _new_object(name, bpy.data.armatures.new(name), collection)
    rig.data.display_type = "STICK"
    rig.show_in_front = True
    view_layer = bpy.context.view_layer
    view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    bones = []
    for i, bone_name in enumerate(skeleton.names):
        bone = rig.data.edit_bones.new(bone_name)
        bone.head = skeleton.heads[i].tolist()
        bone.tail = skeleton.tails[i].tolist()
        bone.roll = float(skeleton.rolls[i])
        bones.append(bone)
    for i, bone in enumerate(bones):
        if skeleton.parents[i] >= 0:
            bone.parent = bones[skeleton.parents[i]]
            bone.use_connect = bool(skeleton.use_connect[i])
    bpy.ops.object.mode_set(mode="OBJECT")
    return rig


def _skinned(obj: bpy.types.Object, rig: bpy.types.Object, weights) -> None:
    obj.parent = rig
    _add_vertex_groups(obj, weights)
    modifier = obj.modifiers.new("Armature", "ARMATURE")
    modifier.object = rig


def _add_pin_group(obj: bpy.types.Object, pin: np.ndarray) -> None:
    obj.vertex_groups.new(name="pin").add(np.flatnonzero(pin > 0).tolist(), 1.0, "REPLACE")


def _add_cloth(obj: bpy.types.Object, colliders: bpy.types.Collection, frames: int, quality: int) -> None:
    """Cotton-like cloth, pinned by "pin", colliding with the ``colliders`` collection only."""
    cloth = obj.modifiers.new("Cloth", "CLOTH")
    s = cloth.settings
    s.quality = quality
    s.mass = 0.3
    s.air_damping = 1.0
    s.tension_stiffness = s.compression_stiffness = s.shear_stiffness = 15.0
    s.bending_stiffness = 0.5
    s.vertex_group_mass = "pin"
    c = cloth.collision_settings
    c.use_collision = True
    c.distance_min = CLOTH_DISTANCE
    c.use_self_collision = False
    c.collection = colliders
    cloth.point_cache.frame_start = 1
    cloth.point_cache.frame_end = frames


def _add_collision(body: bpy.types.Object) -> None:
    body.modifiers.new("Collision", "COLLISION")
    body.collision.thickness_outer = BODY_THICKNESS
    body.collision.cloth_friction = 5.0


@contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence Blender's C-level stdout (the bake prints a line per frame)."""
    sys.stdout.flush()
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # a captured stdout: nothing to silence
        yield
        return
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
            yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, fd)
        os.close(saved)


def _bake(scene: bpy.types.Scene, obj: bpy.types.Object) -> float:
    """Bake the cloth cache of ``obj`` alone (other modifiers as they are); wall seconds."""
    cache = obj.modifiers["Cloth"].point_cache
    t0 = time.perf_counter()
    override = dict(scene=scene, active_object=obj, object=obj, point_cache=cache)
    with _quiet_stdout(), bpy.context.temp_override(**override):
        bpy.ops.ptcache.bake(bake=True)
    seconds = time.perf_counter() - t0
    if not cache.is_baked:
        raise RuntimeError(f"baking {obj.name} failed: {cache.info}")
    return seconds


# --------------------------------------------------------------------------------------------
# The dance
# --------------------------------------------------------------------------------------------


def _q(axis: str, degrees: float) -> Quaternion:
    return Quaternion({"x": (1, 0, 0), "y": (0, 1, 0), "z": (0, 0, 1)}[axis], math.radians(degrees))


def _pose(side: int, dip: float, e: float, leg: float) -> tuple[dict[str, tuple[str, Quaternion]], list[str]]:
    """Targets of one key pose in armature rest axes: bone -> ("abs" | "rel", rotation), and the
    feet that stay planted.

    "abs" is the bone's armature-space rotation delta; "rel" a delta applied in its parent's
    posed frame. ``side`` +1: weight on the left leg (+X), right knee lifted, hips swayed 3 cm
    left (legs ``leg`` long, hip to ankle); -1 the mirror; 0 a knee bend (``dip``) on both feet.
    Legs move in their own sagittal planes (plus the same small lean), so they never cross."""
    sway = 0.03 * e * side
    knee = 18.0 * dip * e
    twist, roll = 8.0 * e * side, 3.0 * e * side
    hips = _q("z", twist) @ _q("y", -roll)
    tilt = _q("y", math.degrees(math.asin(sway / leg)))  # both legs lean under the swayed hips
    spec: dict[str, tuple[str, Quaternion]] = {"root": ("abs", hips)}
    planted = []
    for s, sign in (("L", 1), ("R", -1)):
        if side == 0:
            thigh, shin, foot = _q("x", -knee), _q("x", knee), Quaternion()
            planted.append(f"foot.{s}")
        elif side == sign:  # stance leg, nearly straight
            thigh, shin, foot = tilt @ _q("x", -3 * e), tilt @ _q("x", 3 * e), Quaternion()
            planted.append(f"foot.{s}")
        else:  # free leg: knee forward, foot lifted back
            thigh, shin, foot = tilt @ _q("x", -22 * e), tilt @ _q("x", 28 * e), tilt @ _q("x", 8 * e)
        spec[f"upperleg01.{s}"] = ("abs", thigh)
        spec[f"lowerleg01.{s}"] = ("abs", shin)
        spec[f"foot.{s}"] = ("abs", foot)
        # arms: the one opposite the lifted knee swings forward, mostly about X, a little out
        swing = e * (10.0 * dip if side == 0 else (30.0 if side == sign else -20.0))
        spec[f"upperarm01.{s}"] = ("rel", _q("y", -sign * 8.0 * e) @ _q("x", -swing))
        spec[f"lowerarm01.{s}"] = ("rel", _q("x", -e * (10.0 + 15.0 * max(swing, 0.0) / 30.0)))
    chest = _q("z", -0.5 * twist) @ _q("y", 0.5 * roll) @ _q("x", 4.0 * dip * e)
    share = Quaternion().slerp(hips.inverted() @ chest, 0.2)
    for bone in ("spine05", "spine04", "spine03", "spine02", "spine01"):
        spec[bone] = ("rel", share)
    spec["neck01"] = ("abs", _q("x", -3.0 * dip * e))
    return spec, planted


def _local_rotations(
    skeleton: mh.Skeleton, rest: Mapping[str, Quaternion], spec: Mapping[str, tuple[str, Quaternion]]
) -> tuple[dict[str, Quaternion], np.ndarray]:
    """Pose-bone quaternions (bone-local) realising ``spec`` down the chain, and the posed bone
    heads (B,3) with the root in place (forward kinematics)."""
    accumulated: list[Quaternion] = []
    heads = np.empty_like(skeleton.heads)
    out: dict[str, Quaternion] = {}
    for i, name in enumerate(skeleton.names):
        p = skeleton.parents[i]
        parent = accumulated[p] if p >= 0 else Quaternion()
        kind, q = spec.get(name, ("rel", Quaternion()))
        delta = parent.inverted() @ q if kind == "abs" else q
        accumulated.append(parent @ delta)
        heads[i] = skeleton.heads[i] if p < 0 else heads[p] + np.array(
            parent @ Vector(skeleton.heads[i] - skeleton.heads[p]))
        if name in spec:
            local = rest[name].inverted() @ delta @ rest[name]
            local.normalize()
            out[name] = local if local.w >= 0 else -local
    return out, heads


def dance_keys(
    skeleton: mh.Skeleton, rest: Mapping[str, Quaternion], frames: int
) -> list[tuple[int, dict[str, Quaternion], Vector]]:
    """(frame, pose-bone quaternions, hips translation in armature axes) per key.

    Frames 1 and 2 hold the rest pose; then a key every ``step`` frames (8, a third of a second,
    unless ``frames`` is too short for four keys; at least 2): step-touch left, knee bend,
    step-touch right, knee bend, ..., the first key at half amplitude. The last key is at or
    after ``frames``. The hips translation keeps the planted feet where they were at rest."""
    leg = float(
        np.linalg.norm(skeleton.head("lowerleg01.L") - skeleton.head("upperleg01.L"))
        + np.linalg.norm(skeleton.head("foot.L") - skeleton.head("lowerleg01.L"))
    )
    step = int(np.clip((frames - 2) // 4, 2, 8))
    rest_pose = _local_rotations(skeleton, rest, _pose(0, 0.0, 0.0, leg)[0])[0]
    keys = [(1, rest_pose, Vector()), (2, rest_pose, Vector())]
    k = 0
    while keys[-1][0] < frames:
        k += 1
        side = (0, 1, 0, -1)[k % 4]
        spec, planted = _pose(side, 1.0 if side == 0 else 0.0, min(1.0, k / 2), leg)
        rotations, heads = _local_rotations(skeleton, rest, spec)
        feet = [skeleton.index(f) for f in planted]
        offset = Vector((skeleton.heads[feet] - heads[feet]).mean(axis=0))
        keys.append((2 + k * step, rotations, offset))
    return keys


def _animate(rig: bpy.types.Object, keys, scale: float, to_local: Matrix) -> None:
    """Key the rig: the same quaternions on every rig, the same hips location times ``scale``
    (``to_local``: the source root bone's armature -> bone axes, so pose values stay identical)."""
    root = rig.pose.bones["root"]
    for frame, rotations, offset in keys:
        for name, q in rotations.items():
            bone = rig.pose.bones[name]
            bone.rotation_mode = "QUATERNION"
            bone.rotation_quaternion = q
            bone.keyframe_insert("rotation_quaternion", frame=frame, group=name)
        root.location = (to_local @ offset) * scale
        root.keyframe_insert("location", frame=frame, group="root")


# --------------------------------------------------------------------------------------------
# The scene
# --------------------------------------------------------------------------------------------


@dataclass
class CharacterInfo:
    """Object names and facts of one character (metres). ``skirt`` / ``skirt_simulated`` name the
    garment whichever it is (the top too); ``garment`` / ``garment_simulated`` are aliases."""

    name: str
    collection: str
    body: str
    rig: str
    skirt: str
    skirt_simulated: str | None
    height: float
    body_vertices: int
    location_x: float
    rest_clearance: float

    @property
    def garment(self) -> str:
        return self.skirt

    @property
    def garment_simulated(self) -> str | None:
        return self.skirt_simulated


@dataclass
class DemoScene:
    """What :func:`build_demo_scene` made. ``sim_seconds_per_frame``: cloth object -> wall seconds
    per simulated frame (bake time / frames, the scene evaluation included)."""

    path: Path | None
    source: str
    targets: tuple[str, ...]
    characters: dict[str, CharacterInfo]
    frame_start: int
    frame_end: int
    fps: int
    garment_vertices: int
    garment_faces: int
    sim_seconds_per_frame: dict[str, float] = field(default_factory=dict)
    build_seconds: float = 0.0
    stage_seconds: dict[str, float] = field(default_factory=dict)


def _camera_and_light(scene: bpy.types.Scene, xmin: float, xmax: float, top: float) -> None:
    cam = _new_object("Camera", bpy.data.cameras.new("Camera"), scene.collection)
    cam.data.lens = 50.0
    half_w = math.atan(cam.data.sensor_width / 2 / cam.data.lens)
    half_h = math.atan(cam.data.sensor_width * 9 / 16 / 2 / cam.data.lens)
    centre = Vector(((xmin + xmax) / 2, 0.0, top / 2))
    dist = 1.1 * max((xmax - xmin) / 2 / math.tan(half_w), top / 2 / math.tan(half_h)) + 0.3
    pitch = math.radians(8.0)
    cam.location = centre + Vector((0.0, -dist * math.cos(pitch), dist * math.sin(pitch)))
    cam.rotation_euler = (centre - cam.location).to_track_quat("-Z", "Y").to_euler()
    scene.camera = cam
    sun = _new_object("Sun", bpy.data.lights.new("Sun", "SUN"), scene.collection)
    sun.data.energy = 3.0
    sun.rotation_euler = (math.radians(50), 0.0, math.radians(-30))
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.render.resolution_x, scene.render.resolution_y = 960, 540
    scene.display.shading.color_type = "OBJECT"


def build_demo_scene(
    path: Path | None = None,
    *,
    garment: str = "skirt",
    frames: int = 97,
    subdivisions: int = 1,
    targets: tuple[str, ...] = ("Man", "Child"),
    simulate_targets: bool = True,
    quality: int = 10,
    progress: Progress = print,
) -> DemoScene:
    """Reset the file, build the source and ``targets`` wearing ``garment`` ("skirt" or "top",
    see :data:`GARMENTS`), bake the cloth, save to ``path`` if given."""
    if garment not in GARMENTS:
        raise ValueError(f"unknown garment {garment!r}; one of {sorted(GARMENTS)}")
    label = GARMENTS[garment]
    t_start = time.perf_counter()
    stages: dict[str, float] = {}
    names = (SOURCE, *[t for t in targets if t != SOURCE])
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, frames
    scene.render.fps, scene.render.fps_base = FPS, 1.0
    scene.frame_set(1)

    t0 = time.perf_counter()
    chars = {n: mh.build_character(**vars(CHARACTERS[n])) for n in names}
    src = chars[SOURCE]
    knee = float(np.mean([src.skeleton.head(f"lowerleg01.{s}")[2] for s in "LR"]))
    if garment == "skirt":
        topology = garment_topology(src.skirt, knee)
    else:
        top = top_topology(src)
    half = {n: float(np.abs(c.body.vertices[:, 0]).max()) for n, c in chars.items()}
    xs, x = {}, 0.0
    for i, n in enumerate(names):
        x += 0.0 if i == 0 else half[names[i - 1]] + GAP + half[n]
        xs[n] = x
    shift = (xs[names[0]] - half[names[0]] + xs[names[-1]] + half[names[-1]]) / 2
    xs = {n: v - shift for n, v in xs.items()}
    stages["characters (numpy)"] = time.perf_counter() - t0
    if garment == "skirt":
        progress(f"demo: {len(names)} MakeHuman characters, garment {topology.shape[0]} helper rings "
                 f"x {topology.shape[1]} ({time.perf_counter() - t0:.1f} s)")
    else:
        progress(f"demo: {len(names)} MakeHuman characters, top of {len(top.vertices)} tights helper "
                 f"vertices ({time.perf_counter() - t0:.1f} s)")

    infos: dict[str, CharacterInfo] = {}
    bodies: dict[str, bpy.types.Object] = {}
    cloths: list[bpy.types.Object] = []
    garment_counts: set[tuple[int, int]] = set()
    keys = None
    colours = {"body": (0.80, 0.62, 0.52, 1.0), "source": (0.75, 0.12, 0.15, 1.0),
               "target": (0.15, 0.35, 0.75, 1.0), "simulated": (0.20, 0.60, 0.30, 1.0)}
    for n in names:
        t0 = time.perf_counter()
        c = chars[n]
        coll = bpy.data.collections.new(n)
        scene.collection.children.link(coll)
        rig = _armature(f"{n} Rig", c.skeleton, coll)
        rig.location = (xs[n], 0.0, 0.0)
        body = _new_object(n, _new_mesh(n, c.body.vertices, c.body.faces), coll)
        body.color = colours["body"]
        _skinned(body, rig, c.body_weights)
        _add_collision(body)
        body_distance = BodyDistance(c.body.vertices, c.body.faces)
        if garment == "skirt":
            fitted = fit_garment(c, topology, subdivisions, body_distance)
        else:
            fitted = fit_top(c, top, subdivisions, body_distance)  # the same ease (cm) on every body
        garment_counts.add((len(fitted.vertices), len(fitted.faces)))
        if keys is None:  # the dance is made on the source rig and played on every rig
            rest = {b.name: b.matrix_local.to_quaternion() for b in rig.data.bones}
            keys = dance_keys(c.skeleton, rest, frames)
            to_local = rig.data.bones["root"].matrix_local.to_3x3().inverted()
        _animate(rig, keys, c.height_m / src.height_m, to_local)
        skirt_name = f"{n} {label}"
        skirt = _new_object(skirt_name, _new_mesh(skirt_name, fitted.vertices, fitted.faces), coll)
        skirt.parent = rig
        _add_pin_group(skirt, fitted.pin)
        simulated = None
        if n == SOURCE:
            skirt.color = colours["source"]
            _skinned(skirt, rig, fitted.weights)
            _add_cloth(skirt, coll, frames, quality)
            cloths.append(skirt)
        else:
            skirt.color = colours["target"]
            if simulate_targets:
                sim_name = f"{n} {label} (simulated)"
                sim = _new_object(sim_name, _new_mesh(sim_name, fitted.vertices, fitted.faces), coll)
                sim.color = colours["simulated"]
                sim.hide_render = True
                _add_pin_group(sim, fitted.pin)
                _skinned(sim, rig, fitted.weights)
                _add_cloth(sim, coll, frames, quality)
                cloths.append(sim)
                simulated = sim.name
        bodies[n] = body
        infos[n] = CharacterInfo(
            name=n, collection=coll.name, body=body.name, rig=rig.name, skirt=skirt.name,
            skirt_simulated=simulated, height=c.height_m, body_vertices=c.body.n_verts,
            location_x=xs[n], rest_clearance=float(fitted.clearance.min()),
        )
        stages[f"build {n}"] = time.perf_counter() - t0
        progress(f"demo: {n}: height {c.height_m:.3f} m, body {c.body.n_verts} verts, garment "
                 f"{len(fitted.vertices)} verts, rest clearance >= {fitted.clearance.min() * 1000:.1f} mm "
                 f"({time.perf_counter() - t0:.1f} s)")
    if len(garment_counts) != 1:
        raise RuntimeError(f"garments differ between characters: {garment_counts}")
    (n_verts, n_faces), = garment_counts

    xmin = min(xs[n] - half[n] for n in names)
    xmax = max(xs[n] + half[n] for n in names)
    _camera_and_light(scene, xmin, xmax, max(c.height_m for c in chars.values()))

    # bake each cloth alone (the others' cloth and the other bodies' collisions switched off)
    sim_spf: dict[str, float] = {}
    switchable = [m for o in cloths for m in o.modifiers if m.type == "CLOTH"]
    switchable += [m for o in bodies.values() for m in o.modifiers if m.type == "COLLISION"]
    for obj in cloths:
        owner = next(n for n, i in infos.items() if obj.name in (i.skirt, i.skirt_simulated))
        mine = {obj.modifiers["Cloth"].name: obj, "Collision": bodies[owner]}
        for m in switchable:
            on = mine.get(m.name) is m.id_data
            m.show_viewport = m.show_render = on
        t = _bake(scene, obj)
        sim_spf[obj.name] = t / frames
        stages[f"simulate {obj.name}"] = t
        progress(f"demo: simulated {obj.name}: {frames} frames in {t:.1f} s ({t / frames:.3f} s/frame)")
    for m in switchable:
        m.show_viewport = m.show_render = True
    scene.frame_set(1)

    if path is not None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        bpy.ops.wm.save_as_mainfile(filepath=str(path))
        stages["save"] = time.perf_counter() - t0
    total = time.perf_counter() - t_start
    progress(f"demo: built in {total:.1f} s" + (f", saved {path}" if path else ""))
    return DemoScene(
        path=path, source=SOURCE, targets=names[1:], characters=infos, frame_start=1, frame_end=frames,
        fps=FPS, garment_vertices=n_verts, garment_faces=n_faces, sim_seconds_per_frame=sim_spf,
        build_seconds=total, stage_seconds=stages,
    )
