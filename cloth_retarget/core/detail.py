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

from dataclasses import dataclass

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


#: Refits of a body's turn (:class:`BodyFacing`), each weighing its vertices down by how far they
#: strayed from the last fit: limbs that swing without turning the body then count for little.
TURN_REFITS = 2


def across(up: np.ndarray) -> np.ndarray:
    """Two unit directions (2, 3) across the unit ``up`` (3,), counter-clockwise seen from above."""
    first = np.cross(up, [1.0, 0.0, 0.0] if abs(up[0]) < 0.9 else [0.0, 1.0, 0.0])
    first /= np.linalg.norm(first)
    return np.array([first, np.cross(up, first)])


@dataclass(frozen=True)
class BodyFacing:
    """A body at rest, to tell from its vertices alone how far it turned about ``up`` at a frame:
    a turn keyed on its armature object, on a parent or on a bone (root motion) is all one to it.

    The turn is the 2D Procrustes angle across ``up`` of the body's vertices at the frame against
    their rest positions, each set about its weighted centre, each vertex weighing its share of
    the body's surface (not as densely as the body is modelled: a finely modelled face or hand
    would outweigh the hips); refitted :data:`TURN_REFITS` times, each vertex weighed down by how
    far it strays from the fitted turn (Cauchy's weights). A rigid turn gives its angle exactly,
    wherever the body stands; arms and legs swinging without a turn count for little.
    """

    areas: np.ndarray  #: (M,) each vertex's share of the body's surface at rest
    directions: np.ndarray  #: (2, 3) across up (:func:`across`)
    rest: np.ndarray  #: (2, M) the vertices at rest along each of them

    @classmethod
    def of(cls, rest: np.ndarray, triangles: np.ndarray, up: np.ndarray = UP) -> BodyFacing:
        """The body (M, 3) at rest, with its ``triangles`` (T, 3)."""
        a, b, c = (rest[triangles[:, i]] for i in range(3))
        area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
        areas = np.bincount(triangles.ravel(), np.repeat(area / 3.0, 3), len(rest))
        directions = across(up / np.linalg.norm(up))
        return cls(areas, directions, directions @ rest.T)

    def turned(self, world: np.ndarray) -> float:
        """The angle (radians, counter-clockwise seen from above) the body (M, 3) at a frame turned
        about up since rest."""
        (x, y), (rest_x, rest_y) = self.directions @ world.T, self.rest  # rows: contiguous, fast
        weights = self.areas
        for refit in range(TURN_REFITS + 1):
            total = weights.sum()
            weighed_x, weighed_y = weights * x, weights * y
            centre_x, centre_y = weighed_x.sum() / total, weighed_y.sum() / total
            rest_centre_x, rest_centre_y = weights @ rest_x / total, weights @ rest_y / total
            # the weighted sums of dot and cross products about the centres, without making them
            dot = (weighed_x @ rest_x + weighed_y @ rest_y
                   - total * (centre_x * rest_centre_x + centre_y * rest_centre_y))
            cross = (weighed_y @ rest_x - weighed_x @ rest_y
                     - total * (centre_y * rest_centre_x - centre_x * rest_centre_y))
            angle = float(np.arctan2(cross, dot))
            if refit == TURN_REFITS:
                break
            cos, sin = np.cos(angle), np.sin(angle)
            # how far each vertex is from its rest position turned by the angle, about the centres
            off_x = x - cos * rest_x + sin * rest_y - (centre_x - cos * rest_centre_x + sin * rest_centre_y)
            off_y = y - sin * rest_x - cos * rest_y - (centre_y - sin * rest_centre_x - cos * rest_centre_y)
            strayed = off_x * off_x + off_y * off_y
            spread = self.areas @ strayed / self.areas.sum()
            if spread <= 0.0:  # a rigid turn: exact already
                break
            weights = self.areas / (1.0 + strayed / spread)
        return angle


def character_turn(source_turned: float, target_turned: float, up: np.ndarray = UP) -> np.ndarray:
    """The turn (3, 3) about ``up`` that world details take at a frame where the source and the
    target bodies turned ``source_turned`` and ``target_turned`` radians since the rest frame
    (:meth:`BodyFacing.turned`): the target's turn less the source's."""
    return axis_turn(up / np.linalg.norm(up), target_turned - source_turned)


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

