"""A scene modelled in centimetres, as game pipelines set Blender up: everything 100 times larger
in Blender units, the scene's Unit Scale 0.01. Cloth Retarget's lengths are Blender units, as
Blender's own are: given 100 times larger they give the metre scene's cloth, 100 times larger;
left at their defaults, a warning says what they mean there.

The expectation is the metre scene's result scaled; both scenes' source skirts play the same
baked motion from a point cache.
"""

from pathlib import Path

import bpy
import numpy as np
import pytest

import user_scenes
from user_scenes import ADA, BO, HOME, Placement, character, flags, played_world, run_here

CENTIMETRES = 100.0  #: Blender units per metre in the centimetre scene
MEAN, WORST = 0.001, 0.005


@pytest.fixture(scope="module")
def baked_motion(addon) -> np.ndarray:
    """Ada's skirt simulated in the metre scene (F, N, 3, world, metres)."""
    user_scenes.empty_scene()
    ada = character("Ada", ADA)
    user_scenes.simulate(ada)
    return user_scenes.motion(ada.cloth)


def scene_at(folder: Path, units_per_metre: float, motion: np.ndarray) -> Path:
    """Ada, her skirt playing ``motion``, and Bo dressed by hand, all modelled ``units_per_metre``
    Blender units to the metre, the Unit Scale its inverse."""
    user_scenes.empty_scene()
    bpy.context.scene.unit_settings.scale_length = 1 / units_per_metre
    placement = HOME if units_per_metre == 1 else Placement(how="fbx")  # meshes and bones 100x
    ada, _ = character("Ada", ADA, placement), character("Bo", BO, placement)
    if units_per_metre != 1:
        for root in ("Ada root", "Bo root"):
            bpy.data.objects[root].scale = (units_per_metre / 100,) * 3
    bpy.context.view_layer.update()
    user_scenes.play_cached(ada.cloth, motion * units_per_metre, folder / "skirt.pc2")
    path = folder / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


@pytest.fixture(scope="module")
def metres(baked_motion, tmp_path_factory) -> Path:
    return scene_at(tmp_path_factory.mktemp("metres"), 1.0, baked_motion)


@pytest.fixture(scope="module")
def centimetres(baked_motion, tmp_path_factory) -> Path:
    return scene_at(tmp_path_factory.mktemp("centimetres"), CENTIMETRES, baked_motion)


def retargeted(scene: Path, out: Path, *extra: str) -> tuple[np.ndarray, dict]:
    """Bo's retargeted skirt (F, N, 3, world, Blender units) and the run's report."""
    run = run_here(scene, flags("Ada Skirt", [("Bo", "Bo Skirt")], out / "bo.pc2", *extra))
    assert run.code == 0, run.lines
    return played_world(out / "bo.pc2", bpy.data.objects["Bo Skirt"]), run.report


def test_a_centimetre_scene_given_its_lengths_in_its_units_gets_the_metre_scenes_cloth(metres, centimetres,
                                                                                       tmp_path):
    expected, _ = retargeted(metres, tmp_path)
    result, _ = retargeted(centimetres, tmp_path, "--offset", f"{0.004 * CENTIMETRES:g}", "--max-distance",
                           f"{0.1 * CENTIMETRES:g}")
    distance = np.linalg.norm(result / CENTIMETRES - expected, axis=2)
    assert distance.mean() < MEAN and distance.max() < WORST, \
        f"{1000 * distance.mean():.2f} mm mean, {1000 * distance.max():.2f} mm at worst"


def test_a_centimetre_scene_left_at_the_defaults_is_told_what_its_lengths_mean(metres, centimetres, tmp_path):
    _, report = retargeted(centimetres, tmp_path)
    (note,) = [line for line in report["warnings"] if "Unit Scale" in line]
    assert "'Scene' has a Unit Scale of 0.01" in note and "offset 0.004 keeps 0.04 mm" in note, note
    assert "max distance 0.1 reaches 1 mm" in note and "--offset 0.4 keeps 4 mm" in note, note
    _, report = retargeted(metres, tmp_path)
    assert not [line for line in report["warnings"] if "Unit Scale" in line]
