"""The agent's requests about the live preview in the real Blender GUI: the target side shown alone,
where to click in the timeline, what the preview shows now (its frame, the cloth's box on screen,
its colours) and the session against the one before it was turned on."""

from __future__ import annotations

import bpy
import mathutils
import numpy as np
from agent_scene import addon_module, rect, region, settings, timeline, view3d, window


def preview():
    """The installed extension's blender/preview.py."""
    return addon_module("blender.preview")


def session_now() -> dict:
    """What a preview could leave in the session: objects and their visibility, meshes with their
    attributes, materials, the viewports' shading."""
    scene = bpy.context.scene
    return {
        "objects": {obj.name: [obj.hide_get(view_layer=layer) for layer in scene.view_layers]
                    + [obj.hide_viewport] for obj in bpy.data.objects},
        "meshes": {mesh.name: sorted(a.name for a in mesh.attributes) for mesh in bpy.data.meshes},
        "materials": sorted(m.name for m in bpy.data.materials),
        "shading": [space.shading.color_type for screen in bpy.data.screens for area in screen.areas
                    for space in area.spaces if space.type == "VIEW_3D"],
    }


_before_preview: dict = {}


def op_preview_view() -> dict:
    """Show the target side alone (the source objects hidden with the eye, nothing selected), the
    view on the target cloth, the timeline fitted to the scene's frames; note the session."""
    global _before_preview
    shown, area, ui, main = view3d()
    chosen = settings()
    for obj in bpy.context.view_layer.objects:
        obj.select_set(False)
    for obj in (chosen.source_body, chosen.source_cloth):
        obj.hide_set(True)
    cloth = chosen.target_cloth
    corners = np.array([cloth.matrix_world @ mathutils.Vector(corner) for corner in cloth.bound_box])
    view = area.spaces.active.region_3d
    view.view_location = mathutils.Vector(corners.mean(axis=0))
    view.view_rotation = mathutils.Euler((1.25, 0.0, 0.55)).to_quaternion()
    view.view_distance = 3.2 * float(np.ptp(corners, axis=0).max())
    strip = timeline()
    with bpy.context.temp_override(window=shown, area=strip, region=region(strip, "WINDOW")):
        bpy.ops.action.view_all()
    area.tag_redraw()
    _before_preview = session_now()
    return {"timeline": rect(shown, region(strip, "WINDOW"))}


def op_timeline(frame: int) -> dict:
    """Where to click in the timeline's scrubbing strip (its top) to go to ``frame``."""
    strip = region(timeline(), "WINDOW")
    x, _ = strip.view2d.view_to_region(frame, 0, clip=False)
    scale = bpy.context.preferences.system.ui_scale
    return {"x": strip.x + x, "y": window().height - (strip.y + strip.height) + int(10 * scale)}


def op_preview_info() -> dict:
    """The preview now: its frame, the cloth's box on screen (window pixels, top-left origin), its
    vertices' centroid, the display colours (sRGB) of its colour attribute."""
    from bpy_extras.view3d_utils import location_3d_to_region_2d

    shown = preview().active()
    if shown is None or shown.object is None:
        return {"on": False}
    win, area, ui, main = view3d()
    mesh = shown.object.data
    positions = np.empty(3 * len(mesh.vertices), np.float32)
    mesh.attributes["position"].data.foreach_get("vector", positions)
    positions = positions.reshape(-1, 3)
    view = area.spaces.active.region_3d
    points = [location_3d_to_region_2d(main, view, mathutils.Vector(p)) for p in positions]
    xy = np.array([(main.x + p.x, win.height - (main.y + p.y)) for p in points if p is not None])
    linear = np.empty(4 * len(mesh.vertices), np.float32)
    mesh.attributes[preview().preview_display.COLOUR_ATTRIBUTE].data.foreach_get("color", linear)
    linear = linear.reshape(-1, 4)[:, :3]
    srgb = np.where(linear <= 0.0031308, 12.92 * linear,
                    1.055 * np.power(np.maximum(linear, 0), 1 / 2.4) - 0.055)
    return {"on": True, "frame": shown.frame, "problem": shown.problem, "ms": 1000 * shown.seconds,
            "measure": settings().preview_measure, "box": [int(xy[:, 0].min()), int(xy[:, 1].min()),
                                                          int(xy[:, 0].max()), int(xy[:, 1].max())],
            "centroid": positions.mean(axis=0).tolist(), "colours": srgb.round(3).tolist(),
            "target_hidden": settings().target_cloth.hide_get()}


def op_preview_inspect() -> dict:
    """The session against the one noted before the preview was turned on."""
    now = session_now()
    return {"same": now == _before_preview, "now": now, "before": _before_preview,
            "on": preview().active() is not None, "problem": preview().problem()}


def state() -> dict | None:
    """The preview for the agent's state: its frame, problem, measure and display (None: off)."""
    shown = preview().active()
    if shown is None:
        return None
    return {"frame": shown.frame, "problem": shown.problem, "measure": settings().preview_measure,
            "display": list(shown.key.display)}


OPS = {"preview_view": op_preview_view, "timeline": op_timeline, "preview_info": op_preview_info,
       "preview_inspect": op_preview_inspect}
