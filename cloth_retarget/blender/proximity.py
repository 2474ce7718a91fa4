"""Nearest-point and segment queries on Blender's BVH trees, in the shapes the core expects."""

from __future__ import annotations

import itertools

import numpy as np
from mathutils.bvhtree import BVHTree

from ..core.binding import Candidates, pair_distances
from ..core.collision import BodySurface, NearestTriangles
from ..core.mesh import nearest_of_candidates
from ..core.topology import Topology
from . import kernels
from .mesh_io import MeshSample


class BVHNearestTriangles:
    """Nearest triangle of a body to world-space points (the core's NearestTriangles), exact on
    the body's own fan triangles (``topology.triangles``) in world space.

    The tree is built in C from those triangles at their world ``positions`` (M, 3) (Blender's
    tree of an evaluated object splits a bent quad along whichever diagonal suits its shape, not
    ours, and lies in object space, where a non-uniform scale moves the nearest point: its answers
    can be millimetres off). Each point is one Python call into it, which reports the nearest
    triangle; the nearest point on it and its barycentric weights are then computed again in
    double precision for all points at once.
    """

    def __init__(self, topology: Topology, positions: np.ndarray):
        self._tree = BVHTree.FromPolygons(positions.tolist(), topology.triangle_list, all_triangles=True)
        self._topology = topology
        self._positions = positions

    def nearest(self, points: np.ndarray, bounds: np.ndarray | None = None) -> np.ndarray:
        """The nearest triangle (N,) to each point (N, 3), searched within ``bounds`` (N,) where
        given (each must be at least the true distance: then the answer is the same, found about
        three times faster)."""
        find = self._tree.find_nearest
        listed = points.tolist()
        if bounds is None:
            hits = [find(p)[2] for p in listed]
        else:
            hits = [find(p, b)[2] for p, b in zip(listed, bounds.tolist())]
            if None in hits:  # a bound a rounding error too tight: search without it
                hits = [hit if hit is not None else find(p)[2] for hit, p in zip(hits, listed)]
        return np.fromiter(hits, np.int64, len(hits))

    def __call__(self, points: np.ndarray, hint: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        triangles = self._topology.triangles
        bounds = None
        if hint is not None:  # any point of the hinted triangle bounds the search: its centroid
            corners = triangles.take(hint, axis=0)
            centroid = sum(self._positions.take(corners[:, i], axis=0) for i in range(3)) / 3.0
            bounds = np.linalg.norm(centroid - points, axis=1) * (1 + 1e-6) + 1e-9
        triangle = self.nearest(points, bounds)
        weights = nearest_of_candidates(points, self._positions, triangles, triangle[:, None])[1]
        return triangle, np.maximum(weights, 0.0)  # on an edge, 1 - v - w can round to -1e-17

    def binding_candidates(self, points: np.ndarray, count: int, max_distance: float
                           ) -> tuple[Candidates, np.ndarray]:
        """Triangles among which are each point's (N, 3) ``count`` nearest within
        ``max_distance``, and ``in_reach`` (N,): which points have any triangle that close (the
        others get their nearest one, so every cloth vertex can be bound).

        Each point's search radius starts a little beyond its nearest triangle and doubles until
        ``count`` triangles lie within it (or it reaches ``max_distance``): every triangle nearer
        than those is within the radius, so the answer is exactly that of trying all triangles,
        from a few dozen BVH hits instead of every triangle within ``max_distance``.
        """
        edges = self._topology.edges
        step = float(np.mean(np.linalg.norm(self._positions[edges[:, 1]] - self._positions[edges[:, 0]],
                                            axis=1)))
        find, find_range = self._tree.find_nearest, self._tree.find_nearest_range
        listed = points.tolist()
        first = [find(point) for point in listed]  # one C call per point
        distance = np.array([hit[3] for hit in first])
        in_reach = distance <= max_distance
        found: list[list[int]] = [[hit[2]] for hit in first]
        radius = np.minimum(distance + step, max_distance)
        todo = np.flatnonzero(in_reach)
        done = [self._distances(points, np.flatnonzero(~in_reach), found)]  # out of reach: the nearest one
        while len(todo):
            for row, r in zip(todo.tolist(), radius[todo].tolist()):  # one C call per point
                found[row] = [hit[2] for hit in find_range(listed[row], r)] or found[row]
            rows, faces, distances = self._distances(points, todo, found)
            near = np.bincount(rows[distances <= radius[rows]], minlength=len(points))
            enough = np.zeros(len(points), dtype=bool)
            enough[todo] = (near[todo] >= count) | (radius[todo] >= max_distance)
            done.append(tuple(array[enough[rows]] for array in (rows, faces, distances)))
            todo = todo[~enough[todo]]
            radius[todo] = np.minimum(2.0 * radius[todo], max_distance)
        rows, faces, _ = (np.concatenate(arrays) for arrays in zip(*done))
        return Candidates(rows, faces), in_reach

    def _distances(self, points: np.ndarray, rows: np.ndarray, found: list[list[int]]
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The (point row, triangle) pairs of the triangles ``found`` for ``rows``, with distances."""
        listed = [found[row] for row in rows.tolist()]
        sizes = np.fromiter(map(len, listed), np.int64, len(listed))
        faces = np.fromiter(itertools.chain.from_iterable(listed), np.int64, int(sizes.sum()))
        pair_rows = np.repeat(rows, sizes)
        return pair_rows, faces, pair_distances(points, self._positions, self._topology.triangles, pair_rows,
                                                faces)


def nearest_query(topology: Topology, positions: np.ndarray) -> NearestTriangles:
    """The nearest-triangle query on a mesh of ``topology`` at one frame's ``positions`` (M, 3,
    world space): the compiled kernels' where numba loads (kernels.py), else Blender's BVH tree."""
    return kernels.compiled_query(topology, positions) or BVHNearestTriangles(topology, positions)


def body_surface(topology: Topology, sample: MeshSample, normals: np.ndarray | None = None) -> BodySurface:
    """A body of one frame (``sample``, with ``topology``) as the core's :class:`BodySurface`:
    its nearest-point query, and its vertex normals (M, 3) where given (Blender's, computed in C:
    :func:`~.mesh_io.world_normals`), else the core's."""
    return BodySurface(sample.world, topology.triangles, nearest_query(topology, sample.world), normals)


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
