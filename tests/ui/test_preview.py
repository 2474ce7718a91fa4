"""The live preview's Blender layer (bpy as a module has no window: its handlers are called as
Blender calls them), the worst frames and their buttons."""

import json

import bpy
import numpy as np
import pytest
from mathutils import Matrix
from mathutils.bvhtree import BVHTree

from cloth_retarget.blender import bindings, preview, preview_display, run, session, worst_frames_store
from cloth_retarget.blender.errors import RetargetError
from cloth_retarget.blender.inputs import Inputs
from cloth_retarget.blender.mesh_io import MeshSample, read_topology
from cloth_retarget.blender.settings import job_from_scene
from cloth_retarget.blender.stages import Driver
from cloth_retarget.cli import command as cli
from cloth_retarget.core.body_oriented import body_oriented_cloth
from cloth_retarget.core.vertex_quality import colours

import blender_scene
from blender_scene import FRAMES


@pytest.fixture(params=["captured cloth", "simulated"])
def scene_objects(request, addon, tmp_path):
    objects = blender_scene.build(simulated=request.param == "simulated", cache_dir=str(tmp_path))
    blender_scene.configure(objects, str(tmp_path / "skirt.pc2"))
    yield objects
    preview.stop()


@pytest.fixture
def captured(addon, tmp_path):
    objects = blender_scene.build(simulated=False, cache_dir=str(tmp_path))
    blender_scene.configure(objects, str(tmp_path / "skirt.pc2"))
    yield objects
    preview.stop()


def snapshot() -> dict:
    """Everything of the session a preview could touch, comparable with ==."""
    scene = bpy.context.scene
    objects = {}
    for obj in bpy.data.objects:
        objects[obj.name] = {
            "data": obj.data.name if obj.data else None,
            "hidden": [obj.hide_get(view_layer=layer) for layer in scene.view_layers],
            "flags": (obj.hide_viewport, obj.hide_render, obj.hide_select),
            "modifiers": [(m.name, m.type, m.show_viewport, m.show_render) for m in obj.modifiers],
            "properties": sorted(obj.keys()),
            "collections": sorted(c.name for c in obj.users_collection),
        }
    meshes = {}
    for mesh in bpy.data.meshes:
        positions = np.empty(3 * len(mesh.vertices), np.float32)
        mesh.vertices.foreach_get("co", positions)
        meshes[mesh.name] = (sorted(a.name for a in mesh.attributes), positions.tobytes(), mesh.users,
                             [m.name if m else None for m in mesh.materials])
    return {
        "objects": objects, "meshes": meshes,
        "materials": sorted(m.name for m in bpy.data.materials),
        "scenes": sorted(s.name for s in bpy.data.scenes),
        "collections": sorted(c.name for c in bpy.data.collections),
        "shading": [space.shading.color_type for screen in bpy.data.screens for area in screen.areas
                    for space in area.spaces if space.type == "VIEW_3D"],
        "scene": (scene.frame_current, sorted(scene.keys())),
    }


def shown_positions() -> np.ndarray:
    mesh = preview.active().object.data
    positions = np.empty(3 * len(mesh.vertices), np.float32)
    mesh.attributes["position"].data.foreach_get("vector", positions)
    return positions.reshape(-1, 3)


def shown_attribute(name: str, width: int = 1) -> np.ndarray:
    attribute = preview.active().object.data.attributes[name]
    values = np.empty(width * len(attribute.data), np.float32)
    attribute.data.foreach_get("color" if width == 4 else "value", values)
    return values.reshape(-1, width) if width > 1 else values


def expected_frames(frames, **options) -> dict[int, np.ndarray]:
    """What the core's Retargeter gives at ``frames``, read by a run's own evaluation (not the
    preview's depsgraph reads); ``options`` set first."""
    for name, value in options.items():
        setattr(bpy.context.scene.cloth_retarget, name, value)
    job = job_from_scene(bpy.context.scene)
    with Inputs(job, writes_output=False) as inputs:
        (binding,), _ = Driver(bindings.bindings_for(inputs, rebind=False)).run()
        retargeter = run.make_retargeter(inputs.cells[0], binding, job.targets[0].options)
        expected = {}
        for frame in range(FRAMES[0], max(frames) + 1):  # in order: the simulated skirt needs it
            meshes = inputs.read_frame(frame)
            if frame in frames:
                expected[frame] = retargeter.frame(meshes.source_body, meshes.source_cloths[0],
                                                   inputs.body_surface(meshes, 0)).cloth
    return expected


def play_to(frames) -> dict[int, np.ndarray]:
    """Step the scene through ``FRAMES[0]..max(frames)`` as playback does; the preview at each of
    ``frames``."""
    shown = {}
    for frame in range(FRAMES[0], max(frames) + 1):
        bpy.context.scene.frame_set(frame)
        if frame in frames:
            assert preview.active().frame == frame and not preview.problem()
            shown[frame] = shown_positions()
    return shown


def test_turning_it_on_and_off_leaves_the_scene_as_it_was(scene_objects):
    bpy.context.scene.frame_set(5)
    before = snapshot()
    target = scene_objects["target_cloth"]
    shown = preview.start(bpy.context.scene)
    assert shown.object.name == preview_display.NAME and shown.object.hide_select and shown.object.hide_render
    assert target.hide_get() and not shown.object.hide_get(), "the preview stands in for the target cloth"
    assert set(snapshot()["shading"]) == {preview_display.ATTRIBUTE_SHADING}
    assert shown.object.data.color_attributes.active_color.name == preview_display.COLOUR_ATTRIBUTE
    bpy.context.scene.frame_set(9)
    preview.stop()
    bpy.context.scene.frame_set(5)
    assert snapshot() == before
    assert preview.active() is None and not session.participants()


def test_each_frame_change_shows_what_the_retargeter_gives_for_that_frame(scene_objects):
    frames = (4, 9, 12)
    expected = expected_frames(frames)
    bpy.context.scene.frame_set(FRAMES[0])
    preview.start(bpy.context.scene)
    shown = play_to(frames)
    for frame in frames:
        assert np.abs(shown[frame] - expected[frame]).max() < 1e-5, f"frame {frame}"
    assert np.abs(shown[4] - shown[12]).max() > 0.01, "the cloth moved"
    assert preview.active().object.matrix_world == Matrix.Identity(4), "the preview holds world positions"


def test_a_source_cloth_smoothed_after_its_cache_is_previewed_as_its_cage_and_put_back(captured):
    smoothing = captured["source_cloth"].modifiers.new("Smooth Render", "SUBSURF")
    frames = (5, 8)
    expected = expected_frames(frames)
    before = snapshot()
    preview.start(bpy.context.scene)
    assert not smoothing.show_viewport, "switched off while the preview reads the viewport's cloth"
    for frame in frames:
        bpy.context.scene.frame_set(frame)
        assert not preview.problem() and np.abs(shown_positions() - expected[frame]).max() < 1e-5
    preview.stop()
    bpy.context.scene.frame_set(before["scene"][0])
    assert smoothing.show_viewport and snapshot() == before


def test_jumping_between_frames_needs_no_order(captured):
    expected = expected_frames((3, 7, 11))
    preview.start(bpy.context.scene)
    for frame in (11, 3, 7):
        bpy.context.scene.frame_set(frame)
        assert np.abs(shown_positions() - expected[frame]).max() < 1e-5, f"frame {frame}"


def test_changing_an_option_updates_the_preview_at_the_current_frame(captured):
    settings = bpy.context.scene.cloth_retarget
    expected = expected_frames((8,), strain_passes=0, collision_offset=0.01)
    settings.strain_passes, settings.collision_offset = 20, 0.004
    bpy.context.scene.frame_set(8)
    first = preview.start(bpy.context.scene)
    assert np.abs(shown_positions() - expected[8]).max() > 1e-4
    settings.strain_passes, settings.collision_offset = 0, 0.01
    assert preview.active() is first, "other retarget options need no new start"
    assert np.abs(shown_positions() - expected[8]).max() < 1e-5

    result = first.result
    distance_colours = shown_attribute(preview_display.COLOUR_ATTRIBUTE, 4)
    settings.preview_measure = "PUSH"
    assert first.result is result, "another measure is new colours of the same frame"
    push = shown_attribute(preview_display.ATTRIBUTES["PUSH"])
    assert np.allclose(shown_attribute(preview_display.COLOUR_ATTRIBUTE, 4), colours("PUSH", push, 0.01),
                       atol=1e-5)
    assert not np.array_equal(distance_colours, shown_attribute(preview_display.COLOUR_ATTRIBUTE, 4))
    settings.preview_push_scale = 0.002
    assert np.allclose(shown_attribute(preview_display.COLOUR_ATTRIBUTE, 4), colours("PUSH", push, 0.002),
                       atol=1e-5)

    settings.rest_frame = 2  # frames 1 and 2 hold the rest pose: the same cloth, a new start
    assert preview.active() is not first and preview.active().job.rest_frame == 2
    assert len([obj for obj in bpy.data.objects if preview_display.MARKER in obj]) == 1


def test_turning_the_drape_on_starts_the_preview_anew_on_the_settled_shapes(addon, tmp_path):
    objects = blender_scene.build(simulated=True, cache_dir=str(tmp_path))  # pinned by its cloth modifier
    blender_scene.configure(objects, str(tmp_path / "skirt.pc2"), drape=False, drape_frames=3)
    settings = bpy.context.scene.cloth_retarget
    first = preview.start(bpy.context.scene)
    assert not first.bindings[0].draped
    settings.drape = True
    assert (preview.active() is not first
            and preview.active().bindings[0].draped), "bound to the drape's shapes"
    preview.stop()


def test_the_measures_hold_the_right_values(captured):
    settings = bpy.context.scene.cloth_retarget
    # the paper's transfer (world details, unscaled, unsmoothed), so that the transferred cloth
    # is the body-oriented target plus the source's details, computed here from the binding
    settings.scale_details, settings.body_oriented_smoothing = False, 0
    scene, frame = bpy.context.scene, 8
    scene.frame_set(FRAMES[0])
    depsgraph = bpy.context.evaluated_depsgraph_get()
    rest = {role: MeshSample.read(obj, depsgraph).world for role, obj in captured.items()}
    preview.start(scene)
    binding = preview.active().bindings[0]
    scene.frame_set(frame)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    now = {role: MeshSample.read(obj, depsgraph).world for role, obj in captured.items()}
    topology = {role: read_topology(obj.evaluated_get(depsgraph).data) for role, obj in captured.items()}
    cloth = shown_positions().astype(np.float64)

    body = BVHTree.FromPolygons(now["target_body"].tolist(), topology["target_body"].triangles.tolist())
    nearest = np.array([body.find_nearest(point)[3] for point in cloth.tolist()])
    distance = shown_attribute(preview_display.ATTRIBUTES["DISTANCE"])
    assert np.allclose(np.abs(distance), nearest, atol=2e-5)
    assert distance.min() > -1e-3, "collision handling leaves no vertex inside"

    sums, counts = np.zeros(len(cloth)), np.zeros(len(cloth))
    length = np.linalg.norm
    for a, b in (edge.vertices[:] for edge in preview.active().object.data.edges):
        goal = length(now["source_cloth"][a] - now["source_cloth"][b]) * length(
            rest["target_cloth"][a] - rest["target_cloth"][b]) / length(rest["source_cloth"][a]
                                                                        - rest["source_cloth"][b])
        strain = length(cloth[a] - cloth[b]) / goal - 1
        for vertex in (a, b):
            sums[vertex] += strain
            counts[vertex] += 1
    assert np.allclose(shown_attribute(preview_display.ATTRIBUTES["STRETCH"]), sums / counts, atol=1e-5)

    triangles = {side: topology[f"{side}_body"].triangles for side in ("source", "target")}
    transferred = (body_oriented_cloth(binding.target, now["target_body"], triangles["target"])
                   + now["source_cloth"]
                   - body_oriented_cloth(binding.source, now["source_body"], triangles["source"]))
    push = shown_attribute(preview_display.ATTRIBUTES["PUSH"])
    assert np.allclose(push, np.linalg.norm(cloth - transferred, axis=1), atol=2e-5)
    assert push.max() > 1e-3, "something was pushed"
    assert np.allclose(shown_attribute(preview_display.COLOUR_ATTRIBUTE, 4),
                       colours("DISTANCE", distance, 0.03), atol=1e-5)


def test_a_save_while_it_is_on_writes_no_preview_data(captured, tmp_path):
    before = snapshot()
    preview.start(bpy.context.scene)
    bpy.context.scene.frame_set(6)
    path = str(tmp_path / "saved.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    shown = preview.active()
    assert (shown.object is not None
            and captured["target_cloth"].hide_get()), "the preview goes on after the save"
    assert shown.frame == 6 and np.abs(shown_positions() - shown.result.cloth).max() < 1e-6
    preview.stop()
    bpy.ops.wm.open_mainfile(filepath=path)
    assert not [block.name for collection in (bpy.data.objects, bpy.data.meshes, bpy.data.materials)
                for block in collection if preview_display.MARKER in block]
    saved = snapshot()
    before["scene"] = saved["scene"] = None  # the frame saved is the session's
    assert saved == before


def test_undo_and_loading_turn_it_off_and_leftovers_are_swept(captured, tmp_path):
    before = snapshot()
    preview.start(bpy.context.scene)
    session.HANDLERS["undo_pre"]()
    assert preview.active() is None and snapshot() == before
    assert "undo" in preview.problem()

    # An autosave or an undo step taken while it was on holds the preview: made here by a save
    # the preview is kept out of (autosaves do not run the save handlers).
    shown = preview.start(bpy.context.scene)
    session.untrack(shown)
    path = str(tmp_path / "autosave.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path, copy=True)
    session.track(shown)
    with bpy.data.libraries.load(path) as (saved, _):
        assert preview_display.NAME in saved.objects and preview_display.NAME in saved.materials
    session.HANDLERS["load_pre"]()
    assert preview.active() is None
    bpy.ops.wm.open_mainfile(filepath=path)  # load_post sweeps
    assert not preview.problem(), "another file: the last one's news is not shown"
    loaded = snapshot()
    before["scene"] = loaded["scene"] = None
    assert loaded == before


def test_an_input_the_viewport_does_not_evaluate_is_named_and_an_eye_hidden_one_is_fine(captured):
    expected = expected_frames((7,))
    captured["source_body"].hide_set(True)  # the eye: still evaluated
    preview.start(bpy.context.scene)
    bpy.context.scene.frame_set(7)
    assert not preview.problem() and np.abs(shown_positions() - expected[7]).max() < 1e-5
    captured["source_body"].hide_viewport = True  # disabled in viewports: left at rest by the depsgraph
    bpy.context.scene.frame_set(8)
    assert "source body 'Woman' is disabled in viewports, or not in view layer" in preview.problem()
    assert preview.active().frame == 7, "the last good frame stays shown"
    captured["source_body"].hide_viewport = False
    bpy.context.scene.frame_set(9)
    assert not preview.problem() and preview.active().frame == 9
    hidden = bpy.data.collections.new("Hidden")
    bpy.context.scene.collection.children.link(hidden)
    hidden.objects.link(captured["source_cloth"])
    bpy.context.scene.collection.objects.unlink(captured["source_cloth"])
    bpy.context.view_layer.layer_collection.children["Hidden"].exclude = True
    bpy.context.scene.frame_set(10)
    assert "source cloth 'Skirt' is disabled in viewports, or not in view layer" in preview.problem()


def test_a_deleted_input_turns_it_off_cleanly(captured):
    preview.start(bpy.context.scene)
    bpy.data.objects.remove(captured["source_body"])
    bpy.context.scene.frame_set(4)
    assert preview.active() is None and "deleted" in preview.problem()
    assert not [obj for obj in bpy.data.objects
                if preview_display.MARKER in obj] and not captured["target_cloth"].hide_get()


def test_a_bad_input_is_refused_and_leaves_nothing(captured):
    bpy.context.scene.cloth_retarget.target_cloth = blender_scene.tube("Other", 0.135, 0.28,
                                                                       0.5, segments=12, rings=4)
    before = snapshot()
    with pytest.raises(RetargetError, match="vertices"):
        preview.start(bpy.context.scene)
    assert preview.active() is None and "vertices" in preview.problem()
    assert snapshot() == before


def test_the_operator_toggles_it(captured):
    assert bpy.ops.cloth_retarget.preview() == {"FINISHED"} and preview.active() is not None
    assert bpy.ops.cloth_retarget.preview() == {"FINISHED"} and preview.active() is None


def ranked(per_frame: dict, name: str, vertices: int = 1) -> list[tuple[int, float]]:
    """The three largest positive values of a per-frame list, worst first (ties: earlier frame)."""
    pairs = [(frame, value / vertices) for frame, value in zip(per_frame["frames"], per_frame[name])
             if value is not None and value > 0]
    return sorted(pairs, key=lambda pair: (-pair[1], pair[0]))[:3]


def test_worst_frames_of_a_retarget_are_listed_and_jump_there(captured, tmp_path):
    report_path, saved = tmp_path / "report.json", tmp_path / "result.blend"
    code = cli.main(["--source-body", "Woman", "--source-cloth", "Skirt", "--target-body", "Child",
                     "--target-cloth", "Skirt.child", "--frames", str(FRAMES[0]), str(FRAMES[1]),
                     "--rest-frame", "1",
                     "--offset", "0.02", "--output", str(tmp_path / "skirt.pc2"), "--report",
                     str(report_path), "--save", str(saved), "--processes", "1"])
    assert code == 0
    report = json.loads(report_path.read_text())
    bpy.ops.wm.open_mainfile(filepath=str(saved))
    found = worst_frames_store.load(bpy.context.scene)
    for name, vertices in (("inside_before", report["rows"][0]["vertices"]), ("stretch", 1), ("jitter", 1)):
        assert [(w.frame,
                 pytest.approx(w.value)) for w in found[name]] == ranked(report["rows"][0]["per_frame"], name,
                                                                         vertices)
    assert found["inside_before"] and found["stretch"] and found["jitter"]
    assert {w.target for ws in found.values() for w in ws} == {"Skirt.child"}

    worst = found["stretch"][0].frame
    assert bpy.ops.cloth_retarget.jump_to_frame(frame=worst) == {"FINISHED"}
    assert bpy.context.scene.frame_current == worst
    assert bpy.ops.cloth_retarget.clear() == {"FINISHED"}
    assert not any(worst_frames_store.load(bpy.context.scene).values())


def test_the_retarget_button_lists_the_worst_frames(captured):
    assert not any(worst_frames_store.load(bpy.context.scene).values())
    assert bpy.ops.cloth_retarget.retarget() == {"FINISHED"}
    assert worst_frames_store.load(bpy.context.scene)["stretch"]


def test_frame_handlers_are_there_only_while_the_preview_is_on(captured):
    """Off, a frame change runs none of the preview's code (and a headless run's SIGTERM, which
    Blender would swallow in a handler, reaches the command)."""
    def ours():
        return [handler for name in ("frame_change_post", "depsgraph_update_post")
                for handler in getattr(bpy.app.handlers, name) if handler.__module__ == session.__name__]
    assert ours() == []
    preview.start(bpy.context.scene)
    assert len(ours()) == 2
    preview.start(bpy.context.scene)  # again: not twice
    assert len(ours()) == 2
    preview.stop()
    assert ours() == []
