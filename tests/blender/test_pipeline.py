"""The add-on inside Blender (bpy as a module): operators on small generated scenes."""

import bpy
import numpy as np
import pytest

from cloth_retarget.blender import binding_store, bindings, mesh_cache, runs
from cloth_retarget.blender.errors import RetargetError
from cloth_retarget.blender.mesh_io import MeshSample, local_positions
from cloth_retarget.blender.settings import job_from_scene
from cloth_retarget.blender.shape_key_cache import cache_objects
from cloth_retarget.blender.stages import Driver
from cloth_retarget.core.pc2 import read_pc2

import blender_scene
from blender_scene import FRAMES


@pytest.fixture(params=["simulated", "captured cloth", "all captured", "alembic cloth"])
def scene_objects(request, addon, tmp_path):
    objects = blender_scene.build(simulated=request.param == "simulated", cache_dir=str(tmp_path))
    if request.param == "all captured":  # bodies and cloth as point caches: no rigs, no solver
        objects = blender_scene.captured(objects, str(tmp_path))
    if request.param == "alembic cloth":
        objects = blender_scene.from_alembic(objects, str(tmp_path))
    blender_scene.configure(objects, str(tmp_path / "skirt.pc2"))
    return objects


def evaluated_local(obj, frame):
    bpy.context.scene.frame_set(frame)
    return local_positions(obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data)


def test_operators_bind_bake_retarget_and_clear(scene_objects, tmp_path):
    target = scene_objects["target_cloth"]
    before = {obj.name for obj in bpy.data.objects}
    assert bpy.ops.cloth_retarget.bind() == {"FINISHED"}
    assert bpy.ops.cloth_retarget.bake() == {"FINISHED"}
    assert bpy.ops.cloth_retarget.retarget() == {"FINISHED"}

    modifier = mesh_cache.find_modifier(target)
    assert modifier.cache_format == "PC2" and modifier.frame_start == FRAMES[0]
    assert modifier == target.modifiers[-1]
    samples, start, _ = read_pc2(tmp_path / "skirt.pc2")
    assert samples.shape == (FRAMES[1] - FRAMES[0] + 1, len(target.data.vertices), 3)
    assert start == FRAMES[0]
    caches = {obj.get("cloth_retarget_role"): obj for obj in cache_objects()}
    assert set(caches) == {"body_oriented_source", "body_oriented_target"}
    for cache in caches.values():
        assert len(cache.data.shape_keys.key_blocks) == 1 + FRAMES[1] - FRAMES[0] + 1
    assert bpy.context.scene.frame_current == FRAMES[0], "the current frame is put back"

    assert bpy.ops.cloth_retarget.clear() == {"FINISHED"}
    assert mesh_cache.find_modifier(target) is None and not cache_objects()
    assert binding_store.load(bpy.context.scene) is None
    assert {obj.name for obj in bpy.data.objects} == before
    assert (tmp_path / "skirt.pc2").exists(), "Clear leaves files alone"


def test_mesh_cache_playback_equals_the_pc2_written(scene_objects, tmp_path):
    bpy.ops.cloth_retarget.retarget()
    samples, _, _ = read_pc2(tmp_path / "skirt.pc2")
    for index, frame in enumerate(range(FRAMES[0], FRAMES[1] + 1)):
        played = evaluated_local(scene_objects["target_cloth"], frame)
        assert np.abs(played - samples[index]).max() < 1e-6, f"frame {frame}"


def test_without_the_drape_the_rest_frame_reproduces_the_target_cloth(scene_objects, tmp_path):
    # (with it, the draped target: tests/blender/test_drape.py)
    bpy.context.scene.cloth_retarget.drape = False
    target = scene_objects["target_cloth"]
    rest = np.array([v.co for v in target.data.vertices])
    bpy.ops.cloth_retarget.retarget()
    samples, _, _ = read_pc2(tmp_path / "skirt.pc2")
    assert np.abs(samples[0] - rest).max() < 1e-6


def test_shape_key_caches_play_the_body_oriented_cloth(scene_objects, tmp_path):
    bpy.context.scene.cloth_retarget.drape = False  # its rest frame is then the cloth as made
    bpy.ops.cloth_retarget.bake()
    cache = next(o for o in cache_objects() if o["cloth_retarget_role"] == "body_oriented_target")
    rest = MeshSample.read(scene_objects["target_cloth"], bpy.context.evaluated_depsgraph_get()).world
    for frame in (FRAMES[0], 6, FRAMES[1]):
        keyed = evaluated_local(cache, frame)
        expected = np.array([v.co for v in cache.data.shape_keys.key_blocks[f"frame {frame}"].data])
        assert np.abs(keyed - expected).max() < 1e-6, f"frame {frame} plays its own shape key"
    assert np.abs(evaluated_local(cache, FRAMES[0]) - rest).max() < 1e-5
    moved = evaluated_local(cache, FRAMES[1])
    assert np.abs(moved - rest).max() > 0.01, "the body-oriented cloth follows the body"


def test_retargeted_cloth_stays_out_of_the_target_body(scene_objects, tmp_path):
    bpy.ops.cloth_retarget.retarget()
    report = Driver(runs.retarget(job_from_scene(bpy.context.scene))).run()
    assert report.rows[0].quality["penetration_rate"] == 0.0
    assert report.rows[0].quality["frames"] == FRAMES[1] - FRAMES[0] + 1


def test_rerunning_replaces_and_never_duplicates(scene_objects):
    for _ in range(2):
        bpy.ops.cloth_retarget.bake()
        bpy.ops.cloth_retarget.retarget()
    target = scene_objects["target_cloth"]
    assert [m.type for m in target.modifiers].count("MESH_CACHE") == 1
    assert len(cache_objects()) == 2
    assert len([a for a in bpy.data.actions if a.users == 0]) == 0


def test_a_moved_and_scaled_target_still_lines_up(scene_objects, tmp_path):
    for role in ("target_body", "target_cloth"):
        obj = scene_objects[role]
        obj.location = (2.0, 1.0, 0.0)
        obj.scale = (1.5, 1.5, 1.5)
    rig = bpy.data.objects.get("Child rig")
    if rig is not None:
        rig.location, rig.scale = (2.0, 1.0, 0.0), (1.5, 1.5, 1.5)
    bpy.context.view_layer.update()
    rest = np.array([v.co for v in scene_objects["target_cloth"].data.vertices])
    bpy.context.scene.cloth_retarget.drape = False  # its rest frame is then the cloth as made
    bpy.ops.cloth_retarget.retarget()
    samples, _, _ = read_pc2(tmp_path / "skirt.pc2")
    assert np.abs(samples[0] - rest).max() < 1e-5, "object-local coordinates of the target cloth"
    report = Driver(runs.retarget(job_from_scene(bpy.context.scene))).run()
    assert report.rows[0].quality["penetration_rate"] == 0.0


def test_cancelling_leaves_nothing_behind(scene_objects, tmp_path):
    job = job_from_scene(bpy.context.scene)
    Driver(bindings.bind(job)).run()
    objects_before = {obj.name for obj in bpy.data.objects}
    meshes_before = {mesh.name for mesh in bpy.data.meshes}
    task = Driver(runs.retarget(job, bake_caches=True))
    for _ in range(3):
        assert task.step()
    task.cancel()
    assert not (tmp_path / "skirt.pc2").exists() and list(tmp_path.glob("*.tmp")) == []
    assert {obj.name for obj in bpy.data.objects} == objects_before
    assert {mesh.name for mesh in bpy.data.meshes} == meshes_before
    assert mesh_cache.find_modifier(scene_objects["target_cloth"]) is None
    assert bpy.context.scene.frame_current == FRAMES[0]


def test_a_target_body_with_the_source_mesh_is_bound_to_the_same_triangles(addon, tmp_path):
    objects = blender_scene.build(simulated=False, cache_dir=str(tmp_path))
    source_body = objects["source_body"]
    twin = source_body.copy()  # the same mesh and rig, reshaped: the child's size
    twin.data = source_body.data.copy()
    twin.name = "Woman reshaped"
    twin.scale = (0.72, 0.72, 0.625)
    bpy.context.scene.collection.objects.link(twin)
    objects["target_body"] = twin
    blender_scene.configure(objects, str(tmp_path / "skirt.pc2"))
    job = job_from_scene(bpy.context.scene)
    assert Driver(bindings.bind(job)).run().corresponding_faces
    stored = binding_store.load(bpy.context.scene)
    assert np.array_equal(stored.target.faces, stored.source.faces)
    report = Driver(runs.retarget(job)).run()
    played, _, _ = read_pc2(tmp_path / "skirt.pc2")
    rest = local_positions(objects["target_cloth"].data)
    assert np.abs(played[0] - rest).max() < 1e-5, "the rest frame is still the target cloth"
    assert report.rows[0].quality["penetration_rate"] == 0.0


def test_bodies_with_different_meshes_are_bound_each_to_its_nearest(scene_objects):
    assert not Driver(bindings.bind(job_from_scene(bpy.context.scene))).run().corresponding_faces


def test_saving_in_the_middle_of_a_run_saves_the_scene_as_the_user_had_it(addon, tmp_path):
    objects = blender_scene.build(simulated=True)
    bpy.ops.ptcache.bake_all(bake=True)  # baked: the run evaluates in a scene of its own
    blender_scene.configure(objects, str(tmp_path / "first.pc2"))
    bpy.ops.cloth_retarget.retarget()  # an earlier result plays on the target cloth
    settings = bpy.context.scene.cloth_retarget
    settings.output_path = str(tmp_path / "skirt.pc2")
    scenes = {scene.name for scene in bpy.data.scenes}
    task = Driver(runs.retarget(job_from_scene(bpy.context.scene)))
    for _ in range(4):
        assert task.step()
    assert {scene.name for scene in bpy.data.scenes} != scenes, "the run evaluates in its own scene"
    assert not objects["source_cloth"].modifiers["Cloth"].collision_settings.use_collision
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "mid-run.blend"), copy=True)
    report = task.run()  # the run goes on after the save
    assert report.rows[0].quality["frames"] == FRAMES[1] - FRAMES[0] + 1
    unsaved = read_pc2(tmp_path / "skirt.pc2")[0]
    Driver(runs.retarget(job_from_scene(bpy.context.scene))).run()
    assert np.array_equal(read_pc2(tmp_path / "skirt.pc2")[0], unsaved), "the save changed no result"

    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "mid-run.blend"))
    assert {scene.name for scene in bpy.data.scenes} == scenes
    assert bpy.data.objects["Skirt"].modifiers["Cloth"].collision_settings.use_collision
    assert [m.type for m in bpy.data.objects["Woman"].modifiers] == ["ARMATURE", "COLLISION"]
    assert mesh_cache.find_modifier(bpy.data.objects["Skirt.child"]).show_viewport, "not left muted"
    assert not cache_objects() and len(bpy.data.objects) == len(objects) + 2  # and the two rigs


def test_a_cloth_played_from_alembic_has_no_pin_group_and_the_run_says_so(addon, tmp_path):
    objects = blender_scene.from_alembic(blender_scene.build(simulated=True), str(tmp_path))
    blender_scene.configure(objects, str(tmp_path / "skirt.pc2"), pin_group="pin", drape=False)
    cloth = objects["source_cloth"]
    assert not cloth.vertex_groups and [m.type for m in cloth.modifiers] == ["MESH_SEQUENCE_CACHE"]
    report = Driver(runs.retarget(job_from_scene(bpy.context.scene))).run()
    assert f"source cloth '{cloth.name}' has no vertex group 'pin': its modifier" in " ".join(report.warnings)
    assert read_pc2(tmp_path / "skirt.pc2")[0].shape[0] == FRAMES[1] - FRAMES[0] + 1
    bpy.context.scene.cloth_retarget.drape = True  # nothing pinned: nothing to hold it on the body
    report = Driver(runs.retarget(job_from_scene(bpy.context.scene))).run()
    assert report.rows[0].drape == {"skipped": "nothing pinned"} and any("not draped" in line
                                                                         for line in report.warnings)
    objects["source_cloth"].modifiers.clear()  # a cloth that plays nothing: the name is a typo
    with pytest.raises(RetargetError, match=f"source cloth '{cloth.name}' has no vertex group 'pin'$"):
        Driver(runs.retarget(job_from_scene(bpy.context.scene))).run()


@pytest.mark.parametrize("made", ["inside out", "mirrored"])
def test_a_body_made_inside_out_or_mirrored_keeps_the_cloth_outside_it(addon, tmp_path, made):
    """Its normals point in (faces wound the other way, or a negative scale): the cloth is still
    kept outside, as a test of which side a point is on that knows no normals says."""
    import bmesh

    from brute_force import fan_triangles, inside_by_parity

    objects = blender_scene.build(simulated=False, cache_dir=str(tmp_path))
    body = objects["target_body"]
    if made == "inside out":
        mesh = bmesh.new()
        mesh.from_mesh(body.data)
        bmesh.ops.reverse_faces(mesh, faces=mesh.faces)
        mesh.to_mesh(body.data)
        mesh.free()
    else:
        body.scale.x = -1.0
    blender_scene.configure(objects, str(tmp_path / "skirt.pc2"))
    report = Driver(runs.retarget(job_from_scene(bpy.context.scene))).run()
    assert report.rows[0].quality["penetration_rate"] == 0.0
    triangles = fan_triangles([tuple(p.vertices) for p in body.data.polygons])
    for frame in (3, 8, 12):
        bpy.context.scene.frame_set(frame)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        world = MeshSample.read(body, depsgraph).world
        cloth = MeshSample.read(objects["target_cloth"], depsgraph).world  # the PC2 playing
        assert not inside_by_parity(cloth, world, triangles).any(), frame
