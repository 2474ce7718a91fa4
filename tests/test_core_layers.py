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
    keep = positions[:, 2] <= 1e-9
    index = np.cumsum(keep) - 1
    kept = triangles[keep[triangles].all(axis=1)]
    kept = index[kept]
    return positions[keep], kept[:, ::-1] if flip else kept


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
    assert np.allclose(layer_clearance(np.array([0.001, 0.02, -0.003, np.inf]), 0.004), [0.001, 0.004, 0.0, 0.004])
