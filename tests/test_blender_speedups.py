"""The fast paths give the same results as the plain ones (issue: speed)."""

import importlib.util

import bpy
import numpy as np
import pytest

import blender_scene
from cloth_retarget.blender import evaluation, pipeline
from cloth_retarget.blender.mesh_io import evaluated_mesh, local_positions, read_topology, world_matrix
from cloth_retarget.blender.proximity import BVHNearestTriangles
from cloth_retarget.core.pc2 import read_pc2


@pytest.fixture
def scene_objects(addon, tmp_path):
    objects = blender_scene.build(simulated=True)
    bpy.ops.ptcache.bake_all(bake=True)  # baked: the lean evaluation applies
    blender_scene.configure(objects, str(tmp_path / "lean.pc2"))
    return objects


def test_lean_evaluation_matches_the_users_scene(scene_objects, tmp_path, monkeypatch):
    job = pipeline.job_from_scene(bpy.context.scene)
    pipeline.bind(job)
    with evaluation.Evaluation(job.scene, job.objects) as lean:
        assert lean.lean
    pipeline.Task(pipeline.retarget(job)).run()
    scenes_after = {scene.name for scene in bpy.data.scenes}
    assert scenes_after == {bpy.context.scene.name}, "the evaluation scene is gone"
    cloth_modifier = scene_objects["source_cloth"].modifiers["Cloth"]
    assert cloth_modifier.collision_settings.use_collision and cloth_modifier.point_cache.is_baked
    assert [m.type for m in scene_objects["source_body"].modifiers] == ["ARMATURE", "COLLISION"]

    monkeypatch.setattr(evaluation, "unbaked_simulation_start", lambda objects: 1)  # as if unbaked
    plain_job = pipeline.Job(**{**job.__dict__, "output_path": str(tmp_path / "plain.pc2")})
    pipeline.Task(pipeline.retarget(plain_job)).run()
    lean_samples, plain_samples = read_pc2(tmp_path / "lean.pc2")[0], read_pc2(tmp_path / "plain.pc2")[0]
    assert np.abs(lean_samples - plain_samples).max() < 1e-6


def test_hinted_nearest_queries_give_the_unhinted_answer(scene_objects):
    body = scene_objects["target_body"]
    scene = bpy.context.scene
    scene.frame_set(8)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    mesh = evaluated_mesh(body, depsgraph)
    topology = read_topology(mesh)
    query = BVHNearestTriangles(body, depsgraph, topology, local_positions(mesh), world_matrix(body, depsgraph))
    rng = np.random.default_rng(4)
    points = rng.uniform([-0.3, -0.3, 0.0], [0.3, 0.3, 1.1], size=(500, 3))
    hints = rng.integers(0, len(topology.triangles), size=500)  # even poor hints only bound the search
    plain = query(points)
    hinted = query(points, hints)
    assert np.array_equal(plain[0], hinted[0]) and np.allclose(plain[1], hinted[1])


@pytest.fixture
def numpy_kernels(monkeypatch):
    """Switches the compiled kernels off for what the test runs after calling it (the fallback,
    as where numba cannot be imported), and back on afterwards."""
    from cloth_retarget.core import compiled

    def switch_off():
        monkeypatch.setenv(compiled.VARIABLE, "numpy")
        compiled.reset()

    yield switch_off
    monkeypatch.delenv(compiled.VARIABLE, raising=False)
    compiled.reset()


def test_the_compiled_kernels_give_the_mathutils_paths_cloth(scene_objects, tmp_path, numpy_kernels):
    from cloth_retarget.core import compiled

    job = pipeline.job_from_scene(bpy.context.scene)
    fast = pipeline.Task(pipeline.retarget(job, rebind=True)).run()
    numpy_kernels()
    slow_job = pipeline.Job(**{**job.__dict__, "output_path": str(tmp_path / "mathutils.pc2")})
    slow = pipeline.Task(pipeline.retarget(slow_job, rebind=True)).run()
    if importlib.util.find_spec("numba") is not None:  # (both venvs of make test have it)
        assert not [line for line in fast.warnings if line.startswith("Slower path")]
    assert f"Slower path (no compiled kernels): switched off by ${compiled.VARIABLE}" in slow.warnings
    fast_samples, slow_samples = read_pc2(job.output_path)[0], read_pc2(slow_job.output_path)[0]
    assert np.abs(fast_samples - slow_samples).max() < 1e-5
    assert fast.quality["penetration_rate"] == slow.quality["penetration_rate"]


def test_a_frames_compiled_query_is_exact_on_the_bodys_fan_triangles_and_blenders_without_numba(
        scene_objects, numpy_kernels):
    from cloth_retarget.blender import kernels
    from cloth_retarget.blender.mesh_io import MeshSample
    from cloth_retarget.core.collision import BodySurface, BruteForceSurface

    body = scene_objects["target_body"]
    scene = bpy.context.scene
    scene.frame_set(1)
    rest = MeshSample.read(body, bpy.context.evaluated_depsgraph_get())
    topology = read_topology(evaluated_mesh(body, bpy.context.evaluated_depsgraph_get()))
    kernels.nearest_query(body, bpy.context.evaluated_depsgraph_get(), topology, rest)  # the tree, built at rest
    scene.frame_set(8)  # the armature bent the body (and its quads) since
    depsgraph = bpy.context.evaluated_depsgraph_get()
    sample = MeshSample.read(body, depsgraph)
    points = np.random.default_rng(7).uniform([-0.3, -0.3, 0.0], [0.3, 0.3, 1.1], size=(500, 3))
    query = kernels.nearest_query(body, depsgraph, topology, sample)
    ours, exact = (BodySurface(sample.world, topology.triangles, nearest).sample(points)
                   for nearest in (query, BruteForceSurface(sample.world, topology.triangles)))
    assert np.abs(ours[0] - exact[0]).max() < 1e-12 and np.abs(ours[2] - exact[2]).max() < 1e-12
    numpy_kernels()
    assert isinstance(kernels.nearest_query(body, depsgraph, topology, sample), BVHNearestTriangles)
