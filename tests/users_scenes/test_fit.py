"""Fit Target Cloth on characters as users have them: the target body in the scene's master
collection or a collection of its own, under an FBX-scaled, turned and moved Empty (nothing made
where the user cannot see it). The fitted cloth is where the body is: in its collections, visible, with
the body's world matrix, its vertices on the body's surface; in the scene and in a saved file."""

from pathlib import Path

import bpy
import numpy as np
import pytest

import blender_scene
import user_scenes
from brute_force import fan_triangles, signed_distances
from user_scenes import ADA, BO, REST_FRAME, Placement, character, flags, run_here

#: How far (m, on average) the fitted cloth may be from the skirt dressed on the body by hand.
NEAR = 0.05


def dance(folder: Path, collection: str) -> Path:
    """Ada in her simulated skirt (baked); Bo, FBX-scaled, turned and moved, in ``collection``
    (the scene's master collection, or one of that name)."""
    user_scenes.empty_scene()
    user_scenes.simulate(character("Ada", ADA))
    bo = character("Bo", BO, Placement(90, (2, -3), "fbx"))
    if collection != "master":
        own = bpy.data.collections.new(collection)
        bpy.context.scene.collection.children.link(own)
        for obj in (bo.body, bo.rig, bo.rig.parent):
            own.objects.link(obj)
            bpy.context.scene.collection.objects.unlink(obj)
    path = folder / "dance.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def assert_where_the_body_is(fitted: bpy.types.Object, body: bpy.types.Object) -> None:
    """In the body's collections, visible, placed as the body is, outside it and near the skirt
    dressed on it by hand (within :data:`NEAR` on average: the fit grades the source's skirt
    to the body otherwise than by its proportions)."""
    assert set(fitted.users_collection) == set(body.users_collection), fitted.users_collection
    assert fitted.visible_get(), "visible"
    matrix = np.array(fitted.matrix_world)
    assert np.allclose(matrix, np.array(body.matrix_world), atol=1e-6), matrix
    world = user_scenes.world_positions(fitted, REST_FRAME)
    inside = signed_distances(world, user_scenes.world_positions(body, REST_FRAME),
                              fan_triangles(user_scenes.polygons(body))).min()
    assert inside > 0, f"{-1000 * inside:.1f} mm inside the body"
    dressed = user_scenes.world_positions(bpy.data.objects[f"{body.name} Skirt"], REST_FRAME)
    apart = float(np.linalg.norm(world - dressed, axis=1).mean())
    assert apart < NEAR, f"{apart:.3f} m from the skirt dressed by hand"


@pytest.mark.parametrize("collection", ["master", "Characters"])
def test_the_panels_fit_puts_the_fitted_cloth_where_the_target_body_is(addon, tmp_path, collection):
    bpy.ops.wm.open_mainfile(filepath=str(dance(tmp_path, collection)))
    objects = {"source_body": bpy.data.objects["Ada"], "source_cloth": bpy.data.objects["Ada Skirt"],
               "target_body": bpy.data.objects["Bo"], "target_cloth": None}
    blender_scene.configure(objects, str(tmp_path / "skirt.pc2"), pin_group="pin")
    assert bpy.ops.cloth_retarget.fit() == {"FINISHED"}
    assert_where_the_body_is(bpy.context.scene.cloth_retarget.target_cloth, objects["target_body"])


@pytest.mark.parametrize("collection", ["master", "Characters"])
def test_a_fitted_cloth_saved_by_the_command_is_where_the_target_body_is(addon, tmp_path, collection):
    saved = tmp_path / "result.blend"
    args = flags("Ada Skirt", [("Bo", "Fitted Skirt")], tmp_path / "skirt.pc2", "--fit", "--pin-group", "pin",
                 "--save", str(saved))
    run = run_here(dance(tmp_path, collection), args)
    assert run.code == 0, run.lines
    bpy.ops.wm.open_mainfile(filepath=str(saved))
    assert_where_the_body_is(bpy.data.objects["Fitted Skirt"], bpy.data.objects["Bo"])
