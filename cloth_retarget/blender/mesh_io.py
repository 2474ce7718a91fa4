"""Meshes as Blender evaluates them (armatures, simulations, caches), as numpy arrays."""

from __future__ import annotations

from dataclasses import dataclass

import bpy
import numpy as np

from ..core.mesh import normals_to_world, to_world
from ..core.topology import Topology


def evaluated_mesh(obj: bpy.types.Object, depsgraph: bpy.types.Depsgraph) -> bpy.types.Mesh:
    """The mesh of ``obj`` after its modifiers, shape keys and caches at the current frame."""
    return obj.evaluated_get(depsgraph).data


def world_matrix(obj: bpy.types.Object, depsgraph: bpy.types.Depsgraph) -> np.ndarray:
    """The evaluated object's 4x4 world matrix (animated transforms and parents included)."""
    return np.array(obj.evaluated_get(depsgraph).matrix_world, dtype=np.float64)


def local_positions(mesh: bpy.types.Mesh) -> np.ndarray:
    """Vertex positions (V, 3) float64 in object space, read in one call from the position attribute."""
    buffer = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    if len(buffer):  # a mesh without vertices has no position attribute
        mesh.attributes["position"].data.foreach_get("vector", buffer)
    return buffer.reshape(-1, 3).astype(np.float64)


def world_normals(mesh: bpy.types.Mesh, matrix: np.ndarray) -> np.ndarray:
    """Blender's own vertex normals (V, 3) of ``mesh``, turned into world space (unit length)."""
    buffer = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertex_normals.foreach_get("vector", buffer)
    return normals_to_world(buffer.reshape(-1, 3).astype(np.float64), matrix)


@dataclass(frozen=True)
class MeshSample:
    """One object's evaluated mesh at one frame."""

    local: np.ndarray  #: (V, 3) object space
    matrix: np.ndarray  #: (4, 4) world matrix
    world: np.ndarray  #: (V, 3) world space

    @classmethod
    def read(cls, obj: bpy.types.Object, depsgraph: bpy.types.Depsgraph) -> MeshSample:
        local = local_positions(evaluated_mesh(obj, depsgraph))
        matrix = world_matrix(obj, depsgraph)
        return cls(local, matrix, to_world(local, matrix))


@dataclass(frozen=True)
class RestMesh:
    """An input's evaluated mesh at the rest frame: its connectivity and its positions."""

    topology: Topology
    sample: MeshSample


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
    return Topology.from_polygons(len(mesh.vertices), sizes, starts, corners, edges)


def new_mesh(name: str, topology: Topology, positions: np.ndarray | None = None) -> bpy.types.Mesh:
    """A new mesh ``name`` of ``topology``, its vertices at ``positions`` (N, 3) where given."""
    mesh = bpy.data.meshes.new(name)
    sizes = topology.polygon_sizes
    mesh.vertices.add(topology.num_vertices)
    if positions is not None:
        mesh.vertices.foreach_set("co", np.ascontiguousarray(positions, np.float32).ravel())
    mesh.loops.add(len(topology.corner_vertices))
    mesh.loops.foreach_set("vertex_index", topology.corner_vertices.astype(np.int32))
    mesh.polygons.add(len(sizes))
    mesh.polygons.foreach_set("loop_start", (np.cumsum(sizes) - sizes).astype(np.int32))
    mesh.update(calc_edges=True)
    return mesh


def vertex_group_weights(obj: bpy.types.Object, group_name: str) -> np.ndarray:
    """The weights (V,) of ``obj``'s vertex group ``group_name`` on its mesh before modifiers
    (0 where a vertex is not in it)."""
    index = obj.vertex_groups[group_name].index
    weights = np.zeros(len(obj.data.vertices))
    for vertex in obj.data.vertices:  # once per run or fit; there is no bulk read of weights
        for element in vertex.groups:
            if element.group == index:
                weights[vertex.index] = element.weight
    return weights
