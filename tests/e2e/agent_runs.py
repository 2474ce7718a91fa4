"""The agent's requests about Retarget runs clicked in the real Blender GUI: what a run left (its
Mesh Cache modifier, PC2 and playback, the kernels it ran; the session after a cancelled one), a
long run set up, the target objects framed, and the scene "Outfit" shown and checked."""

from __future__ import annotations

import os

import bpy
import numpy as np
from agent_panel import panel_widgets
from agent_scene import (
    addon_module,
    last_operator,
    mesh_cache,
    pc2,
    played,
    settings,
    target_modifier,
    view3d,
)

AFTER_FRAME = 8


def op_verify() -> dict:
    """After the Retarget click: what the add-on did, checked in the live session."""
    chosen = settings()
    target = chosen.target_cloth
    modifier = target_modifier()
    out = {
        "target": target.name if target else None,
        "modifiers": [(m.name, m.type) for m in target.modifiers] if target else [],
        "has_modifier": modifier is not None,
        "output_path": bpy.path.abspath(chosen.output_path),
        "last_operator": last_operator(),
        "kernels": addon_module("core.compiled").status(),  # the run's, in this session
    }
    if modifier is None:
        return out
    cache = os.path.abspath(bpy.path.abspath(modifier.filepath))
    out.update(modifier_filepath=modifier.filepath, cache_file=cache, cache_exists=os.path.isfile(cache),
               modifier_last=target.modifiers[-1] == modifier)
    if not out["cache_exists"]:
        return out
    samples, start = pc2(cache)
    errors = {frame: float(np.abs(played(target, frame) - samples[int(frame - start)]).max())
              for frame in (1, AFTER_FRAME, 12)}
    out.update(pc2_points=samples.shape[1], pc2_samples=len(samples), pc2_start=start, playback_error=errors)
    return out


def op_targets() -> dict:
    """Select the target cloth (active) and body, isolate and frame them (local view), frame 8."""
    window, area, ui, main = view3d()
    chosen = settings()
    view_layer = bpy.context.view_layer
    for obj in view_layer.objects:
        obj.select_set(False)
    for obj in (chosen.target_body, chosen.target_cloth):
        obj.select_set(True)
    view_layer.objects.active = chosen.target_cloth
    with bpy.context.temp_override(window=window, area=area, region=main):
        bpy.ops.view3d.localview(frame_selected=True)
    bpy.context.scene.frame_set(AFTER_FRAME)
    area.tag_redraw()
    return {"selected": [o.name for o in bpy.context.selected_objects],
            "active": view_layer.objects.active.name, "frame": bpy.context.scene.frame_current}


def op_long_run(output: str, save_as: str = "") -> dict:
    """Make the next Retarget a long one (240 frames, slow strain passes) on a baked source cloth,
    so the driver can press keys while it runs; ``save_as`` first makes that file the session's
    (Ctrl+S then saves there). One undo step holds it all (Ctrl+Z then has a step to undo)."""
    scene = bpy.context.scene
    window, area, ui, main = view3d()
    if save_as:
        bpy.ops.wm.save_as_mainfile(filepath=save_as)
    cloth = settings().source_cloth.modifiers.get("Cloth")
    if cloth is not None and not cloth.point_cache.is_baked:
        with bpy.context.temp_override(window=window, area=area, region=main, scene=scene):
            bpy.ops.ptcache.bake_all(bake=True)
    scene.frame_end = 240
    chosen = settings()
    chosen.frame_end, chosen.strain_passes = 240, 200
    chosen.output_path = output
    with bpy.context.temp_override(window=window, area=area, region=main):
        bpy.ops.ed.undo_push(message="A long run")
    return {"frames": [chosen.frame_start, chosen.frame_end], "output": output,
            "baked": cloth is None or cloth.point_cache.is_baked, "file": bpy.data.filepath}


def op_inspect() -> dict:
    """What a run may have left in the live session."""
    chosen = settings()
    cloth = chosen.source_cloth.modifiers.get("Cloth")
    modifier = target_modifier()
    return {
        "scenes": sorted(scene.name for scene in bpy.data.scenes),
        "objects": sorted(obj.name for obj in bpy.data.objects),
        "collision": cloth.collision_settings.use_collision if cloth else None,
        "mesh_cache_shown": modifier.show_viewport if modifier else None,
        "caches": sorted(obj.name for obj in bpy.data.objects if obj.get("cloth_retarget_role")),
        "output_path": bpy.path.abspath(chosen.output_path),
        "file": bpy.data.filepath,
    }


def op_outfit_scene() -> dict:
    """The window shows the scene "Outfit" (an outfit in its settings: two garments); its panel."""
    window, area, ui, main = view3d()
    window.scene = bpy.data.scenes["Outfit"]
    with bpy.context.temp_override(window=window, area=area, region=main):
        if area.spaces.active.local_view:  # left on by op_targets
            bpy.ops.view3d.localview()
        bpy.ops.view3d.view_all(center=False)
    area.tag_redraw()
    chosen = settings()
    return {"scene": bpy.context.scene.name, "widgets": panel_widgets(),
            "garments": [chosen.target_cloth.name, *(g.target_cloth.name for g in chosen.more_garments)]}


def op_outfit_verify() -> dict:
    """After the Retarget click on the outfit: each target cloth plays its own PC2 (object
    space, at three frames) through its Mesh Cache modifier."""
    chosen = settings()
    folder = os.path.dirname(bpy.path.abspath(chosen.output_path))
    out = {}
    for cloth in (chosen.target_cloth, *(g.target_cloth for g in chosen.more_garments)):
        modifier = mesh_cache(cloth)
        expected = os.path.join(folder, f"{cloth.name}.pc2")
        found = {"modifier": modifier is not None,
                 "plays": os.path.abspath(bpy.path.abspath(modifier.filepath)) if modifier else None,
                 "expected": expected}
        if modifier is not None and os.path.isfile(expected):
            samples, start = pc2(expected)
            errors = {frame: np.abs(played(cloth, frame) - samples[int(frame - start)]).max()
                      for frame in (1, 8, 16)}
            found["playback_error"] = {frame: float(error) for frame, error in errors.items()}
            found["moved"] = float(np.abs(samples[-1] - samples[0]).max())
        out[cloth.name] = found
    return {"cloths": out, "last_operator": last_operator()}


OPS = {"verify": op_verify, "targets": op_targets, "long_run": op_long_run, "inspect": op_inspect,
       "outfit_scene": op_outfit_scene, "outfit_verify": op_outfit_verify}
