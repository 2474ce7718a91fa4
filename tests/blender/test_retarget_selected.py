"""Retarget to Selected: the characters selected in the viewport (their bodies or
their armatures) each fitted a target cloth where they have none, and retargeted in one crowd
run, each target cloth playing its PC2; headless, the same from a collection
(``--target-collection``). Objects that name no character are named in the report, with why."""

from dataclasses import replace
from pathlib import Path

import bpy
import numpy as np
import pytest

from cloth_retarget.blender import dressing, fitting, runs, settings
from cloth_retarget.blender.jobs import Target
from cloth_retarget.blender.mesh_io import local_positions
from cloth_retarget.blender.selection import Character, Skipped
from cloth_retarget.blender.settings import job_from_scene
from cloth_retarget.blender.stages import Driver
from cloth_retarget.core.pc2 import read_pc2

import user_scenes
from user_scenes import (
    ADA,
    BO,
    FRAMES,
    LAYER_GAP,
    REST_FRAME,
    Placement,
    character,
    panel_texts,
    run_here,
    run_process,
)

#: The undressed characters (placed in a row) and the one dressed in its own skirt.
UNDRESSED, DRESSED = ("Bo", "Cy", "Ev"), "Di"


def _lamp(name: str) -> bpy.types.Object:
    lamp = bpy.data.objects.new(name, bpy.data.lights.new(name, "POINT"))
    bpy.context.scene.collection.objects.link(lamp)
    return lamp


def _scene(path: Path, garments: dict[str, float] | None = None) -> Path:
    """Ada dancing in her simulated ``garments`` (baked); Bo, Cy and Ev undressed, Di in her own
    skirt, each turned and placed apart; a Lamp; Bo, Cy (with their rigs) and the Lamp also in
    the collection "Crowd" (only there)."""
    user_scenes.empty_scene()
    user_scenes.simulate(character("Ada", ADA, garments=garments))
    for index, name in enumerate(UNDRESSED):
        character(name, BO, Placement(40 * index, (1.5 * (index + 1), 0.0)), garments={})
    character(DRESSED, BO, Placement(-30, (-1.5, 0.5)))
    crowd = bpy.data.collections.new("Crowd")
    bpy.context.scene.collection.children.link(crowd)
    for obj in ("Bo", "Bo rig", "Cy", "Cy rig", _lamp("Lamp").name):
        crowd.objects.link(bpy.data.objects[obj])
        bpy.context.scene.collection.objects.unlink(bpy.data.objects[obj])
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


@pytest.fixture(scope="module")
def dance(addon, tmp_path_factory) -> Path:
    return _scene(tmp_path_factory.mktemp("selected") / "dance.blend")


@pytest.fixture(scope="module")
def outfit(addon, tmp_path_factory) -> Path:
    return _scene(tmp_path_factory.mktemp("outfit") / "outfit.blend", {"Skirt": 0.0, "Overskirt": LAYER_GAP})


def open_and_configure(path: Path, folder: Path, garments: tuple[str, ...] = ("Skirt",)) -> None:
    """The scene at ``path`` with Ada and her garments (pinned by "pin") as the source, the
    Output in ``folder``, over all of :data:`FRAMES`."""
    bpy.ops.wm.open_mainfile(filepath=str(path))
    settings = bpy.context.scene.cloth_retarget
    settings.source_body = bpy.data.objects["Ada"]
    settings.source_cloth = bpy.data.objects[f"Ada {garments[0]}"]
    settings.pin_group = "pin"
    settings.frame_start, settings.frame_end = FRAMES
    settings.rest_frame = REST_FRAME
    settings.output_path = str(folder / "skirt.pc2")
    for garment in garments[1:]:
        bpy.ops.cloth_retarget.garment_add()
        entry = settings.more_garments[-1]
        entry.source_cloth, entry.pin_group = bpy.data.objects[f"Ada {garment}"], "pin"


def select(*names: str) -> None:
    for obj in bpy.context.view_layer.objects:
        obj.select_set(obj.name in names)


def mesh(name: str, *, cloth: bool = False, like: bpy.types.Object | None = None) -> bpy.types.Object:
    """A new mesh object: a copy of ``like``'s mesh, or a small triangle; with a Cloth modifier."""
    data = like.data.copy() if like is not None else bpy.data.meshes.new(name)
    if like is None:
        data.from_pydata([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [], [(0, 1, 2)])
    obj = bpy.data.objects.new(name, data)
    bpy.context.scene.collection.objects.link(obj)
    if cloth:
        obj.modifiers.new("Cloth", "CLOTH")
    return obj


def test_a_selection_names_each_character_by_its_body_or_its_armature_and_skips_the_rest(dance, tmp_path):
    open_and_configure(dance, tmp_path)
    objects = bpy.data.objects
    hair = mesh("Ev Hair")  # a second mesh Ev's armature deforms: which is the body is not guessed
    hair.modifiers.new("Armature", "ARMATURE").object = objects["Ev rig"]
    bones = bpy.data.objects.new("Bones", bpy.data.armatures.new("Bones"))  # an armature deforming nothing
    bpy.context.scene.collection.objects.link(bones)
    marker = bpy.data.objects.new("Marker", None)
    bpy.context.scene.collection.objects.link(marker)
    mesh("Gown", cloth=True)
    mesh("Dress", like=objects["Ada Skirt"])  # the source cloth's mesh: a garment, dressed on someone
    fitted, _ = Driver(fitting.fit_target_cloth(bpy.context.scene,
                                              {"source_body": objects["Ada"], "source_cloth": objects[
        "Ada Skirt"], "target_body": objects["Cy"]}, REST_FRAME, "Ada Skirt on Cy", "pin")).run()
    select("Ada", "Ada Skirt", "Ada rig", "Bo", "Bo rig", "Cy rig", "Di rig", "Di Skirt", "Ev rig", "Bones",
           "Lamp", "Marker", "Gown", "Dress", fitted.name)

    resolution = dressing.resolve_selected(bpy.context.scene, bpy.context.selected_objects)

    assert resolution.characters == (Character(objects["Bo"], objects["Bo"]),
                                     Character(objects["Cy"], objects["Cy rig"]),
                                     Character(objects["Di"], objects["Di rig"]))
    select_the_body = ": select its body or armature"
    assert resolution.skipped == (
        Skipped("Ada", "it is the source body"),
        Skipped("Ada Skirt", "it is a source cloth"),
        Skipped("Ada Skirt on Cy", "it is a cloth made by Fit Target Cloth" + select_the_body),
        Skipped("Ada rig", "the armature deforms the source body"),
        Skipped("Bones", "the armature deforms no mesh"),
        Skipped("Di Skirt", "it is a cloth (the mesh of source cloth 'Ada Skirt')" + select_the_body),
        Skipped("Dress", "it is a cloth (the mesh of source cloth 'Ada Skirt')" + select_the_body),
        Skipped("Ev rig", "the armature deforms 2 meshes (Ev, Ev Hair): select the body"),
        Skipped("Gown", "it is a cloth (it has a Cloth modifier)" + select_the_body),
        Skipped("Lamp", "it is a light, not a body mesh or an armature"),
        Skipped("Marker", "it is an empty, not a body mesh or an armature"),
    )


def test_the_button_is_greyed_out_with_the_reason_while_no_character_is_selected(dance, tmp_path):
    open_and_configure(dance, tmp_path)
    select()
    with pytest.raises(RuntimeError, match="no character in the selection: select their bodies or armatures"):
        bpy.ops.cloth_retarget.retarget_selected()
    select("Lamp", "Ada")
    with pytest.raises(RuntimeError,
                       match="skipped 'Ada': it is the source body; skipped 'Lamp': it is a light"):
        bpy.ops.cloth_retarget.retarget_selected()


def test_the_panel_names_the_characters_the_button_would_take_and_what_it_skips(dance, tmp_path):
    open_and_configure(dance, tmp_path)
    select("Bo", "Cy rig", "Lamp")
    texts = panel_texts()
    assert "Selected characters: Bo, Cy" in texts
    assert "skipped 'Lamp': it is a light, not a body mesh or an armature" in texts, texts


def coordinates(obj: bpy.types.Object) -> np.ndarray:
    return local_positions(obj.data)


def assert_plays(cloth: bpy.types.Object, pc2: Path) -> None:
    """``cloth`` plays ``pc2`` through its Mesh Cache: its evaluated vertices are the file's at
    each frame, and they move."""
    samples, start, _ = read_pc2(pc2)
    assert samples.shape == (FRAMES[1] - FRAMES[0] + 1, len(cloth.data.vertices), 3) and start == FRAMES[0]
    scene = bpy.context.scene
    for frame in (FRAMES[0], 8, FRAMES[1]):
        scene.frame_set(frame)
        played = local_positions(cloth.evaluated_get(bpy.context.evaluated_depsgraph_get()).data)
        assert np.abs(played - samples[frame - FRAMES[0]]).max() < 1e-5, (cloth.name, frame)
    assert np.abs(samples[-1] - samples[0]).max() > 0.01, f"'{cloth.name}' does not move"


def dress_di_and_ev(folder: Path) -> tuple[bpy.types.Object, np.ndarray]:
    """Di listed under More Targets in her skirt; Ev fitted before: that cloth and its vertices."""
    settings = bpy.context.scene.cloth_retarget
    bpy.ops.cloth_retarget.target_add()
    settings.more_targets[-1].body, settings.more_targets[-1].cloth = (bpy.data.objects["Di"],
                                                                       bpy.data.objects["Di Skirt"])
    objects = {"source_body": bpy.data.objects["Ada"], "source_cloth": bpy.data.objects["Ada Skirt"],
               "target_body": bpy.data.objects["Ev"]}
    ev, _ = Driver(fitting.fit_target_cloth(bpy.context.scene, objects, REST_FRAME, "Ada Skirt on Ev",
                                          "pin")).run()
    return ev, coordinates(ev)


def test_one_click_fits_those_without_a_cloth_reuses_the_others_and_each_plays_its_pc2(dance, tmp_path,
                                                                                       capfd):
    open_and_configure(dance, tmp_path)
    ev, ev_before = dress_di_and_ev(tmp_path)
    ev_mesh = ev.data.as_pointer()
    select("Bo", "Cy rig", "Di", "Ev", "Lamp")

    assert bpy.ops.cloth_retarget.retarget_selected() == {"FINISHED"}

    said = capfd.readouterr().out
    assert "skipped 'Lamp': it is a light, not a body mesh or an armature" in said
    assert "4 characters: 2 cloths fitted, 2 reused; 1 skipped" in said
    cloths = {name: bpy.data.objects[f"Ada Skirt on {name}"] for name in ("Bo", "Cy", "Ev")}
    cloths["Di"] = bpy.data.objects["Di Skirt"]
    assert "Ada Skirt on Di" not in bpy.data.objects, "Di wears her own skirt"
    assert ev.data.as_pointer() == ev_mesh and np.array_equal(coordinates(ev),
                                                              ev_before), "Ev's fit is not remade"
    for name, cloth in cloths.items():
        if name in ("Bo", "Cy"):
            assert fitting.is_fitted(cloth)
            assert set(cloth.users_collection) == set(bpy.data.objects[name].users_collection)
        assert_plays(cloth, tmp_path / f"{cloth.name}.pc2")
    assert not (tmp_path / "skirt.pc2").exists(), "the Output's own file is the main target's"


def test_the_crowd_run_gives_each_target_bit_for_bit_what_it_gets_alone(dance, tmp_path):
    open_and_configure(dance, tmp_path)
    dress_di_and_ev(tmp_path)
    select("Bo", "Cy rig", "Di", "Ev", "Lamp")

    report = Driver(dressing.retarget_selected(bpy.context.scene, bpy.context.selected_objects)).run()

    assert report.characters == [
        {"body": "Bo", "picked": "Bo", "cloths": [{"cloth": "Ada Skirt on Bo", "how": "fitted"}]},
        {"body": "Cy", "picked": "Cy rig", "cloths": [{"cloth": "Ada Skirt on Cy", "how": "fitted"}]},
        {"body": "Di", "picked": "Di", "cloths": [{"cloth": "Di Skirt", "how": "listed"}]},
        {"body": "Ev", "picked": "Ev", "cloths": [{"cloth": "Ada Skirt on Ev", "how": "fitted before"}]}]
    assert report.as_dict()["skipped"] == [{"object": "Lamp",
                                            "reason": "it is a light, not a body mesh or an armature"}]
    assert len(report.rows) == 4 and all(row.quality["penetration_rate"] == 0.0 for row in report.rows)
    scene, options = bpy.context.scene, settings.read(bpy.context.scene).options
    base = job_from_scene(scene)
    alone = tmp_path / "alone"
    alone.mkdir()
    for row in report.rows:
        cloth = row.objects["target_cloth"]
        target = Target(bpy.data.objects[row.objects["target_body"]], (bpy.data.objects[cloth],),
                        (str(alone / f"{cloth}.pc2"),), options)
        Driver(runs.retarget(replace(base, targets=(target,)))).run()
        assert (alone / f"{cloth}.pc2").read_bytes() == Path(row.output).read_bytes(), cloth


def test_clicked_again_it_reuses_its_fits_and_skips_no_cloth_it_retargets(dance, tmp_path):
    open_and_configure(dance, tmp_path)
    select("Bo", "Cy rig", "Lamp")
    first = Driver(dressing.retarget_selected(bpy.context.scene, bpy.context.selected_objects)).run()
    written = [Path(row.output).read_bytes() for row in first.rows]
    # a box around them takes their cloths
    select("Bo", "Cy rig", "Lamp", "Ada Skirt on Bo", "Ada Skirt on Cy")

    again = Driver(dressing.retarget_selected(bpy.context.scene, bpy.context.selected_objects)).run()

    assert [worn["how"] for character in again.characters
            for worn in character["cloths"]] == ["fitted before"] * 2
    assert again.skipped == first.skipped == [{"object": "Lamp",
                                               "reason": "it is a light, not a body mesh or an armature"}]
    assert [Path(row.output).read_bytes() for row in again.rows] == written


def test_an_outfit_fits_each_garment_on_each_character(outfit, tmp_path):
    open_and_configure(outfit, tmp_path, ("Skirt", "Overskirt"))
    select("Bo", "Cy rig")

    assert bpy.ops.cloth_retarget.retarget_selected() == {"FINISHED"}

    for name in ("Bo", "Cy"):
        for garment in ("Skirt", "Overskirt"):
            cloth = bpy.data.objects[f"Ada {garment} on {name}"]
            assert fitting.is_fitted(cloth)
            assert_plays(cloth, tmp_path / f"{cloth.name}.pc2")
    report = Driver(dressing.retarget_selected(bpy.context.scene, bpy.context.selected_objects)).run()
    assert [(row.objects["target_body"], row.objects["target_cloth"]) for row in report.rows] == [
        ("Bo", "Ada Skirt on Bo"), ("Bo", "Ada Overskirt on Bo"), ("Cy", "Ada Skirt on Cy"),
        ("Cy", "Ada Overskirt on Cy")]
    assert [worn["how"] for character in report.characters
            for worn in character["cloths"]] == ["fitted before"] * 4
    assert ["layer_penetration_rate" in row.quality for row in report.rows] == [False, True, False, True]


def test_esc_during_the_fits_or_the_run_leaves_nothing(dance, tmp_path):
    open_and_configure(dance, tmp_path)
    select("Bo", "Cy")
    before = {obj.name for obj in bpy.data.objects}, {mesh.name for mesh in bpy.data.meshes}
    stops = {"fit": lambda progress: progress.subject == "Ada Skirt on Cy",  # Bo's cloth is fitted by then
             "retarget": lambda progress: progress.done == 1}
    for stage, stop in stops.items():
        task = Driver(dressing.retarget_selected(bpy.context.scene, bpy.context.selected_objects))
        while task.step() and not (task.progress.stage == stage and stop(task.progress)):
            pass
        assert task.progress.stage == stage
        if stage == "fit":
            assert "Ada Skirt on Bo" in bpy.data.objects
        task.cancel()
        assert ({obj.name for obj in bpy.data.objects},
                {mesh.name for mesh in bpy.data.meshes}) == before, stage
        assert list(tmp_path.iterdir()) == [], stage


def test_a_character_whose_fit_would_take_another_objects_name_is_skipped_saying_so(dance, tmp_path):
    open_and_configure(dance, tmp_path)
    own = mesh("Ada Skirt on Cy")
    select("Bo", "Cy")

    report = Driver(dressing.retarget_selected(bpy.context.scene, bpy.context.selected_objects)).run()

    assert [character["body"] for character in report.characters] == ["Bo"]
    assert report.skipped == [{"object": "Cy",
                               "reason": "its fitted cloth would be 'Ada Skirt on Cy', the name of "
                                                         "another object: rename that object"}]
    assert not fitting.is_fitted(own) and len(own.data.vertices) == 3


def test_the_command_with_a_target_collection_gives_what_the_button_gives(dance, tmp_path):
    clicked, typed = tmp_path / "clicked", tmp_path / "typed"
    clicked.mkdir()
    typed.mkdir()
    open_and_configure(dance, clicked)
    select("Bo", "Cy rig", "Lamp")  # the collection's characters (and its Lamp)
    assert bpy.ops.cloth_retarget.retarget_selected() == {"FINISHED"}

    run = run_here(dance, ["--source-body", "Ada", "--source-cloth", "Ada Skirt", "--pin-group", "pin",
                           "--target-collection", "Crowd", "--frames", *map(str, FRAMES), "--rest-frame",
                           str(REST_FRAME), "--output", str(typed), "--report", str(typed / "report.json")])

    assert run.code == 0, run.lines
    assert run.lines == ["cloth_retarget: warning: skipped 'Lamp': it is a light, not a body mesh or an "
                         "armature"]
    assert run.report["characters"] == [
        {"body": "Bo", "picked": "Bo", "cloths": [{"cloth": "Ada Skirt on Bo", "how": "fitted"}]},
        {"body": "Cy", "picked": "Cy", "cloths": [{"cloth": "Ada Skirt on Cy", "how": "fitted"}]}]
    assert run.report["skipped"] == [{"object": "Lamp",
                                      "reason": "it is a light, not a body mesh or an armature"}]
    assert [fit["object"] for fit in run.report["fit"]] == ["Ada Skirt on Bo", "Ada Skirt on Cy"]
    for name in ("Ada Skirt on Bo", "Ada Skirt on Cy"):
        assert (typed / f"{name}.pc2").read_bytes() == (clicked / f"{name}.pc2").read_bytes(), name


def test_a_job_file_may_name_a_target_collection_instead_of_targets(dance, tmp_path):
    job = tmp_path / "crowd.toml"
    job.write_text('source_body = "Ada"\nsource_cloth = "Ada Skirt"\npin_group = "pin"\ntarget_collection = '
                   f'"Crowd"\nframes = [{FRAMES[0]}, {FRAMES[1]}]\nrest_frame = {REST_FRAME}\noutput = '
                   '"."\nreport = "report.json"\n')
    run = run_here(dance, ["--job", str(job), "--report", str(tmp_path / "report.json")])
    assert run.code == 0, run.lines
    assert ([row["objects"]["target_cloth"] for row in run.report["rows"]]
            == ["Ada Skirt on Bo", "Ada Skirt on Cy"])
    assert [path.name for path in sorted(tmp_path.glob("*.pc2"))] == ["Ada Skirt on Bo.pc2",
                                                                      "Ada Skirt on Cy.pc2"]


def test_a_target_collection_shared_among_processes_gives_the_bits_of_one(dance, tmp_path):
    """Each process of a --processes run reads the collection from the job file and dresses alike."""
    folders = {count: tmp_path / f"processes{count}" for count in (1, 2)}
    for count, folder in folders.items():
        folder.mkdir()
        run = run_process(dance, ["--source-body", "Ada", "--source-cloth", "Ada Skirt", "--pin-group", "pin",
                                  "--target-collection", "Crowd", "--frames", *map(str, FRAMES),
                                  "--rest-frame", str(REST_FRAME), "--output", str(folder), "--report",
                                  str(folder / "report.json"), "--processes", str(count)])
        assert run.code == 0, run.lines
        assert run.report["processes"] == count
    for name in ("Ada Skirt on Bo", "Ada Skirt on Cy"):
        assert (folders[2] / f"{name}.pc2").read_bytes() == (folders[1] / f"{name}.pc2").read_bytes(), name


@pytest.mark.parametrize("collection, line", [
    ("Nowhere", "--target-collection: no collection named 'Nowhere'"),
    ("Lights",
     "--target-collection: no character in collection 'Lights'; skipped 'Lamp': it is a light, not a body "
               "mesh or an armature"),
])
def test_a_target_collection_without_characters_is_refused_in_one_line(dance, tmp_path, collection, line):
    bpy.ops.wm.open_mainfile(filepath=str(dance))
    lights = bpy.data.collections.new("Lights")
    bpy.context.scene.collection.children.link(lights)
    lights.objects.link(bpy.data.objects["Lamp"])
    scene = tmp_path / "lights.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(scene))
    out = tmp_path / "out"
    out.mkdir()
    run = run_here(scene,
                   ["--source-body", "Ada", "--source-cloth", "Ada Skirt", "--target-collection", collection,
                           "--frames", *map(str, FRAMES), "--rest-frame", str(REST_FRAME), "--output",
                           str(out), "--report", str(out / "report.json")])
    assert run.code == 2 and run.lines == [f"cloth_retarget: error: {line}"], run.lines
    assert list(out.iterdir()) == []
