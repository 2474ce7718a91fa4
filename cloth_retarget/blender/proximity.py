"""Nearest-point and segment queries on Blender's BVH trees, in the shapes the core expects."""

from __future__ import annotations

import bpy
import numpy as np
from mathutils.bvhtree import BVHTree

from ..core.mesh import closest_points_on_triangles, nearest_of_candidates, to_local
from ..core.topology import Topology


class BVHNearestTriangles:
    """Nearest triangle of an evaluated mesh to world-space points (the core's NearestTriangles).

    The tree is built in C from the evaluated object (object space). Each point is one Python
    call into it (about 4.4 us), which reports the nearest polygon; the nearest of that polygon's
    fan triangles is then picked for all points at once.
    """

    def __init__(self, obj: bpy.types.Object, depsgraph: bpy.types.Depsgraph, topology: Topology,
                 local_positions: np.ndarray, matrix: np.ndarray):
        self._tree = BVHTree.FromObject(obj, depsgraph)
        self._topology = topology
        self._local = local_positions
        self._matrix = matrix
        self._scale = float(np.min(np.linalg.norm(matrix[:3, :3], axis=0)))

    def polygons(self, local_points: np.ndarray, bounds: np.ndarray | None = None) -> np.ndarray:
        """The nearest polygon (N,) to each object-space point, searched within ``bounds`` (N,)
        where given (each must be at least the true distance: then the answer is the same,
        found about three times faster)."""
        find = self._tree.find_nearest
        points = local_points.tolist()
        if bounds is None:
            return np.array([find(p)[2] for p in points], dtype=np.int64)
        found = [find(p, b)[2] for p, b in zip(points, bounds.tolist())]
        if None in found:  # a bound a rounding error too tight: search without it
            found = [index if index is not None else find(p)[2] for index, p in zip(found, points)]
        return np.array(found, dtype=np.int64)

    def __call__(self, points: np.ndarray, hint: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        local = to_local(points, self._matrix)
        bounds = None
        if hint is not None:  # the hinted triangle is on the surface: its distance bounds the search
            corners = self._topology.triangles.take(hint, axis=0)
            closest, _ = closest_points_on_triangles(
                local, *(self._local.take(corners[:, i], axis=0) for i in range(3)))
            bounds = np.linalg.norm(closest - local, axis=1) * (1 + 1e-6) + 1e-9
        candidates = self._topology.polygon_triangles.take(self.polygons(local, bounds), axis=0)
        return nearest_of_candidates(local, self._local, self._topology.triangles, candidates)

    def range_candidates(self, points: np.ndarray, radius: float, limit: int
                         ) -> tuple[np.ndarray, np.ndarray]:
        """Triangles (N, C) of the up to ``limit`` polygons within ``radius`` of each point.

        Padded with -1. A point with none in reach gets its nearest polygon, so every cloth vertex
        can be bound; ``in_reach`` (N,) says which had some. ``radius`` is in world units
        (converted with the object's smallest scale).
        """
        local_radius = radius / max(self._scale, 1e-12)
        polygons = np.full((len(points), limit), -1, dtype=np.int64)
        in_reach = np.ones(len(points), dtype=bool)
        for i, point in enumerate(to_local(points, self._matrix).tolist()):  # one C call per point
            found = self._tree.find_nearest_range(point, local_radius)
            if found:
                found.sort(key=lambda hit: hit[3])
                nearest = [hit[2] for hit in found[:limit]]
                polygons[i, : len(nearest)] = nearest
            else:
                polygons[i, 0] = self._tree.find_nearest(point)[2]
                in_reach[i] = False
        widest = int((polygons >= 0).sum(axis=1).max(initial=1))
        return self._topology.triangles_of_polygons(polygons[:, :widest]), in_reach


class BVHFirstHits:
    """First hits of segments on a triangle mesh given as arrays (the core's FirstHits).

    ``triangles`` may be given as a list (converted once by the caller: building the tree
    from lists is what costs, not the tree); ``own`` caches, per vertex, the set of triangles
    its rays must not count (they depend on the topology only, so the cache can be shared
    by all frames).
    """

    def __init__(self, positions: np.ndarray, triangles: np.ndarray | list, min_length: float = 0.0,
                 own: dict[int, set[int]] | None = None):
        if isinstance(triangles, np.ndarray):
            triangles = triangles.tolist()
        self._tree = BVHTree.FromPolygons(positions.tolist(), triangles, all_triangles=True)
        self._min_length = min_length
        self._own = {} if own is None else own

    def __call__(self, origins: np.ndarray, vectors: np.ndarray, skip: np.ndarray) -> np.ndarray:
        fraction = np.ones(len(origins))
        length = np.linalg.norm(vectors, axis=1)
        cast = self._tree.ray_cast
        rows = np.flatnonzero(length > self._min_length)
        directions = vectors[rows] / length[rows, None]
        for row, origin, direction, reach in zip(rows.tolist(), origins[rows].tolist(),
                                                 directions.tolist(), length[rows].tolist()):
            hit = cast(origin, direction, reach)
            if hit[0] is None:
                continue
            # A ray from the cloth surface first meets the cloth's own triangles around its start:
            # step past those hits and look again.
            own = self._own.get(row)
            if own is None:
                own = self._own[row] = set(skip[row].tolist())
            travelled = 0.0
            for _ in range(4):
                if hit[0] is None:
                    break
                if hit[2] not in own:
                    fraction[row] = (travelled + hit[3]) / reach
                    break
                step = hit[3] + 1e-6
                travelled += step
                origin = [o + step * d for o, d in zip(origin, direction)]
                hit = cast(origin, direction, reach - travelled)
        return fraction
