"""Names as users give them: a crowd's PC2 is named after its target cloth (``<name>.pc2`` in
the --output folder), and an object's name may hold a path separator (an importer's "Bo/Skirt",
a "../Skirt"): the file stays in the folder, the name's separators made "_".

The expectation is the same crowd with plain names: the same samples, bit for bit.
"""

from pathlib import Path

import bpy
import numpy as np
import pytest

from cloth_retarget.core.pc2 import read_pc2

import user_scenes
from user_scenes import ADA, BO, Placement, character, flags, run_here


@pytest.fixture(scope="module")
def dance(addon, tmp_path_factory) -> Path:
    """Ada in her simulated skirt (baked), Bo at home and Cy beside him, dressed by hand."""
    user_scenes.empty_scene()
    user_scenes.simulate(character("Ada", ADA))
    character("Bo", BO)
    character("Cy", BO, Placement(0, (3, 0)))
    path = tmp_path_factory.mktemp("names") / "dance.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def crowd(dance: Path, folder: Path, bo_skirt: str) -> Path:
    """The crowd of Bo (his skirt renamed ``bo_skirt``) and Cy into ``folder``, saved beside it."""
    bpy.ops.wm.open_mainfile(filepath=str(dance))
    bpy.data.objects["Bo Skirt"].name = bo_skirt
    renamed = folder.with_suffix(".blend")
    bpy.ops.wm.save_as_mainfile(filepath=str(renamed))
    folder.mkdir()
    run = run_here(renamed, flags("Ada Skirt", [("Bo", bo_skirt), ("Cy", "Cy Skirt")], folder))
    assert run.code == 0, run.lines
    return folder


@pytest.mark.parametrize("name, file", [("Bo/Skirt", "Bo_Skirt.pc2"), ("../Skirt", ".._Skirt.pc2"),
                                        ("Bo\\Skirt", "Bo_Skirt.pc2")])
def test_a_crowd_cloth_named_with_a_path_separator_gets_its_pc2_in_the_output_folder(dance, tmp_path, name,
                                                                                     file):
    plain = crowd(dance, tmp_path / "plain", "Bo Skirt")
    named = crowd(dance, tmp_path / "named", name)
    assert sorted(p.name for p in named.iterdir()) == sorted(["Cy Skirt.pc2", file, "report.json"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["named", "named.blend", "plain", "plain.blend"]
    expected, _, _ = read_pc2(plain / "Bo Skirt.pc2")
    samples, start, _ = read_pc2(named / file)
    assert start == user_scenes.FRAMES[0] and np.array_equal(samples, expected)
    cloth = bpy.data.objects[name]  # the open scene is the named run's: its Mesh Cache plays the file
    played = Path(bpy.path.abspath(cloth.modifiers["Cloth Retarget"].filepath))
    assert played.resolve() == (named / file).resolve()
    frame = 9
    played = user_scenes.world_positions(cloth, frame)
    assert np.abs(played
                  - user_scenes.played_world(named / file, cloth)[frame - user_scenes.FRAMES[0]]).max() < 1e-5


@pytest.mark.parametrize("bo_skirt, cy_skirt", [("Bo Skirt", "bo skirt"), ("Bo/Skirt", "Bo_Skirt")])
def test_two_crowd_cloths_whose_files_would_be_one_are_refused_naming_both(dance,
                                                                           tmp_path, bo_skirt, cy_skirt):
    """"Skirt" and "skirt" are two files here but one on macOS and Windows, where the .blend and
    its farm may go; "Bo/Skirt" is written as "Bo_Skirt"."""
    bpy.ops.wm.open_mainfile(filepath=str(dance))
    bpy.data.objects["Bo Skirt"].name, bpy.data.objects["Cy Skirt"].name = bo_skirt, cy_skirt
    renamed = tmp_path / "renamed.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(renamed))
    out = tmp_path / "out"
    out.mkdir()
    run = run_here(renamed, flags("Ada Skirt", [("Bo", bo_skirt), ("Cy", cy_skirt)], out))
    assert run.code == 2 and len(run.lines) == 1, run.lines
    assert (f"target cloth '{bo_skirt}' and target cloth '{cy_skirt}' would write one file"
            in run.lines[0]), run.lines
    assert list(out.iterdir()) == []
