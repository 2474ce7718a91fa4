"""Step 1, registration: bind each cloth vertex to its nearest body triangles (Singh & Kokkevis).

For a cloth vertex ``p`` and a control triangle ``v0 v1 v2`` with unit normal ``n`` the local
coordinates ``(a, b, h)`` satisfy ``p = v0 + a (v1 - v0) + b (v2 - v0) + h n`` exactly, and the
triangle's weight is inversely proportional to ``|h|``, the distance from ``p`` to its plane.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .mesh import closest_points_on_triangles, edge_lengths, triangle_frames, unique_edges
from .options import BindOptions

#: Bytes of the (points, triangles, 3) temporaries of a nearest search, all of them (about eight
#: at a time): bounds its memory whatever the number of points.
_CHUNK_BYTES = 64 * 2**20


@dataclass(frozen=True)
class Binding:
    """Cloth vertices bound to body triangles.

    ``control_faces`` (U,) are the body triangle indices used by any vertex, so a frame's triangle
    frames are computed once each; ``slots`` (N, k) index into them. ``coords`` (N, k, 3) hold
    ``(a, b, h)`` (``h`` in scene units), ``weights`` (N, k) sum to 1 per vertex (padding slots,
    where fewer than ``k`` triangles were in reach, have weight 0).
    """

    control_faces: np.ndarray
    slots: np.ndarray
    coords: np.ndarray
    weights: np.ndarray

    @cached_property
    def coefficients(self) -> np.ndarray:
        """(N, k, 4): ``w, w a, w b, w h`` per slot, the factors of ``v0, e1, e2, n`` in step 2."""
        return np.concatenate([self.weights[..., None], self.weights[..., None] * self.coords], axis=2)

    @property
    def faces(self) -> np.ndarray:
        """Body triangle index (N, k) of each control slot."""
        return self.control_faces[self.slots]

    @property
    def num_vertices(self) -> int:
        return len(self.slots)


@dataclass(frozen=True)
class Candidates:
    """Triangles that may be among the points' nearest, as pairs in any order: point ``rows``
    (M,) and triangle ``faces`` (M,), each pair once."""

    rows: np.ndarray
    faces: np.ndarray


def nearest_triangles(
    points: np.ndarray,
    positions: np.ndarray,
    triangles: np.ndarray,
    k: int,
    max_distance: float,
    candidates: Candidates | None = None,
) -> np.ndarray:
    """The ``k`` triangles nearest to each point within ``max_distance``, nearest first (equally
    near ones by index).

    points (N, 3); positions (M, 3) and triangles (T, 3) the body. ``candidates`` restricts the
    search (a BVH query gives them); without it every triangle is tried. Returns (N, k) triangle
    indices, -1 where fewer than ``k`` are in reach; a point with none in reach keeps its single
    nearest triangle, so every vertex is bound.
    """
    if candidates is None:
        return _nearest_triangles_exhaustive(points, positions, triangles, k, max_distance)
    rows, faces = candidates.rows, candidates.faces
    distance = pair_distances(points, positions, triangles, rows, faces)
    order = np.lexsort((faces, distance, rows))  # by point, then distance, then index
    rows, faces, distance = rows[order], faces[order], distance[order]
    rank = np.arange(len(rows)) - np.searchsorted(rows, rows)  # place among its point's pairs
    keep = rank < k
    picked = np.full((len(points), k), -1, dtype=np.int64)
    picked_distance = np.full((len(points), k), np.inf)
    picked[rows[keep], rank[keep]] = faces[keep]
    picked_distance[rows[keep], rank[keep]] = distance[keep]
    return _in_reach(picked, picked_distance, max_distance)


def pair_distances(points: np.ndarray, positions: np.ndarray, triangles: np.ndarray, rows: np.ndarray,
                   faces: np.ndarray) -> np.ndarray:
    """Distance (M,) from point ``rows[m]`` (points (N, 3)) to triangle ``faces[m]``; in blocks,
    so that the temporaries stay within ``_CHUNK_BYTES``."""
    distance = np.empty(len(rows))
    size = max(1, _CHUNK_BYTES // (8 * 3 * 8))
    for start in range(0, len(rows), size):
        block = slice(start, start + size)
        corners = triangles.take(faces[block], axis=0)
        near = points.take(rows[block], axis=0)
        closest, _ = closest_points_on_triangles(near,
                                                 *(positions.take(corners[:, i], axis=0) for i in range(3)))
        distance[block] = np.linalg.norm(closest - near, axis=1)
    return distance


def _nearest_triangles_exhaustive(
    points: np.ndarray, positions: np.ndarray, triangles: np.ndarray, k: int, max_distance: float
) -> np.ndarray:
    a, b, c = (positions[triangles[:, i]] for i in range(3))
    chunk = max(1, _CHUNK_BYTES // (len(triangles) * 8 * 3 * 8))
    result = []
    all_faces = np.arange(len(triangles))
    for start in range(0, len(points), chunk):
        block = points[start : start + chunk, None, :]
        closest, _ = closest_points_on_triangles(block, a, b, c)
        distance = np.linalg.norm(closest - block, axis=2)
        result.append(_pick_nearest(np.broadcast_to(all_faces, distance.shape), distance, k, max_distance))
    return np.concatenate(result) if result else np.empty((0, k), dtype=np.int64)


def _pick_nearest(faces: np.ndarray, distance: np.ndarray, k: int, max_distance: float) -> np.ndarray:
    k_avail = min(k, distance.shape[1])
    order = np.argsort(distance, axis=1, kind="stable")[:, :k_avail]
    picked = np.take_along_axis(faces, order, axis=1)
    picked_distance = np.take_along_axis(distance, order, axis=1)
    if k_avail < k:
        picked = np.pad(picked, ((0, 0), (0, k - k_avail)), constant_values=-1)
        picked_distance = np.pad(picked_distance, ((0, 0), (0, k - k_avail)), constant_values=np.inf)
    return _in_reach(picked, picked_distance, max_distance)


def _in_reach(picked: np.ndarray, distance: np.ndarray, max_distance: float) -> np.ndarray:
    """``picked`` (N, k) triangles, -1 where beyond ``max_distance`` but for each point's nearest."""
    out_of_reach = ~(distance <= max_distance)
    out_of_reach[:, 0] &= ~np.isfinite(distance[:, 0])  # always keep the nearest one
    return np.where(out_of_reach, -1, picked)


def local_coordinates(
    points: np.ndarray, positions: np.ndarray, triangles: np.ndarray, faces: np.ndarray
) -> np.ndarray:
    """``(a, b, h)`` (N, k, 3) of each point in the frame of each of its triangles ``faces`` (N, k)."""
    v0, e1, e2, normal = triangle_frames(positions, triangles[faces.ravel()])
    offset = np.repeat(points, faces.shape[1], axis=0) - v0
    h = np.einsum("ij,ij->i", offset, normal)
    in_plane = offset - h[:, None] * normal
    # Solve a e1 + b e2 = in_plane through the 2x2 Gram system (the triangle's own metric).
    g11 = np.einsum("ij,ij->i", e1, e1)
    g12 = np.einsum("ij,ij->i", e1, e2)
    g22 = np.einsum("ij,ij->i", e2, e2)
    r1 = np.einsum("ij,ij->i", e1, in_plane)
    r2 = np.einsum("ij,ij->i", e2, in_plane)
    det = g11 * g22 - g12 * g12
    det = np.where(np.abs(det) > 0, det, 1.0)  # degenerate triangle: a = b = 0, h carries it
    a = (g22 * r1 - g12 * r2) / det
    b = (g11 * r2 - g12 * r1) / det
    return np.stack([a, b, h], axis=1).reshape(*faces.shape, 3)


def plane_distance_weights(h: np.ndarray, valid: np.ndarray, floor: float) -> np.ndarray:
    """Weights (N, k) inversely proportional to ``max(|h|, floor)``, normalised per row.

    ``floor`` guards the zero distance: a vertex lying on a triangle's plane would otherwise give
    that triangle an infinite weight.
    """
    raw = np.where(valid, 1.0 / np.maximum(np.abs(h), floor), 0.0)
    return raw / raw.sum(axis=1, keepdims=True)


def default_plane_distance_floor(positions: np.ndarray, triangles: np.ndarray) -> float:
    """A tenth of the body's mean edge length: small against the cloth's offsets, scale-free."""
    return 0.1 * float(np.mean(edge_lengths(positions, unique_edges(triangles))))


def bind(
    points: np.ndarray,
    positions: np.ndarray,
    triangles: np.ndarray,
    options: BindOptions,
    candidates: Candidates | None = None,
    plane_distance_floor: float | None = None,
) -> Binding:
    """Bind cloth ``points`` (N, 3) to the body (``positions`` (M, 3), ``triangles`` (T, 3)).

    Both at the rest frame, in the same (world) space. See :func:`nearest_triangles` for the
    options' ``control_faces`` (k) and ``max_distance``, and ``candidates``;
    :func:`plane_distance_weights` for the floor.
    """
    if plane_distance_floor is None:
        plane_distance_floor = default_plane_distance_floor(positions, triangles)
    faces = nearest_triangles(points, positions, triangles, options.control_faces, options.max_distance,
                              candidates)
    valid = faces >= 0
    if not valid[:, 0].all():
        raise ValueError(f"{int((~valid[:, 0]).sum())} cloth vertices have no candidate triangle")
    faces = np.where(valid, faces, faces[:, :1])  # padding repeats the nearest, with weight 0
    coords = local_coordinates(points, positions, triangles, faces)
    weights = plane_distance_weights(coords[..., 2], valid, plane_distance_floor)
    return _binding(faces, coords, weights)


def bind_like(reference: Binding, points: np.ndarray, positions: np.ndarray, triangles: np.ndarray
              ) -> Binding:
    """Bind ``points`` (N, 3) to ``reference``'s control triangles, with its weights, on a body
    with the same mesh (another shape of it): corresponding cloth vertices then follow
    corresponding body parts, whichever triangles are nearest on each body. The local
    coordinates are this body's, so its rest frame is still reproduced exactly."""
    faces = reference.faces
    return _binding(faces, local_coordinates(points, positions, triangles, faces), reference.weights.copy())


def _binding(faces: np.ndarray, coords: np.ndarray, weights: np.ndarray) -> Binding:
    control_faces, slots = np.unique(faces, return_inverse=True)
    return Binding(control_faces, slots.reshape(faces.shape), coords, weights)
