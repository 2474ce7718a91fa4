"""A body's surface for the compiled queries: its triangles in a tree built once, refitted to
each frame's positions (the core's NearestTriangles, and the fused queries Proximity uses)."""

from __future__ import annotations

import numpy as np

from . import Kernels


class SurfaceTree:
    """The tree of a body's ``triangles`` (T, 3), built from any of its shapes ``positions``
    (M, 3) (the rest frame's): the topology's part, reused for every frame."""

    def __init__(self, kernels: Kernels, positions: np.ndarray, triangles: np.ndarray):
        self.kernels = kernels
        self.triangles = np.ascontiguousarray(triangles, dtype=np.int64)
        order, first, start, count = kernels.bvh.build(np.ascontiguousarray(positions, dtype=np.float64),
                                                       self.triangles)
        slot = np.empty_like(order)
        slot[order] = np.arange(len(order))
        self.nodes = (order, first, start, count, slot)

    def at(self, positions: np.ndarray) -> CompiledNearest:
        """The nearest-triangle query on the body at ``positions`` (M, 3): the tree refitted."""
        positions = np.ascontiguousarray(positions, dtype=np.float64)
        order, first, start, count, _ = self.nodes
        low, high, corners = np.empty((len(first), 3)), np.empty((len(first), 3)), np.empty((len(order), 9))
        self.kernels.bvh.refit(positions, self.triangles, order, first, start, count, low, high, corners)
        return CompiledNearest(self, positions, (*self.nodes, low, high, corners))


class CompiledNearest:
    """Exact nearest triangles of one frame's body (the core's NearestTriangles): the same answer
    as :class:`~..collision.BruteForceSurface`; ``sample`` and ``update`` are BodySurface.sample
    and Proximity.update in one call each."""

    def __init__(self, tree: SurfaceTree, positions: np.ndarray, nodes: tuple):
        self._bvh, self._triangles, self._positions, self._nodes = (tree.kernels.bvh,
                                                                    tree.triangles, positions, nodes)

    def _hint(self, points: np.ndarray, hint: np.ndarray | None) -> np.ndarray:
        if hint is None:
            return np.full(len(points), -1, dtype=np.int64)
        return np.ascontiguousarray(hint, dtype=np.int64)

    def __call__(self, points: np.ndarray, hint: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        points = np.ascontiguousarray(points, dtype=np.float64)
        return self._bvh.nearest(points, self._hint(points, hint), *self._nodes)

    def sample(self, points: np.ndarray, hint: np.ndarray | None, normals: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Nearest points (N, 3), normals (N, 3) from the vertex ``normals`` (M, 3), signed
        distances (N,), triangles (N,)."""
        points = np.ascontiguousarray(points, dtype=np.float64)
        return self._bvh.sample(points, self._hint(points, hint), self._positions, self._triangles,
                                np.ascontiguousarray(normals, dtype=np.float64), *self._nodes)

    def update(self, points: np.ndarray, threshold: np.ndarray | float, state: tuple, normals: np.ndarray
               ) -> tuple[np.ndarray, int]:
        """Proximity's ``state`` (reference, exact distance, nearest, normal, triangle), updated in
        place for ``points`` (N, 3): the distances (N,) (exact below ``threshold``, else lower
        bounds) and the queries made."""
        points = np.ascontiguousarray(points, dtype=np.float64)
        threshold = np.ascontiguousarray(np.broadcast_to(threshold, len(points)), dtype=np.float64)
        signed = np.empty(len(points))
        queries = self._bvh.update(points, threshold, *state, signed, self._positions, self._triangles,
                                   np.ascontiguousarray(normals, dtype=np.float64), *self._nodes)
        return signed, queries
