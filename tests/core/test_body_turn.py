"""A body's turn about the vertical from its vertices alone (core/detail.py BodyFacing), so that a
turn keyed on a bone is seen as one keyed on the object: exact for a rigid turn, near zero for
limbs that swing without turning the body."""

import math

import numpy as np
import pytest

from cloth_retarget.core.detail import BodyFacing, character_turn

from shapes import cylinder_sleeve, rotation, uv_sphere

SHOULDER, HIP = 1.45, 0.9


def figure(arm_segments: int = 32) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """A figure standing on z = 0 (positions (M, 3), triangles (T, 3)) and its parts' vertices by
    name: a torso, a head, arms hanging beside it (modelled ``arm_segments`` around: finer than
    the rest, as hands are) and legs."""
    parts = {"torso": cylinder_sleeve(0.15, 0.6, 12, 24, z0=HIP), "head": uv_sphere(0.1, 8, 16, (0, 0, 1.7))}
    for side, x in (("left", 0.22), ("right", -0.22)):
        arm, triangles = cylinder_sleeve(0.04, 0.6, arm_segments, arm_segments, z0=SHOULDER - 0.6)
        parts[f"{side} arm"] = arm + [x, 0.0, 0.0], triangles
        leg, triangles = cylinder_sleeve(0.06, HIP, 12, 12)
        parts[f"{side} leg"] = leg + [x / 2, 0.0, 0.0], triangles
    positions, triangles, vertices, start = [], [], {}, 0
    for name, (points, faces) in parts.items():
        positions.append(points)
        triangles.append(faces + start)
        vertices[name] = np.arange(start, start + len(points))
        start += len(points)
    return np.concatenate(positions), np.concatenate(triangles), vertices


def swung(positions: np.ndarray, parts: dict[str, np.ndarray], swings: dict[str, float]) -> np.ndarray:
    """``positions`` with each part of ``swings`` turned forward (radians) about the horizontal
    axis through its shoulder or hip."""
    posed = positions.copy()
    for name, angle in swings.items():
        pivot = np.array([0.0, 0.0, SHOULDER if "arm" in name else HIP])
        vertices = parts[name]
        posed[vertices] = (positions[vertices] - pivot) @ rotation([1, 0, 0], angle).T + pivot
    return posed


#: A walk's swing (radians): each arm with the other side's leg, about 25 and 20 degrees.
WALK = {"left arm": 0.45, "right arm": -0.45, "left leg": -0.35, "right leg": 0.35}


def moved(positions: np.ndarray, degrees: float, offset=(3.0, -2.0, 0.5)) -> np.ndarray:
    return positions @ rotation([0, 0, 1], math.radians(degrees)).T + offset


def test_the_body_at_rest_has_not_turned():
    positions, triangles, _ = figure()
    assert abs(BodyFacing.of(positions, triangles).turned(positions)) < 1e-12


@pytest.mark.parametrize("degrees", [0.0, 37.0, 90.0, -150.0, 179.0])
def test_a_rigid_turn_and_move_is_that_turn_exactly(degrees):
    positions, triangles, parts = figure()
    facing = BodyFacing.of(positions, triangles)
    assert math.degrees(facing.turned(moved(positions, degrees))) == pytest.approx(degrees, abs=1e-9)
    # in any pose: the turn of the posed body moved is the posed body's turn and the move's
    posed = swung(positions, parts, WALK)
    assert math.degrees(facing.turned(moved(posed, degrees)) - facing.turned(posed)) == pytest.approx(degrees,
                                                                                                      abs=1e-9)


def test_arms_and_legs_swinging_in_a_walk_turn_the_body_little():
    """1.4 degrees here (4.0 without the refits, 28 by vertex count with finer arms);
    a source and a target in the same walk read about the same, which the details' turn cancels."""
    positions, triangles, parts = figure()
    assert abs(math.degrees(BodyFacing.of(positions, triangles).turned(swung(positions, parts, WALK)))) < 2.0


def test_a_finely_modelled_arm_weighs_as_its_surface_does():
    coarse, fine = figure(arm_segments=8), figure(arm_segments=48)
    turns = [math.degrees(BodyFacing.of(positions, triangles).turned(swung(positions, parts, WALK)))
             for positions, triangles, parts in (coarse, fine)]
    assert abs(turns[0] - turns[1]) < 0.5
    # where each vertex weighed one, the fine arms' swing would read as a turn of many degrees
    positions, _, parts = fine
    posed = swung(positions, parts, WALK)
    rest, now = (points[:, :2] - points[:, :2].mean(axis=0) for points in (positions, posed))
    unweighted = math.degrees(math.atan2(np.sum(rest[:, 0] * now[:, 1] - rest[:, 1] * now[:, 0]),
                                         np.sum(rest * now)))
    assert abs(unweighted) > 5.0


def test_both_arms_forward_do_not_turn_the_body():
    positions, triangles, parts = figure()
    posed = swung(positions, parts, {"left arm": 1.2, "right arm": 1.2})
    assert abs(BodyFacing.of(positions, triangles).turned(posed)) < 1e-9


def test_the_details_turn_by_the_targets_turn_less_the_sources():
    assert np.allclose(character_turn(0.3, 0.3), np.eye(3), atol=1e-15)
    assert np.allclose(character_turn(0.2, 0.2 + math.pi / 2), rotation([0, 0, 1], math.pi / 2), atol=1e-12)
