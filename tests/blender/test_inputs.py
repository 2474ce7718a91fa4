"""Bad input is refused with one message naming it, before anything is written, and changes
nothing; problems that leave the results finite are warned about; bindings persist."""

import math
import os

import bpy
import numpy as np
import pytest

from cloth_retarget.blender import binding_store, mesh_cache, runs
from cloth_retarget.blender.settings import job_from_scene
from cloth_retarget.blender.shape_key_cache import cache_objects
from cloth_retarget.blender.stages import Driver
from cloth_retarget.cli import command as cli
from cloth_retarget.core.options import option_specs
from cloth_retarget.core.pc2 import read_pc2

import blender_scene
from blender_scene import FRAMES


@pytest.fixture
def scene_objects(addon, tmp_path):
    objects = blender_scene.build(simulated=False, cache_dir=str(tmp_path / "caches"))
    blender_scene.configure(objects, str(tmp_path / "skirt.pc2"))
    return objects


def snapshot(tmp_path):
    """What a refused run must leave as it was: objects, files, modifiers, settings, frame."""
    scene = bpy.context.scene
    return (
        sorted(obj.name for obj in bpy.data.objects),
        sorted(scene.name for scene in bpy.data.scenes),
        sorted(p.name for p in tmp_path.iterdir()),
        [(o.name, m.name, m.show_viewport) for o in bpy.data.objects for m in o.modifiers],
        scene.get(binding_store.KEY) is not None,
        scene.frame_current,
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


def mesh_object(name, vertices, faces):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(vertices, [], faces)
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def with_nan_vertex(obj):
    obj.data.vertices[3].co = (math.nan, 0.0, 0.0)
    obj.data.update()
    return obj


def _shuffled(obj):
    """A copy of ``obj`` with the same vertex count and other faces."""
    verts = [v.co[:] for v in obj.data.vertices]
    faces = [tuple(p.vertices) for p in obj.data.polygons]
    faces[0] = (faces[0][0], faces[0][1], faces[1][2], faces[0][3])
    return mesh_object("Shuffled", verts, faces)


def _vertices_only(obj):
    return mesh_object("Points", [v.co[:] for v in obj.data.vertices], [])


def _shrinking(obj):
    """Frames after 6 build the body's faces away (the Build modifier, reversed): fewer vertices."""
    build = obj.modifiers.new("Build", "BUILD")
    build.frame_start, build.frame_duration, build.use_reverse = 6, 4, True
    return obj


def _not_deforming(rig):
    """``rig`` with Deform unticked on every bone."""
    for bone in rig.data.bones:
        bone.use_deform = False


def _renamed_groups(body):
    """``body``'s vertex groups named as another rig's bones (Mixamo's), not as its own rig's."""
    for group in body.vertex_groups:
        group.name = f"mixamorig:{group.name}"


BAD_INPUTS = {
    "missing object": (lambda o, c: setattr(c, "target_body", None), "Pick the target body first"),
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
    "pin group missing": (lambda o, c: setattr(c, "pin_group", "waist"), "has no vertex group 'waist'"),
    "target body without vertices": (
        lambda o, c: setattr(c, "target_body", mesh_object("Nothing", [], [])),
        "target body 'Nothing' has no vertices at the rest frame 1"),
    "target body without faces": (
        lambda o, c: setattr(c, "target_body", _vertices_only(o["target_body"])),
        "target body 'Points' has no faces"),
    "NaN in the target cloth": (lambda o, c: with_nan_vertex(o["target_cloth"]),
                                "target cloth 'Skirt.child' has a coordinate that is not a finite number at "
                                "frame 1 (vertex 3)"),
    "NaN in the source body": (lambda o, c: with_nan_vertex(o["source_body"]),
                               "source body 'Woman' has a coordinate that is not a finite number at frame 1"),
    "NaN in the target body": (lambda o, c: with_nan_vertex(o["target_body"]),
                               "target body 'Child' has a coordinate that is not a finite number at frame 1"),
    "body losing vertices in the range": (lambda o, c: _shrinking(o["target_body"]),
                                          "it must keep its vertices over the range"),
    "rig with no deforming bones": (lambda o, c: _not_deforming(bpy.data.objects["Child rig"]),
                                    "target body 'Child' is skinned by armature 'Child rig' (modifier "
                                    "'Armature'), which has no deforming bones"),
    "rig whose bones the body has no groups of": (
        lambda o, c: _renamed_groups(o["target_body"]),
        "target body 'Child' is skinned by armature 'Child rig' (modifier 'Armature'), none of whose "
        "deforming bones names a vertex group of the body"),
}
#: Bind reads the rest frame only; Bind and Bake write no PC2.
REST_FRAME_ONLY = {"body losing vertices in the range"}
CASES = [(case, operator) for case in BAD_INPUTS for operator in ("bind", "bake", "retarget")
         if (operator == "retarget" or not case.startswith("output"))
         and not (operator == "bind" and case in REST_FRAME_ONLY)]


@pytest.mark.parametrize("case, operator", CASES)
def test_bad_input_is_refused_and_changes_nothing(scene_objects, tmp_path, case, operator):
    breaking, message = BAD_INPUTS[case]
    breaking(scene_objects, bpy.context.scene.cloth_retarget)
    before = snapshot(tmp_path)
    result, error = run_operator(operator)
    assert result == {"CANCELLED"} and message in error and "\n" not in error.strip(), error
    assert snapshot(tmp_path) == before


def test_a_nan_at_a_later_frame_stops_the_run_and_keeps_the_earlier_result(addon, tmp_path):
    objects = blender_scene.build(simulated=False, cache_dir=str(tmp_path / "caches"))
    blender_scene.configure(objects, str(tmp_path / "skirt.pc2"))
    assert run_operator("retarget")[0] == {"FINISHED"}
    earlier = (tmp_path / "skirt.pc2").read_bytes()
    cloth = objects["source_cloth"]  # its motion, again, with one coordinate broken at frame 7
    samples, start, _ = read_pc2(bpy.path.abspath(cloth.modifiers["Captured"].filepath))
    broken = samples.copy()
    broken[7 - int(start), 5, 2] = np.nan
    blender_scene.write_foreign_pc2(tmp_path / "broken.pc2", broken, start)
    cloth.modifiers["Captured"].filepath = str(tmp_path / "broken.pc2")
    result, error = run_operator("retarget")
    assert result == {"CANCELLED"}
    assert "source cloth 'Skirt' has a coordinate that is not a finite number at frame 7 (vertex 5)" in error
    assert (tmp_path / "skirt.pc2").read_bytes() == earlier, "the partial result is not at the output path"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken.pc2", "caches", "skirt.pc2"]


def degenerate_and_open(body):
    """Collapse one polygon of the closed body onto a point, and cut a four-edged hole elsewhere."""
    mesh = body.data
    polygon = mesh.polygons[len(mesh.polygons) // 2]
    first = mesh.vertices[polygon.vertices[0]].co.copy()
    for index in polygon.vertices:
        mesh.vertices[index].co = first
    import bmesh

    bm = bmesh.new()
    bm.from_mesh(mesh)
    collapsed = set(polygon.vertices)
    # a quad away from the collapsed one (face order differs between machines: no fixed index)
    hole = next(face for face in bm.faces
                if len(face.verts) == 4 and not collapsed & {v.index for v in face.verts})
    bmesh.ops.delete(bm, geom=[hole], context="FACES_ONLY")
    bm.to_mesh(mesh)
    bm.free()
    mesh.update()


def test_degenerate_and_open_bodies_are_warned_about_and_results_stay_finite(scene_objects, tmp_path):
    degenerate_and_open(scene_objects["target_body"])
    assert run_operator("retarget")[0] == {"FINISHED"}
    report = Driver(runs.retarget(job_from_scene(bpy.context.scene))).run()
    assert any("target body 'Child' has" in w and "triangles of zero area" in w for w in report.warnings)
    assert any("target body 'Child' is not closed (4 open edges)" in w for w in report.warnings)
    assert not any("source body" in w for w in report.warnings)
    samples, _, _ = read_pc2(tmp_path / "skirt.pc2")
    assert np.isfinite(samples).all()
    # the panel shows the stored binding's warnings
    assert binding_store.describe(bpy.context.scene)[2] == report.warnings


def test_every_option_has_one_range_for_the_panel_the_flags_and_the_checks(addon):
    """The settings' hard limits are the option table's; the checks refuse what lies outside."""
    settings_type = bpy.types.Scene.bl_rna.properties["cloth_retarget"].fixed_type
    for spec in option_specs():
        prop = settings_type.properties[spec.name]
        assert prop.name == spec.label and prop.description == spec.description
        if spec.minimum is not None:
            assert prop.hard_min == pytest.approx(spec.minimum)
            assert prop.hard_max == pytest.approx(spec.maximum)
            for outside in (spec.minimum - (1 if spec.kind is int else 1e-3), spec.maximum * 2 + 1):
                with pytest.raises(ValueError, match=f"{spec.flag}: .* is outside"):
                    spec.check(outside, spec.flag)


OUT_OF_RANGE = {  # flag values just outside each numeric option's range, and a non-finite one
    spec.flag: [str(spec.minimum - (1 if spec.kind is int else 1e-3)), str(spec.maximum + 1)]
    for spec in option_specs() if spec.minimum is not None
}


@pytest.mark.parametrize("flag, value", [(f, v) for f, values in OUT_OF_RANGE.items() for v in values]
                         + [("--offset", "nan"), ("--max-distance", "inf")])
def test_the_command_refuses_an_option_outside_its_range(scene_objects, tmp_path, capsys, flag, value):
    before = snapshot(tmp_path)
    code = cli.main(["--source-body", "Woman", "--source-cloth", "Skirt", "--target-body", "Child",
                     "--target-cloth", "Skirt.child", "--frames", "1", "12", "--rest-frame", "1",
                     "--output", str(tmp_path / "out.pc2"), "--report", str(tmp_path / "out.json"),
                     flag, value])
    errors = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(errors) == 1 and errors[0].startswith(f"cloth_retarget: error: {flag}: ")
    assert "outside" in errors[0] or "not a finite number" in errors[0]
    assert snapshot(tmp_path)[2:] == before[2:], "nothing written, the settings' objects untouched"


def test_only_meshes_can_be_picked_and_others_are_refused(scene_objects):
    from cloth_retarget.ui.properties import _is_mesh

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
    assert reloaded.options == stored.options and reloaded.warnings == stored.warnings
    # retargets without binding again: the stored binding is used as it is
    job = job_from_scene(bpy.context.scene)
    report = Driver(runs.retarget(job)).run()
    assert report.rows[0].quality["frames"] == FRAMES[1] - FRAMES[0] + 1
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


def test_with_no_pin_group_named_the_retarget_pins_the_cloth_modifiers(addon, tmp_path):
    from cloth_retarget.blender.inputs import Inputs

    objects = blender_scene.build(simulated=True)
    blender_scene.configure(objects, str(tmp_path / "skirt.pc2"), pin_group="")
    cloth = objects["source_cloth"]
    index = cloth.vertex_groups["pin"].index
    expected = np.array([any(e.group == index and e.weight > 0.5 for e in v.groups)
                         for v in cloth.data.vertices])
    job = job_from_scene(bpy.context.scene)
    assert job.garments[0].pin_group == "", "the job holds what the settings say"
    with Inputs(job, writes_output=False) as inputs:
        pinned = inputs.cells[0].pinned
    assert pinned is not None and np.array_equal(pinned, expected) and expected.sum() == 24
    cloth.modifiers["Cloth"].settings.vertex_group_mass = ""
    with Inputs(job_from_scene(bpy.context.scene), writes_output=False) as inputs:
        assert inputs.cells[0].pinned is None, "no pin group anywhere: nothing pinned"
