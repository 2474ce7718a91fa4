"""The measures of bench/looks_simulated (measures.py, garments.py; surfaces.py where bpy is
there) against hand computations."""

import math

import numpy as np
import pytest

from bench.looks_simulated import garments, measures


def square_grid(n: int = 4, size: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An n x n grid of points in the plane z = 0: its vertices, quads and edges."""
    x, y = np.meshgrid(np.linspace(0, size, n), np.linspace(0, size, n), indexing="ij")
    vertices = np.stack([x.ravel(), y.ravel(), np.zeros(n * n)], axis=1)
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    a = (i * n + j).ravel()
    quads = np.stack([a, a + n, a + n + 1, a + 1], axis=1)
    edges = np.unique(np.sort(np.concatenate([quads[:, [k, (k + 1) % 4]] for k in range(4)]), axis=1), axis=0)
    return vertices, quads, edges


def test_the_distance_of_identical_motions_is_zero_and_of_a_shifted_one_the_shift():
    rng = np.random.default_rng(0)
    motion = rng.normal(size=(5, 30, 3))
    assert np.array_equal(measures.distance(motion, motion), np.zeros(5))
    shift = np.array([0.003, -0.004, 0.0])  # 5 mm
    assert measures.distance(motion + shift, motion) == pytest.approx(np.full(5, 0.005))


def test_the_strain_of_a_uniformly_scaled_mesh_is_the_scale_less_one():
    vertices, _, edges = square_grid()
    frames = np.stack([vertices, 1.1 * vertices, 0.95 * vertices])
    strain = measures.edge_strain(frames, edges, vertices)
    assert strain == pytest.approx(np.array([[0.0], [0.1], [-0.05]]) * np.ones((1, len(edges))))
    result = measures.stretch(strain)
    assert result["mean"] == pytest.approx((0.0 + 0.1 + 0.05) / 3)
    assert result["per_frame"] == pytest.approx([0.0, 0.1, 0.05])
    assert result["p99"] == pytest.approx(0.1)


def test_the_strain_of_one_stretched_edge():
    rest = np.array([[0.0, 0, 0], [1.0, 0, 0], [1.0, 2.0, 0]])
    edges = np.array([[0, 1], [1, 2]])
    moved = rest.copy()
    moved[2, 1] = 3.0  # edge 1: 2 m long at rest, now 3 m: strain 0.5
    assert measures.edge_strain(moved[None], edges, rest)[0] == pytest.approx([0.0, 0.5])


def test_jitter_of_a_steady_motion_is_zero_and_of_a_flicker_its_second_difference():
    frames = np.arange(6)[:, None, None] * np.array([0.01, 0.0, 0.0]) * np.ones((1, 4, 1))
    assert measures.jitter(frames) == pytest.approx(0.0)
    flicker = frames.copy()
    flicker[1::2, :, 2] += 0.001  # up 1 mm every other frame: |x(t+1) - 2x(t) + x(t-1)| is 2 mm
    assert measures.jitter(flicker) == pytest.approx(0.002)


@pytest.mark.parametrize("shift", [-4, -1, 0, 3, 6])
def test_the_lag_of_a_shifted_sine_is_found(shift):
    t = np.arange(100)  # four whole periods: each shifted sine has the same std
    reference = np.sin(2 * np.pi * t / 25)
    lagging = np.sin(2 * np.pi * (t - shift) / 25)  # the same swing, ``shift`` frames later
    assert measures.best_lag(lagging, reference) == shift
    assert measures.amplitude_ratio(2 * lagging, reference) == pytest.approx(2.0, rel=1e-3)


def test_the_spread_of_identical_motions_is_zero_in_every_measure():
    rng = np.random.default_rng(1)
    motion = rng.normal(size=(20, 10, 3))
    assert measures.distance(motion, motion).mean() == 0.0
    assert measures.best_lag(motion[:, 0, 0], motion[:, 0, 0]) == 0
    assert measures.amplitude_ratio(motion[:, 0, 0], motion[:, 0, 0]) == 1.0
    assert measures.rest_offset(motion, motion[0]) == 0.0


def test_sideways_is_measured_in_the_body_s_facing_frame():
    # a root turning 90 degrees to its left over the frames, standing at (1, 2, 1)
    angles = np.radians([0.0, 45.0, 90.0])
    roots = np.tile(np.eye(4), (3, 1, 1))
    for f, a in enumerate(angles):
        roots[f, :3, :3] = [[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]]
        roots[f, :3, 3] = (1.0, 2.0, 1.0)
    heads, lefts = measures.facing_frames(roots)
    assert lefts[2] == pytest.approx([0.0, 1.0, 0.0])  # its left was +X, turned to +Y
    # a point 0.3 m to the body's left at each frame, and 0.2 m below its root
    points = heads + 0.3 * lefts + np.array([0.0, 0.0, -0.2])
    assert measures.sideways(points, heads, lefts) == pytest.approx([0.3, 0.3, 0.3])


def test_hem_sideways_of_a_ring_swinging_with_its_body_is_its_own_swing():
    ring = np.stack([np.cos(np.linspace(0, 2 * np.pi, 8, endpoint=False)),
                     np.sin(np.linspace(0, 2 * np.pi, 8, endpoint=False)), np.zeros(8)], axis=1)
    swing = 0.05 * np.sin(np.arange(10) / 2)
    positions = ring[None] + np.stack([swing, np.zeros(10), np.zeros(10)], axis=1)[:, None, :]
    roots = np.tile(np.eye(4), (10, 1, 1))
    assert measures.hem_sideways(positions, np.arange(8), roots) == pytest.approx(swing)


def test_the_hem_is_the_lowest_boundary_loop_of_a_tube():
    rows, columns = 5, 12
    angles = np.linspace(0, 2 * np.pi, columns, endpoint=False)
    vertices = np.array([(math.cos(a), math.sin(a), -r) for r in range(rows) for a in angles])
    faces = garments.grid_faces(rows, columns, closed=True)
    loops = measures.boundary_loops(faces)
    assert sorted(len(loop) for loop in loops) == [columns, columns]
    hem = measures.lowest_loop(faces, vertices)
    assert sorted(hem.tolist()) == list(range((rows - 1) * columns, rows * columns))


def test_a_sheet_has_one_boundary_loop_round_its_edge():
    _, quads, _ = square_grid(4)
    loop, = measures.boundary_loops(quads)
    assert len(loop) == 12  # 4 x 4 points: 12 on the border


def test_a_skirt_grid_clears_a_cylinder_body_and_faces_outwards():
    # a body: points on a vertical cylinder of radius 0.15 about (0.5, 0.5)
    angles, heights = np.meshgrid(np.linspace(0, 2 * np.pi, 90), np.linspace(0.4, 1.1, 60))
    angles, heights = angles.ravel(), heights.ravel()
    body = np.stack([0.5 + 0.15 * np.cos(angles), 0.5 + 0.15 * np.sin(angles), heights], axis=1)
    cut = garments.Cut(top=1.0, bottom=0.5, rows=11, columns=24, flare=0.0, clearance=0.01)
    skirt = garments.grid_garment(cut, np.array([0.5, 0.5]), [(body, cut.clearance)])
    radius = np.linalg.norm(skirt.vertices[:, :2] - 0.5, axis=1)
    assert radius == pytest.approx(np.full(len(radius), 0.16), abs=1e-4)  # the hull of 90 points round
    assert skirt.pinned.sum() == 2 * 24 and sorted(skirt.hem.tolist()) == list(range(10 * 24, 11 * 24))
    corners = skirt.vertices[skirt.faces[:, :3]]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    assert (np.einsum("fi,fi->f", normals[:, :2], corners[:, 0, :2] - 0.5) > 0).all()


def test_a_flared_skirt_grows_by_the_flare_below_its_top():
    cut = garments.Cut(top=1.0, bottom=0.6, rows=5, columns=16, flare=45.0, clearance=0.01)
    around = np.linspace(0, 2 * np.pi, 360)
    ring = np.stack([0.1 * np.cos(around), 0.1 * np.sin(around), np.full(360, 1.0)], axis=1)
    skirt = garments.grid_garment(cut, np.zeros(2), [(ring, cut.clearance)])
    radius = np.linalg.norm(skirt.vertices[:, :2], axis=1).reshape(5, 16)
    assert radius[:, 0] == pytest.approx(0.11 + np.array([0.0, 0.1, 0.2, 0.3, 0.4]), abs=1e-5)


def test_surface_samples_cover_a_triangle():
    triangle = np.array([[0.0, 0, 0], [1.0, 0, 0], [0.0, 1.0, 0]])
    samples = garments.surface_samples(triangle, np.array([[0, 1, 2]]), per_side=2)
    assert len(samples) == 6
    assert {tuple(p) for p in samples.round(6).tolist()} >= {tuple(p) for p in triangle.tolist()}


def test_depth_behind_a_closed_box_and_beside_an_open_sheet():
    pytest.importorskip("bpy")
    from bench.looks_simulated import surfaces

    # a unit cube, triangles winding outwards
    box = np.array([[x, y, z] for x in (0.0, 1.0) for y in (0.0, 1.0) for z in (0.0, 1.0)])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    triangles = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])
    cube = surfaces.Surface(triangles, open_surface=False)
    depth, = cube.depths(box, [np.array([[0.5, 0.5, 0.9], [0.5, 0.5, 1.2], [0.2, 0.5, 0.5]])])
    assert depth == pytest.approx([0.1, 0.0, 0.2], abs=1e-6)
    under_the_lid = np.array([[[0.5, 0.5, 0.9995]], [[0.5, 0.5, 0.99]]])  # 0.5 mm, then 10 mm deep
    result = surfaces.inside(cube, {"row": (under_the_lid, np.stack([box, box]))})["row"]
    assert result["rate"] == pytest.approx(0.5) and result["worst"] == pytest.approx(0.01, abs=1e-6)
    # a sheet (z = 0, normals up): below it is behind, beyond its rim is beside
    vertices, quads2, _ = square_grid(3)
    sheet_triangles = np.concatenate([quads2[:, [0, 1, 2]], quads2[:, [0, 2, 3]]])
    sheet = surfaces.Surface(sheet_triangles, open_surface=True)
    depth, = sheet.depths(vertices, [np.array([[0.5, 0.5, -0.02], [1.3, 0.5, -0.02]])])
    assert depth == pytest.approx([0.02, 0.0], abs=1e-6)


def test_the_reach_of_a_square_s_hull_is_its_distance_from_the_axis():
    corners = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0], [0.0, 0.5], [0.2, -0.3]])
    hull = garments.convex_hull(corners)
    assert len(hull) == 4
    reach = garments.hull_reach(hull, np.zeros(2), np.radians([0.0, 45.0, 90.0, 180.0]))
    assert reach == pytest.approx([1.0, math.sqrt(2), 1.0, 1.0])
    # off centre: towards +x from (0.5, 0) the side at x = 1 is 0.5 away
    assert garments.hull_reach(hull, np.array([0.5, 0.0]), np.array([0.0]))[0] == pytest.approx(0.5)


def test_a_point_outside_a_box_with_a_face_turned_inwards_is_not_inside():
    pytest.importorskip("bpy")
    from bench.looks_simulated import surfaces

    box = np.array([[x, y, z] for x in (0.0, 1.0) for y in (0.0, 1.0) for z in (0.0, 1.0)])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    triangles = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])
    triangles[-4:] = triangles[-4:, ::-1]  # the lid (z = 1) and the side x = 1 wound inwards, as a fold would
    cube = surfaces.Surface(triangles, open_surface=False)
    depth, = cube.depths(box, [np.array([[0.5, 0.5, 1.3], [0.5, 0.5, 0.8]])])
    assert depth == pytest.approx([0.0, 0.2], abs=1e-6)  # whatever the lid's normals say


def test_the_goals_table_marks_each_goal_a_row_misses():
    from bench.looks_simulated import goals

    def row(**values):
        base = {"over_spread": 1.1, "stretch_ratio": 1.1, "p99_ratio": 1.5,
                "hem": {"lag": 1, "amplitude": 0.8}, "inside": {"rate": 0.0}, "jitter_ratio": 1.05}
        return {**base, **values}

    rows = {"source": row(), "re-simulation": row(inside={"rate": 0.001}), "spread": row(),
            "good": row(inside={"rate": 0.001}),
            "bad": row(over_spread=1.3, stretch_ratio=1.3, p99_ratio=2.1, hem={"lag": -2, "amplitude": 1.3},
                       inside={"rate": 0.002}, jitter_ratio=1.2)}
    garments = [{"layer": "Skirt", "rows": rows}]
    results = [{"name": "case", "targets": [{"target": "Man", "garments": garments}]}]
    checked = dict((tuple(key), goals) for key, goals in goals.checked(results))
    assert set(checked) == {("case", "Man", "Skirt", "good"), ("case", "Man", "Skirt", "bad")}
    assert all(met for _, met in checked[("case", "Man", "Skirt", "good")])
    assert not any(met for _, met in checked[("case", "Man", "Skirt", "bad")][:6])
    assert checked[("case", "Man", "Skirt", "bad")][6][1], "no layer beneath: nothing to miss"
    assert not checked[("case", "Man", "Skirt", "bad")][7][1]
    text = goals.markdown(results)
    assert "| case | Man | Skirt | bad | 1.30 ✗ |" in text and text.rstrip().endswith("1/8 |")
