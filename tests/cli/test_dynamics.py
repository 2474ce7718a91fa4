"""The dynamics pass (``--dynamics``) through the command: frames are no longer independent, but
the result still is: one process, two, three, or a farm's tasks in any order give the same bytes;
the rest frame is the target cloth as dressed; the cloth keeps its own edge lengths better than
the geometric result; an unusable Cloth modifier is refused in one line, nothing written."""

import json
import random
import subprocess

import bpy
import numpy as np
import pytest

from cloth_retarget.core.pc2 import read_pc2

import blender_scene
from commands import command

#: Three segments and a part (core/segments.py): seams, warm-ups and fades in every sharing.
FRAMES = (1, 150)


def flags(out, *extra, frames=FRAMES):
    return ["--source-body", "Woman", "--source-cloth", "Skirt", "--target-body", "Child",
            "--target-cloth", "Skirt.child", "--frames", *frames, "--rest-frame", frames[0],
            "--output", out / "skirt.pc2", "--dynamics", *extra]


def test_any_sharing_of_the_frames_gives_the_same_bytes(long_scene_file, tmp_path):
    written = {}
    for count in (1, 2, 3):
        out = tmp_path / f"processes{count}"
        out.mkdir()
        done = command(long_scene_file, *flags(out, "--processes", count))
        assert done.returncode == 0, done.stderr
        written[count] = (out / "skirt.pc2").read_bytes()
    farmed = tmp_path / "farm"
    farmed.mkdir()
    done = command(long_scene_file, *flags(farmed, "--plan", farmed / "tasks.json"))
    assert done.returncode == 0, done.stderr
    plan = json.loads((farmed / "tasks.json").read_text())
    assert len(plan["tasks"]) > 1
    for task in random.Random(3).sample(plan["tasks"], len(plan["tasks"])):  # in any order, as a farm would
        ran = subprocess.run(task["command"], cwd=plan["cwd"], capture_output=True, text=True, timeout=600)
        assert ran.returncode == 0, ran.stderr
    joined = subprocess.run(
        plan["join"]["command"], cwd=plan["cwd"], capture_output=True, text=True, timeout=600
    )
    assert joined.returncode == 0, joined.stderr
    assert written[1] == written[2] == written[3] == (farmed / "skirt.pc2").read_bytes()


@pytest.fixture(scope="module")
def simulated_file(addon, tmp_path_factory):
    """The skirt simulated by Blender on the woman, pinned at its waistband: stretched 5 %."""
    path = tmp_path_factory.mktemp("simulated") / "scene.blend"
    blender_scene.build(simulated=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def test_the_pass_keeps_the_rest_frame_and_the_cloths_own_lengths(simulated_file, tmp_path):
    samples = {}
    for name, extra in (("dynamics", ()), ("geometric", ("--no-dynamics",))):
        out = tmp_path / name
        out.mkdir()
        done = command(simulated_file, *flags(out, *extra, "--pin-group", "pin", frames=blender_scene.FRAMES))
        assert done.returncode == 0, done.stderr
        samples[name] = read_pc2(out / "skirt.pc2")[0].astype(float)
    bpy.ops.wm.open_mainfile(filepath=str(simulated_file))
    cloth = bpy.data.objects["Skirt.child"]
    rest = np.array([v.co for v in cloth.data.vertices])
    edges = np.array([e.vertices for e in cloth.data.edges])
    assert np.abs(samples["dynamics"][0] - rest).max() <= 1e-3, "the rest frame is the cloth as dressed"

    def stretch(cloths):
        lengths = np.linalg.norm(cloths[:, edges[:, 0]] - cloths[:, edges[:, 1]], axis=2)
        rest_lengths = np.linalg.norm(rest[edges[:, 0]] - rest[edges[:, 1]], axis=1)
        return np.abs(lengths / rest_lengths - 1.0).mean()

    assert stretch(samples["dynamics"]) < 0.5 * stretch(samples["geometric"])
    assert np.abs(samples["dynamics"][-1] - samples["geometric"][-1]).max() > 1e-3, "a motion of its own"


@pytest.mark.parametrize(
    "setting, value, says", [("mass", 0.0, "mass"), ("tension_stiffness", -5.0, "tension_stiffness")]
)
def test_an_unusable_cloth_modifier_is_refused_and_nothing_written(
    simulated_file, tmp_path, setting, value, says
):
    bpy.ops.wm.open_mainfile(filepath=str(simulated_file))
    setattr(bpy.data.objects["Skirt"].modifiers["Cloth"].settings, setting, value)
    scene = tmp_path / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(scene))
    done = command(scene, *flags(tmp_path, frames=blender_scene.FRAMES))
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "source cloth 'Skirt'" in lines[0] and says in lines[0], done.stderr
    assert sorted(path.name for path in tmp_path.iterdir()) == ["scene.blend"]
