"""Nearest-point and segment queries on Blender's BVH trees, in the shapes the core expects."""

from __future__ import annotations

import itertools

import bpy
import numpy as np
from mathutils.bvhtree import BVHTree

from ..core.binding import Candidates, pair_distances
from ..core.mesh import locate_on_triangles, nearest_of_candidates, to_local
from ..core.topology import Topology


class BVHNearestTriangles:
    """Nearest triangle of an evaluated mesh to world-space points (the core's NearestTriangles).

    The tree is built in C from the evaluated object (object space). Each point is one Python
    call into it (about 4.4 us), which reports the nearest point and its polygon; the fan
    triangle of that polygon the point lies on, and the point's barycentric weights on it, are
    then found for all points at once (measured: five times cheaper than the nearest point on
    each of the polygon's triangles, which is only computed where the tree's triangles of a
    bent quad are not ours).
    """

    def __init__(self, obj: bpy.types.Object, depsgraph: bpy.types.Depsgraph, topology: Topology,
                 local_positions: np.ndarray, matrix: np.ndarray):
        self._tree = BVHTree.FromObject(obj, depsgraph)
        self._topology = topology
        self._local = local_positions
        self._matrix = matrix
        self._scale = float(np.min(np.linalg.norm(matrix[:3, :3], axis=0)))

    def nearest(self, local_points: np.ndarray, bounds: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
        """The nearest point (N, 3) on the mesh to each object-space point and its polygon (N,),
        searched within ``bounds`` (N,) where given (each must be at least the true distance:
        then the answer is the same, found about three times faster)."""
        find = self._tree.find_nearest
        points = local_points.tolist()
        if bounds is None:
            hits = [find(p) for p in points]
        else:
            hits = [find(p, b) for p, b in zip(points, bounds.tolist())]
            if any(hit[2] is None for hit in hits):  # a bound a rounding error too tight: search without it
                hits = [hit if hit[2] is not None else find(p) for hit, p in zip(hits, points)]
        located = np.fromiter(itertools.chain.from_iterable(hit[0] for hit in hits), np.float64, 3 * len(hits))
        return located.reshape(-1, 3), np.fromiter((hit[2] for hit in hits), np.int64, len(hits))

    def __call__(self, points: np.ndarray, hint: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        local = to_local(points, self._matrix)
        bounds = None
        if hint is not None:  # any point of the hinted triangle bounds the search: its centroid
            corners = self._topology.triangles.take(hint, axis=0)
            centroid = sum(self._local.take(corners[:, i], axis=0) for i in range(3)) / 3.0
            bounds = np.linalg.norm(centroid - local, axis=1) * (1 + 1e-6) + 1e-9
        located, polygons = self.nearest(local, bounds)
        candidates = self._topology.polygon_triangles.take(polygons, axis=0)
        triangle, barycentric, on = locate_on_triangles(located, self._local, self._topology.triangles, candidates)
        off = np.flatnonzero(~on)
        if len(off):
            triangle[off], barycentric[off] = nearest_of_candidates(local[off], self._local, self._topology.triangles,
                                                                    candidates[off])
        return triangle, barycentric

    def binding_candidates(self, points: np.ndarray, count: int, max_distance: float
                           ) -> tuple[Candidates, np.ndarray]:
        """Triangles among which are each point's ``count`` nearest within ``max_distance``
        (world units, converted with the object's smallest scale), and ``in_reach`` (N,): which
        points have any triangle that close (the others get their nearest polygon's, so every
        cloth vertex can be bound).

        Each point's search radius starts a little beyond its nearest polygon and doubles until
        ``count`` triangles lie within it (or it reaches ``max_distance``): every triangle nearer
        than those is within the radius, so the answer is exactly that of trying all triangles,
        from a few dozen BVH hits instead of every polygon within ``max_distance``.
        """
        local = to_local(points, self._matrix)
        reach = max_distance / max(self._scale, 1e-12)
        edges = self._topology.edges
        step = float(np.mean(np.linalg.norm(self._local[edges[:, 1]] - self._local[edges[:, 0]], axis=1)))
        find, find_range = self._tree.find_nearest, self._tree.find_nearest_range
        listed = local.tolist()
        first = [find(point) for point in listed]  # one C call per point
        distance = np.array([hit[3] for hit in first])
        in_reach = distance <= reach
        found: list[list[int]] = [[hit[2]] for hit in first]
        radius = np.minimum(distance + step, reach)
        todo = np.flatnonzero(in_reach)
        done = [self._distances(local, np.flatnonzero(~in_reach), found)]  # out of reach: the nearest polygon's
        while len(todo):
            for row, r in zip(todo.tolist(), radius[todo].tolist()):  # one C call per point
                # the tree holds each triangle, and names a polygon once per triangle of it
                found[row] = list(dict.fromkeys(hit[2] for hit in find_range(listed[row], r))) or found[row]
            rows, faces, distances = self._distances(local, todo, found)
            near = np.bincount(rows[distances <= radius[rows]], minlength=len(points))
            enough = np.zeros(len(points), dtype=bool)
            enough[todo] = (near[todo] >= count) | (radius[todo] >= reach)
            done.append(tuple(array[enough[rows]] for array in (rows, faces, distances)))
            todo = todo[~enough[todo]]
            radius[todo] = np.minimum(2.0 * radius[todo], reach)
        # (the distances, in object space, are measured again in world space by the binding: in
        # single precision, the tree's space would break near-ties another way than the world's)
        rows, faces, _ = (np.concatenate(arrays) for arrays in zip(*done))
        return Candidates(rows, faces), in_reach

    def _distances(self, local: np.ndarray, rows: np.ndarray, found: list[list[int]]
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The (point row, triangle) pairs of the polygons ``found`` for ``rows``, with distances."""
        pair_rows, faces = self._pairs(rows, [found[row] for row in rows.tolist()])
        return pair_rows, faces, pair_distances(local, self._local, self._topology.triangles, pair_rows, faces)

    def _pairs(self, rows: np.ndarray, polygons: list[list[int]]) -> tuple[np.ndarray, np.ndarray]:
        """(point row, triangle) pairs (M,), (M,) of the ``polygons`` of each of ``rows``."""
        sizes = np.array([len(row) for row in polygons], dtype=np.int64)
        listed = np.fromiter((polygon for row in polygons for polygon in row), dtype=np.int64, count=int(sizes.sum()))
        table = self._topology.polygon_triangles.take(listed, axis=0)  # (M', width), -1 padded
        owner = np.repeat(np.repeat(rows, sizes), table.shape[1])
        faces = table.ravel()
        return owner[faces >= 0], faces[faces >= 0]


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
