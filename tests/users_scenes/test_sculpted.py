"""A sculpted body: quads bent out of their plane, some split by Blender along the other
diagonal. The nearest points found on it are the nearest on the body's own fan
triangles (the triangles the method binds to and pushes out of), as a brute-force search finds."""

import bpy
import numpy as np

from cloth_retarget.blender.mesh_io import MeshSample, evaluated_mesh, read_topology
from cloth_retarget.blender.proximity import body_surface

import blender_scene
import user_scenes
from brute_force import closest_on_triangles, fan_triangles


def sculpted_body() -> bpy.types.Object:
    """A capsule whose vertices a sculptor moved by about a third of an edge, every way."""
    user_scenes.empty_scene()
    body = blender_scene.capsule("Sculpted", radius=0.16, height=1.6, segments=24, rings=16)
    positions = np.array([vertex.co[:] for vertex in body.data.vertices])
    positions += np.random.default_rng(1).normal(scale=0.012, size=positions.shape)
    body.data.vertices.foreach_set("co", positions.ravel())
    body.data.update()
    return body


def test_nearest_points_on_a_sculpted_body_are_the_nearest_on_its_own_triangles(addon):
    body = sculpted_body()
    depsgraph = bpy.context.evaluated_depsgraph_get()
    mesh = evaluated_mesh(body, depsgraph)
    topology, sample = read_topology(mesh), MeshSample.read(body, depsgraph)
    mesh.calc_loop_triangles()
    blenders = {tuple(sorted(triangle.vertices)) for triangle in mesh.loop_triangles}
    ours = fan_triangles(user_scenes.polygons(body))
    otherwise = sum(tuple(sorted(triangle)) not in blenders for triangle in ours)
    assert otherwise > 10, "quads Blender splits along their other diagonal"
    rng = np.random.default_rng(2)  # points up to 3 cm off the surface, where the split matters
    directions = rng.normal(size=(2000, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    points = sample.world[rng.integers(0, len(sample.world), 2000)]
    points += directions * rng.uniform(0, 0.03, (2000, 1))
    found = body_surface(topology, sample).sample(points)[0]
    closest, _ = closest_on_triangles(points, sample.world[ours])
    nearest = np.linalg.norm(closest - points[:, None], axis=2).min(axis=1)
    # Blender's tree works in single precision: the same distance to within a few micrometres
    worse = np.linalg.norm(found - points, axis=1) - nearest
    assert worse.max() < 5e-6, \
        f"{np.count_nonzero(worse > 5e-6)} points given a point up to {1000 * worse.max():.2f} mm further"
