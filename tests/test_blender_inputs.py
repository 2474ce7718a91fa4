"""Bad input is refused with one message naming it, and changes nothing; bindings persist."""

import os

import bpy
import numpy as np
import pytest

import blender_scene
from blender_scene import FRAMES
from cloth_retarget.blender import binding_store, mesh_cache, pipeline
from cloth_retarget.blender.shape_key_cache import cache_objects


@pytest.fixture
def scene_objects(addon, tmp_path):
    objects = blender_scene.build(simulated=False, cache_dir=str(tmp_path))
    blender_scene.configure(objects, str(tmp_path / "skirt.pc2"))
    return objects


def snapshot(tmp_path):
    return (
        sorted(obj.name for obj in bpy.data.objects),
        sorted(p.name for p in tmp_path.iterdir()),
        [m.name for o in bpy.data.objects for m in o.modifiers],
        bpy.context.scene.get(binding_store.KEY) is not None,
        bpy.context.scene.frame_current,
    )


def run_operator(name):
    try:
        return getattr(bpy.ops.cloth_retarget, name)(), None
    except RuntimeError as error:  # operators report errors as RuntimeError with bpy as module
        return {"CANCELLED"}, str(error)


def make_curve():
    curve = bpy.data.objects.new("Path", bpy.data.curves.new("Path", "CURVE"))
    bpy.context.scene.collection.objects.link(curve)
    return curve


BAD_INPUTS = {
    "missing object": (lambda o, c: setattr(c, "target_body", None), "no target body set"),
    "same object twice": (lambda o, c: setattr(c, "target_body", o["source_body"]),
                          "is both the source body and the target body"),
    "empty frame range": (lambda o, c: setattr(c, "frame_end", 0), "is empty"),
    "range outside the scene": (lambda o, c: setattr(c, "frame_end", FRAMES[1] + 5),
                                "outside the scene's"),
    "rest frame outside the range": (lambda o, c: setattr(c, "rest_frame", FRAMES[1] + 1),
                                     "rest frame"),
    "output folder missing": (lambda o, c: setattr(c, "output_path", "/nonexistent/x.pc2"),
                              "does not exist"),
    "output is a folder": (lambda o, c: setattr(c, "output_path", "/tmp"), "is a folder"),
    "different cloth meshes": (
        lambda o, c: setattr(c, "target_cloth", blender_scene.tube("Other", 0.1, 0.2, 0.4, 20, 8)),
        "vertices, target cloth 'Other' has"),
    "different connectivity": (
        lambda o, c: setattr(c, "target_cloth", _shuffled(o["target_cloth"])),
        "different connectivity"),
}


def _shuffled(obj):
    """A copy of ``obj`` with the same vertex count and other faces."""
    verts = [v.co[:] for v in obj.data.vertices]
    faces = [tuple(p.vertices) for p in obj.data.polygons]
    faces[0] = (faces[0][0], faces[0][1], faces[1][2], faces[0][3])
    mesh = bpy.data.meshes.new("Shuffled")
    mesh.from_pydata(verts, [], faces)
    copy = bpy.data.objects.new("Shuffled", mesh)
    bpy.context.scene.collection.objects.link(copy)
    return copy


# Bind and Bake write no PC2, so the output path is only Retarget's business.
CASES = [(case, operator) for case in BAD_INPUTS for operator in ("bind", "bake", "retarget")
         if operator == "retarget" or not case.startswith("output")]


@pytest.mark.parametrize("case, operator", CASES)
def test_bad_input_is_refused_and_changes_nothing(scene_objects, tmp_path, case, operator):
    breaking, message = BAD_INPUTS[case]
    breaking(scene_objects, bpy.context.scene.cloth_retarget)
    before = snapshot(tmp_path)
    result, error = run_operator(operator)
    assert result == {"CANCELLED"} and message in error and "\n" not in error.strip()
    assert snapshot(tmp_path) == before


def test_only_meshes_can_be_picked_and_others_are_refused(scene_objects):
    from cloth_retarget.properties import _is_mesh

    curve = make_curve()
    assert not _is_mesh(None, curve) and _is_mesh(None, scene_objects["source_body"])
    settings = bpy.context.scene.cloth_retarget
    settings.source_body = curve  # Python can bypass the picker's filter: the job still refuses
    result, error = run_operator("bind")
    assert result == {"CANCELLED"} and "source body 'Path' is not a mesh (it is a curve)" in error


def test_a_binding_for_a_changed_mesh_is_refused(scene_objects, tmp_path):
    assert run_operator("bind")[0] == {"FINISHED"}
    body = scene_objects["target_body"]
    body.modifiers.new("Subdivide", "SUBSURF").levels = 1
    result, error = run_operator("retarget")
    assert result == {"CANCELLED"}
    assert "target body 'Child' has" in error and "when bound: bind again" in error
    assert not (tmp_path / "skirt.pc2").exists()


def test_save_and_reload_keep_binding_and_settings(scene_objects, tmp_path):
    bpy.context.scene.cloth_retarget.collision_offset = 0.007
    bpy.context.scene.cloth_retarget.detail_mode = "LOCAL"
    assert run_operator("bind")[0] == {"FINISHED"}
    stored = binding_store.load(bpy.context.scene)
    path = str(tmp_path / "scene.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=path)
    settings = bpy.context.scene.cloth_retarget
    assert settings.target_cloth.name == "Skirt.child" and settings.detail_mode == "LOCAL"
    assert settings.collision_offset == pytest.approx(0.007)
    reloaded = binding_store.load(bpy.context.scene)
    for side in ("source", "target"):
        for name in ("control_faces", "slots", "coords", "weights"):
            assert np.array_equal(getattr(getattr(reloaded, side), name),
                                  getattr(getattr(stored, side), name)), (side, name)
    assert reloaded.objects["source_body"] == bpy.data.objects["Woman"]
    # retargets without binding again: the stored binding is used as it is
    job = pipeline.job_from_scene(bpy.context.scene)
    report = pipeline.Task(pipeline.run(job)).run()
    assert report.quality["frames"] == FRAMES[1] - FRAMES[0] + 1
    modifier = mesh_cache.find_modifier(bpy.data.objects["Skirt.child"])
    assert modifier.filepath == "//skirt.pc2", "relative to the saved .blend"
    assert os.path.exists(bpy.path.abspath(modifier.filepath))


def test_cache_objects_do_not_touch_the_users_meshes(scene_objects):
    meshes = {role: obj.data for role, obj in scene_objects.items()}
    positions = {role: np.array([v.co for v in m.vertices]) for role, m in meshes.items()}
    run_operator("bake")
    for role, obj in scene_objects.items():
        assert obj.data == meshes[role] and obj.data.shape_keys is None
        assert np.array_equal(np.array([v.co for v in obj.data.vertices]), positions[role])
    assert len(cache_objects()) == 2
