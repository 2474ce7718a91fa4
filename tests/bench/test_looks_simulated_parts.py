"""Garments of parts (bench/looks_simulated/tubes.py) and the measures of cloth inside its own
garment and of a garment's regions (measures.py, regions.py), against hand computations."""

import numpy as np
import pytest

from bench.looks_simulated import measures, regions, tubes
from bench.looks_simulated.garments import Cut

TRIANGLE = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


@pytest.mark.parametrize("point, closest", [
    ((0.2, 0.2, 1.0), (0.2, 0.2, 0.0)),  # above the face
    ((-1.0, -1.0, 0.3), (0.0, 0.0, 0.0)),  # beyond corner a
    ((2.0, -1.0, 0.5), (1.0, 0.0, 0.0)),  # beyond corner b
    ((-0.5, 3.0, 0.0), (0.0, 1.0, 0.0)),  # beyond corner c
    ((0.5, -1.0, 0.0), (0.5, 0.0, 0.0)),  # beyond edge ab
    ((-1.0, 0.5, 2.0), (0.0, 0.5, 0.0)),  # beyond edge ac
    ((1.0, 1.0, -0.2), (0.5, 0.5, 0.0)),  # beyond edge bc
])
def test_the_closest_point_on_a_triangle(point, closest):
    a, b, c = (np.array([corner]) for corner in TRIANGLE)
    found, weights = measures.closest_on_triangles(np.array([point]), a, b, c)
    assert found[0] == pytest.approx(closest)
    assert weights[0] @ TRIANGLE == pytest.approx(closest) and weights.sum() == pytest.approx(1.0)


def test_the_closest_point_is_no_farther_than_any_point_of_the_triangle():
    rng = np.random.default_rng(3)
    corners = rng.normal(size=(50, 3, 3))
    points = rng.normal(size=(50, 3)) * 2
    found, _ = measures.closest_on_triangles(points, corners[:, 0], corners[:, 1], corners[:, 2])
    u, v = np.meshgrid(np.linspace(0, 1, 41), np.linspace(0, 1, 41))
    keep = u + v <= 1
    weights = np.stack([1 - u[keep] - v[keep], u[keep], v[keep]], axis=1)  # (S, 3)
    samples = np.einsum("sc,tci->tsi", weights, corners)
    sampled = np.linalg.norm(samples - points[:, None], axis=2).min(axis=1)
    exact = np.linalg.norm(found - points, axis=1)
    assert (exact <= sampled + 1e-12).all() and (sampled - exact < 0.05).all()


def open_box(n: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """The unit box without its top (z = 1), each side an n x n grid, triangles facing out."""
    grid = np.linspace(0.0, 1.0, n + 1)
    s, t = (a.ravel() for a in np.meshgrid(grid, grid, indexing="ij"))
    zero, one = np.zeros_like(s), np.ones_like(s)
    sides = [np.stack(side, axis=1) for side in ((s, t, zero), (s, zero, t), (s, one, t), (zero, s, t),
                                                 (one, s, t))]
    vertices, inverse = np.unique(np.round(np.vstack(sides), 9), axis=0, return_inverse=True)
    i, j = (a.ravel() for a in np.meshgrid(np.arange(n), np.arange(n), indexing="ij"))
    corner = i * (n + 1) + j
    quads = np.stack([corner, corner + n + 1, corner + n + 2, corner + 1], axis=1)
    triangles = []
    for k in range(5):
        index = inverse.ravel()[k * (n + 1) ** 2: (k + 1) * (n + 1) ** 2]
        tris = index[np.vstack([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])]
        corners = vertices[tris]
        normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        outward = np.einsum("ti,ti->t", normal, corners.mean(axis=1) - 0.5) > 0
        triangles.append(np.where(outward[:, None], tris, tris[:, ::-1]))
    return vertices, np.vstack(triangles)


@pytest.mark.parametrize("point, depth", [
    ((0.5, 0.5, 0.3), 0.3),  # nearest the bottom
    ((0.3, 0.6, 0.8), 0.3),  # nearest a side (x = 0)
    ((0.5, 0.5, 0.002), 0.002),  # just inside: the depth itself (PART_INSIDE is the caller's)
    ((1.3, 0.5, 0.5), 0.0),  # outside a side
    ((0.5, 0.5, 1.2), 0.0),  # above the opening: the nearest point is on the rim
    ((0.5, 0.02, 1.001), 0.0),  # a hair above the opening, by a wall: beside the rim
    ((0.5, 0.02, 0.999), 0.02),  # a hair below it: behind the wall
])
def test_the_depth_behind_an_open_box(point, depth):
    vertices, triangles = open_box()
    scale = 0.3  # a box of 30 cm: no garment part is deeper than measures.PART_REACH
    normals = measures.vertex_normals(vertices, triangles)
    found = measures.depths_behind(scale * np.array([point]), scale * vertices, triangles, normals)
    assert found[0] == pytest.approx(scale * depth, abs=1e-9)


def test_deeper_than_any_garment_part_is_outside():
    vertices, triangles = open_box()
    normals = measures.vertex_normals(vertices, triangles)
    assert measures.depths_behind(np.array([[0.5, 0.5, 0.3]]), vertices, triangles, normals)[0] == 0.0


def tube_with_patch(radius: float, segments: int = 12) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An open tube (part 1, radius 0.1 along z from 0 to 1, facing out) and a triangle (part 2)
    whose corners are at ``radius`` from the axis, level with three of its faces' centres."""
    rings = 5
    phi = 2 * np.pi * np.arange(segments) / segments
    z = np.linspace(0.0, 1.0, rings)
    tube = np.stack([0.1 * np.cos(phi)[None].repeat(rings, 0), 0.1 * np.sin(phi)[None].repeat(rings, 0),
                     z[:, None].repeat(segments, 1)], axis=2).reshape(-1, 3)
    r, s = (a.ravel() for a in np.meshgrid(np.arange(rings - 1), np.arange(segments), indexing="ij"))
    a, b = r * segments + s, r * segments + (s + 1) % segments
    triangles = np.vstack([np.stack([a, b, b + segments], axis=1),
                           np.stack([a, b + segments, a + segments], axis=1)])
    middle = (phi[:3] + np.pi / segments)  # three faces' centre lines, half-way up the second ring
    patch = np.stack([radius * np.cos(middle), radius * np.sin(middle), np.full(3, 0.375)], axis=1)
    vertices = np.vstack([tube, patch])
    triangles = np.vstack([triangles, len(tube) + np.array([[0, 1, 2]])])
    parts = np.r_[np.ones(len(tube), dtype=int), 2, 2, 2]
    return vertices, triangles, parts


def test_a_part_inside_another_is_as_deep_as_its_distance_to_the_faces():
    vertices, triangles, parts = tube_with_patch(0.05)
    depth = measures.part_depths(vertices, triangles, parts)
    # the faces' planes are 0.1 cos(15 degrees) from the axis
    assert depth[parts == 2] == pytest.approx(np.full(3, 0.1 * np.cos(np.pi / 12) - 0.05))
    assert (depth[parts == 1] == 0).all(), "the tube is in front of the patch, not behind it"
    outside, _, _ = tube_with_patch(0.15)
    assert (measures.part_depths(outside, triangles, parts) == 0).all()
    # wound the other way, the same garment is read with outward -1
    assert measures.part_depths(vertices, triangles[:, ::-1], parts, outward=-1.0) == pytest.approx(depth)
    frames = measures.self_penetration(np.stack([vertices, outside]), triangles, parts)
    assert frames.shape == (2, len(vertices)) and (frames[1] == 0).all() and frames[0].max() > 0.04


def cylinder_points(start: np.ndarray, direction: np.ndarray, length: float, radius: float) -> np.ndarray:
    """Points on a cylinder round the segment from ``start`` along unit ``direction``."""
    u, v = tubes.limb_frame(direction)
    s, phi = (a.ravel() for a in np.meshgrid(np.linspace(0, length, 80), np.linspace(0, 2 * np.pi, 36)))
    return start + s[:, None] * direction + radius * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v)


def arm(side: float) -> tubes.Limb:
    root = np.array([0.15 * side, 0.0, 1.30])
    direction = np.array([side * np.sin(np.pi / 4), 0.0, -np.cos(np.pi / 4)])
    return tubes.Limb(root, direction, 0.45, cylinder_points(root, direction, 0.5, 0.05))


def checked_mesh(garment) -> None:
    """Every edge in one or two faces, each pair of faces agreeing on their shared edge."""
    faces = garment.faces
    directed = np.concatenate([faces[:, [i, (i + 1) % 4]] for i in range(4)])
    assert len(np.unique(directed, axis=0)) == len(directed), "two faces wind the same way along an edge"
    _, counts = np.unique(np.sort(directed, axis=1), axis=0, return_counts=True)
    assert counts.max() == 2
    assert np.unique(faces).tolist() == list(range(len(garment.vertices))), "every vertex in a face"


def outward_share(garment, labels: np.ndarray, part: int, centre) -> float:
    """The share of a part's faces whose normal points away from ``centre(points)``."""
    faces = garment.faces[labels[garment.faces].max(axis=1) == part]
    corners = garment.vertices[faces]
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 3] - corners[:, 0])
    middle = corners.mean(axis=1)
    return float(np.mean(np.einsum("fi,fi->f", normal, middle - centre(middle)) > 0))


def sleeved_top():
    torso = cylinder_points(np.array([0.0, 0.0, 0.85]), np.array([0.0, 0.0, 1.0]), 0.65, 0.16)
    cut = Cut(top=1.45, bottom=0.95, rows=24, columns=48, flare=0.0, clearance=0.012, pinned_rows=1)
    return tubes.sleeved_top(cut, np.zeros(2), torso, (arm(1.0), arm(-1.0)), sleeve_rings=16)


def test_a_sleeved_top_is_one_mesh_of_a_torso_and_two_sleeves_facing_out():
    garment, labels = sleeved_top()
    checked_mesh(garment)
    counts = np.bincount(labels)
    assert counts[1] == counts[2] and counts[1] % 16 == 0, "each sleeve: 16 rings of its armhole's vertices"
    assert counts[0] < 24 * 48, "the armholes' insides are taken out of the torso"
    assert outward_share(garment, labels, 0, lambda p: np.c_[np.zeros((len(p), 2)), p[:, 2]]) == 1.0

    def arm_axis(side):
        def centre(points):
            limb = arm(side)
            along = (points - limb.root) @ limb.direction
            return limb.root + along[:, None] * limb.direction
        return centre

    assert outward_share(garment, labels, 1, arm_axis(1.0)) > 0.97  # the seam's ring leans on the torso
    assert outward_share(garment, labels, 2, arm_axis(-1.0)) > 0.97
    assert garment.pinned.sum() == 48 and (garment.vertices[garment.pinned, 2] == 1.45).all()
    # each sleeve ends round its arm, at its length
    for side, part in ((1.0, 1), (-1.0, 2)):
        limb = arm(side)
        along = (garment.vertices[labels == part] - limb.root) @ limb.direction
        assert along.max() == pytest.approx(0.45)


def test_a_top_at_rest_has_no_part_inside_another_and_a_sleeve_pushed_in_has():
    garment, labels = sleeved_top()
    triangles = np.vstack([garment.faces[:, [0, 1, 2]], garment.faces[:, [0, 2, 3]]])
    assert (measures.part_depths(garment.vertices, triangles, labels) == 0).all()
    moved = garment.vertices.copy()
    sleeve = labels == 1
    moved[sleeve] += np.array([-0.12, 0.0, 0.0])  # the left sleeve's top into the torso
    depth = measures.part_depths(moved, triangles, labels)
    inside = depth > measures.PART_INSIDE
    assert inside[sleeve].sum() > 100 and not inside[labels == 2].any()


def leg(side: float) -> tubes.Limb:
    root = np.array([0.09 * side, 0.0, 0.92])
    direction = np.array([side * np.sin(np.radians(8)), 0.0, -np.cos(np.radians(8))])
    return tubes.Limb(root, direction, 0.84, cylinder_points(root, direction, 0.84, 0.06))


def trousers():
    hips = cylinder_points(np.array([0.0, 0.0, 0.85]), np.array([0.0, 0.0, 1.0]), 0.25, 0.14)
    body = np.vstack([hips, leg(1.0).points, leg(-1.0).points])
    cut = Cut(top=1.05, bottom=0.82, rows=9, columns=48, flare=0.0, clearance=0.012)
    return tubes.trousers(cut, np.zeros(2), body, (leg(1.0), leg(-1.0)), leg_rings=20, hem=0.15, flare=6.0)


def test_trousers_are_one_mesh_of_a_pelvis_and_two_legs_apart():
    garment, labels = trousers()
    checked_mesh(garment)
    counts = np.bincount(labels)
    assert counts.tolist() == [9 * 48 + 5, 20 * (24 + 1 + 5), 20 * (24 + 1 + 5)]
    assert len(garment.hem) == 2 * 30 and (garment.vertices[garment.hem, 2] == pytest.approx(0.15))
    # each leg stays on its side of the plane between them, 8 mm off it once it has left the seam
    x, z = garment.vertices[:, 0], garment.vertices[:, 2]
    assert x[labels == 1].min() > 0 and x[labels == 2].max() < 0
    below = z < 0.82 - tubes.BLEND_RINGS * (0.82 - 0.15) / 20
    assert x[(labels == 1) & below].min() >= 0.008 - 1e-9 and x[(labels == 2) & below].max() <= -0.008 + 1e-9
    triangles = np.vstack([garment.faces[:, [0, 1, 2]], garment.faces[:, [0, 2, 3]]])
    assert (measures.part_depths(garment.vertices, triangles, labels) == 0).all()
    crossed = garment.vertices.copy()
    crossed[labels == 1] -= np.array([0.2, 0.0, 0.0])  # the left leg moved into the right one
    inside = measures.part_depths(crossed, triangles, labels) > measures.PART_INSIDE
    assert inside[labels == 1].sum() > 100


def test_trousers_regions_are_the_pelvis_and_bands_of_leg_height():
    garment, labels = trousers()
    found, names = regions.region_labels("trousers", labels, garment.vertices)
    assert names == ["pelvis", "leg 0-25 %", "leg 25-50 %", "leg 50-75 %", "leg 75-100 %"]
    assert (found[labels == 0] == 0).all() and (found[labels > 0] > 0).all()
    legs = labels > 0
    heights = garment.vertices[legs, 2]
    assert heights[found[legs] == 1].min() > heights[found[legs] == 4].max()


def test_a_regions_distance_is_its_vertices_over_its_frames_and_the_spreads():
    labels = np.array([0, 0, 1, 1])
    reference = np.zeros((4, 4, 3))
    spread = reference.copy()
    spread[..., 0] = 0.001  # 1 mm everywhere
    row = reference.copy()
    row[:, 2:, 2] = 0.01  # region 1 off by 1 cm in every frame
    row[2:, :2, 2] = 0.004  # region 0 off by 4 mm in frames 3-4
    depths = {"ours": np.zeros((4, 4))}
    depths["ours"][3, 3] = 0.002  # one vertex-frame of region 1 2 mm inside another part
    found = regions.region_rows({"ours": row}, reference, spread, labels, ["a", "b"], [("late", 3, 4)], 1,
                                depths)
    a, b = found["ours"]["a"], found["ours"]["b"]
    assert a["phases"]["all"]["distance"] == pytest.approx(0.002)
    assert a["phases"]["late"]["distance"] == pytest.approx(0.004)
    assert a["phases"]["late"]["over_spread"] == pytest.approx(4.0)
    assert b["phases"]["all"]["distance"] == pytest.approx(0.01) and b["vertices"] == 2
    assert b["self"] == {"rate": pytest.approx(1 / 8), "worst": pytest.approx(0.002)}
    assert a["self"]["rate"] == 0


def test_the_depths_agree_with_the_bvh_measure_of_a_garment_beneath():
    from bench.looks_simulated import surfaces

    vertices, triangles = open_box(6)
    vertices = 0.3 * vertices
    rng = np.random.default_rng(5)
    points = rng.uniform(-0.05, 0.35, size=(300, 3))
    ours = measures.depths_behind(points, vertices, triangles, measures.vertex_normals(vertices, triangles))
    theirs = surfaces.Surface(triangles, open_surface=True).depths(vertices, [points])[0]
    assert ours == pytest.approx(theirs, abs=1e-5)
    assert (ours > 0).sum() > 50
