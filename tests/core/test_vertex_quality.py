"""Per-vertex measures, colour ramps and worst frames, against computations written out here."""

import numpy as np
import pytest

from cloth_retarget.core.vertex_quality import (
    MEASURES,
    VertexQuality,
    colours,
    measure,
    ramp,
    rest_length_scale,
    srgb_to_linear,
    vertex_stretch,
)
from cloth_retarget.core.worst_frames import worst_frames


def grid(rows: int, cols: int) -> tuple[np.ndarray, np.ndarray]:
    """A flat grid of points and its edges (rows, columns and one diagonal per quad)."""
    points = np.array([(c, r, 0.0) for r in range(rows) for c in range(cols)], dtype=float)
    edges = set()
    for r in range(rows):
        for c in range(cols):
            i = r * cols + c
            if c + 1 < cols:
                edges.add((i, i + 1))
            if r + 1 < rows:
                edges.add((i, i + cols))
            if c + 1 < cols and r + 1 < rows:
                edges.add((i, i + cols + 1))
    return points, np.array(sorted(edges))


def test_vertex_stretch_is_the_mean_strain_of_each_vertexs_edges_against_the_scaled_source():
    rng = np.random.default_rng(1)
    source_rest, edges = grid(4, 5)
    target_rest = 0.7 * source_rest + rng.normal(scale=0.02, size=source_rest.shape)
    source = source_rest + rng.normal(scale=0.05, size=source_rest.shape)
    target = target_rest + rng.normal(scale=0.05, size=source_rest.shape)
    scale = rest_length_scale(source_rest, target_rest, edges)
    got = vertex_stretch(target, source, edges, scale)

    per_vertex: dict[int, list[float]] = {}
    for a, b in edges.tolist():
        ratio = np.linalg.norm(target_rest[a]
                               - target_rest[b]) / np.linalg.norm(source_rest[a] - source_rest[b])
        strain = np.linalg.norm(target[a] - target[b]) / (ratio * np.linalg.norm(source[a] - source[b])) - 1
        per_vertex.setdefault(a, []).append(strain)
        per_vertex.setdefault(b, []).append(strain)
    expected = np.array([np.mean(per_vertex[i]) for i in range(len(source))])
    assert np.allclose(got, expected, atol=1e-12)


def test_a_garment_scaled_like_the_source_has_no_stretch_and_an_isolated_vertex_none():
    source_rest, edges = grid(3, 3)
    points = np.vstack([source_rest, [[9.0, 9.0, 9.0]]])  # vertex 9 has no edges
    target = 1.3 * points
    stretch = vertex_stretch(target, points, edges, rest_length_scale(points, target, edges))
    assert np.allclose(stretch, 0.0) and stretch[9] == 0.0
    doubled = vertex_stretch(2 * target, points, edges, rest_length_scale(points, target, edges))
    assert np.allclose(doubled[:9], 1.0)


def test_push_is_how_far_each_vertex_moved_and_distance_is_passed_through():
    cloth = np.array([[0.0, 0, 0], [1, 1, 1], [2, 0, 0]])
    transferred = np.array([[0.0, 0, 0], [1, 1, 0], [2, 0.3, 0.4]])
    signed = np.array([-0.01, 0.0, 0.2])
    _, edges = grid(1, 3)
    quality = VertexQuality.of(cloth, signed, transferred, cloth, edges, np.ones(len(edges)))
    assert np.allclose(quality.push, [0.0, 1.0, 0.5])
    assert quality.values["DISTANCE"] is signed


def test_ramps_at_their_stops_and_beyond():
    red, dark_red, yellow, blue = (1, 0, 0), (0.45, 0, 0), (1, 0.9, 0), (0.1, 0.25, 1)
    distance = ramp("DISTANCE", np.array([-0.5, -0.03, -1e-6, 0.0, 0.03, 0.3]), 0.03)
    assert np.allclose(distance, [dark_red, dark_red, red, yellow, blue, blue], atol=1e-3)
    assert (distance[:3, 1:] < 0.01).all(), "inside is red, whatever the depth"
    violet, white, orange = (0.5, 0.2, 0.95), (0.95, 0.95, 0.95), (1, 0.45, 0)
    stretch = ramp("STRETCH", np.array([-0.2, -0.05, 0.0, 0.025, 0.05, 3.0]), 0.05)
    assert np.allclose(stretch, [violet, violet, white, np.mean([white, orange], axis=0), orange, orange])
    magenta = (0.85, 0.1, 0.75)
    assert np.allclose(ramp("PUSH", np.array([0.0, 0.005, 0.01, 0.5]), 0.01),
                       [white, np.mean([white, magenta], axis=0), magenta, magenta])


def test_colours_are_linear_rgba_for_a_float_colour_attribute():
    assert np.allclose(srgb_to_linear(np.array([0.0, 0.04, 0.5, 1.0])), [0.0, 0.04 / 12.92, 0.21404, 1.0],
                       atol=1e-5)
    rgba = colours("DISTANCE", np.array([0.0, 0.03]), 0.03)
    assert rgba.dtype == np.float32 and rgba.shape == (2, 4) and np.all(rgba[:, 3] == 1.0)
    assert np.allclose(rgba[1, :3], [((0.1 + 0.055) / 1.055) ** 2.4,
                                     ((0.25 + 0.055) / 1.055) ** 2.4, 1.0], atol=1e-6)


def test_each_measure_has_a_legend_with_its_scale():
    assert measure("DISTANCE").legend(0.03)[-1] == "blue: 3 cm away or more"
    assert measure("STRETCH").legend(5.0)[0] == "violet: 5 % shorter than the source"
    assert measure("PUSH").legend(0.005)[-1] == "magenta: pushed 5 mm or more"
    assert measure("STRETCH").scale_in_values(5.0) == pytest.approx(0.05)
    assert {item.setting for item in MEASURES} == {"preview_distance_scale", "preview_stretch_scale",
                                                   "preview_push_scale"}


def row(cloth: str, inside_before, stretch, jitter, vertices: int = 10) -> dict:
    """A report's row of one target cloth, with its per-frame measures."""
    frames = list(range(1, len(stretch) + 1))
    return {"objects": {"target_cloth": cloth}, "vertices": vertices,
            "per_frame": {"frames": frames, "inside_before": inside_before, "stretch": stretch,
                          "jitter": jitter}}


def test_worst_frames_are_the_largest_worst_first_ties_in_frame_order():
    found = worst_frames({"rows": [row("Skirt", [0, 5, 2, None, 5, 1], [0.1, 0.3, 0.2, 0.3, 0.05, 0.0],
                                       [None, 0.002, 0.001, 0.004, 0.003, None])]})
    assert [(w.frame, w.value) for w in found["inside_before"]] == [(2, 0.5), (5, 0.5), (3, 0.2)]
    assert [w.frame for w in found["stretch"]] == [2, 4, 3]
    assert [w.frame for w in found["jitter"]] == [4, 5, 2]
    assert {w.target for ws in found.values() for w in ws} == {"Skirt"}
    quiet = worst_frames({"rows": [row("Skirt", [0, 0], [0.0, 0.0], [None, None])]})
    assert quiet == {"inside_before": [], "stretch": [],
                     "jitter": []}, "a frame where nothing is wrong is not listed"


def test_a_crowds_worst_frames_name_the_target_worst_there():
    crowd = {"rows": [row("Man Skirt", [1, 0, 3], [0.1, 0.2, 0.1], [None, 0.01, None]),
                      row("Child Skirt", [2, 4, 0], [0.3, 0.1, 0.05], [None, 0.02, None], vertices=20)]}
    found = worst_frames(crowd, count=2)
    assert [(w.frame, w.target) for w in found["inside_before"]] == [(3, "Man Skirt"), (2, "Child Skirt")]
    assert [(w.frame, w.target) for w in found["stretch"]] == [(1, "Child Skirt"), (2, "Man Skirt")]
    assert [(w.frame, w.target, w.value) for w in found["jitter"]] == [(2, "Child Skirt", 0.02)]
