"""The headless command's --fit and --drape (python -m cloth_retarget, a new process)."""

import itertools
import json
import re

import bpy
import pytest

from cloth_retarget.core.pc2 import read_pc2

import blender_scene
from commands import skirt_command


@pytest.fixture(scope="module")
def scene_file(addon, tmp_path_factory):
    folder = tmp_path_factory.mktemp("fit_cli")
    blender_scene.build(simulated=True)
    path = folder / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def test_fit_makes_the_target_cloth_named_and_retargets_onto_it(scene_file, tmp_path):
    done = skirt_command(scene_file, tmp_path, "--fit", "--pin-group", "pin", "--save",
                         str(tmp_path / "result.blend"),
                   **{"target-cloth": "Fitted Skirt"})
    assert done.returncode == 0, done.stderr
    assert "fitted 'Fitted Skirt' (192 vertices, bones)" in done.stdout
    report = json.loads((tmp_path / "report.json").read_text())
    assert (report["fit"][0]["object"] == "Fitted Skirt"
            and report["rows"][0]["objects"]["target_cloth"] == "Fitted Skirt")
    assert report["fit"][0]["min_distance"] > 0 and report["fit"][0]["pinned"] == 24
    assert report["rows"][0]["quality"]["penetration_rate"] == 0.0
    assert read_pc2(tmp_path / "skirt.pc2")[0].shape == (12, 192, 3)
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "result.blend"))
    fitted = bpy.data.objects["Fitted Skirt"]
    assert fitted.modifiers["Cloth Retarget"].filepath == "//skirt.pc2"
    assert bpy.context.scene.cloth_retarget.target_cloth == fitted


def test_fit_refuses_to_replace_an_object_it_did_not_make(scene_file, tmp_path):
    done = skirt_command(scene_file, tmp_path, "--fit")  # --target-cloth Skirt.child: the user's
    errors = [line for line in done.stderr.splitlines() if "cloth_retarget" in line]
    assert done.returncode == 2 and len(errors) == 1, done.stderr
    assert "'Skirt.child' exists and was not made by a fit" in errors[0]
    assert list(tmp_path.iterdir()) == []


def test_drape_settles_both_cloths_first_and_says_so(scene_file, tmp_path, monkeypatch):
    monkeypatch.setenv("CLOTH_RETARGET_DRAPE_CACHE", "")  # each drape simulated (none read from the disk)
    done = skirt_command(scene_file, tmp_path, "--fit", "--drape", "--drape-frames", "5", "--pin-group",
                         "pin",
                   **{"target-cloth": "Fitted Skirt"})
    assert done.returncode == 0, done.stderr
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["rows"][0]["options"]["drape"] is True and report["rows"][0]["options"]["drape_frames"] == 5
    assert (report["rows"][0]["drape"]["frames"] == 5
            and report["rows"][0]["drape"]["settings"] == "source cloth's")
    assert report["rows"][0]["drape"]["source_moved_max"] > 0
    assert report["rows"][0]["quality"]["penetration_rate"] == 0.0
    # the progress of each fit and each drape, a line per tenth: the fit's steps, each cloth's frames
    lines = done.stdout.splitlines()
    fit = [line for line in lines if line.startswith("cloth_retarget: fit 'Fitted Skirt' ")]
    assert re.fullmatch(r"cloth_retarget: fit 'Fitted Skirt' (\d+)/\1 steps: push out of the body, edge "
                        r"lengths",
                        fit[-1]), fit
    for cloth in ("Skirt", "Fitted Skirt"):
        drape = [line for line in lines if line.startswith(f"cloth_retarget: drape '{cloth}' ")]
        assert drape == [f"cloth_retarget: drape '{cloth}' {frame}/5 frames" for frame in range(1, 6)], lines


def test_the_progress_as_json_lines_names_what_each_step_works_on(scene_file, tmp_path, monkeypatch):
    monkeypatch.setenv("CLOTH_RETARGET_DRAPE_CACHE", "")
    done = skirt_command(scene_file, tmp_path, "--fit", "--drape", "--drape-frames", "3", "--pin-group",
                         "pin",
                   "--progress", "json", **{"target-cloth": "Fitted Skirt"})
    assert done.returncode == 0, done.stderr
    progress = [json.loads(line)["progress"] for line in done.stdout.splitlines()
                if line.startswith('{"progress"')]
    stages = [stage for stage, _ in itertools.groupby(step["stage"] for step in progress)
              if stage != "compile"]
    assert stages == ["read", "fit", "read", "drape", "bind", "retarget"], "the fit's reading, then the run's"
    last_drape = {"stage": "drape", "done": 3, "total": 3, "unit": "frame", "subject": "Fitted Skirt",
                  "detail": ""}
    assert last_drape in progress
    fits = [step for step in progress if step["stage"] == "fit"]
    assert [step["done"] for step in fits] == list(range(1, len(fits) + 1)) and fits[-1]["total"] == len(fits)


def test_fit_and_drape_in_several_processes_give_the_same_result_bit_for_bit(long_scene_file, tmp_path):
    results = {}
    for count in (1, 2):
        out = tmp_path / f"processes{count}"
        out.mkdir()
        done = skirt_command(long_scene_file, out, "--fit", "--drape", "--drape-frames", "5", "--processes",
                             str(count),
                       frames=(1, 120), **{"target-cloth": "Fitted Skirt"})
        assert done.returncode == 0, done.stderr
        results[count] = ((out / "skirt.pc2").read_bytes(), json.loads((out / "report.json").read_text()))
    assert results[2][1]["processes"] == 2
    assert results[1][0] == results[2][0], "every worker fits and drapes alike"
