"""Nearest-point and segment queries on Blender's BVH trees, in the shapes the core expects."""

from __future__ import annotations

import bpy
import numpy as np
from mathutils.bvhtree import BVHTree

from ..core.mesh import closest_points_on_triangles
from .mesh_io import Topology, to_local


class BVHNearestTriangles:
    """Nearest triangle of an evaluated mesh to world-space points (the core's NearestTriangles).

    The tree is built in C from the evaluated object (object space); the query runs per point
    in C and then, vectorised, picks the nearest of the reported polygon's fan triangles.
    """

    def __init__(self, obj: bpy.types.Object, depsgraph: bpy.types.Depsgraph, topology: Topology,
                 local_positions: np.ndarray, matrix: np.ndarray):
        self._tree = BVHTree.FromObject(obj, depsgraph)
        self._topology = topology
        self._local = local_positions
        self._matrix = matrix

    def polygons(self, local_points: np.ndarray) -> np.ndarray:
        """The nearest polygon (N,) to each object-space point."""
        find = self._tree.find_nearest
        return np.fromiter((find(p)[2] for p in local_points.tolist()), dtype=np.int64,
                           count=len(local_points))

    def __call__(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        local = to_local(points, self._matrix)
        candidates = self._topology.polygon_triangles[self.polygons(local)]
        return nearest_of_candidates(local, self._local, self._topology.triangles, candidates)

    def range_candidates(self, points: np.ndarray, radius: float, limit: int
                         ) -> tuple[np.ndarray, np.ndarray]:
        """Triangles (N, C) of the up to ``limit`` polygons within ``radius`` of each point.

        Padded with -1. A point with none in reach gets its nearest polygon, so every cloth vertex
        can be bound; ``in_reach`` (N,) says which had some. ``radius`` is in world units
        (converted with the object's smallest scale).
        """
        local = to_local(points, self._matrix)
        scale = float(np.min(np.linalg.norm(self._matrix[:3, :3], axis=0)))
        local_radius = radius / max(scale, 1e-12)
        rows = []
        in_reach = np.ones(len(local), dtype=bool)
        for i, point in enumerate(local.tolist()):
            found = self._tree.find_nearest_range(point, local_radius)
            if found:
                found.sort(key=lambda hit: hit[3])
                rows.append([hit[2] for hit in found[:limit]])
            else:
                rows.append([self._tree.find_nearest(point)[2]])
                in_reach[i] = False
        width = max(len(row) for row in rows)
        polygons = np.full((len(rows), width), -1, dtype=np.int64)
        for i, row in enumerate(rows):
            polygons[i, : len(row)] = row
        triangles = self._topology.polygon_triangles[np.maximum(polygons, 0)]
        triangles[polygons < 0] = -1
        return triangles.reshape(len(rows), -1), in_reach


def nearest_of_candidates(points: np.ndarray, positions: np.ndarray, triangles: np.ndarray,
                          candidates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The nearest of each point's candidate triangles (N, C) (-1 padded): index and barycentrics."""
    valid = candidates >= 0
    corners = triangles[np.where(valid, candidates, 0)]
    closest, barycentric = closest_points_on_triangles(
        points[:, None, :], positions[corners[..., 0]], positions[corners[..., 1]],
        positions[corners[..., 2]],
    )
    distance = np.sum((closest - points[:, None, :]) ** 2, axis=2)
    distance[~valid] = np.inf
    best = np.argmin(distance, axis=1)
    rows = np.arange(len(points))
    return candidates[rows, best], barycentric[rows, best]


class BVHFirstHits:
    """First hits of segments on a triangle mesh given as arrays (the core's FirstHits)."""

    def __init__(self, positions: np.ndarray, triangles: np.ndarray, min_length: float = 0.0):
        self._tree = BVHTree.FromPolygons(positions.tolist(), triangles.tolist(), all_triangles=True)
        self._min_length = min_length

    def __call__(self, origins: np.ndarray, vectors: np.ndarray, skip: np.ndarray) -> np.ndarray:
        fraction = np.ones(len(origins))
        length = np.linalg.norm(vectors, axis=1)
        cast = self._tree.ray_cast
        for i in np.flatnonzero(length > self._min_length).tolist():
            own = set(skip[i].tolist())
            direction = vectors[i] / length[i]
            travelled = 0.0
            origin = origins[i]
            # A ray from the cloth surface first meets the cloth's own triangles at the start:
            # step past those hits and look again.
            for _ in range(4):
                hit = cast(origin.tolist(), direction.tolist(), length[i] - travelled)
                if hit[0] is None:
                    break
                if hit[2] not in own:
                    fraction[i] = (travelled + hit[3]) / length[i]
                    break
                step = hit[3] + 1e-6
                travelled += step
                origin = origin + step * direction
        return fraction
