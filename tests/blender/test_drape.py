"""The drape (blender/drape.py): cloths settled on their bodies at the rest pose by Blender's
cloth solver, and a retarget against the settled shapes."""

from dataclasses import replace

import bpy
import numpy as np
import pytest

from cloth_retarget.blender import binding_store, bindings, drape, drape_scene, runs, session
from cloth_retarget.blender.inputs import Inputs
from cloth_retarget.blender.jobs import Target
from cloth_retarget.blender.mesh_io import read_topology
from cloth_retarget.blender.settings import job_from_scene
from cloth_retarget.blender.stages import Driver, Progress
from cloth_retarget.core.options import RetargetOptions

import blender_scene


@pytest.fixture
def objects(addon):
    return blender_scene.build(simulated=True)


def positions(obj):
    return np.array([vertex.co[:] for vertex in obj.data.vertices])


def everything():
    return (sorted(o.name for o in bpy.data.objects), sorted(m.name for m in bpy.data.meshes),
            sorted(s.name for s in bpy.data.scenes), bpy.context.scene.frame_current,
            sorted(c.name for c in bpy.data.collections))


def target_drape(objects, frames=20, **changes):
    """The test's child skirt settled on the child, pinned by the source's pin group: the stage,
    and the pinned weights."""
    cloth, body = objects["target_cloth"], objects["target_body"]
    bpy.context.scene.frame_set(1)  # the rest pose
    settings = replace(drape.settings_for(cloth, replace(RetargetOptions(), drape_frames=frames)), **changes)
    pin = np.zeros(len(cloth.data.vertices))
    pin[: cloth["ring_size"]] = 1.0  # the top ring
    evaluated = body.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    body_positions = np.array([v.co[:] for v in evaluated.vertices])
    return drape.settle(bpy.context.scene, positions(cloth), read_topology(cloth.data), body_positions,
                        read_topology(evaluated), settings, pin, name=cloth.name), pin


def settle_target(objects, frames=20, **changes):
    """:func:`target_drape` run to the end: the settled cloth and the pinned weights."""
    steps, pin = target_drape(objects, frames, **changes)
    return Driver(steps).run(), pin


def test_a_settled_cloth_fell_where_free_kept_its_pins_and_left_the_scene_as_it_was(objects):
    before = everything()
    settled, pin = settle_target(objects, stiffness=2.0, mass=1.0)  # soft enough to sag
    rest = positions(objects["target_cloth"])
    assert everything() == before
    held = pin > 0
    assert np.abs(settled[held] - rest[held]).max() < 1e-6
    # the free cloth sagged under gravity, and stays out of the child capsule (r 0.11, 1 m tall)
    assert (settled[~held, 2] - rest[~held, 2]).mean() < -1e-3
    inside = (settled[:, 0] / 0.11) ** 2 + (settled[:, 1] / 0.11) ** 2 + ((settled[:, 2] - 0.5) / 0.5) ** 2
    assert inside.min() > 1.0


def forget_drapes(monkeypatch, tmp_path):
    """Nothing remembered in this process, and another folder of settled shapes on disk."""
    drape._SETTLED.clear()
    monkeypatch.setenv(drape.CACHE_VARIABLE, str(tmp_path / "drapes"))


def test_a_drape_steps_frame_by_frame_and_stopped_leaves_nothing(objects, monkeypatch, tmp_path):
    forget_drapes(monkeypatch, tmp_path)
    before = everything()
    task = Driver(target_drape(objects, frames=10)[0])
    for frame in range(1, 5):
        assert task.step()
        assert task.progress == Progress("drape", frame, 10, "frame", "Skirt.child")
    assert everything()[2] != before[2], "the drape's own scene is there meanwhile"
    task.cancel()
    assert everything() == before
    assert not drape._SETTLED and not list(tmp_path.glob("drapes/*")), "nothing kept of it"


def test_a_save_in_the_middle_of_a_drape_writes_the_users_scene_and_changes_no_result(objects, monkeypatch,
                                                                                       tmp_path):
    forget_drapes(monkeypatch, tmp_path)
    at_once, _ = settle_target(objects, frames=10)
    forget_drapes(monkeypatch, tmp_path / "again")
    before = everything()
    task = Driver(target_drape(objects, frames=10)[0])
    for _ in range(6):
        assert task.step()
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "mid-drape.blend"), copy=True)
    assert task.step() and task.progress.done == 1, "the solver starts again from its first frame"
    assert np.array_equal(task.run(), at_once)
    assert everything() == before

    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "mid-drape.blend"))
    assert everything() == before, "no scene, object or mesh of the drape's in the file"


def test_a_drape_is_the_same_each_time_and_its_settings_count(objects, monkeypatch, tmp_path):
    first, _ = settle_target(objects)
    forget_drapes(monkeypatch, tmp_path)  # computed anew, not remembered
    again, _ = settle_target(objects)
    assert np.array_equal(first, again)
    stiff, _ = settle_target(objects, stiffness=500.0, bending=50.0)
    assert np.abs(stiff - first).max() > 1e-4


def test_a_settled_shape_is_kept_on_disk_for_other_sessions_and_processes(objects, monkeypatch, tmp_path):
    forget_drapes(monkeypatch, tmp_path)
    first, _ = settle_target(objects)
    kept = list((tmp_path / "drapes").glob("*.npy"))
    assert len(kept) == 1 and np.array_equal(np.load(kept[0]), first)
    drape._SETTLED.clear()  # another session: read from the disk, not simulated again
    monkeypatch.setattr(drape, "_simulate", lambda *args: pytest.fail("simulated again"))
    assert np.array_equal(settle_target(objects)[0], first)
    kept[0].write_bytes(b"not a shape")  # a damaged file is simulated again (and replaced)
    drape._SETTLED.clear()
    monkeypatch.undo()
    monkeypatch.setenv(drape.CACHE_VARIABLE, str(tmp_path / "drapes"))
    assert np.array_equal(settle_target(objects)[0], first)
    assert np.array_equal(np.load(kept[0]), first)


def test_a_cloth_without_a_cloth_modifier_drapes_with_the_options(objects):
    options = replace(RetargetOptions(), drape_quality=3, drape_mass=0.5)
    assert drape.settings_for(objects["target_cloth"], options).modifier is None
    assert drape.settings_for(objects["target_cloth"], options).mass == 0.5
    assert drape.settings_for(objects["source_cloth"],
                              options).modifier == objects["source_cloth"].modifiers["Cloth"]


def test_a_retarget_with_the_drape_binds_the_settled_shapes_and_reports_it(objects, tmp_path):
    blender_scene.configure(objects, str(tmp_path / "skirt.pc2"), drape=True, drape_frames=15)
    job = job_from_scene(bpy.context.scene)
    before = everything()
    with Inputs(job, writes_output=False) as inputs:
        (cell,) = inputs.cells
        shapes = {"source_cloth": cell.source_shapes, "target_cloth": cell.target_shapes}
        settled = {role: shape.draped.world for role, shape in shapes.items()}
        undraped = {role: shape.read.world for role, shape in shapes.items()}
    assert everything() == before
    assert np.abs(undraped["target_cloth"] - positions(objects["target_cloth"])).max() < 1e-6
    assert np.abs(settled["source_cloth"] - undraped["source_cloth"]).max() > 1e-4, "the source settled"
    report = Driver(runs.retarget(job)).run()
    assert report.rows[0].drape["frames"] == 15 and report.rows[0].drape["settings"] == "source cloth's"
    assert report.rows[0].drape["pin_group"] == "pin"
    assert report.rows[0].quality["penetration_rate"] == 0.0
    assert everything()[2:] == before[2:]


def test_what_an_undo_step_or_an_autosave_holds_of_a_drape_is_swept(objects, monkeypatch, tmp_path):
    forget_drapes(monkeypatch, tmp_path)
    before = everything()
    task = Driver(target_drape(objects, frames=10)[0])
    for _ in range(3):
        assert task.step()
    (solver,) = session.participants()
    session.untrack(solver)  # an autosave, or an undo step: no save handler takes the drape out of it
    path = str(tmp_path / "autosave.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path, copy=True)
    session.track(solver)
    with bpy.data.libraries.load(path) as (saved, _):
        assert drape_scene.SCENE_NAME in saved.scenes
    task.cancel()  # (the modal operator's, before the load)
    bpy.ops.wm.open_mainfile(filepath=path)  # load_post sweeps
    assert everything() == before


def test_a_run_shows_each_drape_and_stopped_in_one_leaves_nothing(objects, monkeypatch, tmp_path):
    blender_scene.configure(objects, str(tmp_path / "skirt.pc2"), drape=True, drape_frames=6, pin_group="pin")
    job = job_from_scene(bpy.context.scene)
    forget_drapes(monkeypatch, tmp_path)
    before, collision = everything(), objects["source_cloth"].modifiers["Cloth"].collision_settings
    task = Driver(runs.retarget(job))
    while not (task.progress is not None and task.progress.stage == "drape"
               and task.progress.subject == "Skirt.child"
               and task.progress.done == 3):
        assert task.step()
    task.cancel()
    assert everything() == before and collision.use_collision
    assert not list(tmp_path.glob("*.pc2")) and not session.participants()

    forget_drapes(monkeypatch, tmp_path / "again")
    seen = []
    Driver(runs.retarget(job)).run(seen.append)
    drapes = [(progress.subject, progress.done, progress.total) for progress in seen
              if progress.stage == "drape"]
    assert drapes == [(cloth, frame, 6) for cloth in ("Skirt", "Skirt.child") for frame in range(1, 7)]
    assert seen[-1] == Progress("retarget", 12, 12)


def test_a_cloth_that_nothing_holds_is_not_draped_and_that_is_said(objects, tmp_path):
    objects["source_cloth"].modifiers["Cloth"].settings.vertex_group_mass = ""
    blender_scene.configure(objects, str(tmp_path / "skirt.pc2"), drape=True, drape_frames=3)
    with Inputs(job_from_scene(bpy.context.scene), writes_output=False) as inputs:
        (cell,) = inputs.cells
        assert any(warning.startswith("not draped: nothing holds source cloth 'Skirt'")
                   for warning in cell.warnings)
        assert cell.drape == {"skipped": "nothing pinned"} and not cell.draped
        assert np.abs(cell.target_shapes.bound.world - positions(objects["target_cloth"])).max() < 1e-6


@pytest.mark.skipif(bpy.app.version < (4, 3),
                    reason="Blender 4.2's cloth ignores the rest shape key the drape "
                    "gives it its springs' lengths by: a settled cloth sags again (see drape.settle)")
def test_where_the_source_rested_settled_the_rest_frame_gives_the_draped_target(objects, tmp_path):
    """The user's guide's promise (docs/user-guide.md, the drape): retargeted with the drape, the rest frame
    reproduces the draped target where the source's rest frame was settled (here: all of it, a captured source
    cloth that starts from its own drape)."""
    scene = bpy.context.scene
    settings = objects["source_cloth"].modifiers["Cloth"].settings  # soft enough to sag
    settings.tension_stiffness = settings.compression_stiffness = settings.shear_stiffness = 2.0
    settings.mass = 1.0
    blender_scene.configure(objects, str(tmp_path / "skirt.pc2"), drape=True, drape_frames=80,
                            pin_group="pin",
                            drape_stiffness=2.0, drape_mass=1.0)  # the same, once the modifier is gone
    with Inputs(job_from_scene(scene), writes_output=False) as inputs:
        source_settled = inputs.cells[0].source_shapes.bound.world
    # the source cloth, captured: its rest frame the settled shape, then the simulation's motion
    frames = []
    for frame in range(*blender_scene.FRAMES):
        scene.frame_set(frame)
        mesh = objects["source_cloth"].evaluated_get(bpy.context.evaluated_depsgraph_get()).data
        frames.append(np.array([v.co[:] for v in mesh.vertices]))
    frames.append(frames[-1])
    frames = np.array(frames) - frames[0] + source_settled
    objects["source_cloth"].modifiers.remove(objects["source_cloth"].modifiers["Cloth"])
    blender_scene.play_from_pc2(objects["source_cloth"], frames.astype(np.float32),
                                str(tmp_path / "captured.pc2"))
    scene.frame_set(1)
    job = job_from_scene(scene)
    with Inputs(job, writes_output=False) as inputs:
        (cell,) = inputs.cells
        draped_target = cell.target_shapes.bound.world
        assert cell.drape["pin_group"] == "pin" and not cell.warnings
    Driver(runs.retarget(job)).run()
    from cloth_retarget.core.pc2 import read_pc2

    first = read_pc2(job.output(job.cells[0]))[0][0].astype(np.float64)
    target = positions(objects["target_cloth"])
    assert np.abs(draped_target - target).max() > 2e-3, "the drape moved the target"
    assert np.linalg.norm(first - draped_target, axis=1).mean() < 1e-3



def test_a_binding_of_draped_shapes_is_never_taken_for_one_of_the_cloths_own(objects, tmp_path):
    blender_scene.configure(objects, str(tmp_path / "skirt.pc2"), drape=False)
    own = Driver(bindings.bind(job_from_scene(bpy.context.scene))).run()
    assert not own.draped
    blender_scene.configure(objects, str(tmp_path / "skirt.pc2"), drape=True, drape_frames=5)
    with Inputs(job_from_scene(bpy.context.scene), writes_output=False) as inputs:
        (draped,), is_new = Driver(bindings.bindings_for(inputs, rebind=False)).run()
    assert is_new and draped.draped  # bound anew, to the settled shapes
    assert not np.array_equal(draped.target_rest_distance, own.target_rest_distance)
    binding_store.save(bpy.context.scene, draped)
    blender_scene.configure(objects, str(tmp_path / "skirt.pc2"), drape=False)
    with Inputs(job_from_scene(bpy.context.scene), writes_output=False) as inputs:
        (again,), is_new = Driver(bindings.bindings_for(inputs, rebind=False)).run()
    assert is_new and not again.draped
    assert np.array_equal(again.target_rest_distance, own.target_rest_distance)


def test_a_crowd_with_the_drape_gives_each_target_what_it_gets_alone(objects, tmp_path):
    """Each target's drape changes the source's rest shape too: a crowd binds the source for each."""
    from cloth_retarget.core.pc2 import read_pc2

    blender_scene.configure(objects, str(tmp_path / "skirt.pc2"), drape=True, drape_frames=5, pin_group="pin",
                            drape_hanging=0.0)
    job = job_from_scene(bpy.context.scene)
    copies = {}
    for role, obj in job.objects(job.cells[0]).items():
        if role.startswith("target"):
            copies[role] = obj.copy()
            copies[role].data = obj.data.copy()
            bpy.context.scene.collection.objects.link(copies[role])
    cloth = positions(copies["target_cloth"])  # its hem flared: it hangs there, so less of its drape is taken
    low = cloth[:, 2] < np.median(cloth[:, 2])
    cloth[low, :2] *= 1.8
    copies["target_cloth"].data.vertices.foreach_set("co", cloth.ravel())
    both = replace(job, targets=(*job.targets, Target(copies["target_body"], (copies["target_cloth"],),
                                                      (str(tmp_path / "other.pc2"),),
                                                      job.targets[0].options)))
    crowd = Driver(runs.retarget(both, rebind=True)).run()
    alone = [both.of_target(index) for index in range(2)]
    together = [read_pc2(run.output(run.cells[0]))[0] for run in alone]
    assert all(row.drape["source_moved_max"] > 0 for row in crowd.rows)
    for run, crowded in zip(alone, together):
        Driver(runs.retarget(run, rebind=True)).run()
        assert np.array_equal(read_pc2(run.output(run.cells[0]))[0], crowded), run.output(run.cells[0])
    fractions = [row.drape["fraction_mean"] for row in crowd.rows]
    assert fractions[1] < fractions[0] - 0.05, fractions
