"""The fit's correspondence: where each source body vertex lies on the target body, for bodies of
different meshes (core/fit.py, step 1).

The source body is first aligned with the target: each vertex moved by the bones it is skinned
to, from their source to their target rest frames, where both have armatures with bones of the
same names (:func:`align_by_bones`); else by registering their surfaces
(:func:`align_by_registration`). Then it is moved onto the target's surface by nearest points
whose moves are smoothed over the source mesh (:func:`match_surface`). The long ones are
stepwise (core/steps.py): they yield between their steps, and say how often.
"""

from __future__ import annotations

import numpy as np

from .collision import BodySurface
from .mesh import axis_turn, vertex_normals
from .steps import NamedSteps
from .strain import NeighborMean

#: Turns about the up direction the registration starts from (bodies standing alike, facing any way).
REGISTRATION_STARTS = 4
#: Closest-point steps of the registration from each start.
REGISTRATION_STEPS = 30
#: Closest-point steps between two yields of the registration.
STEPS_PER_YIELD = 10
#: Source body vertices the registration follows at most (evenly picked): enough to fix a turn.
REGISTRATION_POINTS = 2000
#: Nearest-point steps of the surface matching, each with the smoothing passes of its move.
MATCH_SMOOTHING = (40, 20, 10, 5, 2)
#: A match whose normals differ by more than this (cosine below) is not trusted: its move comes
#: from its neighbours' (it found the wrong side of a thin part, say).
MATCH_NORMAL_AGREEMENT = 0.3


def registration_steps(starts: int = REGISTRATION_STARTS, steps: int = REGISTRATION_STEPS) -> int:
    """How many times :func:`align_by_registration` yields."""
    return starts * -(-steps // STEPS_PER_YIELD)


def align_by_registration(source: np.ndarray, target: BodySurface, up: np.ndarray = np.array([0.0, 0.0, 1.0]),
                          starts: int = REGISTRATION_STARTS, steps: int = REGISTRATION_STEPS
                          ) -> NamedSteps[np.ndarray]:
    """The source body's vertices (M, 3) moved, turned and scaled as a whole onto the ``target``
    body: iterative closest points, each step the similarity (no mirror) that best takes the
    points to their nearest points on the target (trimesh's Procrustes analysis), from
    ``starts`` turns about ``up`` after matching the bodies' heights and centres; the start
    that ends nearest to the target wins. For bodies of different meshes standing alike but
    facing any way, moved and scaled (where no bones say how they correspond). Yields after each
    :data:`STEPS_PER_YIELD` closest-point steps."""
    from trimesh.registration import procrustes  # the bundled wheel, numpy only

    up = up / np.linalg.norm(up)
    followed = source[::max(1, len(source) // REGISTRATION_POINTS)]
    centre, target_centre = source.mean(axis=0), target.positions.mean(axis=0)
    scale = np.ptp(target.positions @ up) / max(float(np.ptp(source @ up)), 1e-12)
    best, best_cost = np.eye(4), np.inf
    for start in range(starts):
        transform = np.eye(4)  # centred, turned, scaled, placed on the target's centre
        transform[:3, :3] = scale * axis_turn(up, 2.0 * np.pi * start / starts)
        transform[:3, 3] = target_centre - transform[:3, :3] @ centre
        points, hint = followed @ transform[:3, :3].T + transform[:3, 3], None
        for index in range(steps):
            nearest, _, _, hint = target.sample(points, hint)
            step, points, cost = procrustes(points, nearest, reflection=False, translation=True, scale=True)
            transform = step @ transform
            if (index + 1) % STEPS_PER_YIELD == 0 or index == steps - 1:
                yield "register the bodies"
        if cost < best_cost:
            best, best_cost = transform, cost
    return source @ best[:3, :3].T + best[:3, 3]


def bone_transforms(source_frames: np.ndarray, target_frames: np.ndarray, source_lengths: np.ndarray,
                    target_lengths: np.ndarray) -> np.ndarray:
    """(B, 4, 4): for each bone, the map from its source frame to its target frame, scaled by
    the ratio of its lengths. Frames (B, 4, 4) are rigid (a rotation, and the bone's head as
    origin) in world space; lengths (B,) in scene units."""
    scale = target_lengths / np.maximum(source_lengths, 1e-12)
    scaled = target_frames.copy()
    scaled[:, :3, :3] *= scale[:, None, None]
    return scaled @ np.linalg.inv(source_frames)


def align_by_bones(points: np.ndarray, weights: np.ndarray, transforms: np.ndarray) -> np.ndarray:
    """``points`` (M, 3) moved by the blend (linear blend skinning) of the bone ``transforms``
    (B, 4, 4) with their skin ``weights`` (M, B); rows are normalised, a row without weight
    keeps its point (the caller aligns those otherwise)."""
    total = weights.sum(axis=1)
    blend = (weights / np.maximum(total, 1e-12)[:, None]) @ transforms[:, :3, :].reshape(len(transforms), 12)
    blend = blend.reshape(-1, 3, 4)
    moved = np.einsum("mij,mj->mi", blend[:, :, :3], points) + blend[:, :, 3]
    return np.where((total > 0)[:, None], moved, points)


def match_steps(smoothing: tuple[int, ...] = MATCH_SMOOTHING) -> int:
    """How many times :func:`match_surface` yields."""
    return len(smoothing) + 1


def match_surface(aligned: np.ndarray, triangles: np.ndarray, edges: np.ndarray, target: BodySurface,
                  smoothing: tuple[int, ...] = MATCH_SMOOTHING) -> NamedSteps[tuple[np.ndarray, np.ndarray]]:
    """The image on the ``target`` surface of each vertex of a mesh (``triangles`` (T, 3),
    ``edges`` (E, 2)) already ``aligned`` (M, 3) with it.

    Each step moves every vertex towards its nearest target point, the moves smoothed over the
    mesh in ``smoothing[i]`` passes (a non-rigid registration, from coarse to fine), trusting
    only matches whose normals agree; a last step lands every trusted vertex on its nearest
    point. Returns the images (M, 3) and which vertices were trusted (M,) bool; yields after
    each step.
    """
    mean = NeighborMean(edges, len(aligned))
    points = aligned.copy()
    hint = None
    trusted = np.ones(len(points), dtype=bool)
    for passes in (*smoothing, 0):
        nearest, normal, _, hint = target.sample(points, hint)
        trusted = np.einsum("ij,ij->i", vertex_normals(points, triangles), normal) > MATCH_NORMAL_AGREEMENT
        move = np.concatenate([(nearest - points) * trusted[:, None], trusted[:, None].astype(float)], axis=1)
        for _ in range(passes):  # (move, weight) together: an untrusted vertex takes its neighbours'
            move = 0.5 * (move + mean(move))
        points = points + (move[:, :3] / np.maximum(move[:, 3:], 1e-6) if passes else move[:, :3])
        yield "match the surfaces"
    return points, trusted
