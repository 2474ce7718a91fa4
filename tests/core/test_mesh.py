"""Shared geometry of the core: edges of polygon meshes."""

import numpy as np

from cloth_retarget.core.mesh import unique_edges


def test_edges_of_two_triangles_each_once_lower_index_first_sorted():
    triangles = np.array([[2, 0, 1], [1, 3, 2]])
    assert unique_edges(triangles).tolist() == [[0, 1], [0, 2], [1, 2], [1, 3], [2, 3]]


def test_edges_of_a_quad_cube_are_its_twelve_edges():
    cube = np.array([[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]])
    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)])
    edges = unique_edges(cube)
    assert len(edges) == 12 and (edges[:, 0] < edges[:, 1]).all()
    assert (np.abs(corners[edges[:, 0]] - corners[edges[:, 1]]).sum(axis=1) == 1).all()  # unit cube edges


def test_edges_of_pentagons_follow_their_corners():
    pentagons = np.array([[0, 1, 2, 3, 4], [4, 3, 5, 6, 7]])
    expected = {(0, 1), (1, 2), (2, 3), (3, 4), (0, 4), (3, 5), (5, 6), (6, 7), (4, 7)}
    assert {tuple(e) for e in unique_edges(pentagons).tolist()} == expected
    assert len(unique_edges(pentagons)) == len(expected)


def test_a_body_with_faces_wound_both_ways_is_warned_about_and_one_wound_inside_out_is_not():
    from cloth_retarget.core.checks import body_warnings, open_edges

    from shapes import uv_sphere

    positions, triangles = uv_sphere(1.0, rings=12, segments=24)
    assert body_warnings("body 'B'", positions, triangles) == []
    assert body_warnings("body 'B'", positions,
                         triangles[:, ::-1]) == [], "inside out, but one way throughout"
    mixed = triangles.copy()
    mixed[:40] = mixed[:40, ::-1]
    (warning,) = body_warnings("body 'B'", positions, mixed)
    assert warning.startswith("body 'B' has faces wound both ways")
    # three neighbouring fan triangles at the pole gone: the hole's rim is two spokes and three ring edges
    assert open_edges(triangles[3:]) == 5 and open_edges(triangles) == 0
