"""A renamed option in the scene's settings: a .blend saved before keeps the value under the old
name, as an ID property the settings no longer define, and :func:`settings.read` takes it where
the new one was never set (core/options.py's ``old_names``)."""

import dataclasses

import bpy
import pytest

from cloth_retarget.blender import settings as scene_settings
from cloth_retarget.blender.errors import RetargetError
from cloth_retarget.core.options import DetailMode, option_specs


@pytest.fixture
def empty_scene(addon):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return bpy.context.scene


def test_a_blend_saved_with_jobs_reads_as_that_many_processes(empty_scene, tmp_path):
    empty_scene.cloth_retarget["jobs"] = 3  # what the settings kept when the option was "jobs"
    path = str(tmp_path / "old.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=path)
    settings = bpy.context.scene.cloth_retarget
    assert settings.get("processes") is None and settings.processes == 0, "never set: the default"
    assert scene_settings.read(bpy.context.scene).run_options.processes == 3


@pytest.mark.parametrize("processes", [0, 2])
def test_processes_once_set_wins_over_the_old_jobs(empty_scene, processes):
    empty_scene.cloth_retarget["jobs"] = 3
    empty_scene.cloth_retarget.processes = processes
    assert scene_settings.read(empty_scene).run_options.processes == processes


def test_an_old_jobs_out_of_range_is_refused_as_processes(empty_scene):
    empty_scene.cloth_retarget["jobs"] = 300
    with pytest.raises(RetargetError, match="Processes: 300 is outside 0..256"):
        scene_settings.read(empty_scene)


def test_an_enum_kept_under_an_old_name_reads_as_its_item(empty_scene, monkeypatch):
    """An EnumProperty keeps its item's index: read as the item."""
    renamed = tuple(dataclasses.replace(spec, old_names=("details",)) if spec.name == "detail_mode" else spec
                    for spec in option_specs())
    monkeypatch.setattr(scene_settings, "option_specs", lambda: renamed)
    empty_scene.cloth_retarget["details"] = 1
    assert scene_settings.read(empty_scene).options.detail_mode is DetailMode.LOCAL
