"""Where a character stands, which way it faces about the vertical and how it was put there
(its rig's, a parent Empty's or FBX's transforms, or applied ones) change nothing but the
placement: the result is the unplaced character's result placed alike (docs/method.md, Guarantees: placement).

The expectation is the home target's result moved by the known transform, for single targets
and for every target of a crowd, within 1 mm mean and 5 mm max.
"""

from pathlib import Path

import bpy
import numpy as np
import pytest

import user_scenes
from user_scenes import (
    ADA,
    BO,
    FRAMES,
    HOME,
    Placement,
    character,
    flags,
    played_world,
    run_here,
    transformed,
)

#: The targets' placements, each a Bo of its own beside the one at home ("Bo").
TARGETS = {
    "moved 3 m": Placement(0, (3, 0)),
    "turned 90 degrees": Placement(90, (0, 3)),
    "turned 37 degrees and moved 3 m": Placement(37, (3, 3)),
    "under a turned Empty": Placement(-120, (-3, 2), "empty"),
    "FBX-scaled": Placement(0, (0, -3), "fbx"),
    "FBX-scaled and turned": Placement(90, (3, -3), "fbx"),
    "turned and applied": Placement(90, (-3, -3), "applied"),
}
#: The source's placements (the same motion: see source_placed).
SOURCES = {
    "turned 90 degrees and moved 3 m": Placement(90, (3, 0)),
    "under a turned Empty": Placement(-37, (-2, 3), "empty"),
    "FBX-scaled and turned": Placement(90, (0, -3), "fbx"),
}
MEAN, WORST = 0.001, 0.005


def body_name(key: str) -> str:
    return "Bo" if key == "home" else f"Bo {key}"


def pair(key: str) -> tuple[str, str]:
    return body_name(key), f"{body_name(key)} Skirt"


@pytest.fixture(scope="module")
def dance(addon, tmp_path_factory) -> Path:
    """Ada dancing in her simulated skirt (baked), and a Bo dressed by hand at home and at each
    of :data:`TARGETS`."""
    user_scenes.empty_scene()
    ada = character("Ada", ADA)
    user_scenes.simulate(ada)
    for key, placement in {"home": HOME, **TARGETS}.items():
        character(body_name(key), BO, placement)
    path = tmp_path_factory.mktemp("dance") / "dance.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


@pytest.fixture(scope="module")
def alone(dance, tmp_path_factory) -> dict[str, np.ndarray]:
    """Each target retargeted on its own with the defaults: its world positions (F, N, 3)."""
    out = tmp_path_factory.mktemp("alone")
    results = {}
    for key in ("home", *TARGETS):
        run = run_here(dance, flags("Ada Skirt", [pair(key)], out / f"{key}.pc2"))
        assert run.code == 0, run.lines
        results[key] = played_world(out / f"{key}.pc2", bpy.data.objects[pair(key)[1]])
    return results


def assert_placed_alike(result: np.ndarray, home: np.ndarray, placement: Placement) -> None:
    distance = np.linalg.norm(result - transformed(home, placement.matrix()), axis=2)
    mean, worst, frame = float(distance.mean()), float(distance.max()), int(distance.max(axis=1).argmax())
    assert mean < MEAN and worst < WORST, \
        f"{1000 * mean:.2f} mm mean, {1000 * worst:.2f} mm at worst (frame {FRAMES[0] + frame})"


@pytest.mark.parametrize("key", list(TARGETS))
def test_a_target_placed_otherwise_gets_the_home_targets_cloth_placed_alike(alone, key):
    assert_placed_alike(alone[key], alone["home"], TARGETS[key])


def test_every_target_of_a_crowd_gets_the_home_targets_cloth_placed_alike(dance, alone, tmp_path):
    run = run_here(dance, flags("Ada Skirt", [pair(key) for key in ("home", *TARGETS)], tmp_path))
    assert run.code == 0, run.lines
    for key, placement in {"home": HOME, **TARGETS}.items():
        cloth = pair(key)[1]
        played = played_world(tmp_path / f"{cloth}.pc2", bpy.data.objects[cloth])
        assert_placed_alike(played, alone["home"], placement)


@pytest.mark.parametrize("key", ["home", *TARGETS])
def test_with_the_defaults_the_rest_frame_is_the_target_cloth_as_dressed(dance, alone, key):
    bpy.ops.wm.open_mainfile(filepath=str(dance))
    dressed = user_scenes.world_positions(bpy.data.objects[pair(key)[1]], user_scenes.REST_FRAME)
    worst = float(np.linalg.norm(alone[key][0] - dressed, axis=1).max())
    assert worst < 0.001, f"{1000 * worst:.2f} mm from the cloth as dressed"


def source_placed(folder: Path, placement: Placement, motion: np.ndarray) -> np.ndarray:
    """Bo's cloth (F, N, 3, world) retargeted from Ada placed as ``placement`` says, her skirt
    playing ``motion`` (F, N, 3, as it moves at home) placed alike from a point cache in its
    object space; Bo at home.

    (A simulation of the placed character would not do: Blender's solver does not give a
    turned cloth the turned motion, by centimetres, so the expectation would not be exact.)"""
    user_scenes.empty_scene()
    ada = character("Ada", ADA, placement)
    user_scenes.play_cached(ada.cloth, transformed(motion, placement.matrix()), folder / "skirt.pc2")
    character("Bo", BO)
    scene = folder / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(scene))
    run = run_here(scene, flags("Ada Skirt", [("Bo", "Bo Skirt")], folder / "retargeted.pc2"))
    assert run.code == 0, run.lines
    return played_world(folder / "retargeted.pc2", bpy.data.objects["Bo Skirt"])


@pytest.fixture(scope="module")
def baked_motion(dance) -> np.ndarray:
    """Ada's simulated skirt at home (F, N, 3, world)."""
    bpy.ops.wm.open_mainfile(filepath=str(dance))
    return user_scenes.motion(bpy.data.objects["Ada Skirt"])


@pytest.fixture(scope="module")
def cached_at_home(baked_motion, tmp_path_factory) -> np.ndarray:
    return source_placed(tmp_path_factory.mktemp("source_home"), HOME, baked_motion)


@pytest.mark.parametrize("key", list(SOURCES))
def test_a_source_placed_otherwise_gives_the_target_the_same_cloth(baked_motion, cached_at_home, tmp_path,
                                                                     key):
    assert_placed_alike(source_placed(tmp_path, SOURCES[key], baked_motion), cached_at_home, HOME)
