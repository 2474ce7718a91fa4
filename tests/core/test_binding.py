"""Steps 1-3: binding and the body-oriented cloth, on numpy meshes."""

import numpy as np
import pytest

from cloth_retarget.core.binding import (
    Candidates,
    bind,
    bind_like,
    default_plane_distance_floor,
    nearest_triangles,
)
from cloth_retarget.core.body_oriented import body_oriented_cloth
from cloth_retarget.core.options import BindOptions

from shapes import cylinder_sleeve, rotation, uv_sphere


@pytest.fixture
def body_and_cloth():
    body, triangles = uv_sphere(0.3, rings=16, segments=32)
    rng = np.random.default_rng(1)
    directions = rng.normal(size=(200, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    cloth = directions * rng.uniform(0.31, 0.36, size=(200, 1))
    return body, triangles, cloth


def test_rest_frame_reproduces_the_cloth_exactly(body_and_cloth):
    body, triangles, cloth = body_and_cloth
    binding = bind(cloth, body, triangles, BindOptions(control_faces=6, max_distance=0.1))
    assert np.abs(body_oriented_cloth(binding, body, triangles) - cloth).max() < 1e-12


def test_weights_are_inversely_proportional_to_the_plane_distance(body_and_cloth):
    body, triangles, cloth = body_and_cloth
    binding = bind(cloth, body, triangles, BindOptions(control_faces=6, max_distance=0.1))
    floor = default_plane_distance_floor(body, triangles)
    assert np.allclose(binding.weights.sum(axis=1), 1.0)
    product = binding.weights * np.maximum(np.abs(binding.coords[..., 2]), floor)
    assert np.allclose(product, product[:, :1], rtol=1e-9)


def test_a_rigid_motion_of_the_body_moves_the_cloth_rigidly(body_and_cloth):
    body, triangles, cloth = body_and_cloth
    binding = bind(cloth, body, triangles, BindOptions(control_faces=6, max_distance=0.1))
    turn = rotation([1, 2, 3], 0.7)
    shift = np.array([0.5, -1.0, 2.0])
    moved = body_oriented_cloth(binding, body @ turn.T + shift, triangles)
    assert np.abs(moved - (cloth @ turn.T + shift)).max() < 1e-12


def test_a_uniformly_scaled_body_keeps_the_cloth_offset_in_scene_units(body_and_cloth):
    body, triangles, cloth = body_and_cloth
    binding = bind(cloth, body, triangles, BindOptions(control_faces=1, max_distance=0.1))
    grown = body_oriented_cloth(binding, body * 2.0, triangles)
    # the offset h along the normal is kept in metres, the position on the face scales
    radial_before = np.linalg.norm(cloth, axis=1)
    radial_after = np.linalg.norm(grown, axis=1)
    assert np.allclose(radial_after - 2 * radial_before, -(radial_before - 0.3), atol=0.01)


def test_control_faces_are_the_k_nearest_within_reach():
    body, triangles = uv_sphere(1.0, rings=8, segments=16)
    point = np.array([[0.0, 0.0, 1.05]])
    faces = nearest_triangles(point, body, triangles, k=4, max_distance=0.2)
    # the north cap: 16 triangles share the pole, the nearest four of them touch it
    assert (faces >= 0).all() and set(faces[0]) <= set(np.flatnonzero((triangles == 0).any(1)))
    far = nearest_triangles(np.array([[0.0, 0.0, 3.0]]), body, triangles, k=4, max_distance=0.2)
    assert far[0, 0] >= 0 and (far[0, 1:] == -1).all(), "out of reach: only the nearest is kept"


def test_candidates_restrict_the_search_to_the_same_answer():
    body, triangles = uv_sphere(1.0, rings=8, segments=16)
    rng = np.random.default_rng(2)
    points = rng.normal(size=(40, 3)) * 0.7  # inside, on and outside the sphere
    everything = nearest_triangles(points, body, triangles, k=3, max_distance=0.5)
    # every triangle as a candidate, in a shuffled order: the same triangles, in the same order
    rows, faces = np.repeat(np.arange(40), len(triangles)), np.tile(np.arange(len(triangles)), 40)
    shuffle = rng.permutation(len(rows))
    candidates = Candidates(rows[shuffle], faces[shuffle])
    assert np.array_equal(nearest_triangles(points, body, triangles, 3, 0.5, candidates), everything)
    # and a few candidates: the nearest among them
    few = Candidates(np.array([0, 0, 1]), np.array([5, 7, 9]))
    picked = nearest_triangles(points[:2], body, triangles, 2, 10.0, few)
    assert set(picked[0]) == {5, 7} and list(picked[1]) == [9, -1]


def test_a_sleeve_follows_a_bending_arm():
    arm, arm_triangles = cylinder_sleeve(0.05, 0.6, rings=13, segments=16)
    sleeve, _ = cylinder_sleeve(0.06, 0.6, rings=13, segments=16)
    binding = bind(sleeve, arm, arm_triangles, BindOptions(control_faces=4, max_distance=0.05))
    # bend the lower half of the arm by 90 degrees about the elbow at z = 0.3
    bend = rotation([1, 0, 0], np.pi / 2)
    elbow = np.array([0, 0, 0.3])
    bent = arm.copy()
    lower = arm[:, 2] > 0.3 + 1e-9
    bent[lower] = (arm[lower] - elbow) @ bend.T + elbow
    follows = body_oriented_cloth(binding, bent, arm_triangles)
    far_end = sleeve[:, 2] > 0.5
    expected = (sleeve[far_end] - elbow) @ bend.T + elbow
    assert np.abs(follows[far_end] - expected).max() < 1e-9


def test_a_reshaped_body_binds_to_the_same_faces_and_reproduces_its_own_rest(body_and_cloth):
    body, triangles, cloth = body_and_cloth
    source = bind(cloth, body, triangles, BindOptions(control_faces=6, max_distance=0.1))
    wide = body * np.array([1.4, 1.0, 0.8])  # another shape of the same mesh
    wide_cloth = cloth * np.array([1.4, 1.0, 0.8])
    target = bind_like(source, wide_cloth, wide, triangles)
    assert np.array_equal(target.faces, source.faces)
    assert np.array_equal(target.weights, source.weights)
    assert np.abs(body_oriented_cloth(target, wide, triangles) - wide_cloth).max() < 1e-12
    # bound on its own, the reshaped body picks other triangles for some vertices
    assert not np.array_equal(bind(wide_cloth, wide, triangles,
                                   BindOptions(control_faces=6, max_distance=0.1)).faces, source.faces)


def test_body_oriented_cloth_is_the_weighted_sum_of_its_faces_over_several_blocks():
    from cloth_retarget.core import body_oriented
    from cloth_retarget.core.mesh import triangle_frames

    body, triangles = uv_sphere(0.3, rings=16, segments=32)
    rng = np.random.default_rng(4)
    cloth = rng.normal(size=(2 * body_oriented.BLOCK_ROWS + 17, 3))
    cloth *= rng.uniform(0.31, 0.4, size=(len(cloth), 1)) / np.linalg.norm(cloth, axis=1, keepdims=True)
    binding = bind(cloth, body, triangles, BindOptions(control_faces=4, max_distance=0.2))
    moved = body * np.array([1.2, 0.9, 1.1]) + rng.normal(scale=0.01, size=body.shape)
    v0, e1, e2, normal = triangle_frames(moved, triangles[binding.faces.ravel()])
    a, b, h = (binding.coords[..., i].reshape(-1, 1) for i in range(3))
    per_face = (v0 + a * e1 + b * e2 + h * normal).reshape(*binding.faces.shape, 3)
    expected = np.einsum("nk,nki->ni", binding.weights, per_face)
    assert np.abs(body_oriented_cloth(binding, moved, triangles) - expected).max() < 1e-12


def test_a_triangles_distance_through_the_region_is_the_farthest_on_the_best_path():
    from cloth_retarget.core.binding import corner_neighbours, region_distances

    # a strip of four triangles, each sharing a corner with the next, and one apart
    triangles = np.array([[0, 1, 2], [1, 2, 3], [2, 3, 4], [3, 4, 5], [10, 11, 12]])
    starts, around = corner_neighbours(triangles)
    assert set(around[starts[0]:starts[1]]) == {0, 1, 2} and set(around[starts[4]:starts[5]]) == {4}
    rows, faces = np.zeros(5, dtype=np.int64), np.arange(5)
    distance = np.array([0.1, 0.3, 0.2, 0.15, 0.12])
    through = region_distances(rows, faces, distance, (starts, around))
    # from the nearest (0): 1 reached at its own 0.3; 2 directly from 0 (a shared corner) at 0.2;
    # 3 through 2 at 0.2; the one apart never
    assert through.tolist() == [0.1, 0.3, 0.2, 0.2, np.inf]


def test_control_faces_stay_on_the_side_of_a_gap_their_nearest_is_on():
    # two sheets of 4 cm triangles, 3 cm apart; a point 1 cm over the lower one: its 6 nearest
    # triangles take 2 of the upper sheet's, its region none
    n, step = 6, 0.04
    x, y = (a.ravel() for a in np.meshgrid(np.arange(n) * step, np.arange(n) * step, indexing="ij"))
    lower = np.stack([x, y, np.zeros_like(x)], axis=1)
    i, j = (a.ravel() for a in np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij"))
    a = i * n + j
    sheet = np.vstack([np.stack([a, a + n, a + n + 1], axis=1), np.stack([a, a + n + 1, a + 1], axis=1)])
    body = np.vstack([lower, lower + np.array([0.0, 0.0, 0.03])])
    triangles = np.vstack([sheet, sheet + len(lower)])
    point = np.array([[0.105, 0.095, 0.01]])
    from cloth_retarget.core.mesh import closest_points_on_triangles

    corners = [body[triangles[:, c]] for c in range(3)]
    nearest = closest_points_on_triangles(point[:, None], *corners)[0]
    distance = np.linalg.norm(nearest - point[:, None], axis=2)
    assert (np.argsort(distance[0])[:6] >= len(sheet)).sum() == 2, "the plain 6 nearest cross the gap"
    faces = nearest_triangles(point, body, triangles, k=6, max_distance=0.1)
    assert (faces >= 0).all() and (faces < len(sheet)).all()
