"""Characters linked into a shot from their own .blend, as studios have them: a collection of the
character file linked into the shot, with a library override of it (its rig animated in the
shot) or without one. Fit Target Cloth onto such a body makes the fitted cloth in the shot (a
linked or overridden collection takes no new object): the same cloth as on the same character
appended instead, in the scene, saved with the shot."""

from pathlib import Path

import bpy
import numpy as np
import pytest

import blender_scene
import user_scenes
from user_scenes import ADA, BO, REST_FRAME, character


def character_file(folder: Path) -> Path:
    """Bo (body, rig, skirt) in a collection "Bo" of a .blend of its own."""
    user_scenes.empty_scene()
    bo = character("Bo", BO)
    own = bpy.data.collections.new("Bo")
    bpy.context.scene.collection.children.link(own)
    for obj in (bo.body, bo.rig, bo.cloth):
        own.objects.link(obj)
        bpy.context.scene.collection.objects.unlink(obj)
    path = folder / "bo.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def shot(folder: Path, how: str) -> Path:
    """Ada in her skirt, and Bo's collection from his file: linked and overridden, linked
    alone, or appended (local: the expectation)."""
    library = character_file(folder)
    user_scenes.empty_scene()
    character("Ada", ADA)
    with bpy.data.libraries.load(str(library), link=how != "appended") as (_, into):
        into.collections = ["Bo"]
    (bo,) = into.collections
    scene = bpy.context.scene
    if how == "overridden":
        bo = bo.override_hierarchy_create(scene, bpy.context.view_layer)
        if bo not in scene.collection.children.values():
            scene.collection.children.link(bo)
    else:
        scene.collection.children.link(bo)
    path = folder / f"shot {how}.blend"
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
    for folder in ("appended", how):
        (tmp_path / folder).mkdir()
    expected = fit_in(shot(tmp_path / "appended", "appended"))
    got = fit_in(shot(tmp_path / how, how))
    assert bpy.data.objects["Bo"].library is not None or bpy.data.objects["Bo"].override_library is not None
    assert np.abs(got - expected).max() < 1e-6, "the appended character's fit"
