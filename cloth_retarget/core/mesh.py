"""Geometry shared by the steps: triangle frames, normals, edges, per-vertex local frames."""

from __future__ import annotations

import numpy as np

#: Guards a division by a length that may be zero (degenerate triangle or edge), in scene units.
TINY = 1e-12


def normalized(vectors: np.ndarray) -> np.ndarray:
    """Unit vectors along ``vectors`` (..., 3); zero vectors stay zero."""
    length = np.sqrt(np.einsum("...i,...i->...", vectors, vectors))
    return vectors / np.maximum(length, TINY)[..., None]


def triangle_frames(
    positions: np.ndarray, triangles: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Corner ``v0``, edges ``e1 = v1 - v0``, ``e2 = v2 - v0`` and unit normal of each triangle.

    positions (M, 3), triangles (T, 3) int -> four (T, 3) arrays.
    """
    v0 = positions.take(triangles[:, 0], axis=0)
    e1 = positions.take(triangles[:, 1], axis=0) - v0
    e2 = positions.take(triangles[:, 2], axis=0) - v0
    return v0, e1, e2, normalized(np.cross(e1, e2))


def vertex_normals(positions: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals (M, 3) of a triangle mesh."""
    v0 = positions[triangles[:, 0]]
    face_normals = np.cross(positions[triangles[:, 1]] - v0, positions[triangles[:, 2]] - v0)
    corners = triangles.ravel()
    count = len(positions)
    summed = np.stack(
        [np.bincount(corners, np.repeat(face_normals[:, axis], 3), count) for axis in range(3)],
        axis=1,
    )
    return normalized(summed)


def unique_edges(faces: np.ndarray) -> np.ndarray:
    """The undirected edges (E, 2) of a mesh of polygons with the same number of corners each
    (F, k): triangles, quads, ...; each edge once, lower index first, sorted."""
    pairs = np.stack([faces, np.roll(faces, -1, axis=1)], axis=-1).reshape(-1, 2)  # corner, next corner
    return np.unique(np.sort(pairs, axis=1), axis=0)


def edge_lengths(positions: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Length (E,) of each edge."""
    along = positions.take(edges[:, 1], axis=0) - positions.take(edges[:, 0], axis=0)
    return np.sqrt(np.einsum("ij,ij->i", along, along))


def tangent_neighbors(num_vertices: int, edges: np.ndarray) -> np.ndarray:
    """For each vertex, one fixed neighbour (N,) used to orient its tangent; -1 for isolated ones."""
    neighbor = np.full(num_vertices, -1, dtype=np.int64)
    # Later writes win, so each vertex ends with one of its neighbours: which one does not matter,
    # only that the same topology gives the same choice on source and target.
    neighbor[edges[::-1, 0]] = edges[::-1, 1]
    neighbor[edges[::-1, 1]] = edges[::-1, 0]
    return neighbor


def local_frames(
    positions: np.ndarray, triangles: np.ndarray, neighbor: np.ndarray
) -> np.ndarray:
    """Orthonormal frame (N, 3, 3) per vertex of a surface: rows tangent, bitangent, normal.

    The normal is the area-weighted vertex normal, the tangent points towards the vertex's fixed
    ``neighbor`` (projected onto the tangent plane). Same mesh topology gives corresponding frames
    on two differently shaped copies of a cloth.
    """
    normal = vertex_normals(positions, triangles)
    towards = positions[np.maximum(neighbor, 0)] - positions
    tangent = normalized(towards - np.einsum("ij,ij->i", towards, normal)[:, None] * normal)
    bitangent = np.cross(normal, tangent)
    return np.stack([tangent, bitangent, normal], axis=1)


def closest_points_on_triangles(
    points: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Closest point on triangles ``abc`` to ``points`` (all broadcastable to (..., 3)).

    Returns the closest points (..., 3) and their barycentric weights (..., 3) for ``a, b, c``.
    Ericson, Real-Time Collision Detection, 5.1.5, vectorised over the leading axes.
    """
    ab, ac = b - a, c - a
    ap, bp, cp = points - a, points - b, points - c
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v = np.where(denom != 0, vb / denom, 0.0)
        w = np.where(denom != 0, vc / denom, 0.0)
        # Ericson tests vertex A, B, edge AB, vertex C, edges AC, BC in that order and returns at the
        # first match: assigning in the reverse order, later assignments win the same way.
        on_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        t_ab = np.where(on_ab, d1 / np.where(on_ab, d1 - d3, 1.0), 0.0)
        on_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        t_ac = np.where(on_ac, d2 / np.where(on_ac, d2 - d6, 1.0), 0.0)
        on_bc = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
        t_bc = np.where(on_bc, (d4 - d3) / np.where(on_bc, (d4 - d3) + (d5 - d6), 1.0), 0.0)
    v = np.where(on_bc, 1.0 - t_bc, v)
    w = np.where(on_bc, t_bc, w)
    v = np.where(on_ac, 0.0, v)
    w = np.where(on_ac, t_ac, w)
    at_c = (d6 >= 0) & (d5 <= d6)
    v, w = np.where(at_c, 0.0, v), np.where(at_c, 1.0, w)
    v = np.where(on_ab, t_ab, v)
    w = np.where(on_ab, 0.0, w)
    at_b = (d3 >= 0) & (d4 <= d3)
    v, w = np.where(at_b, 1.0, v), np.where(at_b, 0.0, w)
    at_a = (d1 <= 0) & (d2 <= 0)
    v, w = np.where(at_a, 0.0, v), np.where(at_a, 0.0, w)
    closest = a + ab * v[..., None] + ac * w[..., None]
    return closest, np.stack([1.0 - v - w, v, w], axis=-1)


def _dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", x, y)


def vertex_triangles(triangles: np.ndarray, num_vertices: int) -> np.ndarray:
    """The triangles around each vertex (N, max valence), padded with -1."""
    corners = triangles.ravel()
    owner = np.repeat(np.arange(len(triangles)), 3)
    order = np.argsort(corners, kind="stable")
    corners, owner = corners[order], owner[order]
    degree = np.bincount(corners, minlength=num_vertices)
    table = np.full((num_vertices, max(int(degree.max(initial=0)), 1)), -1, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(degree)[:-1]])
    table[corners, np.arange(len(corners)) - starts[corners]] = owner
    return table


def ring_triangles(triangles: np.ndarray, edges: np.ndarray, num_vertices: int, rings: int) -> np.ndarray:
    """The triangles touching each vertex's ``rings``-ring neighbourhood (N, J), -1 padded.

    ``rings=0``: the vertex's own triangles; 1: also those of its neighbours; and so on. A
    vertex's surroundings: what a ray starting on the surface there meets first and must not
    count as piercing another part of the cloth.
    """
    links = np.concatenate([edges, edges[:, ::-1]])
    links = links[np.argsort(links[:, 0], kind="stable")]
    near = np.stack([np.arange(num_vertices)] * 2, axis=1)  # (vertex, vertex within the rings)
    for _ in range(rings):  # (a, b) and the link (b, c) give (a, c)
        starts = np.searchsorted(links[:, 0], near[:, 1], side="left")
        counts = np.searchsorted(links[:, 0], near[:, 1], side="right") - starts
        picks = np.repeat(starts - np.cumsum(counts) + counts, counts) + np.arange(counts.sum())
        grown = np.stack([np.repeat(near[:, 0], counts), links[picks, 1]], axis=1)
        near = np.unique(np.concatenate([near, grown]), axis=0)
    around = vertex_triangles(triangles, num_vertices)[near[:, 1]]
    owner = np.repeat(near[:, 0], around.shape[1])
    found = np.unique(np.stack([owner, around.ravel()], axis=1)[around.ravel() >= 0], axis=0)
    degree = np.bincount(found[:, 0], minlength=num_vertices)
    table = np.full((num_vertices, max(int(degree.max(initial=0)), 1)), -1, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(degree)[:-1]])
    table[found[:, 0], np.arange(len(found)) - starts[found[:, 0]]] = found[:, 1]
    return table


def nearest_of_candidates(points: np.ndarray, positions: np.ndarray, triangles: np.ndarray,
                          candidates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The nearest of each point's candidate triangles (N, C) (-1 padded): index (N,) and the
    barycentric weights (N, 3) of the nearest point on it."""
    valid = candidates >= 0
    corners = triangles.take(np.where(valid, candidates, 0), axis=0)
    closest, barycentric = closest_points_on_triangles(
        points[:, None, :], *(positions.take(corners[..., i], axis=0) for i in range(3))
    )
    distance = np.sum((closest - points[:, None, :]) ** 2, axis=2)
    distance[~valid] = np.inf
    best = np.argmin(distance, axis=1)
    rows = np.arange(len(points))
    return candidates[rows, best], barycentric[rows, best]


def to_world(local: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """Points (N, 3) in object space through the object's 4x4 world ``matrix``."""
    return local @ matrix[:3, :3].T + matrix[:3, 3]


def to_local(world: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """World points (N, 3) into the object space of the 4x4 world ``matrix``."""
    return (world - matrix[:3, 3]) @ np.linalg.inv(matrix[:3, :3]).T


def normals_to_world(normals: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """Object-space normals (N, 3) as unit world-space normals (the inverse transpose keeps them
    perpendicular to a non-uniformly scaled surface)."""
    return normalized(normals @ np.linalg.inv(matrix[:3, :3]))


def axis_turn(axis: np.ndarray, angle: float) -> np.ndarray:
    """The rotation (3, 3) by ``angle`` (radians) about the unit ``axis`` (3,) (Rodrigues)."""
    cross = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + np.sin(angle) * cross + (1.0 - np.cos(angle)) * cross @ cross
