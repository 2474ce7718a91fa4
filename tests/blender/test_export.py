"""Alembic and USD out: a run also writes every target cloth of the job, as it plays
the run's PC2, into one Alembic and one USD file by Blender's own exporters; read back by
Blender's own importers (a Mesh Sequence Cache plays each), they give the PC2's positions placed
as the target cloth is, with its UV maps and materials.

The expectation is computed apart from the exporters: each PC2's samples (the cloth's object
space) through the target cloth's world matrix at each frame, and the UVs and materials of the
target cloth's own mesh.
"""

from __future__ import annotations

import dataclasses
import json
import re
import signal
import subprocess
import sys
from pathlib import Path

import bpy
import numpy as np
import pytest

from cloth_retarget.blender import export
from cloth_retarget.blender.jobs import spec_of_job
from cloth_retarget.blender.settings import job_from_scene
from cloth_retarget.core.pc2 import read_pc2

import blender_scene
import user_scenes
from user_scenes import ADA, BO, REPO, Placement, character, run_here, run_process, transformed

FRAMES = (1, 14)  #: of the scene's 1..16: the USD exporter is given the run's range for its time
FPS = 30  #: not Blender's default: the Alembic file keeps its time in seconds
TOLERANCE = 1e-5  #: metres
#: The crowd: Bo turned, moved and FBX-scaled under an Empty that walks; Cy turned and moved,
#: its cloth's name with a dot (the exporters write it with an underscore), smoothed last.
TARGETS = {"Bo": "Bo Skirt", "Cy": "Cy Skirt.v2"}
MESHES = {"Bo Skirt": "Bo Skirt", "Cy Skirt.v2": "Cy Skirt"}  #: the names of their meshes


@dataclasses.dataclass(frozen=True)
class Expected:
    """What a target cloth's files must give back: world positions (F, N, 3), the UV maps' values
    by face and vertex, the material by face (faces by their vertices, as the file may turn them)."""

    world: np.ndarray
    uvs: dict[str, dict[tuple, tuple]]
    materials: dict[frozenset, str]


def valid_name(name: str) -> str:
    """A name of letters, digits and underscores, as both exporters make this test's names."""
    return re.sub(r"[^A-Za-z0-9_]", "_", name)


def imported_name(path: Path, cloth: str) -> str:
    """The name Blender's importer gives the target cloth ``cloth`` from the file at ``path``:
    the object's, but from USD files of exporters that cannot merge an object's Xform with its Mesh
    (4.2's: an Xform holding a Mesh named after the cloth's mesh), the mesh's (which the importer
    names the object after)."""
    merged = "merge_parent_xform" in bpy.ops.wm.usd_export.get_rna_type().properties.keys()
    return valid_name(cloth if path.suffix == ".abc" or merged else MESHES[cloth])


def dress(cloth: bpy.types.Object, seed: int) -> None:
    """Two UV maps of values of their own and two materials on alternate faces."""
    rng = np.random.default_rng(seed)
    for name in ("UVMap", "Detail"):
        layer = cloth.data.uv_layers.new(name=name)
        layer.data.foreach_set("uv", rng.random(2 * len(cloth.data.loops)).astype(np.float32))
    for name in (f"{cloth.name} Cotton", f"{cloth.name} Lining"):
        cloth.data.materials.append(bpy.data.materials.new(name))
    cloth.data.polygons.foreach_set("material_index", np.arange(len(cloth.data.polygons)) % 2)


@pytest.fixture(scope="module")
def crowd(addon, tmp_path_factory) -> Path:
    """Ada dancing in her simulated skirt (baked), Bo and Cy dressed at their placements, a
    selection and a frame of the user's own."""
    scene = user_scenes.empty_scene()
    scene.render.fps = FPS
    ada = character("Ada", ADA)
    user_scenes.simulate(ada)
    bo = character("Bo", BO, Placement(37, (3, 3), "fbx"))
    cy = character("Cy", BO, Placement(-90, (-3, 1)))
    cy.cloth.name = TARGETS["Cy"]
    cy.cloth.modifiers.new("Subdivision", "SUBSURF")  # render smoothing: the files hold the cage
    root = bpy.data.objects["Bo root"]
    for frame, x in ((1, 3.0), (16, 4.0)):  # Bo's whole character walks 1 m
        root.location.x = x
        root.keyframe_insert("location", frame=frame)
    for seed, dancer in enumerate((bo, cy)):
        dress(dancer.cloth, seed)
    for obj in scene.objects:
        obj.select_set(obj.name in ("Ada", "Cy rig"))
    bpy.context.view_layer.objects.active = bpy.data.objects["Ada rig"]
    scene.frame_set(7)
    path = tmp_path_factory.mktemp("export") / "crowd.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def run_flags(out: Path, *extra: str, frames: tuple[int, int] = FRAMES, targets: dict = TARGETS) -> list[str]:
    args = ["--source-body", "Ada", "--source-cloth", "Ada Skirt"]
    for body, cloth in targets.items():
        args += ["--target-body", body, "--target-cloth", cloth]
    return [*args, "--frames", str(frames[0]), str(frames[1]), "--rest-frame", "1", "--output", str(out),
            "--report", str(out / "report.json"), "--alembic", str(out / "crowd.abc"), "--usd",
            str(out / "crowd.usd"), *extra]


def expected(out: Path, frames: tuple[int, int]) -> dict[str, Expected]:
    """Each target cloth's expectation, from its PC2 in ``out`` and the open scene."""
    scene, result = bpy.context.scene, {}
    for name in TARGETS.values():
        cloth = bpy.data.objects[name]
        samples, start, _ = read_pc2(out / f"{name}.pc2")
        assert start == frames[0] and len(samples) == frames[1] - frames[0] + 1
        world = []
        for index, frame in enumerate(range(frames[0], frames[1] + 1)):
            scene.frame_set(frame)
            world.append(transformed(samples[index].astype(np.float64), np.array(cloth.matrix_world)))
        result[name] = Expected(np.array(world), uv_maps(cloth.data), face_materials(cloth.data))
    return result


def uv_maps(mesh: bpy.types.Mesh) -> dict[str, dict[tuple, tuple]]:
    return {layer.name: {(frozenset(face.vertices), mesh.loops[loop].vertex_index): tuple(layer.data[loop].uv)
                         for face in mesh.polygons for loop in face.loop_indices} for layer in mesh.uv_layers}


def face_materials(mesh: bpy.types.Mesh) -> dict[frozenset, str]:
    names = [valid_name(material.name) for material in mesh.materials]
    return {frozenset(face.vertices): names[face.material_index] if names else None for face in mesh.polygons}


def imported(path: Path, frames: tuple[int, int]) -> dict[str, tuple[bpy.types.Object, np.ndarray]]:
    """The meshes of the file at ``path`` imported by Blender's own importer into an empty scene
    at the file's frame rate: by name, each with its evaluated world positions (F, N, 3)."""
    blender_scene.empty_scene()
    scene = bpy.context.scene
    scene.render.fps = FPS
    importer = bpy.ops.wm.alembic_import if path.suffix == ".abc" else bpy.ops.wm.usd_import
    assert importer(filepath=str(path)) == {"FINISHED"}
    assert (scene.frame_start, scene.frame_end) == frames, "the file holds the run's frames"
    meshes = {obj.name: obj for obj in scene.objects if obj.type == "MESH"}
    for obj in meshes.values():
        assert [modifier.type for modifier in obj.modifiers] == ["MESH_SEQUENCE_CACHE"], obj.name
    positions = {name: [] for name in meshes}
    for frame in range(frames[0], frames[1] + 1):
        scene.frame_set(frame)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        for name, obj in meshes.items():
            evaluated = obj.evaluated_get(depsgraph)
            positions[name].append(transformed(np.array([v.co[:] for v in evaluated.data.vertices]),
                                               np.array(evaluated.matrix_world)))
    return {name: (obj, np.array(positions[name])) for name, obj in meshes.items()}


def assert_round_trip(path: Path, wanted: dict[str, Expected], frames: tuple[int, int] = FRAMES) -> float:
    """The file at ``path`` gives back every target cloth as ``wanted``; the largest distance (m)."""
    got = imported(path, frames)
    assert set(got) == {imported_name(path, name) for name in wanted}, "the target cloths, and nothing else"
    worst = 0.0
    for name, want in wanted.items():
        obj, world = got[imported_name(path, name)]
        assert world.shape == want.world.shape, name
        distance = float(np.linalg.norm(world - want.world, axis=2).max())
        assert distance < TOLERANCE, f"{path.name}: '{name}' {distance:.2e} m from its PC2"
        uvs = uv_maps(obj.data)
        assert set(uvs) == set(want.uvs), f"{path.name}: '{name}' UV maps {sorted(uvs)}"
        for layer, values in want.uvs.items():
            assert uvs[layer].keys() == values.keys(), (name, layer)
            assert max(abs(a - b) for key in values
                       for a, b in zip(uvs[layer][key], values[key])) < 1e-6, layer
        assert face_materials(obj.data) == want.materials, f"{path.name}: '{name}' materials"
        worst = max(worst, distance)
    print(f"\n{bpy.app.version_string}: {path.name} at most {worst:.3g} m from the PC2")
    return worst


@pytest.fixture(scope="module")
def exported(crowd, tmp_path_factory) -> tuple[Path, dict[str, Expected], dict]:
    """The crowd retargeted in this process with both exports: the folder, the expectation and
    what the user's scene was before and after (selection, active object, frame, range)."""
    out = tmp_path_factory.mktemp("exported")

    def state() -> dict:
        scene = bpy.context.scene
        return {"selected": sorted(obj.name for obj in bpy.context.selected_objects),
                "active": bpy.context.view_layer.objects.active.name, "frame": scene.frame_current,
                "range": (scene.frame_start, scene.frame_end)}

    bpy.ops.wm.open_mainfile(filepath=str(crowd))
    before = state()
    run = run_here(crowd, run_flags(out))
    assert run.code == 0, run.lines
    after = state()
    assert run.report["exports"] == {"alembic": str(out / "crowd.abc"), "usd": str(out / "crowd.usd")}
    return out, expected(out, FRAMES), {"before": before, "after": after}


@pytest.mark.parametrize("name", ["crowd.abc", "crowd.usd"])
def test_each_file_gives_back_every_target_cloth_as_its_pc2_plays_placed_as_it_stands(exported, name):
    out, wanted, _ = exported
    assert_round_trip(out / name, wanted)


def test_the_export_leaves_the_users_scene_as_it_was(exported):
    _, _, scene = exported
    assert scene["after"] == scene["before"] == {"selected": ["Ada", "Cy rig"], "active": "Ada rig",
                                                 "frame": 7, "range": (1, 16)}


def test_the_expectation_would_see_a_cloth_left_unplaced_or_unplayed(exported):
    """The comparison can fail: the PC2 in the cloth's object space (no placement), or the
    cloth's rest shape (not played), is metres or centimetres from what the file gives."""
    out, wanted, _ = exported
    got = imported(out / "crowd.abc", FRAMES)
    for name in TARGETS.values():
        samples, _, _ = read_pc2(out / f"{name}.pc2")
        world = got[imported_name(out / "crowd.abc", name)][1]
        unplaced, rest = (np.linalg.norm(world - other, axis=2).max()
                          for other in (samples, wanted[name].world[0]))
        assert unplaced > 1.0 and rest > 0.01, name


def test_frames_shared_among_processes_and_a_farms_join_export_alike(crowd, tmp_path):
    frames = (1, 16)  # two chunks of frames: a run of two processes
    shared = tmp_path / "shared"
    shared.mkdir()
    run = run_process(crowd, run_flags(shared, "--processes", "2", frames=frames))
    assert run.code == 0, run.lines
    assert run.report["processes"] == 2
    farmed = tmp_path / "farmed"
    farmed.mkdir()
    run = run_process(crowd, run_flags(farmed, "--plan", str(tmp_path / "tasks.json"), frames=frames))
    assert run.code == 0 and list(farmed.iterdir()) == [], run.lines
    plan = json.loads((tmp_path / "tasks.json").read_text())
    for command in [task["command"] for task in plan["tasks"]] + [plan["join"]["command"]]:
        done = subprocess.run(command, cwd=plan["cwd"], capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr
    for out in (shared, farmed):
        bpy.ops.wm.open_mainfile(filepath=str(crowd))
        wanted = expected(out, frames)
        for name in ("crowd.abc", "crowd.usd"):
            assert_round_trip(out / name, wanted, frames)


def refused(scene_file: Path, out: Path, *extra: str, **flags) -> str:
    """The one line of a run refused with exit 2, having written nothing."""
    run = run_here(scene_file, run_flags(out, *extra, **flags))
    errors = [line for line in run.lines if "error" in line]
    assert run.code == 2 and len(errors) == 1, run.lines
    assert list(out.iterdir()) == []
    return errors[0]


def test_a_file_of_another_kind_or_that_cannot_be_written_is_refused(crowd, tmp_path):
    assert "is not a USD file name (.usd, .usda, .usdc)" in refused(crowd, tmp_path,
                                                                    "--usd", str(tmp_path / "x.txt"))
    assert "Alembic file folder" in refused(crowd, tmp_path, "--alembic", str(tmp_path / "no" / "x.abc"))


def test_a_blender_without_an_exporter_is_refused(crowd, tmp_path, monkeypatch):
    monkeypatch.setitem(export.FORMATS, "alembic",
                        dataclasses.replace(export.FORMATS["alembic"], built=lambda: False))
    assert "this Blender was built without Alembic" in refused(crowd, tmp_path)


def variant(crowd: Path, folder: Path, change) -> Path:
    """The crowd's scene with ``change`` made, saved apart."""
    bpy.ops.wm.open_mainfile(filepath=str(crowd))
    change()
    path = folder / "variant.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def test_two_target_cloths_of_one_name_in_the_file_are_refused(crowd, tmp_path):
    scene = variant(crowd, tmp_path, lambda: setattr(bpy.data.objects[TARGETS["Cy"]], "name", "Bo_Skirt"))
    out = tmp_path / "out"
    out.mkdir()
    line = refused(scene, out, targets={"Bo": "Bo Skirt", "Cy": "Bo_Skirt"})
    assert "target cloths 'Bo Skirt' and 'Bo_Skirt' would both be 'Bo_Skirt' in the Alembic file" in line


def test_a_hidden_target_cloth_is_refused(crowd, tmp_path):
    scene = variant(crowd, tmp_path, lambda: bpy.data.objects[TARGETS["Cy"]].hide_set(True))
    out = tmp_path / "out"
    out.mkdir()
    assert f"target cloth '{TARGETS['Cy']}' cannot be selected in the view layer" in refused(scene, out)


def test_an_export_failing_at_the_end_puts_every_file_back_as_it_was(crowd, exported, tmp_path, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    for path in exported[0].iterdir():  # an earlier run's files
        (out / path.name).write_bytes(path.read_bytes())
    before = {path.name: path.read_bytes() for path in out.iterdir()}
    write = export.write

    def failing(job, kind, temporary, destination):
        if kind == "usd":
            temporary.write_bytes(b"half a file")
            raise export.RetargetError(f"USD export to '{destination}' failed: a test's failure")
        write(job, kind, temporary, destination)

    monkeypatch.setattr(export, "write", failing)
    run = run_here(crowd, run_flags(out, "--strain-passes", "3"))
    assert run.code == 2 and any("a test's failure" in line for line in run.lines), run.lines
    assert {path.name: path.read_bytes()
            for path in out.iterdir()} == before, "as they were, no temporary file"


@pytest.fixture(scope="module")
def long_scene(addon, tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("long")
    blender_scene.build(simulated=False, cache_dir=str(folder), frames=(1, 400))
    path = folder / "long.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def test_a_stopped_run_leaves_the_earlier_exports_as_they_were(long_scene, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    args = [sys.executable, "-m", "cloth_retarget", str(long_scene), "--source-body", "Woman",
            "--source-cloth",
            "Skirt", "--target-body", "Child", "--target-cloth", "Skirt.child", "--rest-frame", "1",
            "--output",
            str(out / "skirt.pc2"), "--report", str(out / "report.json"), "--alembic", str(out / "skirt.abc"),
            "--usd", str(out / "skirt.usda"), "--frames", "1"]
    assert subprocess.run([*args, "12"], cwd=REPO, capture_output=True, timeout=300).returncode == 0
    before = {path.name: path.read_bytes() for path in out.iterdir()}
    assert set(before) == {"skirt.pc2", "report.json", "skirt.abc", "skirt.usda"}
    process = subprocess.Popen([*args, "400"], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)
    for line in process.stdout:
        done = re.search(r"retarget (\d+)/400", line)
        if done and 80 <= int(done.group(1)) < 300:
            process.send_signal(signal.SIGTERM)
            break
    else:
        pytest.fail("the run ended before it could be stopped in the middle")
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 128 + signal.SIGTERM, stderr
    assert {path.name: path.read_bytes()
            for path in out.iterdir()} == before, "as they were, no temporary file"


def test_the_panels_retarget_and_export_write_the_files_with_the_preview_on(crowd, tmp_path):
    from cloth_retarget.blender import preview

    bpy.ops.wm.open_mainfile(filepath=str(crowd))
    settings = bpy.context.scene.cloth_retarget
    blender_scene.configure({"source_body": bpy.data.objects["Ada"],
                             "source_cloth": bpy.data.objects["Ada Skirt"],
                             "target_body": bpy.data.objects["Bo"],
                             "target_cloth": bpy.data.objects["Bo Skirt"]},
                            str(tmp_path / "bo.pc2"), alembic_path=str(tmp_path / "bo.abc"))
    settings.frame_start, settings.frame_end = FRAMES
    background = spec_of_job(job_from_scene(bpy.context.scene), str(tmp_path / "bo.json"))
    assert (background.alembic, background.usd) == (str(tmp_path / "bo.abc"), ""), "Retarget in Background's"
    assert not bpy.ops.cloth_retarget.export.poll(), "nothing plays yet"
    assert bpy.ops.cloth_retarget.retarget() == {"FINISHED"}
    assert (tmp_path / "bo.abc").exists()
    (tmp_path / "bo.abc").unlink()
    shown = preview.start(bpy.context.scene)  # it hides the target cloth, which the exporters skip
    try:
        assert bpy.ops.cloth_retarget.export() == {"FINISHED"}
        assert preview.active() is shown and bpy.data.objects["Bo Skirt"].hide_get(), "the preview as it was"
    finally:
        preview.stop()
    cloth = bpy.data.objects["Bo Skirt"]
    scene = bpy.context.scene
    samples, _, _ = read_pc2(tmp_path / "bo.pc2")
    world = []
    for index, frame in enumerate(range(FRAMES[0], FRAMES[1] + 1)):
        scene.frame_set(frame)
        world.append(transformed(samples[index].astype(np.float64), np.array(cloth.matrix_world)))
    got = imported(tmp_path / "bo.abc", FRAMES)
    assert set(got) == {"Bo_Skirt"}
    assert np.linalg.norm(got["Bo_Skirt"][1] - np.array(world), axis=2).max() < TOLERANCE
