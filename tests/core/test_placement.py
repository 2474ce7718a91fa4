"""Where the target stands and which way it faces about the vertical change nothing but the
placement of its cloth (docs/method.md, Guarantees: placement): a rigid transform of the
target's inputs (a turn about z and a move) gives the result moved alike, gravity's direction
kept (a turned target swings as if the source were turned with it)."""

import numpy as np
import pytest

from cloth_retarget.core.binding import bind
from cloth_retarget.core.collision import BodySurface, BruteForceSurface
from cloth_retarget.core.mesh import unique_edges
from cloth_retarget.core.options import BindOptions, RetargetOptions
from cloth_retarget.core.retarget import RestState, Retargeter

from shapes import rotation, uv_sphere

BIND = BindOptions(control_faces=4, max_distance=0.1)
FRAMES = 6


def surface(positions: np.ndarray, triangles: np.ndarray) -> BodySurface:
    return BodySurface(positions, triangles, BruteForceSurface(positions, triangles))


def rest_state(source_body: np.ndarray, source_cloth: np.ndarray, target_body: np.ndarray,
               target_cloth: np.ndarray, body_triangles: np.ndarray, cloth_triangles: np.ndarray
               ) -> RestState:
    """What the rest frame fixes, from both characters' rest shapes (world space): the one place
    a test of this module builds it."""
    return RestState(bind(source_cloth, source_body, body_triangles, BIND),
                     bind(target_cloth, target_body, body_triangles, BIND), body_triangles, body_triangles,
                     cloth_triangles, unique_edges(cloth_triangles), source_cloth, target_cloth,
                     surface(target_body, body_triangles).sample(target_cloth)[2])


def moved(points: np.ndarray, turn: np.ndarray, shift: np.ndarray) -> np.ndarray:
    return points @ turn.T + shift


def dance():
    """An ellipsoid body (no two facings alike) in a loose shell, swaying, the shell swinging
    after it along the world's x; and a smaller, rounder target of the same mesh swaying alike:
    the rest shapes, the triangles and, frame by frame, source body, source cloth, target body."""
    body, body_triangles = uv_sphere(1.0, rings=12, segments=24)
    cloth, cloth_triangles = uv_sphere(1.0, rings=8, segments=16)
    body, cloth = body * [0.22, 0.3, 0.5], cloth * [0.26, 0.34, 0.54]
    target_body, target_cloth = body * [0.85, 0.8, 0.9], cloth * [0.85, 0.8, 0.9]
    frames = []
    for frame in range(FRAMES):
        sway = rotation([0, 0, 1], 0.15 * frame), np.array([0.02 * frame, 0.0, 0.0])
        swing = 0.03 * np.sin(frame) * np.clip(0.5 - cloth[:, 2:3], 0, None) * [1.0, 0.0, -0.2]
        frames.append((moved(body, *sway), moved(cloth, *sway) + swing, moved(target_body, *sway)))
    return (body, cloth, target_body, target_cloth), (body_triangles, cloth_triangles), frames


def retarget(turn: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """The target's cloth over the dance (F, N, 3), the target (its rest shapes and its body's
    motion) turned and moved as given."""
    (body, cloth, target_body, target_cloth), (body_triangles, cloth_triangles), frames = dance()
    rest = rest_state(body, cloth, moved(target_body, turn, shift), moved(target_cloth, turn, shift),
                      body_triangles, cloth_triangles)
    retargeter = Retargeter(rest, RetargetOptions())
    return np.array([retargeter.frame(source_body, source_cloth,
                                      surface(moved(target_body_now, turn, shift), body_triangles)).cloth
                     for source_body, source_cloth, target_body_now in frames])


@pytest.mark.parametrize("degrees, shift", [(0, (3.0, 2.0, 0.0)), (90, (0.0, 0.0, 0.0)),
                                            (37, (3.0, -1.0, 0.0)), (-120, (0.0, 3.0, 0.0))],
                         ids=["moved", "turned 90", "turned 37 and moved", "turned -120 and moved"])
def test_a_target_turned_about_the_vertical_and_moved_gets_its_cloth_turned_and_moved(degrees, shift):
    turn, shift = rotation([0, 0, 1], np.radians(degrees)), np.array(shift)
    home = retarget(np.eye(3), np.zeros(3))
    placed = retarget(turn, shift)
    apart = np.linalg.norm(placed - moved(home, turn, shift), axis=2)
    assert apart.max() < 1e-6, f"up to {1000 * apart.max():.2f} mm from the home result turned and moved"
    assert np.abs(home[1:] - home[0]).max() > 0.01, "the cloth swings"
