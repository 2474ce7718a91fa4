"""Characters linked into a shot from their own .blend, as studios have them: a collection of the character
file linked into the shot, with a library override of it or without one. Fit Target Cloth onto such a body
makes the fitted cloth in the shot (a linked or overridden collection takes no new object): the same cloth as
on the same character appended instead, in the scene, saved with the shot. A target cloth linked without an
override is retargeted, with a warning that its Mesh Cache is not saved (Blender saves no change to it)."""

from pathlib import Path

import bpy
import numpy as np
import pytest

from cloth_retarget.core.pc2 import read_pc2

import blender_scene
import user_scenes
from user_scenes import ADA, BO, REST_FRAME, character, flags, run_here


def character_files(folder: Path) -> Path:
    """Ada (body, rig, skirt) and Bo in collections "Ada" and "Bo" of .blend files of their
    own in ``folder``, made once: every shot gets the very same meshes (two capsules built
    apart have their faces in other orders)."""
    for name, figure in (("Ada", ADA), ("Bo", BO)):
        user_scenes.empty_scene()
        made = character(name, figure)
        own = bpy.data.collections.new(name)
        bpy.context.scene.collection.children.link(own)
        for obj in (made.body, made.rig, made.cloth):
            own.objects.link(obj)
            bpy.context.scene.collection.objects.unlink(obj)
        bpy.ops.wm.save_as_mainfile(filepath=str(folder / f"{name}.blend"))
    return folder


def shot(folder: Path, how: str) -> Path:
    """Ada (appended) and Bo's collection from his file in ``folder``: linked and overridden,
    linked alone, or appended (local: the expectation); saved in a folder ``how`` there."""
    user_scenes.empty_scene()
    scene = bpy.context.scene
    for name, link in (("Ada", False), ("Bo", how != "appended")):
        with bpy.data.libraries.load(str(folder / f"{name}.blend"), link=link) as (_, into):
            into.collections = [name]
        (collection,) = into.collections
        if how == "overridden" and name == "Bo":
            collection = collection.override_hierarchy_create(scene, bpy.context.view_layer)
        if collection not in scene.collection.children.values():
            scene.collection.children.link(collection)
    (folder / how).mkdir()
    path = folder / how / f"shot {how}.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def fit_in(path: Path) -> np.ndarray:
    """The panel's Fit Target Cloth onto Bo in the shot ``path``: the fitted cloth's world
    positions at the rest frame, after saving the shot and opening it again."""
    bpy.ops.wm.open_mainfile(filepath=str(path))
    objects = {"source_body": bpy.data.objects["Ada"], "source_cloth": bpy.data.objects["Ada Skirt"],
               "target_body": bpy.data.objects["Bo"], "target_cloth": None}
    blender_scene.configure(objects, str(path.with_suffix(".pc2")), pin_group="pin")
    assert bpy.ops.cloth_retarget.fit() == {"FINISHED"}
    fitted = bpy.context.scene.cloth_retarget.target_cloth
    assert fitted is not None and fitted.name == "Ada Skirt on Bo" and fitted.library is None
    assert fitted.name in bpy.context.scene.objects, "in the shot's scene"
    bpy.ops.wm.save_mainfile()
    bpy.ops.wm.open_mainfile(filepath=str(path))
    fitted = bpy.data.objects["Ada Skirt on Bo"]
    assert fitted.name in bpy.context.scene.objects and fitted.visible_get(), "saved with the shot"
    assert bpy.context.scene.cloth_retarget.target_cloth == fitted
    return user_scenes.world_positions(fitted, REST_FRAME)


@pytest.mark.parametrize("how", ["overridden", "linked"])
def test_fit_target_cloth_onto_a_body_linked_from_a_library(addon, tmp_path, how):
    character_files(tmp_path)
    expected = fit_in(shot(tmp_path, "appended"))
    got = fit_in(shot(tmp_path, how))
    assert bpy.data.objects["Bo"].library is not None or bpy.data.objects["Bo"].override_library is not None
    assert np.array_equal(got, expected), "the appended character's fit"


def test_a_target_cloth_linked_without_an_override_is_retargeted_with_a_warning_that_its_cache_is_not_saved(
        addon, tmp_path):
    """Blender saves no change to a linked object: its Mesh Cache plays the result in this
    session only. The PC2 is the appended character's; the run says the cache is not kept."""
    character_files(tmp_path)
    runs = {}
    for how in ("appended", "linked"):
        path = shot(tmp_path, how)
        output = tmp_path / how / "skirt.pc2"
        runs[how] = run_here(path, flags("Ada Skirt", [("Bo", "Bo Skirt")], output, "--save", str(path)))
        assert runs[how].code == 0, runs[how].lines
    read = {how: read_pc2(tmp_path / how / "skirt.pc2")[0] for how in runs}
    assert np.array_equal(read["linked"], read["appended"])
    assert not [line for line in runs["appended"].report["warnings"] if "linked" in line]
    (warning,) = [line for line in runs["linked"].report["warnings"] if "linked from" in line]
    assert "'Bo Skirt'" in warning and "not saved" in warning and "library override" in warning
    assert any(warning in line for line in runs["linked"].lines), "said, not only in the report"
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "linked" / "shot linked.blend"))
    assert "Cloth Retarget" not in bpy.data.objects["Bo Skirt"].modifiers, "as the warning says"
