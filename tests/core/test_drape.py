"""How much of a settled cloth replaces its rest shape (core/drape.py)."""

import numpy as np
import pytest

from cloth_retarget.core import drape
from cloth_retarget.core.collision import BodySurface, BruteForceSurface
from cloth_retarget.core.mesh import edge_lengths, unique_edges

from shapes import cylinder_sleeve, rotation, uv_sphere

BODY, BODY_TRIANGLES = uv_sphere(1.0, rings=24, segments=48)


def test_the_whole_drape_where_the_cloth_rests_a_part_where_it_hangs():
    distance = np.array([0.004, 0.006, 0.012, 0.05, 0.2])  # the closest is 4 mm
    fraction = drape.drape_fractions(distance, distance, hanging=0.3)
    assert fraction[:2] == pytest.approx([1.0, 1.0])  # within twice the closest distance
    assert fraction[3:] == pytest.approx([0.3, 0.3])  # beyond five times
    assert 0.3 < fraction[2] < 1.0
    # source and target take the same fraction: the mean of their resting
    both = drape.drape_fractions(np.array([0.004, 0.004]), np.array([0.004, 0.2]), hanging=0.0)
    assert both == pytest.approx([1.0, 0.5])


def swung_tube():
    """A tube hanging around the sphere, and the same tube swung (turned about a level axis
    through its top ring), as a drape might leave a cloth: the same edge lengths."""
    rest, triangles = cylinder_sleeve(1.05, 1.6, rings=17, segments=32, z0=-1.4)
    pivot = np.array([0.0, 0.0, 0.2])
    settled = (rest - pivot) @ rotation([1.0, 0.0, 0.0], 0.3).T + pivot
    return rest, settled, unique_edges(triangles)


def test_a_blend_keeps_the_cloths_lengths_where_a_plain_one_would_shrink_them():
    rest, settled, edges = swung_tube()
    fraction = np.where(rest[:, 2] < -1.0, 0.3, 1.0)  # changes from all to a part down the tube
    blended = drape.blend_drape(rest, settled, fraction, edges)
    wanted = edge_lengths(rest, edges)  # turning the lower half kept the lengths: so must the blend
    plain = rest + fraction[:, None] * (settled - rest)
    assert np.mean(np.abs(edge_lengths(plain, edges) / wanted - 1)) > 0.01
    assert np.mean(np.abs(edge_lengths(blended, edges) / wanted - 1)) < 2e-3
    # and nearer the settled shape where it takes all of the drape
    top = rest[:, 2] > -0.4
    to_settled, to_rest = (np.linalg.norm(blended[top] - shape[top], axis=1).mean()
                           for shape in (settled, rest))
    assert to_settled < 0.5 * to_rest


def test_a_blend_keeps_pinned_vertices_and_stays_out_of_the_body():
    rest, _, edges = swung_tube()
    settled = rest.copy()
    settled[:, :2] *= 0.96  # the settled tube 1 cm above the body, where it is wider
    pinned = rest[:, 2] > 0.15
    settled[pinned] = rest[pinned]
    body = BodySurface(BODY, BODY_TRIANGLES, BruteForceSurface(BODY, BODY_TRIANGLES))
    blended = drape.blend_drape(rest, settled, np.full(len(rest), 0.5), edges, body, pinned)
    assert np.abs(blended[pinned] - rest[pinned]).max() < 1e-12
    # outside the sphere (its equation, less the facets' sag of a 48 x 24 sphere)
    assert np.linalg.norm(blended, axis=1).min() > 0.995


def test_all_or_none_of_the_drape_gives_either_shape():
    rest, settled, edges = swung_tube()
    assert np.array_equal(drape.blend_drape(rest, settled, np.ones(len(rest)), edges), settled)
    assert np.array_equal(drape.blend_drape(rest, settled, np.zeros(len(rest)), edges), rest)
