"""Blender's BVH trees behind the core's queries give exactly the answers of trying everything."""

import bpy
import numpy as np
import pytest

from cloth_retarget.blender.mesh_io import MeshSample, evaluated_mesh, read_topology
from cloth_retarget.blender.proximity import BVHNearestTriangles
from cloth_retarget.core.binding import nearest_triangles
from cloth_retarget.core.mesh import closest_points_on_triangles

import blender_scene


@pytest.fixture
def body(addon):
    blender_scene.empty_scene()
    obj = blender_scene.capsule("Body", radius=0.16, height=1.6, segments=32, rings=24)
    obj.location, obj.scale = (0.3, -0.2, 0.1), (1.2, 1.2, 1.2)  # off the origin, scaled
    bpy.context.view_layer.update()
    depsgraph = bpy.context.evaluated_depsgraph_get()
    topology = read_topology(evaluated_mesh(obj, depsgraph))
    sample = MeshSample.read(obj, depsgraph)
    return BVHNearestTriangles(topology, sample.world), sample, topology


def test_binding_candidates_hold_the_k_nearest_triangles_of_an_exhaustive_search(body):
    query, sample, topology = body
    points = points_around(sample, 400, seed=3, spread=(0.6, 1.4))  # some beyond the max distance
    for k, max_distance in ((6, 0.1), (1, 0.05), (12, 0.3)):
        candidates, in_reach = query.binding_candidates(points, k, max_distance)
        exhaustive = nearest_triangles(points, sample.world, topology.triangles, k, max_distance)
        searched = nearest_triangles(points, sample.world, topology.triangles, k, max_distance, candidates)
        # the same triangles, but where two are equally near (around a shared vertex) either one, and
        # for a point out of reach, the nearest as Blender's tree finds it in single precision
        assert np.allclose(distances(points, sample, topology, searched),
                           distances(points, sample, topology, exhaustive), rtol=0,
                           atol=1e-6), (k, max_distance)
        assert (searched >= 0).sum() == (exhaustive >= 0).sum()
        assert all(len(set(row[row >= 0])) == (row >= 0).sum() for row in searched), "no triangle twice"
        assert not in_reach.all() and in_reach.any()
        assert np.array_equal(in_reach, distances(points, sample, topology, exhaustive)[:, 0] <= max_distance)


def points_around(sample, count, seed, spread):
    """``count`` points around the capsule, from ``spread`` times its half extents from its centre."""
    rng = np.random.default_rng(seed)
    directions = rng.normal(size=(count, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    return sample.world.mean(axis=0) + directions * np.array([0.25, 0.25,
                                                              1.1]) * rng.uniform(*spread, size=(count, 1))


def distances(points, sample, topology, faces):
    """Distance (N, k) from each point to each of its triangles (inf for padding)."""
    corners = [sample.world[topology.triangles[np.maximum(faces, 0), i]] for i in range(3)]
    closest, _ = closest_points_on_triangles(points[:, None, :], *corners)
    return np.where(faces >= 0, np.linalg.norm(closest - points[:, None, :], axis=2), np.inf)


def test_nearest_triangle_and_weights_give_the_nearest_point_of_an_exhaustive_search(body):
    query, sample, topology = body
    points = points_around(sample, 300, seed=5, spread=(0.8, 1.2))
    triangle, weights = query(points)
    corners = sample.world[topology.triangles[triangle]]
    found = np.einsum("nc,nci->ni", weights, corners)
    every = np.arange(len(topology.triangles))[None, :].repeat(len(points), axis=0)
    nearest = distances(points, sample, topology, every).min(axis=1)
    assert np.allclose(weights.sum(axis=1), 1.0) and (weights >= 0).all()
    # Blender's tree works in single precision: the same nearest point to within a few micrometres
    assert np.allclose(np.linalg.norm(found - points, axis=1), nearest, rtol=0, atol=5e-6)


def test_nearest_points_are_exact_on_our_triangles_of_bent_quads(addon):
    """Quads folded along their first diagonal, which Blender's own tree of the object splits
    along the other one: our query answers on our fan triangles, as trying all of them does."""
    from mathutils.bvhtree import BVHTree

    from cloth_retarget.core.collision import BruteForceSurface

    blender_scene.empty_scene()
    rng = np.random.default_rng(7)
    corners = []
    for x in range(6):
        for y in range(6):  # a square folded steeply along its 0-2 diagonal
            fold = rng.uniform(0.6, 1.0)
            corners += [(x, y, 0.0), (x + 1, y, fold), (x + 1, y + 1, 0.0), (x, y + 1, fold)]
    quads = [tuple(range(i, i + 4)) for i in range(0, len(corners), 4)]
    mesh = bpy.data.meshes.new("Folded")
    mesh.from_pydata([tuple(0.1 * np.array(c)) for c in corners], [], quads)
    obj = bpy.data.objects.new("Folded", mesh)
    bpy.context.scene.collection.objects.link(obj)
    obj.location, obj.scale = (0.5, -0.3, 0.2), (1.0, 2.0, 0.7)  # off the origin, scaled unevenly
    bpy.context.view_layer.update()
    depsgraph = bpy.context.evaluated_depsgraph_get()
    topology = read_topology(evaluated_mesh(obj, depsgraph))
    sample = MeshSample.read(obj, depsgraph)
    points = sample.world.mean(axis=0) + rng.uniform(-0.35, 0.35, size=(600, 3)) * [1, 2, 0.3]

    triangle, weights = BVHNearestTriangles(topology, sample.world)(points)
    found = np.einsum("nc,nci->ni", weights, sample.world[topology.triangles[triangle]])
    exact_triangle, exact_weights = BruteForceSurface(sample.world, topology.triangles)(points)
    exact = np.einsum("nc,nci->ni", exact_weights, sample.world[topology.triangles[exact_triangle]])
    assert np.abs(np.linalg.norm(found - points, axis=1)
                  - np.linalg.norm(exact - points, axis=1)).max() < 1e-6

    blenders = BVHTree.FromObject(obj, depsgraph)  # its own split, in object space
    local = (points - sample.matrix[:3, 3]) @ np.linalg.inv(sample.matrix[:3, :3]).T
    theirs = np.array([blenders.find_nearest(p)[0] for p in local.tolist()]) @ sample.matrix[:3, :3].T \
        + sample.matrix[:3, 3]
    off = np.abs(np.linalg.norm(theirs - points, axis=1) - np.linalg.norm(exact - points, axis=1))
    assert off.max() > 1e-3, "the scene shows the difference Blender's split makes"
