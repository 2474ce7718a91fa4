"""The fast paths give the same results as the plain ones (each speed-up is a
rewrite of the same computation)."""

from dataclasses import replace

import bpy
import numpy as np
import pytest

from cloth_retarget.blender import bindings, evaluation, runs
from cloth_retarget.blender.mesh_io import (
    MeshSample,
    evaluated_mesh,
    local_positions,
    read_topology,
    world_matrix,
)
from cloth_retarget.blender.proximity import BVHNearestTriangles
from cloth_retarget.blender.settings import job_from_scene
from cloth_retarget.blender.stages import Driver
from cloth_retarget.core.mesh import to_world
from cloth_retarget.core.pc2 import read_pc2

import blender_scene


@pytest.fixture
def scene_objects(addon, tmp_path):
    objects = blender_scene.build(simulated=True)
    bpy.ops.ptcache.bake_all(bake=True)  # baked: the lean evaluation applies
    blender_scene.configure(objects, str(tmp_path / "lean.pc2"))
    return objects


def test_lean_evaluation_matches_the_users_scene(scene_objects, tmp_path, monkeypatch):
    job = job_from_scene(bpy.context.scene)
    Driver(bindings.bind(job)).run()
    with evaluation.Evaluation(job.scene, job.objects(job.cells[0]).values()) as lean:
        assert lean.lean
    Driver(runs.retarget(job)).run()
    scenes_after = {scene.name for scene in bpy.data.scenes}
    assert scenes_after == {bpy.context.scene.name}, "the evaluation scene is gone"
    cloth_modifier = scene_objects["source_cloth"].modifiers["Cloth"]
    assert cloth_modifier.collision_settings.use_collision and cloth_modifier.point_cache.is_baked
    assert [m.type for m in scene_objects["source_body"].modifiers] == ["ARMATURE", "COLLISION"]

    monkeypatch.setattr(evaluation, "unbaked_simulation_start", lambda objects: 1)  # as if unbaked
    plain_job = replace(job, targets=(replace(job.targets[0], outputs=(str(tmp_path / "plain.pc2"),)),))
    Driver(runs.retarget(plain_job)).run()
    lean_samples, plain_samples = read_pc2(tmp_path / "lean.pc2")[0], read_pc2(tmp_path / "plain.pc2")[0]
    assert np.abs(lean_samples - plain_samples).max() < 1e-6


def test_hinted_nearest_queries_give_the_unhinted_answer(scene_objects):
    body = scene_objects["target_body"]
    scene = bpy.context.scene
    scene.frame_set(8)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    mesh = evaluated_mesh(body, depsgraph)
    topology = read_topology(mesh)
    query = BVHNearestTriangles(topology, to_world(local_positions(mesh), world_matrix(body, depsgraph)))
    rng = np.random.default_rng(4)
    points = rng.uniform([-0.3, -0.3, 0.0], [0.3, 0.3, 1.1], size=(500, 3))
    hints = rng.integers(0, len(topology.triangles), size=500)  # even poor hints only bound the search
    plain = query(points)
    hinted = query(points, hints)
    assert np.array_equal(plain[0], hinted[0]) and np.allclose(plain[1], hinted[1])


def test_a_baked_cloth_that_others_collide_with_is_read_as_baked_in_any_order(scene_objects):
    """A Collision modifier after the Cloth (an inner garment): the lean evaluation reads its bake,
    whichever frame comes first (as a worker process starting in the middle of the range does)."""
    cloth = scene_objects["source_cloth"]
    bpy.ops.ptcache.free_bake_all()
    cloth.modifiers.new("Collision", "COLLISION")
    bpy.ops.ptcache.bake_all(bake=True)
    scene = bpy.context.scene
    baked = {}
    for frame in (4, 9):
        scene.frame_set(frame)
        baked[frame] = MeshSample.read(cloth, bpy.context.evaluated_depsgraph_get()).world
    for order in ((9, 4), (4, 9)):
        with evaluation.Evaluation(scene, [cloth]) as lean:
            assert lean.lean
            for frame in order:
                read = MeshSample.read(lean.object(cloth), lean.go(frame)).world
                assert np.array_equal(read, baked[frame]), (order, frame)
    assert [m.type for m in cloth.modifiers] == ["CLOTH", "COLLISION"]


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

    job = job_from_scene(bpy.context.scene)
    fast = Driver(runs.retarget(job, rebind=True)).run()
    numpy_kernels()
    slow_job = replace(job, targets=(replace(job.targets[0], outputs=(str(tmp_path / "mathutils.pc2"),)),))
    slow = Driver(runs.retarget(slow_job, rebind=True)).run()
    # (make test installs numba)
    assert not [line for line in fast.warnings if line.startswith("Slower path")]
    assert f"Slower path (no compiled kernels): switched off by ${compiled.VARIABLE}" in slow.warnings
    fast_samples, slow_samples = (read_pc2(run.output(run.cells[0]))[0] for run in (job, slow_job))
    assert np.abs(fast_samples - slow_samples).max() < 1e-5
    assert fast.rows[0].quality["penetration_rate"] == slow.rows[0].quality["penetration_rate"]


def test_a_frames_compiled_query_is_exact_on_the_bodys_fan_triangles_and_blenders_without_numba(
        scene_objects, numpy_kernels):
    from cloth_retarget.blender.proximity import nearest_query
    from cloth_retarget.core.collision import BodySurface, BruteForceSurface

    body = scene_objects["target_body"]
    scene = bpy.context.scene
    scene.frame_set(1)
    rest = MeshSample.read(body, bpy.context.evaluated_depsgraph_get())
    topology = read_topology(evaluated_mesh(body, bpy.context.evaluated_depsgraph_get()))
    nearest_query(topology, rest.world)  # the tree, built at rest
    scene.frame_set(8)  # the armature bent the body (and its quads) since
    depsgraph = bpy.context.evaluated_depsgraph_get()
    sample = MeshSample.read(body, depsgraph)
    points = np.random.default_rng(7).uniform([-0.3, -0.3, 0.0], [0.3, 0.3, 1.1], size=(500, 3))
    query = nearest_query(topology, sample.world)
    ours, exact = (BodySurface(sample.world, topology.triangles, nearest).sample(points)
                   for nearest in (query, BruteForceSurface(sample.world, topology.triangles)))
    assert np.abs(ours[0] - exact[0]).max() < 1e-12 and np.abs(ours[2] - exact[2]).max() < 1e-12
    numpy_kernels()
    assert isinstance(nearest_query(topology, sample.world), BVHNearestTriangles)
