"""A crowd: one source cloth retargeted to many targets in one run, the source's side of every
frame shared; by flags, by a job file, in processes of their own and as a farm's tasks. Each
target's cloth is bit for bit what a run for that target alone gives."""

import json
import random
import subprocess
from pathlib import Path

import bpy
import pytest

from cloth_retarget.core.pc2 import read_pc2

import blender_scene
from blender_scene import FRAMES
from commands import command, crowd_flags


def test_a_crowd_gives_each_target_what_it_would_get_alone(crowd_file, alone, tmp_path):
    scene, pairs = crowd_file
    done = command(scene, *crowd_flags(pairs, tmp_path), "--processes", 1)
    assert done.returncode == 0, done.stderr
    report = json.loads((tmp_path / "report.json").read_text())
    assert [row["objects"]["target_cloth"] for row in report["rows"]] == [cloth for _, cloth in pairs]
    for row in report["rows"]:
        cloth = row["objects"]["target_cloth"]
        assert Path(row["output"]) == tmp_path / f"{cloth}.pc2"
        assert (tmp_path / f"{cloth}.pc2").read_bytes() == alone[cloth][0], cloth
        assert row["quality"] == alone[cloth][1]["quality"], cloth
    assert {"total", "evaluate", "body_collision"} <= set(report["seconds"])


def test_a_crowd_in_processes_and_as_a_farms_tasks_gives_the_same(crowd_file, alone, tmp_path):
    scene, pairs = crowd_file
    shared = tmp_path / "shared"
    shared.mkdir()
    done = command(scene, *crowd_flags(pairs, shared), "--processes", 2)
    assert done.returncode == 0, done.stderr
    assert json.loads((shared / "report.json").read_text())["processes"] == 2
    farmed = tmp_path / "farmed"
    farmed.mkdir()
    done = command(scene, *crowd_flags(pairs, farmed), "--plan", tmp_path / "tasks.json")
    assert done.returncode == 0, done.stderr
    plan = json.loads((tmp_path / "tasks.json").read_text())
    assert len(plan["tasks"]) >= 2 and list(farmed.iterdir()) == [], "a plan computes nothing"
    for task in random.Random(5).sample(plan["tasks"], len(plan["tasks"])):  # in any order, as a farm would
        ran = subprocess.run(task["command"], cwd=plan["cwd"], capture_output=True, text=True, timeout=600)
        assert ran.returncode == 0, ran.stderr
    joined = subprocess.run(plan["join"]["command"], cwd=plan["cwd"], capture_output=True, text=True,
                            timeout=600)
    assert joined.returncode == 0, joined.stderr
    for _, cloth in pairs:
        assert (shared / f"{cloth}.pc2").read_bytes() == alone[cloth][0], cloth
        assert (farmed / f"{cloth}.pc2").read_bytes() == alone[cloth][0], cloth


def test_the_join_refuses_a_missing_or_short_chunk(crowd_file, tmp_path):
    scene, pairs = crowd_file
    out = tmp_path / "out"
    out.mkdir()
    assert command(scene, *crowd_flags(pairs, out), "--plan", tmp_path / "tasks.json").returncode == 0
    plan = json.loads((tmp_path / "tasks.json").read_text())
    for task in plan["tasks"]:
        assert subprocess.run(task["command"], cwd=plan["cwd"], capture_output=True,
                              timeout=600).returncode == 0
    folder = Path(plan["folder"])
    pc2 = sorted(folder.glob("cell1.*.pc2"))[0]
    pc2.write_bytes(pc2.read_bytes()[:-12])  # one point short
    joined = subprocess.run(plan["join"]["command"], cwd=plan["cwd"], capture_output=True, text=True,
                            timeout=600)
    errors = [line for line in joined.stderr.splitlines() if "cloth_retarget" in line]
    assert joined.returncode == 2 and len(errors) == 1 and pc2.name in errors[0], joined.stderr
    assert list(out.iterdir()) == []
    pc2.unlink()
    joined = subprocess.run(plan["join"]["command"], cwd=plan["cwd"], capture_output=True, text=True,
                            timeout=600)
    assert joined.returncode == 2 and "missing" in joined.stderr and pc2.stem.split(".")[1] in joined.stderr


def test_a_job_file_with_options_per_target(crowd_file, tmp_path):
    scene, pairs = crowd_file
    job = tmp_path / "crowd.toml"
    targets = "\n".join(f'[[target]]\nbody = "{body}"\ncloth = "{cloth}"\n' for body, cloth in pairs)
    job.write_text(f'source_body = "Woman"\nsource_cloth = "Skirt"\nframes = [1, 12]\nrest_frame = 1\n'
                   f'output = "out"\nreport = "crowd.json"\n[options]\nstrain_passes = 7\n{targets}'
                   f'[target.options]\ncollision_offset = 0.006\n')
    (tmp_path / "out").mkdir()
    done = command(scene, "--job", job)
    assert done.returncode == 0, done.stderr
    rows = json.loads((tmp_path / "crowd.json").read_text())["rows"]
    assert [row["options"]["strain_passes"] for row in rows] == [7] * len(pairs)
    assert [round(row["options"]["collision_offset"],
                  6) for row in rows] == [0.004] * (len(pairs) - 1) + [0.006]
    for _, cloth in pairs:
        assert read_pc2(tmp_path / "out" / f"{cloth}.pc2")[0].shape[0] == 12


BAD = {
    "unpaired": (["--target-body", "Teen"], "go in pairs"),
    "output not a folder": (["--output", "/tmp/x.pc2"], "a crowd's output is a folder"),
    "a target twice": (["--target-body", "Teen", "--target-cloth", "Skirt.teen"], "is both"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_a_bad_crowd_is_refused_in_one_line(crowd_file, tmp_path, case):
    scene, pairs = crowd_file
    extra, message = BAD[case]
    done = command(scene, *crowd_flags(pairs, tmp_path, FRAMES), *extra)
    errors = [line for line in done.stderr.splitlines() if "cloth_retarget" in line]
    assert done.returncode == 2 and len(errors) == 1 and message in errors[0], done.stderr
    assert list(tmp_path.iterdir()) == []


def test_the_panels_more_targets_retarget_a_crowd_and_a_background_run_is_offered(addon, tmp_path):
    pairs = blender_scene.crowd(str(tmp_path / "caches"))
    objects = {"source_body": bpy.data.objects["Woman"], "source_cloth": bpy.data.objects["Skirt"],
               "target_body": pairs[0][0], "target_cloth": pairs[0][1]}
    blender_scene.configure(objects, str(tmp_path / "first.pc2"))
    settings = bpy.context.scene.cloth_retarget
    for body, cloth in pairs[1:]:
        assert bpy.ops.cloth_retarget.target_add() == {"FINISHED"}
        settings.more_targets[-1].body, settings.more_targets[-1].cloth = body, cloth
    assert bpy.ops.cloth_retarget.retarget() == {"FINISHED"}
    for body, cloth in pairs:
        samples, start, _ = read_pc2(tmp_path / f"{cloth.name}.pc2")
        assert samples.shape[0] == FRAMES[1] - FRAMES[0] + 1
        assert cloth.modifiers["Cloth Retarget"].filepath.endswith(f"{cloth.name}.pc2")
    assert not (tmp_path
                / "first.pc2").exists(), "with more targets, each target's PC2 is named after its cloth"
    settings.active_target = 0
    assert (bpy.ops.cloth_retarget.target_remove() == {"FINISHED"}
            and len(settings.more_targets) == len(pairs) - 2)
    # bpy as a module has no Blender binary to run in the background: the button says so
    assert not bpy.ops.cloth_retarget.retarget_background.poll()
