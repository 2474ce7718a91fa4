"""Restoring edge lengths: keeps the retargeted cloth from stretching like rubber.

Position-based projection (Jacobi): every edge moves its two ends half of its length error
towards its wanted length, and each vertex takes the mean of its edges' moves. A few passes per
frame, on that frame alone (no dynamics, no velocities: a frame can be recomputed by itself).
The wanted length of an edge is the source cloth's at that frame, scaled to the target garment:
the target stretches where and as much as the source does, no more.

The passes are accelerated with Chebyshev's semi-iterative method (Wang 2015, "A Chebyshev
semi-iterative approach for accelerating projective and position-based dynamics"): each pass
moves on from the one before last by a growing factor of what the plain pass would do. Measured
on the demo's four garment x target cases: 20 accelerated passes leave 8-11 % less stretch than
50 plain ones, at the same distance to re-simulation.
"""

from __future__ import annotations

import numpy as np

from . import compiled

#: Over-relaxation of the Jacobi passes: converges about twice as fast as 1.0, stable below 2.
RELAXATION = 1.8
#: The Chebyshev method's estimate of the passes' spectral radius (measured best of 0.9-0.995).
SPECTRAL_RADIUS = 0.98


class EdgeLengths:
    """Projection of a cloth with ``edges`` (E, 2) onto given edge lengths (E,); ``fixed`` (N,)
    bool vertices stay put."""

    def __init__(self, edges: np.ndarray, num_vertices: int, fixed: np.ndarray | None = None):
        self._i, self._j = edges[:, 0], edges[:, 1]
        # one bincount gathers every edge's move into both its ends, all three axes at once
        self._slots = np.concatenate([3 * self._i[:, None] + np.arange(3),
                                      3 * self._j[:, None] + np.arange(3)]).ravel()
        degree = np.maximum(np.bincount(edges.ravel(), minlength=num_vertices), 1)
        gain = RELAXATION / degree
        self._gain = (np.where(fixed, 0.0, gain) if fixed is not None else gain)[:, None]
        self._size = 3 * num_vertices
        self._kernels = compiled.load()
        if self._kernels is not None:
            self._edges = tuple(np.ascontiguousarray(end, dtype=np.int64) for end in (self._i, self._j))
            self._vertex_gain = np.ascontiguousarray(self._gain[:, 0])

    def project(self, points: np.ndarray, lengths: np.ndarray, passes: int = 1) -> np.ndarray:
        """``passes`` Jacobi passes moving ``points`` (N, 3) towards edge ``lengths`` (E,)."""
        if self._kernels is not None:
            return self._kernels.passes.project(*self._compiled_arguments(points, lengths), passes)
        i, j = self._i, self._j
        for _ in range(passes):
            along = points.take(j, axis=0) - points.take(i, axis=0)  # take: 4x faster than [j]
            length = np.sqrt(np.einsum("ij,ij->i", along, along))
            move = along * (0.5 * (length - lengths) / np.maximum(length, 1e-12))[:, None]
            total = np.bincount(self._slots, np.concatenate([move, -move]).ravel(), self._size)
            points = points + self._gain * total.reshape(-1, 3)  # i moves +move, j moves -move
        return points

    def project_accelerated(self, points: np.ndarray, lengths: np.ndarray, passes: int) -> np.ndarray:
        """``passes`` Chebyshev-accelerated passes (see the module's notes) from ``points`` (N, 3)."""
        if self._kernels is not None:
            return self._kernels.passes.project_accelerated(*self._compiled_arguments(points, lengths),
                                                            passes, SPECTRAL_RADIUS)
        before, weight = points, 1.0
        for done in range(1, passes + 1):
            if done == 2:
                weight = 2.0 / (2.0 - SPECTRAL_RADIUS**2)
            elif done > 2:
                weight = 4.0 / (4.0 - SPECTRAL_RADIUS**2 * weight)
            before, points = points, before + weight * (self.project(points, lengths) - before)
        return points

    def _compiled_arguments(self, points: np.ndarray, lengths: np.ndarray) -> tuple:
        return (np.ascontiguousarray(points, dtype=np.float64), *self._edges,
                np.ascontiguousarray(lengths, dtype=np.float64), self._vertex_gain)


class NeighborMean:
    """Mean (N, C) of each vertex's neighbours' values (N, C) over the mesh ``edges`` (E, 2):
    one gather and one bincount for all columns (a pass of Laplacian smoothing is
    ``0.5 * (values + mean(values))``)."""

    def __init__(self, edges: np.ndarray, num_vertices: int):
        self._gather = np.concatenate([edges[:, 1], edges[:, 0]])  # each edge feeds both its ends
        self._scatter = np.concatenate([edges[:, 0], edges[:, 1]])
        degree = np.bincount(edges.ravel(), minlength=num_vertices)
        self._inverse_degree = (1.0 / np.maximum(degree, 1))[:, None]
        self._count = num_vertices
        self._slots: dict[int, np.ndarray] = {}
        self._kernels = compiled.load()
        if self._kernels is not None:  # each vertex's neighbours in a row, in the order bincount adds them
            order = np.argsort(self._scatter, kind="stable")
            offsets = np.concatenate([[0], np.cumsum(np.bincount(self._scatter, minlength=num_vertices))])
            self._compiled = (offsets.astype(np.int64),
                              np.ascontiguousarray(self._gather[order], dtype=np.int64),
                              np.ascontiguousarray(self._inverse_degree[:, 0]))

    def __call__(self, values: np.ndarray) -> np.ndarray:
        if self._kernels is not None:
            return self._kernels.passes.neighbor_mean(np.ascontiguousarray(values, dtype=np.float64),
                                                      *self._compiled)
        columns = values.shape[1]
        slots = self._slots.get(columns)
        if slots is None:
            slots = self._slots[columns] = (self._scatter[:, None] * columns + np.arange(columns)).ravel()
        summed = np.bincount(slots, values.take(self._gather, axis=0).ravel(), self._count * columns)
        return summed.reshape(self._count, columns) * self._inverse_degree

    def smooth(self, values: np.ndarray, passes: int, kept: np.ndarray | None = None) -> np.ndarray:
        """``passes`` means of ``values`` (N, C) in turn, the vertices ``kept`` (N,) bool put back
        to their ``values`` after each."""
        if self._kernels is not None:
            kept = np.zeros(self._count,
                            dtype=bool) if kept is None else np.ascontiguousarray(kept, dtype=bool)
            return self._kernels.passes.smooth(np.ascontiguousarray(values, dtype=np.float64), passes,
                                               *self._compiled, kept)
        smoothed = values
        for _ in range(passes):
            smoothed = self(smoothed)
            if kept is not None:
                smoothed[kept] = values[kept]
        return smoothed
