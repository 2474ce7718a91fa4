"""What the agent (gui_agent.py, inside the real Blender GUI) reads of the session for every request:
the window and its largest 3D viewport, the scene's Cloth Retarget settings, our Mesh Cache
modifiers, PC2 files read here (not by the add-on's code) and what a cloth plays at a frame, and
the installed extension's own modules."""

from __future__ import annotations

import importlib

import bpy
import numpy as np

MODIFIER = "Cloth Retarget"


def window() -> bpy.types.Window:
    return bpy.context.window_manager.windows[0]


def view3d() -> tuple:
    """The largest 3D viewport of the first window, with its UI (sidebar) and WINDOW regions."""
    shown = window()
    areas = [a for a in shown.screen.areas if a.type == "VIEW_3D"]
    if not areas:
        raise RuntimeError(f"no 3D viewport in screen {shown.screen.name}")
    area = max(areas, key=lambda a: a.width * a.height)
    regions = {r.type: r for r in area.regions}
    return shown, area, regions["UI"], regions["WINDOW"]


def rect(shown: bpy.types.Window, region: bpy.types.Region) -> dict:
    """Region rectangle in window pixels with a top-left origin (as X11 and screenshots use)."""
    return {"left": region.x, "top": shown.height - (region.y + region.height),
            "width": region.width, "height": region.height}


def region(area: bpy.types.Area, kind: str) -> bpy.types.Region:
    return next(found for found in area.regions if found.type == kind)


def timeline() -> bpy.types.Area:
    return min((a for a in window().screen.areas if a.type == "DOPESHEET_EDITOR"), key=lambda a: a.height)


def settings():
    return bpy.context.scene.cloth_retarget


def mesh_cache(obj: bpy.types.Object):
    """``obj``'s Cloth Retarget Mesh Cache modifier, or None."""
    modifier = obj.modifiers.get(MODIFIER)
    return modifier if modifier is not None and modifier.type == "MESH_CACHE" else None


def target_modifier():
    target = settings().target_cloth
    return None if target is None else mesh_cache(target)


def pc2(path: str) -> tuple[np.ndarray, float]:
    """The PC2 file's samples (S, N, 3) and its start frame."""
    data = open(path, "rb").read()
    points, start, count = (np.frombuffer(data[16:20], "<i4")[0], np.frombuffer(data[20:24], "<f4")[0],
                            np.frombuffer(data[28:32], "<i4")[0])
    samples = np.frombuffer(data, "<f4", offset=32, count=count * points * 3).reshape(count, points, 3)
    return samples, float(start)


def played(obj: bpy.types.Object, frame: int) -> np.ndarray:
    """``obj``'s evaluated vertices (N, 3, object space) at ``frame``: what the viewport plays."""
    bpy.context.scene.frame_set(frame)
    evaluated = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = evaluated.to_mesh()
    co = np.empty(len(mesh.vertices) * 3, np.float32)
    mesh.vertices.foreach_get("co", co)
    evaluated.to_mesh_clear()
    return co.reshape(-1, 3)


def package() -> str:
    """The installed extension's package (its panels are in its ui/)."""
    return bpy.types.CLOTHRETARGET_PT_main.__module__.rsplit(".ui.", 1)[0]


def addon_module(name: str):
    """The installed extension's module ``name`` ("blender.preview")."""
    return importlib.import_module(f"{package()}.{name}")


def last_operator() -> str | None:
    operators = bpy.context.window_manager.operators
    return operators[-1].bl_idname if len(operators) else None


def selected() -> list[str]:
    return sorted(obj.name for obj in bpy.context.view_layer.objects if obj.select_get())
