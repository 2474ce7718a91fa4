"""Outfits: a skirt and an overskirt over it, simulated together on the source and
retargeted in one run: one frame evaluation, a PC2 and a report row per garment, the overskirt
kept outside the skirt (measured by brute force, tests/brute_force.py) and both outside the body.
"""

import json
from pathlib import Path

import bpy
import numpy as np
import pytest

from cloth_retarget.blender import runs
from cloth_retarget.blender.inputs import Inputs
from cloth_retarget.blender.settings import job_from_scene
from cloth_retarget.blender.stages import Driver

import blender_scene
import user_scenes
from brute_force import fan_triangles, inside_by_parity, inside_rate
from user_scenes import ADA, BO, FRAMES, LAYER_GAP, REST_FRAME, character, played_world, run_here

GARMENTS = {"Skirt": 0.0, "Overskirt": LAYER_GAP}


@pytest.fixture(scope="module")
def outfit(addon, tmp_path_factory) -> Path:
    """Ada in her skirt and overskirt (simulated together, baked), Bo and Cy dressed in theirs."""
    user_scenes.empty_scene()
    user_scenes.simulate(character("Ada", ADA, garments=GARMENTS))
    character("Bo", BO, garments=GARMENTS)
    character("Cy", BO, user_scenes.Placement(75, (2.0, 1.0), "rig"), garments=GARMENTS)
    path = tmp_path_factory.mktemp("outfit") / "outfit.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def outfit_flags(target: str, out: Path, *extra: str) -> list[str]:
    return ["--source-body", "Ada", "--target-body", target, "--garment", "Ada Skirt", f"{target} Skirt",
            "pin", "--garment", "Ada Overskirt", f"{target} Overskirt", "pin", "--frames", *map(str, FRAMES),
            "--rest-frame", str(REST_FRAME), "--output", str(out), "--report", str(out / "report.json"),
            *extra]


def rate_inside(outer: np.ndarray, inner: np.ndarray) -> float:
    """The outer garment's vertex-frames more than 1 mm inside the inner (both (F, N, 3), the
    skirts' one mesh), by brute force."""
    return inside_rate(outer, inner, fan_triangles(user_scenes.polygons(bpy.data.objects["Bo Skirt"])))


def test_an_outfit_is_one_run_with_a_pc2_and_a_row_per_garment_the_outer_kept_outside_the_inner(outfit,
                                                                                                tmp_path):
    run = run_here(outfit, outfit_flags("Bo", tmp_path))
    assert run.code == 0, run.lines
    rows = run.report["rows"]
    assert [(row["objects"]["source_cloth"], row["objects"]["target_cloth"]) for row in rows] == [
        ("Ada Skirt", "Bo Skirt"), ("Ada Overskirt", "Bo Overskirt")]
    assert [Path(row["output"]).name for row in rows] == ["Bo Skirt.pc2", "Bo Overskirt.pc2"]
    played = {name: played_world(tmp_path / f"Bo {name}.pc2", bpy.data.objects[f"Bo {name}"])
              for name in GARMENTS}
    source = rate_inside(user_scenes.motion(bpy.data.objects["Ada Overskirt"]),
                         user_scenes.motion(bpy.data.objects["Ada Skirt"]))
    assert rate_inside(played["Overskirt"], played["Skirt"]) <= source
    assert (rows[1]["quality"]["layer_penetration_rate"] <= source
            and "layer_penetration_rate" not in rows[0]["quality"])
    body = bpy.data.objects["Bo"]
    triangles = fan_triangles(user_scenes.polygons(body))
    for index, frame in enumerate(range(FRAMES[0], FRAMES[1] + 1)):  # the body first: no garment inside it
        skin = user_scenes.world_positions(body, frame)
        assert not any(inside_by_parity(played[name][index], skin, triangles).any()
                       for name in GARMENTS), frame


def test_each_frame_is_evaluated_once_for_the_whole_outfit(outfit, tmp_path, monkeypatch):
    bpy.ops.wm.open_mainfile(filepath=str(outfit))
    read = []
    frame_reader = Inputs.read_frame
    monkeypatch.setattr(Inputs, "read_frame", lambda inputs, frame, cloths=True: read.append(frame) or
                        frame_reader(inputs, frame, cloths))
    objects = {"source_body": "Ada", "source_cloth": "Ada Skirt", "target_body": "Bo",
               "target_cloth": "Bo Skirt"}
    blender_scene.configure({role: bpy.data.objects[name] for role, name in objects.items()},
                            str(tmp_path / "x.pc2"), pin_group="pin", frame_end=FRAMES[1])
    settings = bpy.context.scene.cloth_retarget
    assert bpy.ops.cloth_retarget.garment_add() == {"FINISHED"}
    garment = settings.more_garments[0]
    garment.source_cloth, garment.target_cloth = (bpy.data.objects["Ada Overskirt"],
                                                  bpy.data.objects["Bo Overskirt"])
    garment.pin_group = "pin"
    report = Driver(runs.retarget(job_from_scene(bpy.context.scene))).run()
    assert read == list(range(FRAMES[0], FRAMES[1] + 1)), "one read of each frame, for both garments"
    assert len(report.rows) == 2
    for name in ("Bo Skirt", "Bo Overskirt"):  # each target cloth plays its own PC2
        modifier = bpy.data.objects[name].modifiers["Cloth Retarget"]
        assert Path(bpy.path.abspath(modifier.filepath)).resolve() == tmp_path / f"{name}.pc2"


def test_a_crowd_of_outfits_gives_each_target_what_it_gets_alone(outfit, tmp_path):
    alone = {}
    for target in ("Bo", "Cy"):
        out = tmp_path / target
        out.mkdir()
        assert run_here(outfit, outfit_flags(target, out)).code == 0
        alone[target] = {name: (out / f"{target} {name}.pc2").read_bytes() for name in GARMENTS}
    job = tmp_path / "crowd.toml"
    job.write_text("\n".join([
        'source_body = "Ada"', f"frames = [{FRAMES[0]}, {FRAMES[1]}]", f"rest_frame = {REST_FRAME}",
        'output = "crowd"', 'report = "crowd.json"',
        '[[garment]]', 'cloth = "Ada Skirt"', 'pin_group = "pin"', '[[garment]]', 'cloth = "Ada Overskirt"',
        'pin_group = "pin"', '[[target]]', 'body = "Bo"', 'cloths = ["Bo Skirt", "Bo Overskirt"]',
        '[[target]]', 'body = "Cy"', 'cloths = ["Cy Skirt", "Cy Overskirt"]']))
    (tmp_path / "crowd").mkdir()
    bpy.ops.wm.open_mainfile(filepath=str(outfit))
    from cloth_retarget.cli import command as cli

    assert cli.main(["--job", str(job), "--processes", "1"]) == 0
    rows = json.loads((tmp_path / "crowd.json").read_text())["rows"]
    assert [(row["target"], row["garment"]) for row in rows] == [(0, 0), (0, 1), (1, 0), (1, 1)]
    for target in ("Bo", "Cy"):
        for name in GARMENTS:
            assert (tmp_path / "crowd"
                    / f"{target} {name}.pc2").read_bytes() == alone[target][name], (target, name)


def test_garments_that_start_inside_each_other_are_named_and_kept_in_order_from_the_first_frame(outfit,
                                                                                                tmp_path):
    """A hand-dressed target whose overskirt pokes through its skirt at rest."""
    scene = tmp_path / "poking.blend"
    bpy.ops.wm.open_mainfile(filepath=str(outfit))
    over = bpy.data.objects["Bo Overskirt"]
    positions = np.array([v.co[:] for v in over.data.vertices])
    low = positions[:, 2] < np.percentile(positions[:, 2], 30)
    positions[low, :2] *= 0.9  # its hem 10 % in: inside the skirt
    over.data.vertices.foreach_set("co", positions.ravel())
    over.data.update()
    bpy.ops.wm.save_as_mainfile(filepath=str(scene))
    run = run_here(scene, outfit_flags("Bo", tmp_path))
    assert run.code == 0, run.lines
    (warning,) = [line for line in run.report["warnings"] if "starts inside" in line]
    inside = int(warning.split("(")[1].split(" ")[0])
    assert "'Bo Overskirt' starts inside 'Bo Skirt'" in warning and inside >= np.count_nonzero(low) // 2
    played = {name: played_world(tmp_path / f"Bo {name}.pc2", bpy.data.objects[f"Bo {name}"])
              for name in GARMENTS}
    assert rate_inside(played["Overskirt"][:1], played["Skirt"][:1]) == 0.0, "outside from the first frame on"


def test_the_outfits_list_keeps_every_targets_cloth_of_each_garment_in_its_order(addon):
    blender_scene.empty_scene()
    settings = bpy.context.scene.cloth_retarget
    for _ in range(2):
        bpy.ops.cloth_retarget.target_add()
    meshes = [blender_scene.tube(f"Cloth {i}", 0.1, 0.0, 0.2, 8, 3) for i in range(6)]
    for _ in range(3):
        bpy.ops.cloth_retarget.garment_add()
    assert [len(target.outfit) for target in settings.more_targets] == [3, 3]
    for target, base in zip(settings.more_targets, (0, 3)):
        for slot, mesh in zip(target.outfit, meshes[base:]):
            slot.cloth = mesh
    for garment, mesh in zip(settings.more_garments, meshes):
        garment.source_cloth = mesh
    settings.active_garment = 0
    bpy.ops.cloth_retarget.garment_move(direction="DOWN")  # garment 0 one place out
    assert [g.source_cloth.name for g in settings.more_garments] == ["Cloth 1", "Cloth 0", "Cloth 2"]
    assert [s.cloth.name for s in settings.more_targets[1].outfit] == ["Cloth 4", "Cloth 3", "Cloth 5"]
    settings.active_garment = 2
    bpy.ops.cloth_retarget.garment_remove()
    assert [[s.cloth.name for s in target.outfit] for target in settings.more_targets] == [
        ["Cloth 1", "Cloth 0"], ["Cloth 4", "Cloth 3"]]


def test_the_lists_buttons_are_greyed_out_saying_why_while_they_have_nothing_to_act_on(addon):
    blender_scene.empty_scene()
    settings = bpy.context.scene.cloth_retarget
    refused = {
        "garment_remove": "Select a garment in the list first",
        "garment_move": "Select a garment in the list first",
        "target_remove": "Select a target in the list first",
    }
    for name, reason in refused.items():
        with pytest.raises(RuntimeError, match=reason):
            getattr(bpy.ops.cloth_retarget, name)()
    bpy.ops.cloth_retarget.garment_add()
    with pytest.raises(RuntimeError, match="no other to move past"):
        bpy.ops.cloth_retarget.garment_move(direction="DOWN")
    bpy.ops.cloth_retarget.garment_add()
    assert bpy.ops.cloth_retarget.garment_move(direction="UP") == {"FINISHED"}
    assert settings.active_garment == 0
    assert bpy.ops.cloth_retarget.garment_remove() == {"FINISHED"}


def configure_outfit(out: Path) -> None:
    """The outfit on Bo in the scene's settings: the skirt as the main garment, the overskirt over it."""
    objects = {"source_body": "Ada", "source_cloth": "Ada Skirt", "target_body": "Bo",
               "target_cloth": "Bo Skirt"}
    blender_scene.configure({role: bpy.data.objects[name] for role, name in objects.items()},
                            str(out / "x.pc2"), pin_group="pin", frame_end=FRAMES[1])
    settings = bpy.context.scene.cloth_retarget
    settings.frame_start, settings.rest_frame = FRAMES[0], REST_FRAME
    assert bpy.ops.cloth_retarget.garment_add() == {"FINISHED"}
    garment = settings.more_garments[0]
    garment.source_cloth, garment.target_cloth = (bpy.data.objects["Ada Overskirt"],
                                                  bpy.data.objects["Bo Overskirt"])
    garment.pin_group = "pin"


def test_the_preview_of_an_outfit_shows_each_garment_as_the_run_writes_it(outfit, tmp_path):
    from cloth_retarget.blender import preview

    bpy.ops.wm.open_mainfile(filepath=str(outfit))
    configure_outfit(tmp_path)
    Driver(runs.retarget(job_from_scene(bpy.context.scene))).run()
    written = {name: played_world(tmp_path / f"Bo {name}.pc2", bpy.data.objects[f"Bo {name}"])
               for name in GARMENTS}
    for name in GARMENTS:  # the preview stands in for the target cloths, not for their PC2s
        modifiers = bpy.data.objects[f"Bo {name}"].modifiers
        modifiers.remove(modifiers["Cloth Retarget"])
    bpy.context.scene.frame_set(FRAMES[0])
    try:
        shown = preview.start(bpy.context.scene)
        for frame in range(FRAMES[0], FRAMES[1] + 1):
            bpy.context.scene.frame_set(frame)
            assert not preview.problem() and shown.frame == frame
            for name, display in zip(GARMENTS, shown._displays):
                mesh = display.object.data
                positions = np.empty(3 * len(mesh.vertices), np.float32)
                mesh.attributes["position"].data.foreach_get("vector", positions)
                assert np.abs(positions.reshape(-1, 3)
                              - written[name][frame - FRAMES[0]]).max() < 1e-4, (name, frame)
    finally:
        preview.stop()


def test_an_outfit_in_processes_and_as_a_farms_tasks_gives_what_one_process_gives(outfit, tmp_path):
    import random
    import subprocess

    from user_scenes import run_process

    one = tmp_path / "one"
    one.mkdir()
    assert run_here(outfit, outfit_flags("Bo", one)).code == 0
    expected = {name: (one / f"Bo {name}.pc2").read_bytes() for name in GARMENTS}
    shared = tmp_path / "shared"
    shared.mkdir()
    run = run_process(outfit, [*outfit_flags("Bo", shared), "--processes", "2"])
    assert run.code == 0, run.lines[-5:]
    assert run.report["processes"] == 2 and len(run.report["rows"]) == 2
    farmed = tmp_path / "farmed"
    farmed.mkdir()
    plan_file = tmp_path / "tasks.json"
    assert run_process(outfit, [*outfit_flags("Bo", farmed), "--plan", str(plan_file)]).code == 0
    plan = json.loads(plan_file.read_text())
    for task in random.Random(3).sample(plan["tasks"], len(plan["tasks"])):
        ran = subprocess.run(task["command"], cwd=plan["cwd"], capture_output=True, text=True, timeout=600)
        assert ran.returncode == 0, ran.stderr
    joined = subprocess.run(plan["join"]["command"], cwd=plan["cwd"], capture_output=True, text=True,
                            timeout=600)
    assert joined.returncode == 0, joined.stderr
    for name in GARMENTS:
        assert (shared / f"Bo {name}.pc2").read_bytes() == expected[name], name
        assert (farmed / f"Bo {name}.pc2").read_bytes() == expected[name], name
