"""Distances measured the slow, obvious way, every point against every triangle: the tests' own
oracle, independent of the product's queries and quality measures (no bpy)."""

from __future__ import annotations

import numpy as np


def fan_triangles(polygons: list[tuple[int, ...]]) -> np.ndarray:
    """Triangles (T, 3) fanning each polygon from its first corner."""
    return np.array([(polygon[0], polygon[i], polygon[i + 1]) for polygon in polygons
                     for i in range(1, len(polygon) - 1)])


def closest_on_triangles(points: np.ndarray, corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The closest point (P, T, 3) of each triangle (T, 3 corners, 3) to each point (P, 3), and its
    barycentric weights (P, T, 3): the projection onto the plane where it falls inside the
    triangle, else the closest point of the nearest of its three edges."""
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    normal = np.cross(b - a, c - a)
    area2 = np.einsum("ti,ti->t", normal, normal)
    offset = points[:, None, :] - a[None]
    projected = offset - np.einsum("pti,ti->pt", offset, normal)[..., None] * normal / area2[:, None]
    # barycentric weights of the projection: the sub-triangles' signed areas
    w1 = np.einsum("pti,ti->pt", np.cross(projected, (c - a)[None]), normal) / area2
    w2 = np.einsum("pti,ti->pt", np.cross((b - a)[None], projected), normal) / area2
    weights = np.stack([1 - w1 - w2, w1, w2], axis=-1)
    best = a[None] + projected
    inside = (weights >= 0).all(axis=-1)
    distance = np.where(inside, np.linalg.norm(best - points[:, None, :], axis=-1), np.inf)
    for i, j in ((0, 1), (1, 2), (2, 0)):
        start, edge = corners[:, i], corners[:, j] - corners[:, i]
        t = np.clip(np.einsum("pti,ti->pt", points[:, None, :] - start[None], edge)
                    / np.einsum("ti,ti->t", edge, edge), 0.0, 1.0)
        on_edge = start[None] + t[..., None] * edge[None]
        closer = np.linalg.norm(on_edge - points[:, None, :], axis=-1) < distance
        distance = np.where(closer, np.linalg.norm(on_edge - points[:, None, :], axis=-1), distance)
        best = np.where(closer[..., None], on_edge, best)
        edge_weights = np.zeros(weights.shape)
        edge_weights[..., i], edge_weights[..., j] = 1 - t, t
        weights = np.where(closer[..., None], edge_weights, weights)
    return best, weights


def vertex_normals(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Unit vertex normals (V, 3): the area-weighted normals of the triangles around each vertex
    (oriented as the triangles wind)."""
    a, b, c = (vertices[triangles[:, i]] for i in range(3))
    face = np.cross(b - a, c - a)
    normals = np.zeros_like(vertices)
    for i in range(3):
        np.add.at(normals, triangles[:, i], face)
    return normals / np.linalg.norm(normals, axis=1, keepdims=True)


def signed_distances(points: np.ndarray, vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Distance (P,) of each point to the surface (vertices (V, 3), triangles (T, 3)), negative
    behind it: on the side opposite its vertex normals interpolated at the nearest point."""
    closest, weights = closest_on_triangles(points, vertices[triangles])
    distance = np.linalg.norm(closest - points[:, None, :], axis=-1)
    nearest = np.argmin(distance, axis=1)
    rows = np.arange(len(points))
    normals = vertex_normals(vertices, triangles)[triangles[nearest]]
    normal = np.einsum("pc,pci->pi", weights[rows, nearest], normals)
    side = np.sign(np.einsum("pi,pi->p", points - closest[rows, nearest], normal))
    return np.where(side < 0, -1.0, 1.0) * distance[rows, nearest]


def inside_rate(points: np.ndarray, surfaces: np.ndarray, triangles: np.ndarray, tolerance: float = 1e-3
                ) -> float:
    """The share of (vertex, frame) pairs of ``points`` (F, N, 3) more than ``tolerance`` behind
    that frame's surface (``surfaces`` (F, V, 3) with ``triangles``): docs/method.md's penetration and
    layer penetration, measured by brute force."""
    inside = [np.count_nonzero(signed_distances(frame, surface, triangles) < -tolerance)
              for frame, surface in zip(points, surfaces)]
    return sum(inside) / points.shape[0] / points.shape[1]


def inside_by_parity(points: np.ndarray, vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Whether each point (P,) lies inside the closed surface (vertices (V, 3), triangles (T, 3)):
    a ray from it crosses the surface an odd number of times, whichever way the faces are wound."""
    direction = np.array([0.5773, 0.5774, 0.5774])  # off every axis: no ray along an edge of a grid
    a, b, c = (vertices[triangles[:, i]] for i in range(3))
    e1, e2 = b - a, c - a
    p = np.cross(direction, e2)
    det = np.einsum("ti,ti->t", e1, p)
    s = points[:, None, :] - a[None]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.einsum("pti,ti->pt", s, p) / det
        q = np.cross(s, e1[None])
        v = np.einsum("pti,i->pt", q, direction) / det
        t = np.einsum("pti,ti->pt", q, e2) / det
    crossing = (np.abs(det) > 1e-15) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
    return crossing.sum(axis=1) % 2 == 1
