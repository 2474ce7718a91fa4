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


def turned_since(rest_matrix: np.ndarray, matrix: np.ndarray, up: np.ndarray = UP) -> float:
    """The angle (radians) an object turned about ``up`` (3,) from its world matrix at rest
    (4, 4) to ``matrix`` (4, 4): the 2D Procrustes angle of the relative linear part across
    ``up`` (a scale or a lean leaves it alone)."""
    up = up / np.linalg.norm(up)
    relative = matrix[:3, :3] @ np.linalg.inv(rest_matrix[:3, :3])
    first = np.cross(up, [1.0, 0.0, 0.0] if abs(up[0]) < 0.9 else [0.0, 1.0, 0.0])
    first /= np.linalg.norm(first)
    second = np.cross(up, first)
    cos = first @ relative @ first + second @ relative @ second
    sin = second @ relative @ first - first @ relative @ second
    return float(np.arctan2(sin, cos))


def character_turn(source_rest: np.ndarray, source: np.ndarray, target_rest: np.ndarray, target: np.ndarray,
                   up: np.ndarray = UP) -> np.ndarray | None:
    """The turn (3, 3) about ``up`` that world details take at a frame where the source and the
    target characters' objects (their bodies' world matrices (4, 4) at rest and at the frame)
    turned at object level since the rest frame (root motion keyed on the armature object or a
    parent): the target's turn less the source's. None where neither object moved."""
    if np.array_equal(source_rest, source) and np.array_equal(target_rest, target):
        return None
    return axis_turn(up, turned_since(target_rest, target, up) - turned_since(source_rest, source, up))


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

