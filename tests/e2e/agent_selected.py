"""The agent's requests about Retarget to Selected in the real Blender GUI: the characters framed to
be clicked, where each is on screen, and every cloth that plays our Mesh Cache afterwards."""

from __future__ import annotations

import os

import bpy
import mathutils
import numpy as np
from agent_scene import last_operator, mesh_cache, pc2, played, rect, selected, view3d, window

AFTER_FRAME = 8


def window_point(main: bpy.types.Region, view: bpy.types.RegionView3D, world) -> list[int] | None:
    """Where the world point ``world`` is in the window (pixels, top-left origin), or None."""
    from bpy_extras.view3d_utils import location_3d_to_region_2d

    point = location_3d_to_region_2d(main, view, mathutils.Vector(world))
    if point is None:
        return None
    return [int(round(main.x + point.x)), int(round(window().height - (main.y + point.y)))]


def op_frame_characters(names: list[str]) -> dict:
    """A front orthographic view of the objects ``names`` (to click), nothing selected: they
    stand in a row along x, framed in the half of the viewport left of the sidebar."""
    shown, area, ui, main = view3d()
    view = area.spaces.active.region_3d
    for obj in bpy.context.view_layer.objects:
        obj.select_set(False)
    corners = np.array([obj.matrix_world @ mathutils.Vector(corner) for name in names
                        for obj in [bpy.data.objects[name]] for corner in obj.bound_box])
    low, high = corners.min(axis=0), corners.max(axis=0)
    view.view_perspective = "ORTHO"
    view.view_rotation = mathutils.Euler((np.pi / 2, 0.0, 0.0)).to_quaternion()  # looking along +y
    view.view_location = mathutils.Vector((low + high) / 2)
    view.view_distance = 1.6 * float(max(high[0] - low[0], high[2] - low[2]))
    bpy.context.scene.frame_set(1)
    area.tag_redraw()
    return {"region": rect(shown, main), "ui": rect(shown, ui)}


def op_character_points(names: list[str]) -> dict:
    """Where to click each of ``names`` in the view op_frame_characters made (once drawn): a body
    at its chest, an armature on its upper bone, a fifth of the way from its head (where it is
    widest; the armature is drawn in front of its body)."""
    shown, area, ui, main = view3d()
    view = area.spaces.active.region_3d
    points = {}
    for name in names:
        obj = bpy.data.objects[name]
        if obj.type == "ARMATURE":
            bone = obj.pose.bones["chest"]
            local = bone.head + 0.2 * (bone.tail - bone.head)
        else:
            box = np.array(obj.bound_box)
            low, high = box.min(axis=0), box.max(axis=0)
            middle = (low + high) / 2
            local = mathutils.Vector((middle[0], middle[1], low[2] + 0.7 * (high[2] - low[2])))
        points[name] = window_point(main, view, obj.matrix_world @ local)
    return {"points": points, "region": rect(shown, main), "ui": rect(shown, ui)}


def op_verify_selected(save_as: str) -> dict:
    """After the Retarget to Selected click: each cloth that plays our Mesh Cache, fitted or not,
    its PC2, and how its evaluated vertices compare with the PC2's and move over frames; the
    session saved (a copy) to ``save_as`` for the headless playback check."""
    scene = bpy.context.scene
    cloths = {}
    for obj in sorted((o for o in bpy.data.objects if mesh_cache(o) is not None), key=lambda o: o.name):
        path = os.path.abspath(bpy.path.abspath(mesh_cache(obj).filepath))
        entry = {"pc2": path, "exists": os.path.isfile(path), "fitted": "cloth_retarget_fitted" in obj.keys(),
                 "parent": obj.parent.name if obj.parent else None}
        if entry["exists"]:
            samples, start = pc2(path)
            shapes = {frame: played(obj, frame) for frame in (1, AFTER_FRAME, scene.frame_end)}
            errors = {frame: float(np.abs(co - samples[int(frame - start)]).max())
                      for frame, co in shapes.items()}
            entry.update(playback_error=errors, samples=len(samples),
                         moved=float(np.abs(shapes[scene.frame_end] - shapes[1]).max()))
        cloths[obj.name] = entry
    scene.frame_set(AFTER_FRAME)
    bpy.ops.wm.save_as_mainfile(filepath=save_as, copy=True)
    return {"cloths": cloths, "last_operator": last_operator(), "selected": selected()}


def op_leftovers() -> dict:
    """What of a Retarget to Selected the session holds: fitted objects, our Mesh Caches."""
    return {"fitted": sorted(o.name for o in bpy.data.objects if "cloth_retarget_fitted" in o.keys()),
            "playing": sorted(o.name for o in bpy.data.objects if mesh_cache(o) is not None)}


OPS = {"frame_characters": op_frame_characters, "character_points": op_character_points,
       "verify_selected": op_verify_selected, "leftovers": op_leftovers}
