"""Meshes as Blender evaluates them (armatures, simulations, caches), as numpy arrays."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import bpy
import numpy as np


@dataclass(frozen=True)
class Topology:
    """Connectivity of an evaluated mesh, fixed over the animation.

    ``triangles`` (T, 3) fan-triangulate every polygon the same way whatever its shape, so two
    meshes with the same polygons get the same triangles; ``triangle_polygons`` (T,) maps each
    triangle to its polygon (the index Blender's BVH trees report); ``edges`` (E, 2) sorted.
    """

    num_vertices: int
    polygon_sizes: np.ndarray
    corner_vertices: np.ndarray
    triangles: np.ndarray
    triangle_polygons: np.ndarray
    edges: np.ndarray

    @cached_property
    def polygon_triangles(self) -> np.ndarray:
        """Triangles of each polygon (P, max polygon size - 2), padded with -1."""
        counts = np.maximum(self.polygon_sizes - 2, 0)
        table = np.full((len(counts), max(int(counts.max(initial=1)), 1)), -1, dtype=np.int64)
        first = np.concatenate([[0], np.cumsum(counts)[:-1]])
        column = np.arange(len(self.triangles)) - first[self.triangle_polygons]
        table[self.triangle_polygons, column] = np.arange(len(self.triangles))
        return table

    def same_connectivity(self, other: Topology) -> bool:
        return (
            self.num_vertices == other.num_vertices
            and np.array_equal(self.polygon_sizes, other.polygon_sizes)
            and np.array_equal(self.corner_vertices, other.corner_vertices)
        )


def evaluated_mesh(obj: bpy.types.Object, depsgraph: bpy.types.Depsgraph) -> bpy.types.Mesh:
    """The mesh of ``obj`` after its modifiers, shape keys and caches at the current frame."""
    return obj.evaluated_get(depsgraph).data


def world_matrix(obj: bpy.types.Object, depsgraph: bpy.types.Depsgraph) -> np.ndarray:
    """The evaluated object's 4x4 world matrix (animated transforms and parents included)."""
    return np.array(obj.evaluated_get(depsgraph).matrix_world, dtype=np.float64)


def local_positions(mesh: bpy.types.Mesh) -> np.ndarray:
    """Vertex positions (V, 3) float64 in object space, read in one call from the position attribute."""
    buffer = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.attributes["position"].data.foreach_get("vector", buffer)
    return buffer.reshape(-1, 3).astype(np.float64)


def world_normals(mesh: bpy.types.Mesh, matrix: np.ndarray) -> np.ndarray:
    """Blender's own vertex normals (V, 3) of ``mesh``, turned into world space (unit length)."""
    buffer = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertex_normals.foreach_get("vector", buffer)
    normals = buffer.reshape(-1, 3).astype(np.float64) @ np.linalg.inv(matrix[:3, :3])
    return normals / np.maximum(np.linalg.norm(normals, axis=1), 1e-12)[:, None]


def to_world(local: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    return local @ matrix[:3, :3].T + matrix[:3, 3]


def to_local(world: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    return (world - matrix[:3, 3]) @ np.linalg.inv(matrix[:3, :3]).T


def world_positions(obj: bpy.types.Object, depsgraph: bpy.types.Depsgraph) -> np.ndarray:
    """Evaluated vertex positions (V, 3) in world space (scene units)."""
    return to_world(local_positions(evaluated_mesh(obj, depsgraph)), world_matrix(obj, depsgraph))


def read_topology(mesh: bpy.types.Mesh) -> Topology:
    """The connectivity of ``mesh`` (an evaluated mesh: see :func:`evaluated_mesh`)."""
    num_polygons = len(mesh.polygons)
    sizes = np.empty(num_polygons, dtype=np.int64)
    mesh.polygons.foreach_get("loop_total", sizes)
    starts = np.empty(num_polygons, dtype=np.int64)
    mesh.polygons.foreach_get("loop_start", starts)
    corners = np.empty(len(mesh.loops), dtype=np.int64)
    mesh.loops.foreach_get("vertex_index", corners)
    edges = np.empty(len(mesh.edges) * 2, dtype=np.int64)
    mesh.edges.foreach_get("vertices", edges)
    edges = np.unique(np.sort(edges.reshape(-1, 2), axis=1), axis=0)
    # Fan triangles (c0, c_i, c_i+1) for i = 1 .. size - 2 of every polygon.
    fans = np.maximum(sizes - 2, 0)
    polygon = np.repeat(np.arange(num_polygons), fans)
    step = np.arange(len(polygon)) - np.repeat(np.cumsum(fans) - fans, fans)
    first = starts[polygon]
    triangles = np.stack(
        [corners[first], corners[first + 1 + step], corners[first + 2 + step]], axis=1
    )
    return Topology(
        num_vertices=len(mesh.vertices),
        polygon_sizes=sizes,
        corner_vertices=corners,  # Blender keeps corners in polygon order
        triangles=triangles,
        triangle_polygons=polygon,
        edges=edges,
    )


def body_height(positions: np.ndarray) -> float:
    """Height (z extent, scene units) of a body: what jitter is normalised by."""
    return float(np.ptp(positions[:, 2])) if len(positions) else 1.0
