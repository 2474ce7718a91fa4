"""The skirt's geometry (numpy): MakeHuman's ``helper-skirt`` cut to a knee-length flared skirt on
its periodic quad grid, and subdivided.

The helper is a 20 x 36 quad tube. Its rings are found by topology on the source
(:func:`skirt_topology`: top boundary loop, then one ring per edge step down), cut at the first
ring at or below the source's knee joint (14 rings), flared (:func:`flare`: radial push from the
waist axis growing linearly from the hips down, the hem's mean radius ``FLARE`` x the hips'
half-width, nearly round), then subdivided with Catmull-Clark (:func:`subdivide`: on this
regular periodic grid it is exactly tensor-product cubic B-spline subdivision, so it is two small
matrices). Counts: subdivisions 0 / 1 / 2 give 504 / 1944 / 7632 vertices. Fitting it onto a
body is :func:`demo.fitting.fit_skirt`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cloth_retarget.core.mesh import unique_edges
from demo import makehuman as mh

#: Hem mean radius / hip half-width.
FLARE = 1.4
#: Original skirt rings (from the waist) in the pinned waistband: rings 0 and 1.
PIN_RINGS = 1.0


@dataclass(frozen=True)
class SkirtTopology:
    """The skirt's rows of helper-skirt vertices, decided once on the source.

    rings: (R, M) indices into ``Character.skirt.vertices``, waist first; each row runs
    counter-clockwise seen from above, starting at the front (-Y).
    """

    rings: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.rings.shape[0], self.rings.shape[1]


def skirt_topology(skirt: mh.Mesh, hem_z: float) -> SkirtTopology:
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
    return SkirtTopology(rings=grid[: last + 1])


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


def subdivide(grid: np.ndarray, levels: int) -> np.ndarray:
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


def flare(grid: np.ndarray, factor: float) -> np.ndarray:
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


def smooth_grid(field: np.ndarray, passes: int) -> np.ndarray:
    """(1,2,1)/4 smoothing along both grid directions (periodic along columns)."""
    for _ in range(passes):
        field = 0.5 * field + 0.25 * (np.roll(field, 1, axis=1) + np.roll(field, -1, axis=1))
        up = np.concatenate([field[:1], field[:-1]])
        down = np.concatenate([field[1:], field[-1:]])
        field = 0.5 * field + 0.25 * (up + down)
    return field
