"""Outfits: a garment kept outside the garments beneath it (core/layers.py)."""

import numpy as np

from cloth_retarget.core.collision import BodySurface, BruteForceSurface
from cloth_retarget.core.layers import Layers, layer_clearance, layer_penetration

from shapes import uv_sphere


def surface(positions, triangles):
    return BodySurface(positions, triangles, BruteForceSurface(positions, triangles))


def lower_shell(radius: float, flip: bool = False):
    """The lower half of a sphere of ``radius`` (an open shell, like a skirt around the body),
    its normals out (or in, ``flip``)."""
    positions, triangles = uv_sphere(radius, rings=16, segments=32)
    kept = triangles[(positions[triangles, 2] <= 1e-9).all(axis=1)]
    used, kept = np.unique(kept, return_inverse=True)  # only the vertices of its triangles
    kept = kept.reshape(-1, 3)
    return positions[used], kept[:, ::-1] if flip else kept


def layer_surface(garments, body):
    layers = Layers.of(garments, body)
    stacked = np.concatenate([positions for positions, _ in garments])
    return layers.surface(stacked, BruteForceSurface(stacked, layers.triangles))


def test_a_point_is_outside_inside_or_beside_the_garment_beneath_whichever_way_it_is_wound():
    body = surface(*uv_sphere(0.3, rings=16, segments=32))
    for flip in (False, True):
        inner = layer_surface([lower_shell(0.4, flip)], body)
        points = np.array([[0.0, 0.0, -0.5], [0.0, 0.0, -0.35], [0.45, 0.0, -0.05], [0.0, 0.0, 0.5],
                           [0.41, 0.0, 0.2]])
        signed = inner.sample(points)[2]
        # below and outside: +; between the shell and the body: -; above the rim: beside, not inside
        assert signed[0] > 0.09 and -0.06 < signed[1] < -0.04 and 0.0 < signed[2] < 0.06, (flip, signed)
        assert np.isinf(signed[3]) and np.isinf(signed[4]), (flip, signed)
        assert layer_penetration(signed) == 1


def test_two_garments_beneath_are_one_surface_with_each_side_its_own():
    body = surface(*uv_sphere(0.3, rings=16, segments=32))
    inner, middle = lower_shell(0.35), lower_shell(0.4, flip=True)
    layers = layer_surface([inner, middle], body)
    signed = layers.sample(np.array([[0.0, 0.0, -0.36], [0.0, 0.0, -0.45]]))[2]
    assert abs(signed[0] - 0.01) < 0.003 and abs(signed[1] - 0.05) < 0.003  # outside the nearer one


def test_the_layer_clearance_is_the_sources_where_less_than_the_offset_and_never_negative():
    assert np.allclose(layer_clearance(np.array([0.001, 0.02, -0.003, np.inf]), 0.004),
                       [0.001, 0.004, 0.0, 0.004])


def shell_retargeter(shell, body, body_triangles, layer_clearance=None):
    """A retargeter of a garment ``shell`` (positions, triangles) onto the same body (source and
    target alike: the result is the source's cloth, resolved)."""
    from cloth_retarget.core.binding import bind
    from cloth_retarget.core.mesh import unique_edges
    from cloth_retarget.core.options import BindOptions, RetargetOptions
    from cloth_retarget.core.retarget import RestState, Retargeter

    positions, triangles = shell
    binding = bind(positions, body, body_triangles, BindOptions(control_faces=4, max_distance=0.2))
    rest_distance = surface(body, body_triangles).sample(positions)[2]
    rest = RestState(binding, binding, body_triangles, body_triangles, triangles, unique_edges(triangles),
                     positions, positions, rest_distance, layer_clearance=layer_clearance)
    return Retargeter(rest, RetargetOptions(body_oriented_smoothing=0))


def test_the_outer_of_two_shells_pushed_into_the_inner_comes_out_of_it_and_the_body_first():
    from brute_force import inside_by_parity, signed_distances

    body, body_triangles = uv_sphere(0.3, rings=16, segments=32)
    inner, outer = lower_shell(0.34), lower_shell(0.37)
    body_surface = surface(body, body_triangles)
    layers = Layers.of([inner], body_surface)
    source_layer = layers.surface(inner[0], BruteForceSurface(inner[0], layers.triangles))
    clearance = layer_clearance(source_layer.sample(outer[0])[2], 0.004)  # the source keeps 3 cm: the offset
    assert np.allclose(clearance[outer[0][:, 2] < -0.05], 0.004)
    inner_retargeter = shell_retargeter(inner, body, body_triangles)
    outer_retargeter = shell_retargeter(outer, body, body_triangles, clearance)
    # a frame where the outer shell's lower half sags 5 cm in: through the inner one, into the body
    sagging = outer[0].copy()
    low = sagging[:, 2] < -0.2
    radius = np.linalg.norm(sagging[low], axis=1, keepdims=True)
    sagging[low] *= (radius - 0.1) / radius
    inner_result = inner_retargeter.frame(body, inner[0], body_surface).cloth
    frame_layers = layers.surface(inner_result, BruteForceSurface(inner_result, layers.triangles))
    plain = outer_retargeter.frame(body, sagging, body_surface)  # without the layer: out of the body only
    result = outer_retargeter.frame_from(outer_retargeter.source.frame(body, sagging), body_surface,
                                         frame_layers)
    # the brute force's side: the normals
    beneath = signed_distances(result.cloth, inner_result, layers.triangles)
    over = np.abs(result.cloth[:, 2]) > 0.05  # (near the rim the nearest point is the inner's border)
    assert (beneath[over & low] > 0.004 - 5e-4).all(), beneath[over & low].min()
    assert (signed_distances(plain.cloth, inner_result, layers.triangles)[over & low] <
            -0.01).any(), "it was inside"
    assert not inside_by_parity(result.cloth, body, body_triangles).any(), "the body first"
    assert layer_penetration(result.layer_distance) == 0


def test_the_frames_layer_distances_are_those_of_the_resolved_cloth():
    """A folded inner shell close to the body, the outer sagging through both: the distances the
    frame reports are those of where each vertex ended, pushed by the garment beneath and then
    by the body (against the brute force's), exact within the clearance, lower bounds beyond."""
    from brute_force import signed_distances

    body, body_triangles = uv_sphere(0.3, rings=16, segments=32)
    body_surface = surface(body, body_triangles)
    inner_positions, inner_triangles = lower_shell(0.32)
    height = inner_positions[:, 2]
    wrinkled = inner_positions * (1 + 0.04 * np.sin(80 * height) * (height < -0.05))[:, None]  # steep folds
    outer = lower_shell(0.33)
    layers = Layers.of([(wrinkled, inner_triangles)], body_surface)
    frame_layers = layers.surface(wrinkled, BruteForceSurface(wrinkled, layers.triangles))
    clearance = np.full(len(outer[0]), 0.004)
    retargeter = shell_retargeter(outer, body, body_triangles, clearance)
    sagging = outer[0] * np.where(outer[0][:, 2] < -0.1, 0.9, 1.0)[:, None]  # 3 cm in: into the body
    result = retargeter.frame_from(retargeter.source.frame(body, sagging), body_surface, frame_layers)
    exact = signed_distances(result.cloth, wrinkled, layers.triangles)
    near = result.layer_distance < 0.004 - 1e-6  # where the frame's distances are exact (else lower bounds)
    assert near.any()
    np.testing.assert_allclose(result.layer_distance[near], exact[near], atol=1e-6)
    assert (result.layer_distance <= exact
            + 1e-6)[np.isfinite(result.layer_distance)].all(), "lower bounds elsewhere"


def test_a_vertex_beside_the_garment_beneath_is_measured_again_wherever_it_moves():
    """Beside the rim there is no distance to bound a move by: a vertex 2 cm above the inner
    shell's rim moved 3 cm down, to 2 cm behind the shell, is found inside it."""
    from cloth_retarget.core.collision import Proximity

    from brute_force import signed_distances

    body = surface(*uv_sphere(0.3, rings=16, segments=32))
    positions, triangles = lower_shell(0.35)
    inner = layer_surface([(positions, triangles)], body)
    beside = np.array([[0.33, 0.0, 0.02]])
    proximity = Proximity(inner, beside)
    assert np.isinf(proximity.signed).all()
    behind = np.array([[0.33, 0.0, -0.01]])
    signed = proximity.update(behind, np.array([0.004]))
    expected = signed_distances(behind, positions, Layers.of([(positions, triangles)], body).triangles)
    assert signed[0] < -0.01 and abs(signed[0] - expected[0]) < 1e-9
