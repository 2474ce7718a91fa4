"""The headless command as users type it: --save written once the PC2 is in place,
flags only in full."""

from pathlib import Path

import bpy
import numpy as np
import pytest

import user_scenes
from user_scenes import ADA, BO, FRAMES, character, flags, run_here, run_process

BO_SKIRT = [("Bo", "Bo Skirt")]


@pytest.fixture(scope="module")
def dance(addon, tmp_path_factory) -> Path:
    user_scenes.empty_scene()
    user_scenes.simulate(character("Ada", ADA))
    character("Bo", BO)
    path = tmp_path_factory.mktemp("command") / "dance.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def test_save_writes_a_blend_that_finds_its_pc2_and_says_nothing_of_a_missing_file(dance, tmp_path):
    saved = tmp_path / "result.blend"
    run = run_process(dance, flags("Ada Skirt", BO_SKIRT, tmp_path / "skirt.pc2", "--save", str(saved)))
    assert run.code == 0, run.lines
    assert not [line for line in run.lines if "No such file or directory" in line]
    bpy.ops.wm.open_mainfile(filepath=str(saved))
    cloth, frame = bpy.data.objects["Bo Skirt"], 8
    played = user_scenes.world_positions(cloth, frame)
    expected = user_scenes.played_world(tmp_path / "skirt.pc2", cloth)[frame - FRAMES[0]]
    assert np.abs(played - expected).max() < 1e-5


@pytest.mark.parametrize("flag, abbreviated", [("--source-body", "--source-bod"), ("--rest-frame", "--rest")])
def test_an_abbreviated_flag_is_refused_naming_it(dance, tmp_path, flag, abbreviated):
    args = flags("Ada Skirt", BO_SKIRT, tmp_path / "skirt.pc2")
    args[args.index(flag)] = abbreviated
    run = run_here(dance, args)
    assert run.code == 2 and len(run.lines) == 1 and abbreviated in run.lines[0], run.lines
    assert list(tmp_path.iterdir()) == []
