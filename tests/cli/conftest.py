"""The scenes the command's tests run on, saved once per module."""

import json

import bpy
import pytest

import blender_scene
from commands import LONG, command


@pytest.fixture(scope="module")
def long_scene_file(addon, tmp_path_factory):
    """The captured skirt dancing over 400 frames: a run of seconds."""
    folder = tmp_path_factory.mktemp("long")
    blender_scene.build(simulated=False, cache_dir=str(folder), frames=(1, 400))
    path = folder / "long.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


@pytest.fixture(scope="module")
def crowd_file(addon, tmp_path_factory):
    folder = tmp_path_factory.mktemp("crowd")
    pairs = blender_scene.crowd(str(folder), frames=LONG)
    path = folder / "crowd.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path, [(body.name, cloth.name) for body, cloth in pairs]


@pytest.fixture(scope="module")
def alone(crowd_file, tmp_path_factory):
    """Each target retargeted on its own, in one process: what every crowd run must give."""
    scene, pairs = crowd_file
    cloths = {}
    for body, cloth in pairs:
        out = tmp_path_factory.mktemp("alone")
        done = command(scene, "--source-body", "Woman", "--source-cloth", "Skirt", "--target-body", body,
                       "--target-cloth", cloth, "--frames", *LONG, "--rest-frame", LONG[0], "--output",
                       out / "cloth.pc2", "--report", out / "report.json", "--processes", 1)
        assert done.returncode == 0, done.stderr
        cloths[cloth] = ((out / "cloth.pc2").read_bytes(),
                         json.loads((out / "report.json").read_text())["rows"][0])
    return cloths
