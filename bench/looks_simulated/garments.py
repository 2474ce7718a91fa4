"""Garments of our own, as numpy grids (bpy-free) around a body at rest: a flared skirt, a
cape, and a two-layer outfit (a straight skirt under a flared overskirt).

Each is a grid of rows (top to bottom) by columns about a vertical axis, each vertex at the
radius of a cone (the cut) or out of the body's reach (its envelope, plus a clearance),
whichever is further out: so the garment never starts inside the body, nor inside the layer
beneath it. A skirt's columns go once round (its rows are rings); a cape's span the back only.
Quads wind so that their normals point away from the axis (out of the body).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Cut:
    """A garment's shape: from ``top`` to ``bottom`` (heights, m) in ``rows`` rows of ``columns``
    columns, flaring ``flare`` degrees out from the vertical below its top ring, ``clearance``
    out of the body's envelope; ``span`` the angles it covers (degrees, about the character's
    back), 360 for a skirt; ``pinned_rows`` held at the top."""

    top: float
    bottom: float
    rows: int
    columns: int
    flare: float
    clearance: float = 0.012
    span: float = 360.0
    pinned_rows: int = 2


@dataclass(frozen=True)
class Garment:
    """A garment's rest shape (N, 3) and quads (F, 4), its pinned vertices (N,) and its hem
    (the bottom row's vertices)."""

    vertices: np.ndarray
    faces: np.ndarray
    pinned: np.ndarray
    hem: np.ndarray


def column_angles(cut: Cut) -> np.ndarray:
    """Each column's angle (radians) about the axis from +X, counter-clockwise from above: the
    back is +Y (the character faces -Y), at 90 degrees."""
    if cut.span >= 360.0:
        return np.linspace(0.0, 2 * np.pi, cut.columns, endpoint=False)
    half = np.radians(cut.span) / 2
    return np.pi / 2 + np.linspace(-half, half, cut.columns)


def surface_samples(vertices: np.ndarray, triangles: np.ndarray, per_side: int = 3) -> np.ndarray:
    """Points spread over the triangles (their corners among them): ``per_side`` steps along
    each side, so that an envelope sees a coarse mesh's faces, not only its vertices."""
    steps = [(a, b) for a in range(per_side + 1) for b in range(per_side + 1 - a)]
    weights = np.array([(a / per_side, b / per_side, 1 - (a + b) / per_side) for a, b in steps])
    corners = vertices[triangles]  # (T, 3, 3)
    return np.einsum("sc,tci->tsi", weights, corners).reshape(-1, 3)


def convex_hull(points: np.ndarray) -> np.ndarray:
    """The convex hull (H, 2) of 2-D points, counter-clockwise (Andrew's monotone chain)."""
    unique = np.unique(points, axis=0)
    if len(unique) < 3:
        return unique

    def half(ordered: np.ndarray) -> list[np.ndarray]:
        chain: list[np.ndarray] = []
        for p in ordered:
            while len(chain) >= 2 and np.cross(chain[-1] - chain[-2], p - chain[-2]) <= 0:
                chain.pop()
            chain.append(p)
        return chain

    return np.array(half(unique)[:-1] + half(unique[::-1])[:-1])


def hull_reach(hull: np.ndarray, axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """How far (C,) from ``axis`` the boundary of the convex polygon ``hull`` (H, 2) is towards
    each of ``angles``: a string drawn tight round the points (0 where ``axis`` is outside)."""
    if len(hull) < 3:
        return np.zeros(len(angles))
    start, edge = hull - axis, np.roll(hull, -1, axis=0) - hull  # (H, 2)
    directions = np.stack([np.cos(angles), np.sin(angles)], axis=1)  # (C, 2)
    # axis + t d = start + s edge: t = (start x edge) / (d x edge), s = (start x d) / (d x edge)
    across = directions[:, None, 0] * edge[None, :, 1] - directions[:, None, 1] * edge[None, :, 0]  # (C, H)
    safe = np.where(np.abs(across) < 1e-12, np.nan, across)
    t = (start[None, :, 0] * edge[None, :, 1] - start[None, :, 1] * edge[None, :, 0]) / safe
    s = (start[None, :, 0] * directions[:, None, 1] - start[None, :, 1] * directions[:, None, 0]) / safe
    hits = np.where((s >= -1e-9) & (s <= 1 + 1e-9) & (t > 0), t, 0.0)
    return np.nan_to_num(hits).max(axis=1)


def envelope(points: np.ndarray, axis: np.ndarray, heights: np.ndarray, angles: np.ndarray,
             band: float = 0.015) -> np.ndarray:
    """How far from ``axis`` (x, y) the ``points`` (P, 3) reach (R, C) at each of ``heights``
    (R,) towards each of ``angles`` (C,): the convex hull of those within ``band`` of the
    height, as a garment's ring would be drawn round them (0 where there are none)."""
    reach = np.zeros((len(heights), len(angles)))
    for row, height in enumerate(heights):
        near = points[np.abs(points[:, 2] - height) < band, :2]
        if len(near):
            reach[row] = hull_reach(convex_hull(near), axis, angles)
    return reach


def _smooth_around(radius: np.ndarray, closed: bool) -> np.ndarray:
    """A pass of (1, 2, 1) smoothing along each row (wrapping round a closed one)."""
    padded = np.concatenate([radius[:, -1:], radius, radius[:, :1]], axis=1) if closed else \
        np.concatenate([radius[:, :1], radius, radius[:, -1:]], axis=1)
    return (padded[:, :-2] + 2 * padded[:, 1:-1] + padded[:, 2:]) / 4


def grid_garment(cut: Cut, axis: np.ndarray, reach: list[tuple[np.ndarray, float]]) -> Garment:
    """The garment ``cut`` about ``axis`` (x, y), clear of each point set of ``reach`` by its
    clearance (the body by the cut's, a layer beneath by the gap to keep from it)."""
    heights = np.linspace(cut.top, cut.bottom, cut.rows)
    angles = column_angles(cut)
    closed = cut.span >= 360.0
    out = np.zeros((cut.rows, cut.columns))
    for points, clearance in reach:
        env = envelope(points, axis, heights, angles)
        # a garment falls from its top ring: nothing it passed above narrows it below
        out = np.maximum(out, np.maximum.accumulate(env, axis=0) + clearance)
    cone = out[0][None, :] + (cut.top - heights)[:, None] * np.tan(np.radians(cut.flare))
    radius = np.maximum(cone, out)
    for _ in range(2):
        radius = np.maximum(_smooth_around(radius, closed), out)
    vertices = np.stack([axis[0] + radius * np.cos(angles), axis[1] + radius * np.sin(angles),
                         np.repeat(heights[:, None], cut.columns, axis=1)], axis=2).reshape(-1, 3)
    faces = grid_faces(cut.rows, cut.columns, closed)
    pinned = np.zeros(len(vertices), dtype=bool)
    pinned[: cut.pinned_rows * cut.columns] = True
    hem = np.arange((cut.rows - 1) * cut.columns, cut.rows * cut.columns)
    return Garment(vertices, faces, pinned, hem)


def grid_faces(rows: int, columns: int, closed: bool) -> np.ndarray:
    """Quads (row i, column j) -> (i+1, j) -> (i+1, j+1) -> (i, j+1): down, then round
    counter-clockwise, so their normals point out from the axis."""
    i, j = np.meshgrid(np.arange(rows - 1), np.arange(columns if closed else columns - 1), indexing="ij")
    i, j = i.ravel(), j.ravel()
    k = (j + 1) % columns
    return np.stack([i * columns + j, (i + 1) * columns + j, (i + 1) * columns + k, i * columns + k], axis=1)


def least_distance(points: np.ndarray, others: np.ndarray) -> float:
    """The least distance (m) between two point sets (brute force, a block at a time)."""
    return min(float(np.linalg.norm(block[:, None, :] - others[None, :, :], axis=2).min())
               for block in np.array_split(points, max(1, len(points) // 256)))
