"""Runs inside the real Blender GUI (``blender GUI.blend --python gui_agent.py -- DIR``).

A timer that (1) writes DIR/state.json every tick: the sidebar's active tab, running modal
operators, the last finished operator, whether the target cloth has its Mesh Cache modifier, and
(2) answers the driver's requests: the driver writes DIR/cmd.json {"seq": N, "op": NAME}, the agent
runs op NAME and writes DIR/resp.json {"seq": N, "ok": ..., ...}. The driver (gui_driver.py)
does the clicks and key presses with xdotool: this script never presses a button itself.
"""

import importlib
import json
import os
import sys
import time
import traceback

import bpy
import mathutils
import numpy as np

DIR = sys.argv[sys.argv.index("--") + 1]
CATEGORY = "Cloth Retarget"
MODIFIER = "Cloth Retarget"
AFTER_FRAME = 8
_last_seq = None
_started = time.time()


def _write(name: str, data: dict) -> None:
    path = os.path.join(DIR, name)
    with open(path + ".tmp", "w") as file:
        json.dump(data, file, indent=1, default=str)
    os.replace(path + ".tmp", path)


def _window():
    return bpy.context.window_manager.windows[0]


def _view3d():
    """The largest 3D viewport of the first window, with its UI (sidebar) and WINDOW regions."""
    window = _window()
    areas = [a for a in window.screen.areas if a.type == "VIEW_3D"]
    if not areas:
        raise RuntimeError(f"no 3D viewport in screen {window.screen.name}")
    area = max(areas, key=lambda a: a.width * a.height)
    regions = {r.type: r for r in area.regions}
    return window, area, regions["UI"], regions["WINDOW"]


def _rect(window, region) -> dict:
    """Region rectangle in window pixels with a top-left origin (as X11 and screenshots use)."""
    return {"left": region.x, "top": window.height - (region.y + region.height),
            "width": region.width, "height": region.height}


def _settings():
    return bpy.context.scene.cloth_retarget


def _mesh_cache(obj):
    """``obj``'s Cloth Retarget Mesh Cache modifier, or None."""
    modifier = obj.modifiers.get(MODIFIER)
    return modifier if modifier is not None and modifier.type == "MESH_CACHE" else None


def _target_modifier():
    target = _settings().target_cloth
    return None if target is None else _mesh_cache(target)


def _pc2(path: str) -> tuple[np.ndarray, float]:
    """The PC2 file's samples (S, N, 3) and its start frame, read here (not by the add-on's code)."""
    data = open(path, "rb").read()
    points, start, count = (np.frombuffer(data[16:20], "<i4")[0], np.frombuffer(data[20:24], "<f4")[0],
                            np.frombuffer(data[28:32], "<i4")[0])
    return np.frombuffer(data, "<f4", offset=32, count=count * points * 3).reshape(count, points, 3), float(start)


def _played(obj, frame: int) -> np.ndarray:
    """``obj``'s evaluated vertices (N, 3, object space) at ``frame``: what the viewport plays."""
    bpy.context.scene.frame_set(frame)
    evaluated = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = evaluated.to_mesh()
    co = np.empty(len(mesh.vertices) * 3, np.float32)
    mesh.vertices.foreach_get("co", co)
    evaluated.to_mesh_clear()
    return co.reshape(-1, 3)


#: The tab's panels in the order Blender draws them (the order they are registered in).
PANELS = ("CLOTHRETARGET_PT_main", "CLOTHRETARGET_PT_targets", "CLOTHRETARGET_PT_options",
          "CLOTHRETARGET_PT_preview", "CLOTHRETARGET_PT_worst_frames")


def _prop_widgets(data, name: str, expand: bool) -> list[dict]:
    """The boxes of the theme's button colours a ``layout.prop`` draws: a number field, or one
    box per item of an expanded enum; none for text fields, pointers and menus."""
    prop = data.bl_rna.properties[name]
    if prop.type in ("INT", "FLOAT") and not getattr(prop, "array_length", 0):
        return [{"kind": "number", "name": name}]
    if prop.type == "ENUM" and expand:
        return [{"kind": "enum", "name": name, "value": item.identifier} for item in prop.enum_items]
    return []


def _panel_widgets() -> list[dict]:
    """The button-coloured boxes the tab's open panels draw, in reading order: each panel's
    draw() run on a recording layout (operators with the properties set on them)."""
    widgets: list[dict] = []

    class Properties:
        def __init__(self, record: dict):
            object.__setattr__(self, "record", record)

        def __setattr__(self, name, value):
            self.record["props"][name] = value

    class Recorder:
        def __setattr__(self, name, value):  # use_property_split etc.
            pass

        def __getattr__(self, name):
            def call(*args, **kwargs):
                if name == "operator":
                    idname = args[0] if args else kwargs["operator"]
                    module, operator = idname.split(".")
                    # a greyed-out button is drawn in other colours: the driver leaves it out
                    record = {"kind": "operator", "name": idname, "props": {},
                              "enabled": getattr(getattr(bpy.ops, module), operator).poll()}
                    widgets.append(record)
                    return Properties(record)
                if name == "prop":
                    widgets.extend(_prop_widgets(args[0], args[1], kwargs.get("expand", False)))
                return Recorder()
            return call

    class FakePanel:
        layout = Recorder()

    for name in PANELS:
        panel = getattr(bpy.types, name, None)
        if panel is None or "DEFAULT_CLOSED" in getattr(panel, "bl_options", set()):
            continue
        if hasattr(panel, "poll") and not panel.poll(bpy.context):
            continue
        panel.draw(FakePanel(), bpy.context)
    return widgets


def _panel_operators() -> list[str]:
    return [widget["name"] for widget in _panel_widgets() if widget["kind"] == "operator"]


def op_setup() -> dict:
    """Show the sidebar and frame the whole scene; report where things are."""
    window, area, ui, main = _view3d()
    space = area.spaces.active
    space.show_region_ui = True
    with bpy.context.temp_override(window=window, area=area, region=main):
        bpy.ops.view3d.view_all(center=False)
    area.tag_redraw()
    prefs = bpy.context.preferences
    theme = prefs.themes[0].user_interface
    tool = theme.wcol_tool
    # buttons, depressed ones, enum items (the chosen one selected), number fields
    colors = [theme.wcol_tool.inner, theme.wcol_tool.inner_sel, theme.wcol_radio.inner, theme.wcol_radio.inner_sel,
              theme.wcol_num.inner]
    return {
        "window": {"x": window.x, "y": window.y, "width": window.width, "height": window.height},
        "ui_scale": prefs.system.ui_scale, "pixel_size": prefs.system.pixel_size,
        "button_color": [round(255 * c) for c in tool.inner[:3]],
        "button_hover_color": [round(255 * c) for c in tool.inner_sel[:3]],
        "button_colors": sorted({tuple(round(255 * c) for c in color[:3]) for color in colors}),
        "operators": _panel_operators(),
        "widgets": _panel_widgets(),
        "addon": bpy.types.CLOTHRETARGET_PT_main.__module__,
    }


def op_geometry() -> dict:
    """Where the 3D viewport and its sidebar are now (the sidebar has its size once shown)."""
    window, area, ui, main = _view3d()
    return {"ui": _rect(window, ui), "view3d": _rect(window, main), "category": ui.active_panel_category,
            "window": {"width": window.width, "height": window.height}}


def op_verify() -> dict:
    """After the Retarget click: what the add-on did, checked in the live session."""
    settings = _settings()
    target = settings.target_cloth
    modifier = _target_modifier()
    out = {
        "target": target.name if target else None,
        "modifiers": [(m.name, m.type) for m in target.modifiers] if target else [],
        "has_modifier": modifier is not None,
        "output_path": bpy.path.abspath(settings.output_path),
        "last_operator": _last_operator(),
        "kernels": importlib.import_module(f"{_package()}.core.compiled").status(),  # the run's, in this session
    }
    if modifier is None:
        return out
    cache = os.path.abspath(bpy.path.abspath(modifier.filepath))
    out.update(modifier_filepath=modifier.filepath, cache_file=cache, cache_exists=os.path.isfile(cache),
               modifier_last=target.modifiers[-1] == modifier)
    if not out["cache_exists"]:
        return out
    samples, start = _pc2(cache)
    errors = {frame: float(np.abs(_played(target, frame) - samples[int(frame - start)]).max())
              for frame in (1, AFTER_FRAME, 12)}
    out.update(pc2_points=samples.shape[1], pc2_samples=len(samples), pc2_start=start, playback_error=errors)
    return out


def op_targets() -> dict:
    """Select the target cloth (active) and body, isolate and frame them (local view), frame 8."""
    window, area, ui, main = _view3d()
    settings = _settings()
    view_layer = bpy.context.view_layer
    for obj in view_layer.objects:
        obj.select_set(False)
    for obj in (settings.target_body, settings.target_cloth):
        obj.select_set(True)
    view_layer.objects.active = settings.target_cloth
    with bpy.context.temp_override(window=window, area=area, region=main):
        bpy.ops.view3d.localview(frame_selected=True)
    bpy.context.scene.frame_set(AFTER_FRAME)
    area.tag_redraw()
    return {"selected": [o.name for o in bpy.context.selected_objects],
            "active": view_layer.objects.active.name, "frame": bpy.context.scene.frame_current}


def op_long_run(output: str, save_as: str = "") -> dict:
    """Make the next Retarget a long one (240 frames, slow strain passes) on a baked source cloth,
    so the driver can press keys while it runs; ``save_as`` first makes that file the session's
    (Ctrl+S then saves there)."""
    scene = bpy.context.scene
    if save_as:
        bpy.ops.wm.save_as_mainfile(filepath=save_as)
    cloth = _settings().source_cloth.modifiers.get("Cloth")
    if cloth is not None and not cloth.point_cache.is_baked:
        window, area, ui, main = _view3d()
        with bpy.context.temp_override(window=window, area=area, region=main, scene=scene):
            bpy.ops.ptcache.bake_all(bake=True)
    scene.frame_end = 240
    settings = _settings()
    settings.frame_end, settings.strain_passes = 240, 200
    settings.output_path = output
    return {"frames": [settings.frame_start, settings.frame_end], "output": output,
            "baked": cloth is None or cloth.point_cache.is_baked, "file": bpy.data.filepath}


def op_inspect() -> dict:
    """What a run may have left in the live session."""
    settings = _settings()
    cloth = settings.source_cloth.modifiers.get("Cloth")
    modifier = _target_modifier()
    return {
        "scenes": sorted(scene.name for scene in bpy.data.scenes),
        "objects": sorted(obj.name for obj in bpy.data.objects),
        "collision": cloth.collision_settings.use_collision if cloth else None,
        "mesh_cache_shown": modifier.show_viewport if modifier else None,
        "caches": sorted(obj.name for obj in bpy.data.objects if obj.get("cloth_retarget_role")),
        "output_path": bpy.path.abspath(settings.output_path),
        "file": bpy.data.filepath,
    }


def op_widgets() -> dict:
    """The panels' widgets now (the Worst Frames panel shows after a Retarget, say)."""
    return {"widgets": _panel_widgets()}


def _package() -> str:
    """The installed extension's add-on package (the one the panels come from)."""
    return bpy.types.CLOTHRETARGET_PT_main.__module__.rsplit(".", 1)[0]


def _preview():
    """The installed extension's blender/preview.py."""
    return importlib.import_module(f"{_package()}.blender.preview")


def _session() -> dict:
    """What a preview could leave in the session: objects and their visibility, meshes with their
    attributes, materials, the viewports' shading."""
    scene = bpy.context.scene
    return {
        "objects": {obj.name: [obj.hide_get(view_layer=layer) for layer in scene.view_layers] + [obj.hide_viewport]
                    for obj in bpy.data.objects},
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
    window, area, ui, main = _view3d()
    settings = _settings()
    for obj in bpy.context.view_layer.objects:
        obj.select_set(False)
    for obj in (settings.source_body, settings.source_cloth):
        obj.hide_set(True)
    cloth = settings.target_cloth
    corners = np.array([cloth.matrix_world @ mathutils.Vector(corner) for corner in cloth.bound_box])
    view = area.spaces.active.region_3d
    view.view_location = mathutils.Vector(corners.mean(axis=0))
    view.view_rotation = mathutils.Euler((1.25, 0.0, 0.55)).to_quaternion()
    view.view_distance = 3.2 * float(np.ptp(corners, axis=0).max())
    timeline = min((a for a in window.screen.areas if a.type == "DOPESHEET_EDITOR"), key=lambda a: a.height)
    with bpy.context.temp_override(window=window, area=timeline, region=_region(timeline, "WINDOW")):
        bpy.ops.action.view_all()
    area.tag_redraw()
    _before_preview = _session()
    return {"timeline": _rect(window, _region(timeline, "WINDOW"))}


def _region(area, kind: str):
    return next(region for region in area.regions if region.type == kind)


def op_timeline(frame: int) -> dict:
    """Where to click in the timeline's scrubbing strip (its top) to go to ``frame``."""
    window = _window()
    timeline = min((a for a in window.screen.areas if a.type == "DOPESHEET_EDITOR"), key=lambda a: a.height)
    region = _region(timeline, "WINDOW")
    x, _ = region.view2d.view_to_region(frame, 0, clip=False)
    scale = bpy.context.preferences.system.ui_scale
    return {"x": region.x + x, "y": window.height - (region.y + region.height) + int(10 * scale)}


def op_preview_info() -> dict:
    """The preview now: its frame, the cloth's box on screen (window pixels, top-left origin), its
    vertices' centroid, the display colours (sRGB) of its colour attribute."""
    from bpy_extras.view3d_utils import location_3d_to_region_2d

    shown = _preview().active()
    if shown is None or shown.object is None:
        return {"on": False}
    window, area, ui, main = _view3d()
    mesh = shown.object.data
    positions = np.empty(3 * len(mesh.vertices), np.float32)
    mesh.attributes["position"].data.foreach_get("vector", positions)
    positions = positions.reshape(-1, 3)
    points = [location_3d_to_region_2d(main, area.spaces.active.region_3d, mathutils.Vector(p)) for p in positions]
    xy = np.array([(main.x + p.x, window.height - (main.y + p.y)) for p in points if p is not None])
    linear = np.empty(4 * len(mesh.vertices), np.float32)
    mesh.attributes[_preview().preview_display.COLOUR_ATTRIBUTE].data.foreach_get("color", linear)
    linear = linear.reshape(-1, 4)[:, :3]
    srgb = np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * np.power(np.maximum(linear, 0), 1 / 2.4) - 0.055)
    return {"on": True, "frame": shown.frame, "problem": shown.problem, "ms": 1000 * shown.seconds,
            "measure": _settings().preview_measure, "box": [int(xy[:, 0].min()), int(xy[:, 1].min()),
                                                           int(xy[:, 0].max()), int(xy[:, 1].max())],
            "centroid": positions.mean(axis=0).tolist(), "colours": srgb.round(3).tolist(),
            "target_hidden": _settings().target_cloth.hide_get()}


def op_preview_inspect() -> dict:
    """The session against the one noted before the preview was turned on."""
    now = _session()
    return {"same": now == _before_preview, "now": now, "before": _before_preview,
            "on": _preview().active() is not None, "problem": _preview().problem()}


def op_preview_done() -> dict:
    """The source objects shown again, as the later steps expect them."""
    settings = _settings()
    for obj in (settings.source_body, settings.source_cloth):
        obj.hide_set(False)
    return {}


def op_outfit_scene() -> dict:
    """The window shows the scene "Outfit" (an outfit in its settings: two garments); its panel."""
    window, area, ui, main = _view3d()
    window.scene = bpy.data.scenes["Outfit"]
    with bpy.context.temp_override(window=window, area=area, region=main):
        if area.spaces.active.local_view:  # left on by op_targets
            bpy.ops.view3d.localview()
        bpy.ops.view3d.view_all(center=False)
    area.tag_redraw()
    settings = _settings()
    return {"scene": bpy.context.scene.name, "widgets": _panel_widgets(),
            "garments": [settings.target_cloth.name, *(g.target_cloth.name for g in settings.more_garments)]}


def op_outfit_verify() -> dict:
    """After the Retarget click on the outfit: each target cloth plays its own PC2 (object
    space, at three frames) through its Mesh Cache modifier."""
    settings = _settings()
    folder = os.path.dirname(bpy.path.abspath(settings.output_path))
    out = {}
    for cloth in (settings.target_cloth, *(g.target_cloth for g in settings.more_garments)):
        modifier = _mesh_cache(cloth)
        expected = os.path.join(folder, f"{cloth.name}.pc2")
        found = {"modifier": modifier is not None,
                 "plays": os.path.abspath(bpy.path.abspath(modifier.filepath)) if modifier else None,
                 "expected": expected}
        if modifier is not None and os.path.isfile(expected):
            samples, start = _pc2(expected)
            found["playback_error"] = {frame: float(np.abs(_played(cloth, frame) - samples[int(frame - start)]).max())
                                       for frame in (1, 8, 16)}
            found["moved"] = float(np.abs(samples[-1] - samples[0]).max())
        out[cloth.name] = found
    return {"cloths": out, "last_operator": _last_operator()}


def _window_point(main, view, world) -> list[int] | None:
    """Where the world point ``world`` is in the window (pixels, top-left origin), or None."""
    from bpy_extras.view3d_utils import location_3d_to_region_2d

    point = location_3d_to_region_2d(main, view, mathutils.Vector(world))
    if point is None:
        return None
    return [int(round(main.x + point.x)), int(round(_window().height - (main.y + point.y)))]


def op_frame_characters(names: list[str]) -> dict:
    """A front orthographic view of the objects ``names`` (to click), nothing selected: they
    stand in a row along x, framed in the half of the viewport left of the sidebar."""
    window, area, ui, main = _view3d()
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
    return {"region": _rect(window, main), "ui": _rect(window, ui)}


def op_character_points(names: list[str]) -> dict:
    """Where to click each of ``names`` in the view op_frame_characters made (once drawn): a body
    at its chest, an armature on its upper bone, a fifth of the way from its head (where it is
    widest; the armature is drawn in front of its body)."""
    window, area, ui, main = _view3d()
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
            local = mathutils.Vector(((low[0] + high[0]) / 2, (low[1] + high[1]) / 2, low[2] + 0.7 * (high[2] - low[2])))
        points[name] = _window_point(main, view, obj.matrix_world @ local)
    return {"points": points, "region": _rect(window, main), "ui": _rect(window, ui)}


def op_verify_selected(save_as: str) -> dict:
    """After the Retarget to Selected click: each cloth that plays our Mesh Cache, fitted or not,
    its PC2, and how its evaluated vertices compare with the PC2's and move over frames; the
    session saved (a copy) to ``save_as`` for the headless playback check."""
    scene = bpy.context.scene
    cloths = {}
    for obj in sorted((o for o in bpy.data.objects if _mesh_cache(o) is not None), key=lambda o: o.name):
        path = os.path.abspath(bpy.path.abspath(_mesh_cache(obj).filepath))
        entry = {"pc2": path, "exists": os.path.isfile(path), "fitted": "cloth_retarget_fitted" in obj.keys(),
                 "parent": obj.parent.name if obj.parent else None}
        if entry["exists"]:
            samples, start = _pc2(path)
            played = {frame: _played(obj, frame) for frame in (1, AFTER_FRAME, scene.frame_end)}
            errors = {frame: float(np.abs(co - samples[int(frame - start)]).max()) for frame, co in played.items()}
            entry.update(playback_error=errors, samples=len(samples),
                         moved=float(np.abs(played[scene.frame_end] - played[1]).max()))
        cloths[obj.name] = entry
    scene.frame_set(AFTER_FRAME)
    bpy.ops.wm.save_as_mainfile(filepath=save_as, copy=True)
    return {"cloths": cloths, "last_operator": _last_operator(), "selected": _selected()}


def op_leftovers() -> dict:
    """What of a Retarget to Selected the session holds: fitted objects, our Mesh Caches."""
    return {"fitted": sorted(o.name for o in bpy.data.objects if "cloth_retarget_fitted" in o.keys()),
            "playing": sorted(o.name for o in bpy.data.objects if _mesh_cache(o) is not None)}


def _selected() -> list[str]:
    return sorted(obj.name for obj in bpy.context.view_layer.objects if obj.select_get())


def _last_operator():
    operators = bpy.context.window_manager.operators
    return operators[-1].bl_idname if len(operators) else None


OPS = {"setup": op_setup, "geometry": op_geometry, "verify": op_verify, "targets": op_targets,
       "long_run": op_long_run, "inspect": op_inspect, "widgets": op_widgets, "preview_view": op_preview_view,
       "timeline": op_timeline, "preview_info": op_preview_info, "preview_inspect": op_preview_inspect,
       "preview_done": op_preview_done, "outfit_scene": op_outfit_scene, "outfit_verify": op_outfit_verify,
       "frame_characters": op_frame_characters, "character_points": op_character_points,
       "verify_selected": op_verify_selected, "leftovers": op_leftovers}


def tick():
    global _last_seq
    state = {"t": round(time.time() - _started, 2)}
    try:
        window, area, ui, main = _view3d()
        state["category"] = ui.active_panel_category
        state["modal"] = [op.bl_idname for op in getattr(window, "modal_operators", [])]
        state["last_operator"] = _last_operator()
        state["has_modifier"] = _target_modifier() is not None
        state["frame"] = bpy.context.scene.frame_current
        state["scenes"] = len(bpy.data.scenes)
        state["retarget_enabled"] = bpy.ops.cloth_retarget.retarget.poll()
        state["selected"] = _selected()
        shown = _preview().active()
        state["preview"] = None if shown is None else {"frame": shown.frame, "problem": shown.problem,
                                                       "measure": _settings().preview_measure,
                                                       "display": list(shown.key.display)}
        cmd_path = os.path.join(DIR, "cmd.json")
        if os.path.exists(cmd_path):
            with open(cmd_path) as file:
                cmd = json.load(file)
            if cmd["seq"] != _last_seq:
                _last_seq = cmd["seq"]
                try:
                    response = {"seq": cmd["seq"], "ok": True, **OPS[cmd["op"]](**cmd.get("args", {}))}
                except Exception:  # noqa: BLE001 - the driver reports it
                    response = {"seq": cmd["seq"], "ok": False, "error": traceback.format_exc()}
                _write("resp.json", response)
    except Exception:  # noqa: BLE001
        state["error"] = traceback.format_exc()
    _write("state.json", state)
    return 0.1


os.makedirs(DIR, exist_ok=True)
bpy.app.timers.register(tick, first_interval=0.5, persistent=True)
print(f"gui_agent: watching {DIR}", flush=True)
