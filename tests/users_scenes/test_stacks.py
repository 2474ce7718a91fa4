"""Modifier stacks as artists make them, on the cloths and the bodies (nothing hidden from the
user, no run stopped by a stack, cloths read as simulated): render smoothing after a simulation (read
as its cage) or before it (refused, naming the cloth); modifiers added to the retargeted cloth
or dragged in its stack (acting on its result, or named in the panel); an Alembic cache of a
simulation; a decimated body."""

from pathlib import Path

import bpy
import numpy as np
import pytest

from cloth_retarget.core.pc2 import read_pc2

import user_scenes
from brute_force import fan_triangles, inside_rate
from user_scenes import ADA, BO, FRAMES, Placement, character, flags, panel_texts, played_world, run_here

BO_SKIRT = [("Bo", "Bo Skirt")]


@pytest.fixture(scope="module")
def dance(addon, tmp_path_factory) -> Path:
    """Ada in her simulated skirt (baked); Bo, and Bo with a decimated body beside him."""
    user_scenes.empty_scene()
    user_scenes.simulate(character("Ada", ADA))
    character("Bo", BO)
    user_scenes.decimate(character("Bo decimated", BO, Placement(0, (3, 0))).body, 0.4)
    path = tmp_path_factory.mktemp("stacks") / "dance.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


@pytest.fixture(scope="module")
def plain(dance, tmp_path_factory) -> Path:
    """Bo's PC2 from the scene as built."""
    out = tmp_path_factory.mktemp("plain") / "skirt.pc2"
    run = run_here(dance, flags("Ada Skirt", BO_SKIRT, out))
    assert run.code == 0, run.lines
    return out


def with_source_subdivided(dance: Path, folder: Path) -> Path:
    """The scene with render smoothing on Ada's skirt: a Subdivision Surface after its Cloth."""
    bpy.ops.wm.open_mainfile(filepath=str(dance))
    bpy.data.objects["Ada Skirt"].modifiers.new("Subdivision", "SUBSURF")
    path = folder / "subdivided.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def test_a_subdivision_after_the_simulation_is_left_out_of_what_is_read_and_named(dance, plain, tmp_path):
    scene = with_source_subdivided(dance, tmp_path)
    run = run_here(scene, flags("Ada Skirt", BO_SKIRT, tmp_path / "skirt.pc2"))
    assert run.code == 0, run.lines
    assert (tmp_path / "skirt.pc2").read_bytes() == plain.read_bytes(), "the simulated cage is what is read"
    assert any("'Ada Skirt'" in warning and "Subdivision" in warning for warning in run.report["warnings"]), \
        run.report["warnings"]


def test_a_fit_from_a_source_subdivided_after_its_simulation_fits_the_cage(dance, tmp_path):
    args = flags("Ada Skirt", [("Bo", "Fitted Skirt")], tmp_path / "skirt.pc2", "--fit", "--pin-group", "pin")
    run = run_here(with_source_subdivided(dance, tmp_path), args)
    assert run.code == 0, run.lines
    fitted, source = (bpy.data.objects[name].data for name in ("Fitted Skirt", "Ada Skirt"))
    assert [tuple(p.vertices) for p in fitted.polygons] == [tuple(p.vertices) for p in source.polygons], \
        "the simulated mesh, before its Subdivision"


@pytest.fixture(scope="module")
def finer(addon, tmp_path_factory) -> Path:
    """Ada's skirt subdivided before it is simulated (a finer cloth than its mesh; its pin group
    on the coarser one); Bo."""
    user_scenes.empty_scene()
    ada = character("Ada", ADA)
    user_scenes.first_in_stack(ada.cloth, "Finer", "SUBSURF")
    user_scenes.simulate(ada)
    character("Bo", BO)
    path = tmp_path_factory.mktemp("finer") / "finer.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


@pytest.mark.parametrize("extra", [[], ["--pin-group", "pin"], ["--fit", "--pin-group", "pin"]],
                         ids=["retargeted", "pinned", "fitted"])
def test_a_source_cloth_finer_than_its_mesh_is_refused_naming_it(finer, tmp_path, extra):
    pairs = [("Bo", "Fitted Skirt" if "--fit" in extra else "Bo Skirt")]
    run = run_here(finer, flags("Ada Skirt", pairs, tmp_path / "skirt.pc2", *extra))
    assert run.code == 2 and len(run.lines) == 1 and "'Ada Skirt'" in run.lines[0], run.lines


ADDED = {  # modifiers an artist adds to the retargeted cloth, and their settings
    "SOLIDIFY": {"thickness": 0.01},
    "SUBSURF": {"levels": 1},
    "DISPLACE": {"strength": 0.02},
}


def add(obj: bpy.types.Object, kind: str) -> bpy.types.Modifier:
    modifier = obj.modifiers.new("Added", kind)
    for name, value in ADDED[kind].items():
        setattr(modifier, name, value)
    return modifier


def assert_acts_on_the_pc2(cloth: bpy.types.Object, kind: str, pc2: Path) -> None:
    """``cloth`` evaluates, frame by frame, as the modifier ``kind`` (:data:`ADDED`) alone makes
    of a plain copy of it standing where the PC2 puts it."""
    check = bpy.data.objects.new("Check", cloth.data.copy())
    bpy.context.scene.collection.objects.link(check)
    add(check, kind)
    samples = read_pc2(pc2)[0]
    for frame in (FRAMES[0], 8, FRAMES[1]):
        check.data.vertices.foreach_set("co", samples[frame - FRAMES[0]].ravel())
        check.data.update()
        bpy.context.scene.frame_set(frame)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        played, expected = (np.array([v.co[:] for v in obj.evaluated_get(depsgraph).data.vertices])
                            for obj in (cloth, check))
        assert played.shape == expected.shape, f"frame {frame}: {len(played)} vertices, not {len(expected)}"
        apart = float(np.abs(played - expected).max())
        assert apart < 1e-5, f"frame {frame}: {1000 * apart:.2f} mm from the modifier's output of the PC2"


@pytest.mark.parametrize("kind", list(ADDED))
def test_a_modifier_added_after_a_retarget_acts_on_the_retargeted_cloth(dance, tmp_path, kind):
    run = run_here(dance, flags("Ada Skirt", BO_SKIRT, tmp_path / "skirt.pc2"))
    assert run.code == 0, run.lines
    cloth = bpy.data.objects["Bo Skirt"]
    add(cloth, kind)
    assert_acts_on_the_pc2(cloth, kind, tmp_path / "skirt.pc2")


def retarget_with_the_smoothing_moved(dance: Path, folder: Path, place: int) -> bpy.types.Object:
    """Retarget, add a Subdivision to Bo's skirt (after the cache), drag it to ``place`` in the
    stack, and retarget again; Bo's skirt."""
    run = run_here(dance, flags("Ada Skirt", BO_SKIRT, folder / "first.pc2"))
    assert run.code == 0, run.lines
    cloth = bpy.data.objects["Bo Skirt"]
    add(cloth, "SUBSURF")
    cloth.modifiers.move(len(cloth.modifiers) - 1, place)
    texts = panel_texts()
    assert any("'Added'" in text for text in texts), f"named before the next retarget: {texts}"
    moved = folder / "moved.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(moved))
    run = run_here(moved, flags("Ada Skirt", BO_SKIRT, folder / "skirt.pc2"))
    assert run.code == 0, run.lines
    return bpy.data.objects["Bo Skirt"]


def test_a_modifier_dragged_just_above_the_cache_is_named_and_the_next_retarget_plays_under_it(dance,
                                                                                              tmp_path):
    cloth = retarget_with_the_smoothing_moved(dance, tmp_path, place=1)  # [Armature, Added, Cloth Retarget]
    assert_acts_on_the_pc2(cloth, "SUBSURF", tmp_path / "skirt.pc2")


def test_a_smoothing_moved_above_the_skinning_plays_under_it_unless_the_panel_says_it_does_not(dance,
                                                                                                 tmp_path):
    # [Added, Armature, Cloth Retarget]: a cache before the Armature is deformed by it again, one
    # after it meets the smoothing's vertices; whatever the product does, the panel tells the truth
    cloth = retarget_with_the_smoothing_moved(dance, tmp_path, place=0)
    if f"Playing on '{cloth.name}'" in panel_texts():
        assert_acts_on_the_pc2(cloth, "SUBSURF", tmp_path / "skirt.pc2")


def test_a_decimated_target_body_keeps_the_retargeted_cloth_outside_it(dance, tmp_path):
    pairs = [("Bo decimated", "Bo decimated Skirt")]
    run = run_here(dance, flags("Ada Skirt", pairs, tmp_path / "skirt.pc2"))
    assert run.code == 0, run.lines
    body = bpy.data.objects["Bo decimated"]
    triangles = fan_triangles(user_scenes.polygons(body))
    assert len(triangles) < 2 * len(body.data.polygons), "decimated"
    played = played_world(tmp_path / "skirt.pc2", bpy.data.objects["Bo decimated Skirt"])
    assert inside_rate(played, user_scenes.motion(body), triangles) == 0.0


@pytest.fixture(scope="module")
def from_alembic(dance, tmp_path_factory) -> Path:
    """The scene with Ada's simulated skirt exported to Alembic and imported again ("Ada_Skirt")."""
    folder = tmp_path_factory.mktemp("alembic")
    bpy.ops.wm.open_mainfile(filepath=str(dance))
    imported = user_scenes.to_alembic(bpy.data.objects["Ada Skirt"], folder / "skirt.abc")
    assert imported.name == "Ada_Skirt" and not imported.vertex_groups
    # the cache keeps no vertex groups, so nothing of it is pinned: nor of the bake it is compared
    # with, whose Cloth modifier's pin group would be the retarget's by default (its bake is kept)
    baked = bpy.data.objects["Ada Skirt"]
    baked.vertex_groups.remove(baked.vertex_groups["pin"])
    path = folder / "alembic.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def test_an_alembic_cache_of_a_simulation_gives_what_its_bake_gives(from_alembic, tmp_path):
    # without the drape: a drape takes its settings from the cloth modifier, which a cache has not
    results = {}
    for cloth in ("Ada Skirt", "Ada_Skirt"):
        run = run_here(from_alembic, flags(cloth, BO_SKIRT, tmp_path / f"{cloth}.pc2", "--no-drape"))
        assert run.code == 0, run.lines
        results[cloth] = (tmp_path / f"{cloth}.pc2").read_bytes()
    assert results["Ada_Skirt"] == results["Ada Skirt"]


def test_an_alembic_cache_without_the_pin_group_runs_unpinned_with_a_warning_naming_it(from_alembic,
                                                                                      tmp_path):
    run = run_here(from_alembic, flags("Ada_Skirt", BO_SKIRT, tmp_path / "skirt.pc2", "--pin-group", "pin"))
    assert run.code == 0, run.lines
    assert any("'Ada_Skirt'" in warning and "'pin'" in warning for warning in run.report["warnings"]), \
        run.report["warnings"]
