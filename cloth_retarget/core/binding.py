"""Step 1, registration: bind each cloth vertex to its nearest body triangles (Singh & Kokkevis).

For a cloth vertex ``p`` and a control triangle ``v0 v1 v2`` with unit normal ``n`` the local
coordinates ``(a, b, h)`` satisfy ``p = v0 + a (v1 - v0) + b (v2 - v0) + h n`` exactly, and the
triangle's weight is inversely proportional to ``|h|``, the distance from ``p`` to its plane.

Beyond the paper, a vertex's control triangles are the nearest of the body region of its nearest
triangle: those reached from it through triangles sharing a corner, each no farther from the vertex
than the one reached (a triangle's distance through the region is the farthest on the best such
path). A sleeve's vertex between a lowered arm and the torso is then bound to the arm alone: the
torso's triangles across the gap are reached only round the armpit, through farther ones.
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
    """The ``k`` triangles nearest to each point within ``max_distance`` through the body region of
    its nearest triangle (:func:`region_distances`; across a gap between two body parts the other
    part is not in reach), nearest first (equally near ones by index).

    points (N, 3); positions (M, 3) and triangles (T, 3) the body. ``candidates`` restricts the
    search (a BVH query gives them; the region is then searched among them); without it every
    triangle is tried. Returns (N, k) triangle indices, -1 where fewer than ``k`` are in reach; a
    point with none in reach keeps its single nearest triangle, so every vertex is bound.
    """
    if candidates is None:
        rows, faces, distance = _pairs_in_reach(points, positions, triangles, max_distance)
    else:
        rows, faces = candidates.rows, candidates.faces
        distance = pair_distances(points, positions, triangles, rows, faces)
    through = region_distances(rows, faces, distance, corner_neighbours(triangles))
    order = np.lexsort((faces, distance, through, rows))  # by point, then through its region, then index
    rows, faces, through = rows[order], faces[order], through[order]
    rank = np.arange(len(rows)) - np.searchsorted(rows, rows)  # place among its point's pairs
    keep = (rank < k) & np.isfinite(through)
    picked = np.full((len(points), k), -1, dtype=np.int64)
    picked_distance = np.full((len(points), k), np.inf)
    picked[rows[keep], rank[keep]] = faces[keep]
    picked_distance[rows[keep], rank[keep]] = through[keep]
    return _in_reach(picked, picked_distance, max_distance)


def corner_neighbours(triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The triangles sharing a corner with each triangle (itself among them), as CSR arrays:
    triangle ``t``'s are ``neighbours[starts[t]:starts[t + 1]]``. Returns (starts, neighbours)."""
    count = len(triangles)
    owner = np.repeat(np.arange(count), 3)
    by_vertex = np.argsort(triangles.ravel(), kind="stable")
    vertex_of = triangles.ravel()[by_vertex]
    first = np.searchsorted(vertex_of, np.arange(triangles.max() + 2 if count else 1))
    # each (triangle, corner) pair: the triangles round that corner
    corner = triangles.ravel()
    sizes = first[corner + 1] - first[corner]
    at = np.repeat(first[corner], sizes) + np.arange(sizes.sum()) - np.repeat(np.cumsum(sizes) - sizes, sizes)
    pairs = np.unique(np.stack([np.repeat(owner, sizes), owner[by_vertex][at]], axis=1), axis=0)
    starts = np.searchsorted(pairs[:, 0], np.arange(count + 1))
    return starts, pairs[:, 1]


def region_distances(rows: np.ndarray, faces: np.ndarray, distance: np.ndarray,
                     neighbours: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """Each pair's distance (M,) through the body region of its point's nearest triangle: the least,
    over paths from that triangle through the point's other pairs' triangles, each sharing a corner
    with the next (``neighbours``: :func:`corner_neighbours`), of the farthest triangle on the path
    (inf where none reaches it). Point ``rows`` (M,), triangle ``faces`` (M,), their ``distance``."""
    if not len(rows):
        return np.empty(0)
    count = len(neighbours[0]) - 1
    key = rows.astype(np.int64) * count + faces
    order = np.argsort(key)
    sorted_key = key[order]
    starts, around = neighbours
    sizes = starts[faces + 1] - starts[faces]
    source = np.repeat(np.arange(len(rows)), sizes)
    offsets = np.arange(sizes.sum()) - np.repeat(np.cumsum(sizes) - sizes, sizes)
    wanted = rows[source].astype(np.int64) * count + around[np.repeat(starts[faces], sizes) + offsets]
    at = np.minimum(np.searchsorted(sorted_key, wanted), len(key) - 1)
    linked = sorted_key[at] == wanted
    source, target = source[linked], order[at[linked]]  # (source, target): both pairs of one point
    by_source = np.argsort(source, kind="stable")
    source, target = source[by_source], target[by_source]
    heads = np.flatnonzero(np.r_[True, source[1:] != source[:-1]]) if len(source) else np.empty(0, int)
    nearest = np.lexsort((faces, distance, rows))
    is_first = np.r_[True, rows[nearest][1:] != rows[nearest][:-1]]
    through = np.full(len(rows), np.inf)
    through[nearest[is_first]] = distance[nearest[is_first]]
    while len(source):  # relax until no pair is reached more cheaply (a path grows a step a pass)
        reached = np.minimum.reduceat(through[target], heads) if len(heads) else np.empty(0)
        better = np.maximum(distance[source[heads]], reached)
        improved = better < through[source[heads]]
        if not improved.any():
            break
        through[source[heads][improved]] = better[improved]
    return through


def _pairs_in_reach(points: np.ndarray, positions: np.ndarray, triangles: np.ndarray, max_distance: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every (point, triangle) pair within ``max_distance``, and each point's nearest triangle
    where none is: rows, faces and distances, by trying every triangle."""
    a, b, c = (positions[triangles[:, i]] for i in range(3))
    chunk = max(1, _CHUNK_BYTES // (max(len(triangles), 1) * 8 * 3 * 8))
    rows, faces, distances = [], [], []
    for start in range(0, len(points), chunk):
        block = points[start : start + chunk, None, :]
        closest, _ = closest_points_on_triangles(block, a, b, c)
        distance = np.linalg.norm(closest - block, axis=2)
        near = distance <= max_distance
        near[np.arange(len(distance)), distance.argmin(axis=1)] = True  # the nearest, in reach or not
        row, face = np.nonzero(near)
        rows.append(row + start)
        faces.append(face)
        distances.append(distance[row, face])
    if not rows:
        return np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0)
    return np.concatenate(rows), np.concatenate(faces), np.concatenate(distances)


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
