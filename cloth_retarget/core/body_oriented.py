"""Steps 2-3, the body-oriented cloth: the bound cloth carried along by its body's triangles.

``BO(p, t) = sum_j w_j (v0' + a (v1' - v0') + b (v2' - v0') + h n')`` with the corners of each
control triangle at frame ``t``. At the rest frame it gives the bound cloth back exactly.
"""

from __future__ import annotations

import numpy as np

from . import compiled
from .binding import Binding
from .mesh import triangle_frames

#: Cloth vertices per block: a block's gathered triangle frames (about 0.6 MB) stay in the CPU
#: cache; measured twice as fast as one pass at 30k vertices, and no slower at 2k.
BLOCK_ROWS = 1024


def body_oriented_cloth(binding: Binding, positions: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Cloth positions (N, 3) that keep the binding's relation to the body at ``positions`` (M, 3)."""
    kernels = compiled.load()
    if kernels is not None:
        return kernels.passes.body_oriented(np.ascontiguousarray(positions, dtype=np.float64),
                                            np.ascontiguousarray(triangles, dtype=np.int64),
                                            np.ascontiguousarray(binding.control_faces, dtype=np.int64),
                                            np.ascontiguousarray(binding.slots, dtype=np.int64),
                                            np.ascontiguousarray(binding.coefficients, dtype=np.float64))
    v0, e1, e2, normal = triangle_frames(positions, triangles[binding.control_faces])
    frames = np.stack([v0, e1, e2, normal], axis=1)  # (U, 4, 3): each control triangle once
    n, k = binding.slots.shape
    coefficients = binding.coefficients.reshape(n, 1, 4 * k)
    cloth = np.empty((n, 1, 3))
    for start in range(0, n, BLOCK_ROWS):
        rows = slice(start, start + BLOCK_ROWS)
        # take() gathers rows several times faster than fancy indexing, and a batched (1 x 4k) @
        # (4k x 3) product sums the slots two to three times faster than einsum
        gathered = frames.take(binding.slots[rows], axis=0).reshape(-1, 4 * k, 3)
        np.matmul(coefficients[rows], gathered, out=cloth[rows])
    return cloth[:, 0]
