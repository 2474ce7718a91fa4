"""Fit Target Cloth in Blender (blender/fitting.py, the operator): a new target cloth object made
from the source cloth and both bodies at the rest frame."""

import bpy
import numpy as np
import pytest
from mathutils.bvhtree import BVHTree

from cloth_retarget.blender import fitting, session
from cloth_retarget.blender.checks import group_weights
from cloth_retarget.blender.errors import RetargetError
from cloth_retarget.blender.stages import Driver
from cloth_retarget.core.mesh import edge_lengths, unique_edges

import blender_scene

#: The test scene's target capsule: radius and height (blender_scene.build).
CHILD_RADIUS, CHILD_HEIGHT = 0.11, 1.0


@pytest.fixture
def objects(addon):
    built = blender_scene.build(simulated=True)
    return {role: built[role] for role in fitting.FIT_ROLES}


def fit_now(*args, **options):
    """A fit run to the end (the stage all at once, as a command does), its progress checked on
    the way: the fit's steps counted one by one up to the total it announced."""
    seen = []
    result = Driver(fitting.fit_target_cloth(*args, **options)).run(seen.append)
    fits = [progress for progress in seen if progress.stage == "fit"]
    assert [progress.done for progress in fits] == list(range(1, len(fits) + 1))
    assert {progress.total for progress in fits} == {len(fits)}, "the total is right from the first step"
    return result


def user_data():
    """What the user's file holds: the names of its objects, meshes, collections and scenes."""
    return {kind: sorted(getattr(bpy.data, kind).keys())
            for kind in ("objects", "meshes", "collections", "scenes")}


def fit_until(objects, name, stage, done):
    """A fit of ``name`` stepped until its progress is ``done`` steps of ``stage``."""
    task = Driver(fitting.fit_target_cloth(bpy.context.scene, objects, 1, name, "pin"))
    while not (task.progress is not None and task.progress.stage == stage and task.progress.done == done):
        assert task.step(), f"the fit ended before {done} steps of {stage}"
    return task


def linked_copy(scene, body, name: str | None = None):
    """A copy of ``body`` with a mesh of its own (its modifiers, parent and rig alike), in ``scene``."""
    copy = body.copy()
    copy.data = body.data.copy()
    if name is not None:
        copy.name = name
    scene.collection.objects.link(copy)
    return copy


def coordinates(obj):
    return np.array([vertex.co[:] for vertex in obj.data.vertices])


def world(obj):
    return coordinates(obj) @ np.array(obj.matrix_world)[:3, :3].T + np.array(obj.matrix_world)[:3, 3]


def polygons(obj):
    return [tuple(polygon.vertices) for polygon in obj.data.polygons]


def test_a_fit_makes_a_new_object_of_the_source_cloths_mesh_and_changes_nothing_else(objects):
    source = objects["source_cloth"]
    source.data.uv_layers.new(name="UVMap")
    source.data.materials.append(bpy.data.materials.new("Cotton"))
    before = {obj.name: (coordinates(obj).tobytes() if obj.type == "MESH" else None, len(obj.modifiers))
              for obj in bpy.data.objects}
    frame = bpy.context.scene.frame_current
    obj, report = fit_now(bpy.context.scene, objects, 1, "Fitted Skirt", "pin")
    assert obj.name == "Fitted Skirt" and report.vertices == len(source.data.vertices)
    assert polygons(obj) == polygons(source), "the same mesh: vertex for vertex, face for face"
    assert [g.name for g in obj.vertex_groups] == [g.name for g in source.vertex_groups]
    assert obj.data.uv_layers.keys() == ["UVMap"] and obj.data.materials[0].name == "Cotton"
    assert len(obj.modifiers) == 0 and obj.data.shape_keys is None
    assert obj.users_collection == objects["target_body"].users_collection
    assert report.correspondence == "bones", "both capsules have the bones hips and chest"
    after = {o.name: (coordinates(o).tobytes() if o.type == "MESH" else None, len(o.modifiers))
             for o in bpy.data.objects if o is not obj}
    assert after == before and bpy.context.scene.frame_current == frame
    assert len(bpy.data.scenes) == 1


def test_a_fit_shows_what_it_reads_and_each_of_its_steps(objects):
    seen = []
    Driver(fitting.fit_target_cloth(bpy.context.scene, objects, 1, "Fitted Skirt", "pin")).run(seen.append)
    stages = [progress.stage for progress in seen]
    assert set(stages) <= {"compile", "read", "fit"} and stages[-1] == "fit"
    reads = [(progress.done, progress.total, progress.detail) for progress in seen
             if progress.stage == "read"]
    assert reads == [(1, 3, "Woman"), (2, 3, "Skirt"), (3, 3, "Child")]
    fits = [progress for progress in seen if progress.stage == "fit"]
    assert {(progress.subject, progress.unit) for progress in fits} == {("Fitted Skirt", "step")}
    assert (fits[0].detail == "the bodies' surfaces"
            and fits[-1].detail == "push out of the body, edge lengths")
    assert "match the surfaces" in {progress.detail for progress in fits}, "bodies of two meshes"
    assert (fits[-1].text()
            == f"fit 'Fitted Skirt' step {len(fits)}/{len(fits)}: push out of the body, edge lengths")


@pytest.mark.parametrize("baked", [False, True], ids=["in the user's scene", "in a scene of its own"])
@pytest.mark.parametrize("stage", ["read", "fit"])
def test_a_fit_stopped_midway_leaves_nothing_behind(objects, baked, stage):
    scene = bpy.context.scene
    if baked:  # every simulation baked: the rest frame is evaluated in a scene of the fit's own
        bpy.ops.ptcache.bake_all(bake=True)
    first, _ = fit_now(scene, objects, 1, "Fitted Skirt", "pin")
    mesh = coordinates(first).tobytes()
    scene.frame_set(7)
    before = user_data()
    task = fit_until(objects, "Fitted Skirt", stage, 2)  # fitting it again, from frame 1
    assert (user_data() != before) == baked, "the evaluation's own scene is there midway"
    task.cancel()
    assert user_data() == before and scene.frame_current == 7
    assert coordinates(first).tobytes() == mesh, "the earlier fit is as it was"
    assert objects["source_cloth"].modifiers["Cloth"].collision_settings.use_collision
    assert not session.participants()


def test_a_save_in_the_middle_of_a_fit_writes_the_users_scene_and_changes_no_result(objects, tmp_path):
    scene = bpy.context.scene
    bpy.ops.ptcache.bake_all(bake=True)  # the fit evaluates in a scene of its own
    at_once, _ = fit_now(scene, objects, 1, "At once", "pin")
    saved = user_data()
    task = fit_until(objects, "Stepped", "fit", 3)
    assert user_data() != saved
    collision = objects["source_cloth"].modifiers["Cloth"].collision_settings
    assert not collision.use_collision, "switched off meanwhile"
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "mid-fit.blend"), copy=True)
    stepped, _ = task.run()  # the fit goes on after the save
    assert coordinates(stepped).tobytes() == coordinates(at_once).tobytes()
    assert np.array_equal(np.array(stepped.matrix_world), np.array(at_once.matrix_world))

    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "mid-fit.blend"))
    assert user_data() == saved, "no fitted object, no evaluation scene"
    assert bpy.data.objects["Skirt"].modifiers["Cloth"].collision_settings.use_collision


def test_the_fitted_cloth_is_outside_the_target_body_graded_as_the_body_is(objects):
    obj, report = fit_now(bpy.context.scene, objects, 1, "Fitted Skirt", "pin")
    fitted = world(obj)
    # the capsule is an ellipsoid (its equation; its facets lie within 1 % of it)
    half = CHILD_HEIGHT / 2
    inside = (fitted[:, 0] / CHILD_RADIUS) ** 2 + (fitted[:, 1]
                                                   / CHILD_RADIUS) ** 2 + ((fitted[:, 2] - half) / half) ** 2
    assert inside.min() > 1.02
    # edge lengths: the source's as the capsules' proportions scale them, within twice the
    # source cloth's own mean strain over its simulation
    source = objects["source_cloth"]
    edges = unique_edges(np.array(polygons(source)))
    graded = edge_lengths(world(source)
                          * np.array([CHILD_RADIUS / 0.16, CHILD_RADIUS / 0.16, CHILD_HEIGHT / 1.6]), edges)
    strain = np.mean(np.abs(edge_lengths(fitted, edges) / graded - 1))
    scene, rest = bpy.context.scene, edge_lengths(world(source), edges)
    own = []
    for frame in range(*blender_scene.FRAMES):
        scene.frame_set(frame)
        mesh = source.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
        own.append(np.mean(np.abs(edge_lengths(np.array([v.co[:] for v in mesh.vertices]), edges) / rest
                                  - 1)))
    scene.frame_set(1)
    assert strain <= 2 * np.mean(own)
    # the pinned ring is on the body where the source's is: at the hips, the same share of the height up
    pinned = group_weights(source, "pin", len(fitted)) > 0.5
    assert np.allclose(fitted[pinned, 2] / CHILD_HEIGHT, world(source)[pinned, 2] / 1.6, atol=0.01)


def test_the_fit_keeps_the_source_cloth_solvers_collision_distance_from_the_target_body(objects):
    # a re-simulation of a fit any closer would push it out at its first frame
    cloth = next(m for m in objects["source_cloth"].modifiers if m.type == "CLOTH")
    cloth.collision_settings.distance_min = 0.02
    objects["target_body"].modifiers.new("Collision", "COLLISION")
    objects["target_body"].collision.thickness_outer = 0.01
    obj, report = fit_now(bpy.context.scene, objects, 1, "Fitted Skirt", "pin")
    assert report.facts["clearance"] == pytest.approx(0.03)
    body = objects["target_body"]
    mesh = body.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    tree = BVHTree.FromPolygons([body.matrix_world @ v.co for v in mesh.vertices],
                                [p.vertices for p in mesh.polygons])
    assert min(tree.find_nearest(point)[3] for point in world(obj)) > 0.03 - 1e-4
    assert any(m.type == "COLLISION" for m in body.modifiers), "the user's modifiers as they were"


@pytest.mark.parametrize("remesh", ["REMESH", "DECIMATE", "SUBSURF"])
def test_a_remeshed_target_body_gives_the_same_cloth_within_3_mm(objects, remesh):
    scene = bpy.context.scene
    original, _ = fit_now(scene, objects, 1, "Fitted Skirt", "pin")
    body = objects["target_body"]
    copy = linked_copy(scene, body, f"{body.name} {remesh.lower()}")
    modifier = copy.modifiers.new(remesh, remesh)  # after the Armature: the posed body remeshed
    if remesh == "REMESH":
        modifier.mode, modifier.voxel_size = "VOXEL", 0.01
    elif remesh == "DECIMATE":
        modifier.ratio = 0.5
    evaluated = copy.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    assert len(evaluated.vertices) != len(body.data.vertices)
    remeshed, report = fit_now(scene, {**objects, "target_body": copy}, 1, "Fitted again", "pin")
    assert np.linalg.norm(world(remeshed) - world(original), axis=1).mean() < 0.003


def test_fitting_again_remakes_the_fitted_object_but_never_a_users_own(objects):
    scene = bpy.context.scene
    first, _ = fit_now(scene, objects, 1, "Fitted Skirt", "pin")
    old_mesh, meshes = first.data.as_pointer(), len(bpy.data.meshes)
    again, _ = fit_now(scene, objects, 2, "Fitted Skirt", "pin")
    assert again == first and again.data.as_pointer() != old_mesh, "the same object, a new mesh"
    assert len(bpy.data.meshes) == meshes, "the old mesh is gone"
    assert len([o for o in bpy.data.objects if o.name.startswith("Fitted Skirt")]) == 1
    with pytest.raises(RetargetError, match="'Skirt.child' exists and was not made by a fit"):
        fit_now(scene, objects, 1, "Skirt.child", "pin")
    with pytest.raises(RetargetError, match="has no vertex group 'belt'"):
        fit_now(scene, objects, 1, "Fitted Skirt", "belt")


def test_the_panels_button_fits_and_picks_the_result_as_target_cloth(objects, tmp_path):
    blender_scene.configure({**objects, "target_cloth": None}, str(tmp_path / "out.pc2"), pin_group="pin")
    assert bpy.ops.cloth_retarget.fit() == {"FINISHED"}
    settings = bpy.context.scene.cloth_retarget
    assert settings.target_cloth.name == "Skirt on Child"
    assert bpy.ops.cloth_retarget.fit() == {"FINISHED"}, "again: the fitted one is remade"
    assert settings.target_cloth.name == "Skirt on Child" and "Skirt on Child.001" not in bpy.data.objects
    assert bpy.ops.cloth_retarget.retarget() == {"FINISHED"}  # and it can be retargeted onto
    settings.target_body = None
    assert not bpy.ops.cloth_retarget.fit.poll()


def makehuman_scene():
    """The demo's woman in its skirt and its man, at rest (no simulation): one body mesh, rigged."""
    from demo import makehuman as mh
    from demo.blender_objects import add_pin_group, add_skinning, new_armature, new_mesh, new_object
    from demo.fitting import fit_skirt
    from demo.scene import CHARACTERS
    from demo.skirt import skirt_topology

    mh.fetch_assets()
    blender_scene.empty_scene()
    collection = bpy.context.scene.collection
    made = {}
    for name in ("Woman", "Man"):
        character = mh.build_character(**vars(CHARACTERS[name]))
        rig = new_armature(f"{name} Rig", character.skeleton, collection)
        body = new_object(name, new_mesh(name, character.body.vertices, character.body.faces), collection)
        add_skinning(body, rig, character.body_weights)
        made[name] = body
        if name == "Woman":
            knee = float(np.mean([character.skeleton.head(f"lowerleg01.{s}")[2] for s in "LR"]))
            skirt = fit_skirt(character, skirt_topology(character.skirt, knee), 1)
            cloth = new_object("Woman Skirt", new_mesh("Woman Skirt", skirt.vertices, skirt.faces),
                               collection)
            add_pin_group(cloth, skirt.pin)
            made["skirt"] = cloth
    return {"source_body": made["Woman"], "source_cloth": made["skirt"], "target_body": made["Man"]}


def test_on_the_demos_bodies_a_remeshed_target_gives_the_same_cloth_within_3_mm(addon):
    objects = makehuman_scene()
    scene = bpy.context.scene
    body = objects["target_body"]
    copy = linked_copy(scene, body)
    copy.modifiers.new("Decimate", "DECIMATE").ratio = 0.3
    same, same_report = fit_now(scene, objects, 1, "Fit by mesh", "pin")
    surfaces, _ = fit_now(scene, objects, 1, "Fit by surface", "pin", match_surfaces=True)
    remeshed, report = fit_now(scene, {**objects, "target_body": copy}, 1, "Fit remeshed", "pin")
    assert same_report.correspondence == "same mesh" and report.correspondence == "bones"
    assert np.linalg.norm(world(remeshed) - world(surfaces), axis=1).mean() < 0.003
    # the bodies' own correspondence (one mesh) places the skirt otherwise than matching their
    # surfaces does: MakeHuman slides the man's skin along his hips (see docs/measurements.md)
    assert np.linalg.norm(world(remeshed) - world(same), axis=1).mean() < 0.04


def test_a_body_of_another_mesh_without_bones_turned_gets_the_fit_turned(addon):
    """No bones to match (the rig taken off, the mesh decimated): the bodies are registered by
    their surfaces, whichever way the target faces."""
    import math

    objects = makehuman_scene()
    scene = bpy.context.scene
    body = objects["target_body"]
    plain = linked_copy(scene, body)
    plain.modifiers.clear()
    plain.modifiers.new("Decimate", "DECIMATE").ratio = 0.5
    fitted = {}
    for turn in (0, 90):
        plain.rotation_euler.z = math.radians(turn)
        bpy.context.view_layer.update()
        obj, report = fit_now(scene, {**objects, "target_body": plain}, 1, f"Fit {turn}", "pin")
        assert report.correspondence == "registration"
        fitted[turn] = world(obj)
    quarter = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    assert np.linalg.norm(fitted[90] - fitted[0] @ quarter.T, axis=1).mean() < 0.003


def pin_weights(cloth, group="pin"):
    """The weights of ``cloth``'s vertex group, read vertex by vertex (not by the add-on)."""
    index = cloth.vertex_groups[group].index
    return np.array([next((e.weight for e in v.groups if e.group == index), 0.0)
                     for v in cloth.data.vertices])


def test_with_no_pin_group_named_the_fit_carries_the_cloth_modifiers(objects):
    source = objects["source_cloth"]
    assert source.modifiers["Cloth"].settings.vertex_group_mass == "pin"
    obj, report = fit_now(bpy.context.scene, objects, 1, "Fitted Skirt", "")
    assert report.pin_group == "pin" and report.as_dict()["pin_group"] == "pin"
    assert report.facts["pinned"] == np.count_nonzero(pin_weights(source) > 0.5) == 24
    # the pinned ring on the body where the source's is, as when the group is named
    named, _ = fit_now(bpy.context.scene, objects, 1, "Named", "pin")
    assert np.abs(world(obj) - world(named)).max() < 1e-6
    source.modifiers["Cloth"].settings.vertex_group_mass = ""
    _, report = fit_now(bpy.context.scene, objects, 1, "Fitted Skirt", "")
    assert report.pin_group == "" and report.facts["pinned"] == 0, "no group anywhere: nothing pinned"


def test_a_fit_that_would_carry_no_pinned_vertex_is_refused_and_makes_nothing(objects):
    source = objects["source_cloth"]
    source.vertex_groups["pin"].add(list(range(len(source.data.vertices))), 0.4, "REPLACE")
    before = user_data()
    for named in ("", "pin"):
        with pytest.raises(RetargetError) as refused:
            fit_now(bpy.context.scene, objects, 1, "Fitted Skirt", named)
        message = str(refused.value)
        assert "\n" not in message and "source cloth 'Skirt' has pin group 'pin'" in message, message
        assert user_data() == before and not session.participants()


def test_the_demos_skirt_on_its_man_keeps_its_length_relative_to_his_height(addon):
    """(0.88 of it before the fit graded garments by the bodies' heights; heights from the bodies'
    vertices, the length and edges from the meshes: bench/fit_proportions.py)."""
    from bench.fit_proportions import KEPT_WITHIN, SHORTEST, fit_and_measure

    objects = makehuman_scene()
    measures, _, report = fit_and_measure(objects["source_body"], objects["source_cloth"],
                                          objects["target_body"])
    assert measures["kept"] == pytest.approx(1.0, abs=KEPT_WITHIN)
    assert measures["shortest"] > SHORTEST and report.facts["pinned"] > 0
