"""Restoring edge lengths: keeps the retargeted cloth from stretching like rubber.

Position-based projection (Jacobi): every edge moves its two ends half of its length error
towards its wanted length, and each vertex takes the mean of its edges' moves. A few passes per
frame, on that frame alone (no dynamics, no velocities: a frame can be recomputed by itself).
The wanted length of an edge is the source cloth's at that frame, scaled to the target garment:
the target stretches where and as much as the source does, no more.
"""

from __future__ import annotations

import numpy as np


#: Over-relaxation of the Jacobi passes: converges about twice as fast as 1.0, stable below 2.
RELAXATION = 1.8


class EdgeLengths:
    """Projection of a cloth with ``edges`` (E, 2) onto given edge lengths (E,)."""

    def __init__(self, edges: np.ndarray, num_vertices: int):
        self.edges = edges
        self.num_vertices = num_vertices
        self._degree = np.maximum(np.bincount(edges.ravel(), minlength=num_vertices), 1)

    def project(self, points: np.ndarray, lengths: np.ndarray, passes: int,
                fixed: np.ndarray | None = None) -> np.ndarray:
        """``passes`` Jacobi passes moving ``points`` (N, 3) towards edge ``lengths`` (E,);
        ``fixed`` (N,) bool vertices stay put."""
        i, j = self.edges[:, 0], self.edges[:, 1]
        for _ in range(passes):
            along = points[j] - points[i]
            length = np.sqrt(np.einsum("ij,ij->i", along, along))
            half_error = 0.5 * (length - lengths) / np.maximum(length, 1e-12)
            move = along * half_error[:, None]  # i moves +move, j moves -move
            total = np.stack(
                [np.bincount(i, move[:, axis], self.num_vertices)
                 - np.bincount(j, move[:, axis], self.num_vertices) for axis in range(3)],
                axis=1,
            )
            step = (RELAXATION / self._degree)[:, None] * total
            if fixed is not None:
                step[fixed] = 0.0
            points = points + step
        return points


def neighbor_mean(values: np.ndarray, edges: np.ndarray, degree: np.ndarray) -> np.ndarray:
    """Mean (N, 3) of each vertex's neighbours' ``values`` (N, 3) over the mesh ``edges``."""
    i, j = edges[:, 0], edges[:, 1]
    count = len(values)
    summed = np.stack(
        [np.bincount(i, values[j, axis], count) + np.bincount(j, values[i, axis], count)
         for axis in range(3)],
        axis=1,
    )
    return summed / np.maximum(degree, 1)[:, None]
