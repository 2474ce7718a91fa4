"""A target cloth with render smoothing of its own, and its source smoothed after its simulation:
both read as their cages, the result played under the smoothing, the user's modifiers switched
on again (blender/modifier_stack.py, mesh_cache.py; more stacks in tests/users_scenes/test_stacks.py)."""

import bpy
import numpy as np
import pytest

from cloth_retarget.blender import mesh_cache, runs
from cloth_retarget.blender.settings import job_from_scene
from cloth_retarget.blender.stages import Driver
from cloth_retarget.core.pc2 import read_pc2

import blender_scene


@pytest.fixture
def smoothed(addon, tmp_path):
    """The test scene with a Subdivision Surface after the source's Cloth and on the target cloth
    (render smoothing), baked."""
    objects = blender_scene.build(simulated=True)
    for role in ("source_cloth", "target_cloth"):
        objects[role].modifiers.new("Smooth Render", "SUBSURF")
    bpy.ops.ptcache.bake_all(bake=True)
    blender_scene.configure(objects, str(tmp_path / "skirt.pc2"), pin_group="pin", drape=False)
    return objects


def evaluated_positions(obj, frame):
    bpy.context.scene.frame_set(frame)
    mesh = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    return np.array([vertex.co[:] for vertex in mesh.vertices])


def cage_positions(obj, frame):
    """``obj`` evaluated with every modifier after the retarget's cache switched off."""
    modifiers = list(obj.modifiers)
    after = modifiers[modifiers.index(mesh_cache.find_modifier(obj)) + 1:]
    for modifier in after:
        modifier.show_viewport = False
    try:
        return evaluated_positions(obj, frame)
    finally:
        for modifier in after:
            modifier.show_viewport = True


def test_a_cloth_smoothed_after_its_simulation_is_retargeted_as_its_cage(smoothed, tmp_path):
    report = Driver(runs.retarget(job_from_scene(bpy.context.scene))).run()
    source, target = smoothed["source_cloth"], smoothed["target_cloth"]
    samples = read_pc2(tmp_path / "skirt.pc2")[0]
    assert samples.shape[1] == len(source.data.vertices) == len(target.data.vertices)
    notes = [line for line in report.warnings if "'Smooth Render' left out of what is read" in line]
    assert [note.split(":")[0] for note in notes] == ["source cloth 'Skirt'", "target cloth 'Skirt.child'"]
    # the cache plays before the smoothing, which acts on its result
    assert [m.name for m in target.modifiers] == ["Cloth Retarget", "Smooth Render"]
    assert len(evaluated_positions(target, 7)) > 3 * len(target.data.vertices)
    assert np.abs(cage_positions(target, 7) - samples[6]).max() < 1e-6
    assert [m.show_viewport for m in source.modifiers] == [True, True], "switched on again"
