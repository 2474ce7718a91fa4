"""The fit (core/fit.py): the target cloth made from the source cloth and both bodies at rest.

Bodies are numpy spheres; the expected cloths are computed here directly (the similarity or
affine map applied to the source cloth, inside-outside of an ellipsoid from its equation)."""

import numpy as np
import pytest

from cloth_retarget.core import correspondence, fit, local_maps
from cloth_retarget.core.binding import bind
from cloth_retarget.core.collision import BodySurface, BruteForceSurface
from cloth_retarget.core.mesh import edge_lengths, unique_edges
from cloth_retarget.core.options import BindOptions
from cloth_retarget.core.steps import finished

from shapes import cylinder_sleeve, rotation, uv_sphere

BODY, BODY_TRIANGLES = uv_sphere(1.0, rings=24, segments=48)
BODY_EDGES = unique_edges(BODY_TRIANGLES)


def surface(positions, triangles=BODY_TRIANGLES):
    return BodySurface(positions, triangles, BruteForceSurface(positions, triangles))


def garment():
    """A tube around the sphere from above its equator to far below it: its upper rings rest on
    the body (5 cm away), its lower ones hang. Pinned: the top ring."""
    cloth, triangles = cylinder_sleeve(1.05, 1.6, rings=9, segments=32, z0=-1.4)
    pinned = np.zeros(len(cloth), dtype=bool)
    pinned[-32:] = True  # the top ring (rings run up from z0)
    return cloth, unique_edges(triangles), pinned


def fit_onto(image, cloth, edges, pinned=None, target_triangles=BODY_TRIANGLES, target=None,
             solver_distance=0.0):
    pin_binding = bind(cloth[pinned], BODY, BODY_TRIANGLES, BindOptions()) if pinned is not None else None
    target = target if target is not None else surface(image)
    return finished(fit.fit_cloth(cloth, edges, BODY, image, BODY_TRIANGLES, surface(BODY), target, pinned,
                                  pin_binding, solver_distance=solver_distance))


def similarity(points, scale, turn, move):
    return scale * points @ turn.T + move


def test_a_moved_turned_scaled_body_gets_the_moved_turned_scaled_cloth_pins_included():
    cloth, edges, pinned = garment()
    turn, move = rotation([0.0, 0.0, 1.0], 0.7), np.array([2.0, -1.0, 0.5])
    result = fit_onto(similarity(BODY, 0.6, turn, move), cloth, edges, pinned)
    expected = similarity(cloth, 0.6, turn, move)
    assert np.abs(result.cloth - expected).max() < 1e-6
    assert result.facts["size_ratio"] == pytest.approx(0.6)
    assert result.clearance == pytest.approx(0.6 * 0.05, rel=0.05)  # the source's closest distance, scaled


def test_a_smaller_body_keeps_at_least_the_cloth_solvers_distance_from_the_cloth():
    cloth, edges, pinned = garment()
    result = fit_onto(0.5 * BODY, cloth, edges, pinned, solver_distance=0.04)
    assert (result.clearance
            == pytest.approx(0.04)), "the source's 5 cm halved is 2.5 cm: the solver's 4 cm instead"
    # the distance to the half-size sphere from its equation, less the sag of its 48 x 24 facets
    # (0.5 (1 - cos^2(pi / 48)) = 2.1 mm): without the solver's distance it would be 2.5 cm
    assert (np.linalg.norm(result.cloth, axis=1) - 0.5).min() > 0.04 - 2.5e-3
    assert fit_onto(0.5 * BODY, cloth, edges, pinned).clearance == pytest.approx(0.5 * 0.05, rel=0.05)


def test_the_same_body_gives_the_source_cloth_back():
    cloth, edges, pinned = garment()
    result = fit_onto(BODY.copy(), cloth, edges, pinned)
    assert np.abs(result.cloth - cloth).max() < 1e-6
    assert result.facts["stretch"] < 1e-9


def test_a_stretched_body_gives_a_cloth_outside_it_graded_as_the_body_is():
    cloth, edges, pinned = garment()
    axes = np.array([1.3, 0.9, 1.1])
    result = fit_onto(BODY * axes, cloth, edges, pinned)
    # outside the ellipsoid (its equation, less the facets' sag of the 48 x 24 sphere)
    assert np.min(np.sum((result.cloth / axes) ** 2, axis=1)) > 1.0
    # edge lengths near those of the source cloth stretched as the body is
    graded = edge_lengths(cloth * axes, edges)
    assert np.mean(np.abs(edge_lengths(result.cloth, edges) / graded - 1)) < 0.02
    # the pinned ring stays on the body where the source's is: at the same height over the
    # body's equator, scaled
    assert np.allclose(result.cloth[pinned, 2], cloth[pinned, 2] * 1.1, atol=0.02)


def vertical_edges(cloth, edges, where):
    """The unit directions of the edges along z (in the source) with both ends ``where``."""
    along = cloth[edges[:, 1]] - cloth[edges[:, 0]]
    chosen = where[edges].all(axis=1) & (np.abs(along[:, 2]) > 0.9 * np.linalg.norm(along, axis=1))
    return chosen


def test_a_hanging_part_hangs_down_from_a_leaning_body():
    cloth, edges, pinned = garment()
    lean = np.eye(3)
    lean[0, 2] = 0.4  # x += 0.4 z: a map of the body turns its verticals by 22 degrees
    result = fit_onto(BODY @ lean.T, cloth, edges, pinned)
    hanging = vertical_edges(cloth, edges, cloth[:, 2] < -0.9)  # where it rests nowhere near the body
    along = result.cloth[edges[hanging, 1]] - result.cloth[edges[hanging, 0]]
    assert np.degrees(np.arccos(np.abs(along[:, 2]) / np.linalg.norm(along, axis=1))).max() < 3.0


def test_no_vertex_inside_a_body_smaller_where_the_cloth_rests():
    cloth, edges, pinned = garment()
    image = BODY.copy()
    bulge = BODY[:, 2] > -0.2  # the upper half grows by 10 %: the resting part must move out
    image[bulge] *= 1.1
    result = fit_onto(image, cloth, edges, pinned)
    exact = BruteForceSurface(image, BODY_TRIANGLES)
    signed = BodySurface(image, BODY_TRIANGLES, exact).sample(result.cloth)[2]
    assert signed.min() > result.clearance - 1e-3
    assert result.facts["min_distance"] == pytest.approx(signed.min(), abs=1e-9)


def test_local_maps_reproduce_a_similarity_and_nearly_an_affine_map():
    rng = np.random.default_rng(1)
    anchors = rng.normal(size=(400, 3))
    points = rng.normal(size=(50, 3))
    turn = rotation([1.0, 2.0, 0.5], 1.1)
    maps = local_maps.local_maps(points, anchors, similarity(anchors, 1.7, turn, np.array([1.0, 0, 0])))
    assert np.abs(local_maps.apply_maps(maps, points)
                  - similarity(points, 1.7, turn, np.array([1.0, 0, 0]))).max() < 1e-9
    affine = np.array([[1.2, 0.1, 0.0], [0.0, 0.8, 0.2], [0.1, 0.0, 1.0]])
    maps = local_maps.local_maps(points, anchors, anchors @ affine.T)
    assert np.abs(local_maps.apply_maps(maps, points) - points @ affine.T).max() < 0.05


def test_bones_move_the_vertices_skinned_to_them():
    source = np.eye(4)[None].repeat(2, axis=0)
    target = source.copy()
    target[0, :3, :3] = rotation([0, 0, 1], np.pi / 2)
    target[0, :3, 3] = [1.0, 0.0, 0.0]  # bone 0: turned a quarter about z, moved along x
    target[1, :3, 3] = [0.0, 0.0, 2.0]  # bone 1: moved up, twice as long
    transforms = correspondence.bone_transforms(source, target, np.array([1.0, 1.0]), np.array([1.0, 2.0]))
    points = np.array([[1.0, 0, 0], [1.0, 0, 0], [1.0, 0, 0], [5.0, 5.0, 5.0]])
    weights = np.array([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5], [0.0, 0.0]])
    moved = correspondence.align_by_bones(points, weights, transforms)
    assert np.allclose(moved[0], [1.0, 1.0, 0.0])
    assert np.allclose(moved[1], [2.0, 0.0, 2.0])
    assert np.allclose(moved[2], (moved[0] + moved[1]) / 2)
    assert np.allclose(moved[3], points[3])  # no weight: stays for the caller to align


def test_a_body_of_another_mesh_turned_scaled_and_moved_is_found_by_registering_its_surface():
    """An egg with a nose (no turn of it is like another), against its image of another mesh."""
    def egg(rings, segments):
        positions, triangles = uv_sphere(1.0, rings=rings, segments=segments)
        positions = positions * [0.6, 0.4, 1.0]
        # the nose
        positions[:, 0] += 0.3 * np.exp(-((positions[:, 2] - 0.4) ** 2 + positions[:, 1] ** 2) / 0.02)
        return positions, triangles

    source, _ = egg(16, 32)
    target, target_triangles = egg(13, 27)
    turn, shift = rotation([0, 0, 1], np.radians(125)), np.array([2.0, -1.0, 0.5])
    target = 1.3 * target @ turn.T + shift
    aligned = finished(correspondence.align_by_registration(source, surface(target, target_triangles)))
    exact = 1.3 * source @ turn.T + shift
    # turned as the target is (the nose where its nose is), to within the two meshes' facets
    assert np.linalg.norm(aligned - exact, axis=1).mean() < 0.03 * np.ptp(target[:, 2])
    nose = np.argmax(source[:, 0])
    assert np.linalg.norm(aligned[nose] - exact[nose]) < 0.1  # (a wrong turn puts it a metre off)


def test_a_body_of_another_mesh_is_matched_by_its_surface():
    target, target_triangles = uv_sphere(1.2, rings=17, segments=31, center=(0.3, 0.0, 0.0))
    aligned = 1.2 * BODY + [0.3, 0.0, 0.0]  # aligned already: a sphere's turn is any
    images, trusted = finished(correspondence.match_surface(aligned, BODY_TRIANGLES, BODY_EDGES,
                                                           surface(target, target_triangles)))
    radial = images - np.array([0.3, 0.0, 0.0])
    used = np.unique(BODY_TRIANGLES)  # (shapes.uv_sphere leaves its last ring out of its triangles)
    assert trusted[used].all()
    # on the surface, less the facets' sag
    assert np.allclose(np.linalg.norm(radial[used], axis=1), 1.2, atol=0.02)
    cosine = np.einsum("ij,ij->i", radial[used] / np.linalg.norm(radial[used], axis=1, keepdims=True),
                       BODY[used])
    assert cosine.min() > np.cos(np.radians(3))  # and where the source vertex points


def test_positions_are_solved_from_edge_vectors_and_anchors():
    edges = np.array([[0, 1], [1, 2], [2, 3]])
    vectors = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    weight = np.array([1.0, 0, 0, 0])
    anchored = np.array([[5.0, 5, 5], [0, 0, 0], [0, 0, 0], [0, 0, 0]])
    solved = fit.solve_positions(edges, vectors, anchored, weight, np.zeros((4, 3)))
    assert np.allclose(solved, [[5, 5, 5], [6, 5, 5], [6, 6, 5], [6, 6, 6]])


def test_the_nearest_vertices_are_found_in_order():
    rng = np.random.default_rng(2)
    positions, points = rng.normal(size=(300, 3)), rng.normal(size=(40, 3))
    index, distance = finished(local_maps.nearest_vertices(points, positions, 5))
    brute = np.linalg.norm(points[:, None] - positions[None], axis=2)
    assert np.array_equal(index, np.argsort(brute, axis=1)[:, :5])
    assert np.allclose(distance, np.sort(brute, axis=1)[:, :5])


def garment_length(positions, source):
    """How far the hem hangs below the top: the mean heights of the source's highest and lowest
    tenth of vertices (the top ring and the hem), in ``positions``."""
    order = np.argsort(source[:, 2])
    top, hem = order[-len(order) // 10:], order[:len(order) // 10]
    return positions[top, 2].mean() - positions[hem, 2].mean()


@pytest.mark.parametrize("pinned", [True, False], ids=["pinned", "pinned nowhere"])
def test_a_garment_keeps_its_length_relative_to_the_bodys_height_wherever_the_skin_slides(pinned):
    """The target 1.2 times as tall, its skin slid along its height: squeezed to 0.62 at the
    equator where the cloth rests, stretched to 1.38 at the poles (heights from the vertices, the
    length from the fitted cloth)."""
    cloth, edges, pins = garment()
    z = BODY[:, 2]
    image = np.column_stack([BODY[:, :2], 1.2 * (z - 0.12 * np.sin(np.pi * z))])
    result = fit_onto(image, cloth, edges, pins if pinned else None)
    heights = np.ptp(image[:, 2]) / np.ptp(BODY[:, 2])
    kept = garment_length(result.cloth, cloth) / heights / garment_length(cloth, cloth)
    assert kept == pytest.approx(1.0, abs=0.05)
    assert result.facts["height_ratio"] == pytest.approx(1.2)
