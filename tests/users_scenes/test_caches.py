"""A run never writes a file an input plays: the source skirt's own point cache, or the PC2 of a
cloth retargeted before and now the source of the next run (which plays the default Output
too). Writing it would change that input; the run is refused in one line naming the object and
its modifier, and the file stays byte for byte. Retargeting again to the file the target cloth's
own Cloth Retarget cache plays is what a second run does, and works (nothing of the user's scene
changes but what the run is for).
"""

from pathlib import Path

import bpy
import pytest

import user_scenes
from user_scenes import ADA, BO, Placement, character, flags, run_here


@pytest.fixture(scope="module")
def cached(addon, tmp_path_factory) -> Path:
    """Ada's skirt simulated, then played from a point cache of its own; Bo, and Cy beside him."""
    folder = tmp_path_factory.mktemp("cached")
    user_scenes.empty_scene()
    ada = character("Ada", ADA)
    user_scenes.simulate(ada)
    user_scenes.play_cached(ada.cloth, user_scenes.motion(ada.cloth), folder / "ada skirt.pc2")
    character("Bo", BO)
    character("Cy", BO, Placement(0, (3, 0)))
    path = folder / "cached.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def test_the_output_is_refused_where_it_is_the_sources_own_cache(cached):
    source_cache = cached.parent / "ada skirt.pc2"
    before = source_cache.read_bytes()
    run = run_here(cached, flags("Ada Skirt", [("Bo", "Bo Skirt")], source_cache))
    assert run.code == 2 and len(run.lines) == 1, run.lines
    assert f"'{source_cache}' is the file source cloth 'Ada Skirt''s modifier" in run.lines[0], run.lines
    assert source_cache.read_bytes() == before


def test_a_chained_retarget_may_not_write_what_its_source_plays_but_a_rerun_may(cached, tmp_path):
    first = tmp_path / "bo.pc2"
    assert run_here(cached, flags("Ada Skirt", [("Bo", "Bo Skirt")], first)).code == 0
    chained = tmp_path / "chained.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(chained))  # Bo's skirt now plays bo.pc2
    before = first.read_bytes()
    run = run_here(chained, flags("Bo Skirt", [("Cy", "Cy Skirt")], first, source_body="Bo"))
    assert run.code == 2 and "source cloth 'Bo Skirt''s modifier 'Cloth Retarget'" in run.lines[0], run.lines
    assert first.read_bytes() == before
    again = run_here(chained, flags("Ada Skirt", [("Bo", "Bo Skirt")], first))
    assert again.code == 0, again.lines
    assert first.read_bytes() == before, "the same run again writes the same bits"
