"""Root motion at object level: a character whose armature object (or a parent Empty) is keyed to
walk and turn over the frames, not its bones. The cloth is carried along: the result is the
standing character's result moved by each frame's transform, and the PC2 is in the cloth's
object space of each frame, so that its Mesh Cache plays it right while the object moves.

Before, world detail vectors were turned by the facing at the rest frame only: a target turning
90 degrees over the frames got its swing unturned (2.3 mm mean, 12 mm at worst here), and a
source turning gave a standing target its swing turned.

The expectation is the standing target's result (the same scene, nothing keyed at object level)
moved by the known transform of each frame, within 1 mm mean and 5 mm max.
"""

import math
from pathlib import Path

import bpy
import numpy as np
import pytest

import user_scenes
from user_scenes import ADA, BO, FRAMES, Placement, character, flags, run_here, transformed

MEAN, WORST = 0.001, 0.005
#: each target's walk: (metres along x, degrees about the vertical) from the first frame to the last
WALKS = {"Bo": (0.0, 0.0), "Bo walking": (2.0, 90.0), "Bo turning back": (-1.0, -180.0)}


def walk(frame: int, metres: float, degrees: float, start: tuple[float, float]) -> np.ndarray:
    """The transform (4, 4) a walk has reached at ``frame``, starting at ``start`` (x, y)."""
    share = (frame - FRAMES[0]) / (FRAMES[1] - FRAMES[0])
    angle = math.radians(degrees * share)
    matrix = np.eye(4)
    matrix[:2, :2] = [[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]]
    matrix[:2, 3] = start[0] + metres * share, start[1]
    return matrix


def key_walk(obj: bpy.types.Object, metres: float, degrees: float) -> None:
    """``obj`` (a rig or a parent Empty) keyed on every frame to walk from where it stands."""
    start = tuple(obj.location.xy)
    for frame in range(FRAMES[0], FRAMES[1] + 1):
        matrix = walk(frame, metres, degrees, start)
        obj.location = (*matrix[:2, 3], 0.0)
        obj.rotation_euler = (0.0, 0.0, math.atan2(matrix[1, 0], matrix[0, 0]))
        obj.keyframe_insert("location", frame=frame)
        obj.keyframe_insert("rotation_euler", frame=frame)


def start_of(index: int) -> tuple[float, float]:
    return 0.0, 1.5 * index


@pytest.fixture(scope="module")
def motion(addon, tmp_path_factory) -> np.ndarray:
    """Ada's simulated skirt at home (F, N, 3, world), played from a cache by the scenes here."""
    user_scenes.empty_scene()
    ada = character("Ada", ADA)
    user_scenes.simulate(ada)
    return user_scenes.motion(ada.cloth)


def scene(folder: Path, motion: np.ndarray, source_walk: tuple[float, float] | None,
          how: str = "rig") -> Path:
    """Ada playing ``motion`` from a point cache (her rig keyed to ``source_walk``, if given), and
    the Bos of :data:`WALKS` side by side, each walking so (by its rig, or by a parent Empty)."""
    user_scenes.empty_scene()
    ada = character("Ada", ADA)
    user_scenes.play_cached(ada.cloth, motion, folder / "skirt.pc2")
    if source_walk is not None:
        key_walk(ada.rig, *source_walk)
    for index, (name, (metres, degrees)) in enumerate(WALKS.items()):
        bo = character(name, BO, Placement(move=start_of(index), how=how))
        key_walk(bo.rig if how == "rig" else bo.rig.parent, metres, degrees)
    path = folder / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def played(cloth: str) -> np.ndarray:
    """What the target cloth's Mesh Cache plays at each frame (F, N, 3, world)."""
    return user_scenes.motion(bpy.data.objects[cloth])


def assert_moved_alike(result: np.ndarray, standing: np.ndarray, matrices: list[np.ndarray]) -> None:
    expected = np.array([transformed(frame, matrix) for frame, matrix in zip(standing, matrices)])
    distance = np.linalg.norm(result - expected, axis=2)
    mean, worst, frame = float(distance.mean()), float(distance.max()), int(distance.max(axis=1).argmax())
    assert mean < MEAN and worst < WORST, \
        f"{1000 * mean:.2f} mm mean, {1000 * worst:.2f} mm at worst (frame {FRAMES[0] + frame})"


def at_frames(metres: float, degrees: float, index: int) -> list[np.ndarray]:
    """Each frame's transform from the character standing at the origin to where it walked."""
    return [walk(frame, metres, degrees, start_of(index)) for frame in range(FRAMES[0], FRAMES[1] + 1)]


@pytest.mark.parametrize("how", ["rig", "empty"])
def test_targets_walking_and_turning_get_the_standing_targets_cloth_moved_with_them(motion, tmp_path, how):
    path = scene(tmp_path, motion, None, how)
    run = run_here(path, flags("Ada Skirt", [("Bo", "Bo Skirt")], tmp_path / "standing.pc2"))
    assert run.code == 0, run.lines
    standing = played("Bo Skirt")  # Bo's walk is (0, 0): he stands at the origin
    for index, name in enumerate(WALKS):  # each alone
        if name != "Bo":
            run = run_here(path, flags("Ada Skirt", [(name, f"{name} Skirt")], tmp_path / f"{name}.pc2"))
            assert run.code == 0, run.lines
            assert_moved_alike(played(f"{name} Skirt"), standing, at_frames(*WALKS[name], index))
    (tmp_path / "crowd").mkdir()  # and all of them in one crowd
    run = run_here(path, flags("Ada Skirt", [(name, f"{name} Skirt") for name in WALKS], tmp_path / "crowd"))
    assert run.code == 0, run.lines
    for index, name in enumerate(WALKS):
        assert_moved_alike(played(f"{name} Skirt"), standing, at_frames(*WALKS[name], index))


def test_a_source_walking_and_turning_gives_a_standing_target_the_cloth_it_gives_standing(motion, tmp_path):
    results = {}
    for key, source_walk in (("standing", None), ("walking", (2.0, 90.0))):
        (tmp_path / key).mkdir()
        run = run_here(scene(tmp_path / key, motion, source_walk),
                       flags("Ada Skirt", [("Bo", "Bo Skirt")], tmp_path / f"{key}.pc2"))
        assert run.code == 0, run.lines
        results[key] = played("Bo Skirt")
    assert_moved_alike(results["walking"], results["standing"], [np.eye(4)] * (FRAMES[1] - FRAMES[0] + 1))
