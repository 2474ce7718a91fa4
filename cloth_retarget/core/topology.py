"""Connectivity of a polygon mesh as the method uses it: fan triangles and edges."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class Topology:
    """Connectivity of a mesh, fixed over the animation.

    ``triangles`` (T, 3) fan-triangulate every polygon the same way whatever its shape, so two
    meshes with the same polygons get the same triangles (and one mesh the same ones at every
    frame); ``edges`` (E, 2) sorted, lower index first.
    """

    num_vertices: int
    polygon_sizes: np.ndarray
    corner_vertices: np.ndarray
    triangles: np.ndarray
    edges: np.ndarray

    @classmethod
    def from_polygons(cls, num_vertices: int, polygon_sizes: np.ndarray, loop_starts: np.ndarray,
                      corner_vertices: np.ndarray, edges: np.ndarray) -> Topology:
        """From a mesh's polygon sizes and first corners (P,), the corners' vertices (L,) in
        polygon order (as Blender keeps them) and its edges (E, 2) in any order."""
        # Fan triangles (c0, c_i, c_i+1) for i = 1 .. size - 2 of every polygon.
        fans = np.maximum(polygon_sizes - 2, 0)
        polygon = np.repeat(np.arange(len(polygon_sizes)), fans)
        step = np.arange(len(polygon)) - np.repeat(np.cumsum(fans) - fans, fans)
        first = loop_starts[polygon]
        triangles = np.stack([corner_vertices[first], corner_vertices[first + 1 + step],
                              corner_vertices[first + 2 + step]], axis=1)
        edges = np.unique(np.sort(np.asarray(edges).reshape(-1, 2), axis=1), axis=0)
        return cls(num_vertices, polygon_sizes, corner_vertices, triangles, edges)

    @classmethod
    def of_triangles(cls, num_vertices: int, triangles: np.ndarray) -> Topology:
        """The connectivity of a mesh of ``triangles`` (T, 3) alone (each its own polygon)."""
        return cls.from_polygons(num_vertices, np.full(len(triangles), 3), 3 * np.arange(len(triangles)),
                                 triangles.ravel(), triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2))

    @cached_property
    def triangle_list(self) -> list[list[int]]:
        """``triangles`` as lists (what C functions taking sequences want, made once)."""
        return self.triangles.tolist()

    def same_connectivity(self, other: Topology) -> bool:
        return (
            self.num_vertices == other.num_vertices
            and np.array_equal(self.polygon_sizes, other.polygon_sizes)
            and np.array_equal(self.corner_vertices, other.corner_vertices)
        )
