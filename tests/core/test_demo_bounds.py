"""The demo's lower bounds for any per-vertex rescaling of our transfer (demo/bounds.py); here with
the tests that need no bpy."""

import numpy as np

from demo.bounds import transfer_bounds


def animation(seed: int = 0, frames: int = 12, vertices: int = 30):
    rng = np.random.default_rng(seed)
    body_oriented = rng.normal(size=(frames, vertices, 3))
    details = rng.normal(size=(frames, vertices, 3))
    return body_oriented, details


def test_a_resimulation_that_is_an_offset_and_rescaled_detail_is_reached_exactly():
    body_oriented, details = animation()
    offset = np.random.default_rng(1).normal(size=(30, 3))
    scale = np.linspace(0.3, 1.5, 30)
    swing = details - details.mean(axis=0)
    resim = body_oriented + offset + scale[None, :, None] * swing
    bounds = transfer_bounds(body_oriented, details, resim)
    assert bounds["fitted_offset_and_scale"] < 1e-12
    assert bounds["fitted_offset"] > 0.1  # the scale is not one: the offset alone cannot get there
    assert bounds["transferred"] > bounds["fitted_offset"]


def test_fitting_the_family_gets_nearer_than_the_transfer_it_contains():
    body_oriented, details = animation(2)
    resim = body_oriented + np.random.default_rng(3).normal(size=details.shape)  # unrelated motion
    bounds = transfer_bounds(body_oriented, details, resim)
    assert bounds["transferred"] == np.linalg.norm(body_oriented + details - resim, axis=2).mean()
    assert bounds["fitted_offset_and_scale"] <= bounds["fitted_offset"] <= bounds["transferred"]
