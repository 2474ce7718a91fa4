"""Steps 4-5: the source's detail vectors, carried onto the body-oriented target cloth.

``d(p, t) = C_S(p, t) - BO_S(p, t)`` holds the wrinkles and swing the body does not explain.
The paper adds ``d`` as it is (``WORLD``). ``LOCAL`` carries it in the rotating frame of the
body-oriented cloth, ``d' = R_T R_S^T d``, so a detail on a limb turns with the limb, and the
detail may be scaled by how much smaller or larger the target garment is around the vertex.
"""

from __future__ import annotations

import numpy as np

from .mesh import edge_lengths
from .options import DetailMode


def detail_vectors(source_cloth: np.ndarray, body_oriented_source: np.ndarray) -> np.ndarray:
    """Detail vectors (N, 3): the source cloth relative to its body-oriented approximation."""
    return source_cloth - body_oriented_source


def transfer_details(
    details: np.ndarray,
    mode: DetailMode,
    source_frames: np.ndarray | None = None,
    target_frames: np.ndarray | None = None,
    scale: np.ndarray | None = None,
) -> np.ndarray:
    """Detail vectors (N, 3) for the target.

    ``source_frames``/``target_frames`` (N, 3, 3), rows tangent, bitangent, normal (see
    :func:`~.mesh.local_frames`), are needed in ``LOCAL`` mode; ``scale`` (N,) multiplies.
    """
    if mode is DetailMode.LOCAL:
        local = np.einsum("nij,nj->ni", source_frames, details)
        details = np.einsum("nji,nj->ni", target_frames, local)
    elif mode is not DetailMode.WORLD:
        raise ValueError(f"unknown detail mode {mode!r}")
    if scale is not None:
        details = details * scale[:, None]
    return details


def size_ratio(source_rest: np.ndarray, target_rest: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Per-vertex size ratio (N,) of the target garment to the source one at rest.

    The mean ratio of the rest lengths of the edges around each vertex: a child's skirt is
    smaller than a woman's, so is its swing.
    """
    ratio = edge_lengths(target_rest, edges) / np.maximum(edge_lengths(source_rest, edges), 1e-12)
    count = len(source_rest)
    total = np.bincount(edges.ravel(), np.repeat(ratio, 2), count)
    degree = np.bincount(edges.ravel(), minlength=count)
    return np.where(degree > 0, total / np.maximum(degree, 1), 1.0)
