"""Steps 4-6 and the whole frame: detail transfer, collisions, the retargeter."""

import numpy as np
import pytest

from cloth_retarget.core.binding import bind
from cloth_retarget.core.collision import (
    BodySurface,
    BruteForceHits,
    BruteForceSurface,
    Proximity,
    push_out_of_body,
    shorten_piercing_details,
)
from cloth_retarget.core.detail import facing_turn, size_ratio, transfer_details
from cloth_retarget.core.mesh import local_frames, tangent_neighbors, unique_edges, vertex_triangles
from cloth_retarget.core.options import BindOptions, DetailMode, RetargetOptions
from cloth_retarget.core.retarget import RestState, Retargeter

from shapes import cylinder_sleeve, rotation, uv_sphere


def surface(positions, triangles):
    return BodySurface(positions, triangles, BruteForceSurface(positions, triangles))


def test_a_vertex_inside_a_sphere_ends_at_the_offset_outside():
    body, triangles = uv_sphere(1.0, rings=24, segments=48)
    points = np.array([[0.0, 0.0, 0.8], [0.5, 0.5, 0.0], [0.0, 1.2, 0.0]])
    proximity = Proximity(surface(body, triangles), points)
    moved = push_out_of_body(points, proximity, np.full(3, 0.01))
    signed = proximity.signed
    radius = np.linalg.norm(moved, axis=1)
    # the first two come out to 1 cm outside the faceted sphere (facets sag up to 5 mm inside
    # the round one), the outside one stays
    assert np.allclose(radius[:2], 1.01, atol=5e-3)
    assert np.allclose(signed[:2], 0.01, atol=5e-5)  # moved along the smooth normal, not the facet's
    assert np.array_equal(moved[2], points[2])


def test_signed_distance_is_negative_inside_and_exact_outside():
    body, triangles = uv_sphere(1.0, rings=24, segments=48)
    _, normal, signed, _ = surface(body, triangles).sample(np.array([[0, 0, 0.5], [0, 0, 1.5]]))
    # inside, the nearest facet lies a little closer than the pole; outside, the pole is nearest
    assert -0.5 < signed[0] < -0.49 and signed[1] == pytest.approx(0.5, abs=1e-12)
    assert np.allclose(normal[1], [0, 0, 1]) and normal[0] @ [0, 0, 1] > 0.99


def test_local_mode_turns_details_with_the_cloth():
    cloth, triangles = cylinder_sleeve(0.1, 0.3, rings=4, segments=12)
    neighbors = tangent_neighbors(len(cloth), unique_edges(triangles))
    turn = rotation([0, 1, 0], 0.9)
    source_frames = local_frames(cloth, triangles, neighbors)
    target_frames = local_frames(cloth @ turn.T, triangles, neighbors)
    details = np.random.default_rng(0).normal(size=(len(cloth), 3))
    moved = transfer_details(details, DetailMode.LOCAL, source_frames, target_frames)
    assert np.allclose(moved, details @ turn.T)
    assert np.array_equal(transfer_details(details, DetailMode.WORLD), details)


def test_the_facing_of_a_garment_is_its_turn_about_the_vertical_whatever_its_size_and_place():
    cloth, _ = cylinder_sleeve(0.1, 0.3, rings=4, segments=12)
    cloth = cloth * [1.0, 0.6, 1.0]  # not round: a turn shows
    assert np.allclose(facing_turn(cloth, cloth * 0.5 + [3.0, 1.0, 0.2]), np.eye(3), atol=1e-12)
    turned = cloth @ rotation([0, 0, 1], 1.2).T * [1.3, 1.3, 0.8] + [-2.0, 0.5, 1.0]  # wider, shorter
    assert np.allclose(facing_turn(cloth, turned), rotation([0, 0, 1], 1.2), atol=1e-12)


def test_size_ratio_of_a_half_size_garment_is_one_half():
    cloth, triangles = cylinder_sleeve(0.1, 0.3, rings=4, segments=12)
    assert np.allclose(size_ratio(cloth, cloth * 0.5, unique_edges(triangles)), 0.5)


def test_a_detail_vector_piercing_the_cloth_is_cut_short():
    sheet = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0], [0, 0, 1.0]])
    triangles = np.array([[0, 1, 2], [0, 2, 3]])
    hits = BruteForceHits(sheet, triangles)
    origins = np.array([[0.2, 0.1, 0.5], [0.2, 0.1, 0.5]])
    details = np.array([[0, 0, -1.0], [0, 0, 0.4]])
    skip = vertex_triangles(triangles, 5)[[4, 4]]
    cut = shorten_piercing_details(origins, details, hits, skip, margin=0.1)
    assert np.allclose(cut[0], [0, 0, -0.4])  # hits the sheet after 0.5, keeps 0.5 - 0.1
    assert np.array_equal(cut[1], details[1])


def skirt_case(target_scale=1.0, offset=0.004):
    """A sphere body in a loose shell; the target is a scaled copy of body and shell."""
    body, body_triangles = uv_sphere(0.3, rings=16, segments=32)
    cloth, cloth_triangles = uv_sphere(0.34, rings=10, segments=20)
    target_body, target_cloth = body * target_scale, cloth * target_scale
    source_binding = bind(cloth, body, body_triangles, BindOptions(control_faces=4, max_distance=0.1))
    target_binding = bind(target_cloth, target_body, body_triangles,
                          BindOptions(control_faces=4, max_distance=0.1))
    rest_distance = surface(target_body, body_triangles).sample(target_cloth)[2]
    rest = RestState(source_binding, target_binding, body_triangles, body_triangles,
                     cloth_triangles, unique_edges(cloth_triangles), cloth, target_cloth,
                     rest_distance)
    retargeter = Retargeter(rest, RetargetOptions(collision_offset=offset), BruteForceHits)
    return body, cloth, target_body, target_cloth, body_triangles, retargeter


def test_the_rest_frame_gives_the_target_cloth_back():
    body, cloth, target_body, target_cloth, triangles, retargeter = skirt_case(0.5)
    result = retargeter.frame(body, cloth, surface(target_body, triangles))
    assert np.abs(result.cloth - target_cloth).max() < 1e-12


def test_source_equal_to_target_gives_back_the_source_cloth():
    body, cloth, _, _, triangles, retargeter = skirt_case(1.0)
    turn = rotation([0, 0, 1], 0.4)
    moved_body = body @ turn.T + [0.1, 0, 0]
    rng = np.random.default_rng(3)
    swinging = cloth @ turn.T + [0.1, 0, 0] + rng.normal(scale=0.004, size=cloth.shape)
    result = retargeter.frame(moved_body, swinging, surface(moved_body, triangles))
    assert np.abs(result.cloth - swinging).max() < 1e-12


def test_smoothed_body_oriented_cloth_still_moves_rigidly_with_a_rigid_body():
    body, cloth, target_body, target_cloth, _, retargeter = skirt_case(0.5)
    assert retargeter.options.body_oriented_smoothing > 0
    turn, shift = rotation([1, 2, 3], 2.5), np.array([0.3, -0.2, 1.0])
    source, target = retargeter.body_oriented(body @ turn.T + shift, target_body @ turn.T + shift)
    assert np.abs(source - (cloth @ turn.T + shift)).max() < 1e-12
    assert np.abs(target - (target_cloth @ turn.T + shift)).max() < 1e-12


def test_body_oriented_smoothing_spreads_a_local_bump_of_the_body():
    body, cloth, target_body, _, _, smoothed = skirt_case(0.5)
    plain = Retargeter(smoothed.rest, RetargetOptions(body_oriented_smoothing=0), BruteForceHits)
    bumped = target_body.copy()
    bumped[np.argmax(target_body[:, 2])] += [0, 0, 0.05]  # the pole of the body rises 5 cm
    raw = plain.body_oriented(body, bumped)[1] - smoothed.rest.target_cloth_rest
    spread = smoothed.body_oriented(body, bumped)[1] - smoothed.rest.target_cloth_rest
    assert np.abs(spread).max() < 0.5 * np.abs(raw).max()  # the peak is lower ...
    assert np.count_nonzero(np.linalg.norm(spread, axis=1) > 1e-6) > np.count_nonzero(
        np.linalg.norm(raw, axis=1) > 1e-6)  # ... and wider


def test_a_detail_pushing_into_the_smaller_target_is_resolved():
    body, cloth, target_body, _, triangles, retargeter = skirt_case(0.5)
    sagging = cloth.copy()
    sagging[np.argmax(cloth[:, 2])] -= [0, 0, 0.1]  # the top vertex dips 10 cm into the body
    result = retargeter.frame(body, sagging, surface(target_body, triangles))
    assert result.signed_distance.min() >= -1e-9
    assert (result.signed_distance >= np.minimum(retargeter.clearance, 0.004) - 1e-3).all()


def test_proximity_is_exact_below_the_threshold_and_a_lower_bound_above():
    body, triangles = uv_sphere(1.0, rings=16, segments=32)
    body_surface = surface(body, triangles)
    rng = np.random.default_rng(5)
    start = rng.normal(size=(300, 3))
    start *= rng.uniform(0.8, 1.6, size=(300, 1)) / np.linalg.norm(start, axis=1, keepdims=True)
    proximity = Proximity(body_surface, start)
    moved = start + rng.normal(scale=0.05, size=start.shape)
    lower = proximity.update(moved, 0.1)
    exact = body_surface.sample(moved)[2]
    near = exact < 0.1
    assert np.allclose(lower[near], exact[near]) and (lower <= exact + 1e-12).all()
    assert proximity.queries < 2 * len(start), "far vertices were not queried again"


def test_edge_projection_restores_rest_lengths_and_keeps_fixed_vertices():
    from cloth_retarget.core.strain import EdgeLengths

    rest = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0.0]])
    edges = np.array([[0, 1], [1, 2], [2, 3]])
    stretched = rest * [1.5, 1, 1]
    fixed = np.array([True, False, False, False])
    projection = EdgeLengths(edges, 4, fixed)
    restored = projection.project(stretched, np.ones(3), passes=200)
    assert np.allclose(np.linalg.norm(np.diff(restored, axis=0), axis=1), 1.0, atol=1e-3)
    assert np.array_equal(restored[0], stretched[0])


@pytest.mark.parametrize("passes", [(0, 0), (3, 0), (0, 3), (3, 3)])
def test_every_round_of_smoothing_and_strain_keeps_the_cloth_out(passes):
    body, cloth, target_body, target_cloth, triangles, paper = skirt_case(0.5)
    options = RetargetOptions(collision_offset=0.004, smoothing_passes=passes[0], strain_passes=passes[1])
    retargeter = Retargeter(paper.rest, options, BruteForceHits)
    sagging = cloth.copy()
    top = np.argsort(cloth[:, 2])[-25:]
    sagging[top] -= [0, 0, 0.06]  # the top cap dips into the body
    target_surface = surface(target_body, triangles)
    result = retargeter.frame(body, sagging, target_surface)
    exact = target_surface.sample(result.cloth)[2]
    assert exact.min() > -1e-3
    assert np.abs(retargeter.frame(body, cloth, target_surface).cloth - target_cloth).max() < 1e-12


def test_pinned_vertices_stay_where_the_binding_puts_them():
    body, cloth, target_body, _, triangles, paper = skirt_case(0.5)
    pinned = cloth[:, 2] > 0.3
    rest = RestState(**{**paper.rest.__dict__, "pinned": pinned})
    retargeter = Retargeter(rest, RetargetOptions(strain_passes=3, smoothing_passes=2), BruteForceHits)
    swinging = cloth + np.random.default_rng(2).normal(scale=0.01, size=cloth.shape)
    result = retargeter.frame(body, swinging, surface(target_body, triangles))
    assert np.abs(result.cloth[pinned] - result.body_oriented_target[pinned]).max() < 1e-12
    assert np.abs(result.cloth[~pinned] - result.body_oriented_target[~pinned]).max() > 1e-3


def test_accelerated_edge_passes_get_nearer_the_lengths_than_as_many_plain_ones():
    from cloth_retarget.core.strain import EdgeLengths

    sheet, triangles = cylinder_sleeve(0.1, 0.3, rings=12, segments=24)
    edges = unique_edges(triangles)
    lengths = np.linalg.norm(sheet[edges[:, 1]] - sheet[edges[:, 0]], axis=1)
    crumpled = sheet * [1.3, 0.8, 1.2] + np.random.default_rng(1).normal(scale=0.005, size=sheet.shape)
    projection = EdgeLengths(edges, len(sheet))

    def error(points):
        return np.abs(np.linalg.norm(points[edges[:, 1]] - points[edges[:, 0]], axis=1) / lengths - 1).mean()

    plain, accelerated = projection.project(crumpled, lengths,
                                            10), projection.project_accelerated(crumpled, lengths, 10)
    assert error(accelerated) < 0.5 * error(plain) < 0.5 * error(crumpled)
    assert error(projection.project_accelerated(crumpled, lengths,
                                                20)) < error(projection.project(crumpled, lengths, 50))


def test_a_body_wound_inside_out_tells_inside_from_outside_as_the_right_one():
    body, triangles = uv_sphere(1.0, rings=16, segments=32)
    points = np.array([[0.0, 0.0, 0.5], [0.0, 1.5, 0.0]])
    right = surface(body, triangles).sample(points)[2]
    inside_out = surface(body, triangles[:, ::-1]).sample(points)[2]
    mirrored = surface(body * [-1, 1, 1], triangles).sample(points * [-1, 1, 1])[2]  # a negative scale
    assert right[0] < 0 < right[1]
    assert np.allclose(inside_out, right) and np.allclose(mirrored, right)
