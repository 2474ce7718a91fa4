"""Two layers of clothing, a skirt and an overskirt 1 cm outside it, simulated together (the
skirt a collider: a Collision modifier after its Cloth) and baked; each retargeted on its own
with the defaults; the same inputs give the same bits.

Layer penetration is measured by brute force (tests/brute_force.py); the motion read is checked
against the same bake without the Collision modifier; runs against each other byte for byte.
"""

import json
import os
import subprocess
import tempfile
from pathlib import Path

import bpy
import numpy as np
import pytest

from cloth_retarget.core.pc2 import read_pc2

import user_scenes
from brute_force import fan_triangles, inside_rate
from user_scenes import ADA, BO, FRAMES, LAYER_GAP, character, flags, played_world, run_here, run_process

GARMENTS = {"Skirt": 0.0, "Overskirt": LAYER_GAP}
#: How many more of the overskirt's vertex-frames than the source's may be inside the skirt.
LAYER_ALLOWANCE = 0.0005


@pytest.fixture(scope="module")
def layers(addon, tmp_path_factory) -> Path:
    user_scenes.empty_scene()
    user_scenes.simulate(character("Ada", ADA, garments=GARMENTS))
    character("Bo", BO, garments=GARMENTS)
    path = tmp_path_factory.mktemp("layers") / "layers.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def skirt_flags(out: Path, *extra: str) -> list[str]:
    """The skirt (a cloth with a Collision modifier after its Cloth) retargeted to Bo."""
    return flags("Ada Skirt", [("Bo", "Bo Skirt")], out, *extra)


def test_an_overskirt_retargeted_on_its_own_stays_outside_the_skirt_as_in_the_source(layers, tmp_path):
    played = {}
    for garment in GARMENTS:
        pc2 = tmp_path / f"{garment}.pc2"
        run = run_here(layers, flags(f"Ada {garment}", [("Bo", f"Bo {garment}")], pc2))
        assert run.code == 0, run.lines
        played[garment] = played_world(pc2, bpy.data.objects[f"Bo {garment}"])
    triangles = fan_triangles(user_scenes.polygons(bpy.data.objects["Bo Skirt"]))  # every skirt's mesh
    source = inside_rate(user_scenes.motion(bpy.data.objects["Ada Overskirt"]),
                         user_scenes.motion(bpy.data.objects["Ada Skirt"]), triangles)
    retargeted = inside_rate(played["Overskirt"], played["Skirt"], triangles)
    assert retargeted <= source + LAYER_ALLOWANCE, \
        f"{100 * retargeted:.2f} % of the overskirt's vertex-frames inside the skirt, {100 * source:.2f} % " \
        "in the source"


def empty_drape_cache(folder: Path) -> dict[str, str]:
    """The environment of a process whose drape cache is a new, empty folder in ``folder``."""
    return {**os.environ, "CLOTH_RETARGET_DRAPE_CACHE": tempfile.mkdtemp(prefix="drapes_", dir=folder)}


@pytest.fixture(scope="module")
def serial(layers, tmp_path_factory) -> Path:
    """The skirt's PC2 from one process (and an empty drape cache)."""
    folder = tmp_path_factory.mktemp("serial")
    run = run_process(layers, skirt_flags(folder / "skirt.pc2", "--processes", "1"),
                      empty_drape_cache(folder))
    assert run.code == 0, run.lines
    return folder / "skirt.pc2"


def assert_same_bits(pc2: Path, expected: Path, what: str) -> None:
    if pc2.read_bytes() != expected.read_bytes():
        apart = np.linalg.norm(read_pc2(pc2)[0] - read_pc2(expected)[0], axis=2).max(axis=1)
        if not apart.any():
            pytest.fail(f"{what}: other bytes")
        first = FRAMES[0] + int(np.flatnonzero(apart)[0])
        pytest.fail(f"{what}: up to {1000 * apart.max():.2f} mm apart, from frame {first} on")


def test_frames_shared_among_processes_or_a_farms_tasks_give_the_bits_of_one_process(layers, serial,
                                                                                   tmp_path):
    shared = run_process(layers, skirt_flags(tmp_path / "shared.pc2", "--processes", "2"),
                         empty_drape_cache(tmp_path))
    assert shared.code == 0, shared.lines
    assert_same_bits(tmp_path / "shared.pc2", serial, "--processes 2")
    # (over these few frames the second process may find no chunk left) a farm's tasks: each
    # chunk of frames computed by a process of its own, from its first frame
    env = empty_drape_cache(tmp_path)
    planned = run_process(layers, skirt_flags(tmp_path / "farmed.pc2", "--processes", "2", "--plan",
                                              str(tmp_path / "tasks.json")), env)
    assert planned.code == 0, planned.lines
    plan = json.loads((tmp_path / "tasks.json").read_text())
    assert len(plan["tasks"]) > 1
    for step in [*plan["tasks"], plan["join"]]:
        done = subprocess.run(step["command"], cwd=plan["cwd"], capture_output=True, text=True, timeout=300,
                              env=env)
        assert done.returncode == 0, done.stderr
    assert_same_bits(tmp_path / "farmed.pc2", serial, "a farm's tasks")


def test_with_the_drape_runs_again_with_its_cache_full_or_empty_give_the_same_bits(layers, tmp_path):
    first = empty_drape_cache(tmp_path)
    for name, env in (("first", first), ("full", first), ("empty", empty_drape_cache(tmp_path))):
        run = run_process(layers, skirt_flags(tmp_path / f"{name}.pc2", "--processes", "1", "--drape"), env)
        assert run.code == 0, run.lines
        assert_same_bits(tmp_path / f"{name}.pc2", tmp_path / "first.pc2", f"the drape cache {name}")


def test_the_skirts_motion_is_read_from_its_bake_whatever_collides_with_it(layers, serial, tmp_path):
    bpy.ops.wm.open_mainfile(filepath=str(layers))
    cloth = bpy.data.objects["Ada Skirt"]
    baked = user_scenes.motion(cloth)
    cloth.modifiers.remove(cloth.modifiers["Collision"])  # the overskirt no longer collides with it ...
    assert np.array_equal(user_scenes.motion(cloth), baked), "... and its bake is as it was"
    without = tmp_path / "without_collision.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(without))
    run = run_process(without, skirt_flags(tmp_path / "skirt.pc2", "--processes", "1"),
                      empty_drape_cache(tmp_path))
    assert run.code == 0, run.lines
    assert_same_bits(tmp_path / "skirt.pc2", serial, "without the Collision modifier")
