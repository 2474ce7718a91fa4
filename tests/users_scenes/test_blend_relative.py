"""Paths given to the command as Blender gives them, ``//`` next to the open .blend (as the
panel's Output takes them): ``--output //cache/skirt.pc2`` writes beside the shot, from any
working folder. Before, every ``//`` flag was refused as "relative to an unsaved .blend", the
.blend saved and open.

The expectation is the same run with full paths: the same PC2, byte for byte.
"""

import os

import bpy

import user_scenes
from user_scenes import ADA, BO, character, flags, run_here


def test_blend_relative_output_and_report_are_next_to_the_blend(addon, tmp_path, monkeypatch):
    user_scenes.empty_scene()
    ada = character("Ada", ADA)
    user_scenes.play_cached(ada.cloth, user_scenes.motion(ada.cloth), tmp_path / "skirt.pc2")
    character("Bo", BO)
    shot = tmp_path / "shot folder" / "shot ü.blend"
    shot.parent.mkdir()
    (shot.parent / "cache").mkdir()
    bpy.ops.wm.save_as_mainfile(filepath=str(shot))
    full = run_here(shot, flags("Ada Skirt", [("Bo", "Bo Skirt")], tmp_path / "full.pc2"))
    assert full.code == 0, full.lines
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    args = flags("Ada Skirt", [("Bo", "Bo Skirt")], tmp_path / "unused.pc2")
    args[args.index("--output") + 1] = "//cache/skirt ü.pc2"
    args[args.index("--report") + 1] = str(tmp_path / "relative.json")
    relative = run_here(shot, [*args, "--save", "//shot saved.blend"])
    assert relative.code == 0, relative.lines
    written = shot.parent / "cache" / "skirt ü.pc2"
    assert written.read_bytes() == (tmp_path / "full.pc2").read_bytes()
    assert (shot.parent / "shot saved.blend").exists() and not os.listdir(elsewhere)
    played = bpy.data.objects["Bo Skirt"].modifiers["Cloth Retarget"].filepath
    assert played in (str(written), "//cache/skirt ü.pc2")
