"""The drape bench's own measure (bench/drape_effect.py): an outer garment's vertices inside the
garment beneath it, the side from its interpolated vertex normals."""

from __future__ import annotations

import numpy as np

from bench.drape_effect import layer_inside, layer_rate


def grid(size: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """A 1 m square in the z = 0 plane, its triangles facing +z."""
    x, y = np.meshgrid(np.linspace(0.0, 1.0, size), np.linspace(0.0, 1.0, size), indexing="ij")
    vertices = np.stack([x.ravel(), y.ravel(), np.zeros(size * size)], axis=1)
    i, j = np.meshgrid(np.arange(size - 1), np.arange(size - 1), indexing="ij")
    a = (i * size + j).ravel()
    quads = np.stack([a, a + size, a + size + 1, a + 1], axis=1)
    return vertices, np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])


def test_only_vertices_more_than_a_millimetre_behind_the_inner_garment_are_inside_it() -> None:
    inner, triangles = grid()
    outer = np.array([[0.3, 0.4, 0.005], [0.5, 0.5, -0.0005], [0.6, 0.2, -0.003], [0.7, 0.7, -0.02]])
    assert layer_inside(outer, inner, triangles) == 2
    flipped = triangles[:, ::-1]  # facing -z: the other side is inside
    assert layer_inside(outer, inner, flipped) == 1


def test_the_layer_rate_is_over_every_vertex_frame() -> None:
    inner, triangles = grid()
    outer = np.array([[[0.3, 0.4, 0.005], [0.6, 0.2, -0.003]], [[0.3, 0.4, 0.005], [0.6, 0.2, 0.003]]])
    assert layer_rate(outer, np.array([inner, inner]), triangles) == 0.25
