"""Steps 4-5: the source's detail vectors, carried onto the body-oriented target cloth.

``d(p, t) = C_S(p, t) - BO_S(p, t)`` holds the wrinkles and swing the body does not explain.
The paper adds ``d`` as it is (``WORLD``), which holds only for a target that faces the way the
source does: a character turned about the vertical would swing sideways. So world details are
turned by the target's facing relative to the source's (:func:`facing_turn`, a turn about the up
direction only: gravity keeps its direction). ``LOCAL`` carries them in the rotating frame of
the body-oriented cloth, ``d' = R_T R_S^T d``, so a detail on a limb turns with the limb. Either
may be scaled by how much smaller or larger the target garment is around the vertex.
"""

from __future__ import annotations

import numpy as np

from .mesh import axis_turn, edge_lengths
from .options import DetailMode

#: The direction against gravity (world space): details turn about it, never away from it.
UP = np.array([0.0, 0.0, 1.0])


def detail_vectors(source_cloth: np.ndarray, body_oriented_source: np.ndarray) -> np.ndarray:
    """Detail vectors (N, 3): the source cloth relative to its body-oriented approximation."""
    return source_cloth - body_oriented_source


def transfer_details(
    details: np.ndarray,
    mode: DetailMode,
    source_frames: np.ndarray | None = None,
    target_frames: np.ndarray | None = None,
    scale: np.ndarray | None = None,
    turn: np.ndarray | None = None,
) -> np.ndarray:
    """Detail vectors (N, 3) for the target.

    ``source_frames``/``target_frames`` (N, 3, 3), rows tangent, bitangent, normal (see
    :func:`~.mesh.local_frames`), are needed in ``LOCAL`` mode; ``turn`` (3, 3), the target's
    facing relative to the source's (:func:`facing_turn`), turns ``WORLD`` details; ``scale`` (N,)
    multiplies.
    """
    if mode is DetailMode.LOCAL:
        local = np.einsum("nij,nj->ni", source_frames, details)
        details = np.einsum("nji,nj->ni", target_frames, local)
    elif mode is not DetailMode.WORLD:
        raise ValueError(f"unknown detail mode {mode!r}")
    elif turn is not None:
        details = details @ turn.T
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


def facing_turn(source_rest: np.ndarray, target_rest: np.ndarray, up: np.ndarray = UP) -> np.ndarray:
    """The turn (3, 3) about ``up`` (3,) that best takes the source garment at rest (N, 3) onto
    the target garment at rest (N, 3), vertex by vertex, each about its own centre (least
    squares across ``up``; a larger or smaller garment turns the same): which way the target
    character faces relative to the source. The identity for garments that face alike."""
    up = up / np.linalg.norm(up)
    source = source_rest - source_rest.mean(axis=0)
    target = target_rest - target_rest.mean(axis=0)
    source_across = source - np.outer(source @ up, up)
    target_across = target - np.outer(target @ up, up)
    # the 2D Procrustes angle: atan2 of the summed cross (about up) and dot products
    angle = np.arctan2(float(np.sum(np.cross(source_across, target_across) @ up)),
                       float(np.sum(source_across * target_across)))
    return axis_turn(up, angle)

