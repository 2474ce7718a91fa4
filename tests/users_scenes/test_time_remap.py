"""A shot with Time Stretching (Output Properties > Frame Range > Time Stretching: frame_map_old
and frame_map_new): Blender evaluates scene frame f at the remapped time f * old / new, and a
Mesh Cache reads its file at that remapped time too. The retarget reads what the user sees at
each scene frame, so the target cloth's Mesh Cache must play the PC2's sample i at scene frame
start + i. Before, its frame scale stayed 1: with old 100 and new 50 it played sample 2i, the
skirt up to a quarter of a metre away from what was computed for the frame.

The expectation is the PC2 itself: its sample for each frame, placed as the cloth stands.
"""

import bpy
import numpy as np
import pytest

from cloth_retarget.core.pc2 import read_pc2

import user_scenes
from user_scenes import ADA, BO, FRAMES, character, flags, run_here, transformed


@pytest.mark.parametrize("old, new", [(100, 50), (50, 100)])
def test_mesh_cache_plays_each_frames_sample_under_time_stretching(addon, tmp_path, old, new):
    user_scenes.empty_scene()
    ada = character("Ada", ADA)
    user_scenes.play_cached(ada.cloth, user_scenes.motion(ada.cloth),
                            tmp_path / "skirt.pc2")
    character("Bo", BO)
    scene = bpy.context.scene
    scene.render.frame_map_old, scene.render.frame_map_new = old, new
    shot = tmp_path / "shot.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(shot))
    run = run_here(shot, flags("Ada Skirt", [("Bo", "Bo Skirt")], tmp_path / "bo.pc2"))
    assert run.code == 0, run.lines
    samples, start, _ = read_pc2(tmp_path / "bo.pc2")
    assert start == FRAMES[0] and len(samples) == FRAMES[1] - FRAMES[0] + 1
    cloth = bpy.data.objects["Bo Skirt"]
    # the retargeted skirt moves over the frames: playing the wrong sample shows
    assert np.ptp(samples, axis=0).max() > 0.01
    for index, frame in enumerate(range(FRAMES[0], FRAMES[1] + 1)):
        played = user_scenes.world_positions(cloth, frame)
        expected = transformed(samples[index].astype(np.float64), np.array(cloth.matrix_world))
        assert np.abs(played - expected).max() < 1e-5, (frame, np.abs(played - expected).max())
