"""Plays the retargeted PC2 on the target cloth through one Mesh Cache modifier."""

from __future__ import annotations

import os

import bpy

from . import modifier_stack
from .checks import job_objects
from .errors import RetargetError
from .jobs import Job, who

MODIFIER_NAME = "Cloth Retarget"


def find_modifier(obj: bpy.types.Object) -> bpy.types.Modifier | None:
    """Our Mesh Cache modifier on ``obj`` (found by name, never a user's own Mesh Cache)."""
    modifier = obj.modifiers.get(MODIFIER_NAME)
    return modifier if modifier is not None and modifier.type == "MESH_CACHE" else None


def cache_path_for_blend(filepath: str, blend_path: str) -> str:
    """``filepath`` as Blender should store it: ``//``-relative when the .blend has a home."""
    if not blend_path:
        return os.path.abspath(filepath)
    try:
        return bpy.path.relpath(os.path.abspath(filepath), start=os.path.dirname(blend_path))
    except ValueError:  # another drive on Windows
        return os.path.abspath(filepath)


def apply_mesh_cache(obj: bpy.types.Object, filepath: str, start_frame: int,
                     blend_path: str | None = None,
                     scene: bpy.types.Scene | None = None) -> bpy.types.Modifier:
    """Add, or update, the Mesh Cache modifier that plays ``filepath`` on ``obj``.

    It overwrites what the stack made of the cloth where the retarget read it (see
    modifier_stack.cache_place): the modifiers after it, and the ones the artist adds later, act
    on its result. Scene frame ``start_frame`` plays the file's first sample, and each later
    frame of ``scene`` the next one, also where its Time Stretching (frame_map_old/new) remaps
    the time the Mesh Cache reads: its frame scale undoes the remapping.
    """
    modifier = find_modifier(obj) or obj.modifiers.new(MODIFIER_NAME, "MESH_CACHE")
    modifier.use_pin_to_last = False  # (made pinned before: what is added later went before it)
    position, place = list(obj.modifiers).index(modifier), modifier_stack.cache_place(obj, modifier)
    if place != position:
        obj.modifiers.move(position, place)
    modifier.cache_format = "PC2"
    modifier.filepath = cache_path_for_blend(
        filepath, bpy.data.filepath if blend_path is None else blend_path
    )
    modifier.play_mode = "SCENE"
    modifier.time_mode = "FRAME"
    modifier.frame_start = float(start_frame)
    modifier.frame_scale = 1.0 if scene is None else scene.render.frame_map_new / scene.render.frame_map_old
    modifier.deform_mode = "OVERWRITE"
    modifier.interpolation = "LINEAR"
    modifier.forward_axis = "POS_Y"
    modifier.up_axis = "POS_Z"
    # an enum set up to 4.x, three booleans from 5.0
    modifier.flip_axis = set() if isinstance(modifier.flip_axis, set) else (False, False, False)
    modifier.factor = 1.0
    modifier.vertex_group = ""
    modifier.show_viewport = modifier.show_render = True
    return modifier


def remove_mesh_cache(obj: bpy.types.Object) -> bool:
    modifier = find_modifier(obj)
    if modifier is None:
        return False
    obj.modifiers.remove(modifier)
    return True


def check_inputs_keep_their_files(job: Job) -> None:
    """Raise if a file the run writes (a PC2, the Alembic or USD file) is one an input plays: a
    Mesh Cache's PC2, or the file of a Mesh Sequence Cache. Writing it would change that input;
    a cloth retargeted before, made the source of the next run, plays the default Output too.
    A target cloth's own Cloth Retarget cache plays what the run replaces, as it should."""
    played: dict[str, str] = {}
    for role, obj in job_objects(job):
        for modifier in obj.modifiers:
            if role == "target_cloth" and modifier == find_modifier(obj):
                continue
            if modifier.type == "MESH_CACHE" and modifier.filepath:
                path = bpy.path.abspath(modifier.filepath, library=obj.library)
            elif modifier.type == "MESH_SEQUENCE_CACHE" and modifier.cache_file is not None:
                path = bpy.path.abspath(modifier.cache_file.filepath, library=modifier.cache_file.library)
            else:
                continue
            played.setdefault(_same_file(path), f"{who(role, obj)}'s modifier '{modifier.name}'")
    for path in [*(job.output(cell) for cell in job.cells), *(path for _, path in job.exports.items())]:
        player = played.get(_same_file(bpy.path.abspath(path)))
        if player is not None:
            raise RetargetError(f"'{path}' is the file {player} plays: writing it would change that input; "
                                "choose another path")


def _same_file(path: str) -> str:
    return os.path.normcase(os.path.abspath(path))
