"""The agent's requests about the Cloth Retarget tab (inside the real Blender GUI): the sidebar shown,
where it and the viewport are, and the widgets its open panels draw, in reading order (each
panel's draw() run on a recording layout), for the driver to find on screen and click."""

from __future__ import annotations

import bpy
from agent_scene import rect, view3d

#: The tab's panels in the order Blender draws them (the order they are registered in).
PANELS = ("CLOTHRETARGET_PT_main", "CLOTHRETARGET_PT_targets", "CLOTHRETARGET_PT_options",
          "CLOTHRETARGET_PT_preview", "CLOTHRETARGET_PT_worst_frames")


def prop_widgets(data, name: str, expand: bool) -> list[dict]:
    """The boxes of the theme's button colours a ``layout.prop`` draws: a number field, or one
    box per item of an expanded enum; none for text fields, pointers and menus."""
    prop = data.bl_rna.properties[name]
    if prop.type in ("INT", "FLOAT") and not getattr(prop, "array_length", 0):
        return [{"kind": "number", "name": name}]
    if prop.type == "ENUM" and expand:
        return [{"kind": "enum", "name": name, "value": item.identifier} for item in prop.enum_items]
    return []


def panel_widgets() -> list[dict]:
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
                    widgets.extend(prop_widgets(args[0], args[1], kwargs.get("expand", False)))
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


def op_setup() -> dict:
    """Show the sidebar and frame the whole scene; report where things are."""
    window, area, ui, main = view3d()
    space = area.spaces.active
    space.show_region_ui = True
    with bpy.context.temp_override(window=window, area=area, region=main):
        bpy.ops.view3d.view_all(center=False)
    area.tag_redraw()
    prefs = bpy.context.preferences
    theme = prefs.themes[0].user_interface
    tool = theme.wcol_tool
    # buttons, depressed ones, enum items (the chosen one selected), number fields
    colors = [theme.wcol_tool.inner, theme.wcol_tool.inner_sel, theme.wcol_radio.inner,
              theme.wcol_radio.inner_sel, theme.wcol_num.inner]
    widgets = panel_widgets()
    return {
        "window": {"x": window.x, "y": window.y, "width": window.width, "height": window.height},
        "ui_scale": prefs.system.ui_scale, "pixel_size": prefs.system.pixel_size,
        "button_color": [round(255 * c) for c in tool.inner[:3]],
        "button_hover_color": [round(255 * c) for c in tool.inner_sel[:3]],
        "button_colors": sorted({tuple(round(255 * c) for c in color[:3]) for color in colors}),
        "operators": [widget["name"] for widget in widgets if widget["kind"] == "operator"],
        "widgets": widgets,
        "addon": bpy.types.CLOTHRETARGET_PT_main.__module__,
    }


def op_geometry() -> dict:
    """Where the 3D viewport and its sidebar are now (the sidebar has its size once shown)."""
    window, area, ui, main = view3d()
    return {"ui": rect(window, ui), "view3d": rect(window, main), "category": ui.active_panel_category,
            "window": {"width": window.width, "height": window.height}}


def op_widgets() -> dict:
    """The panels' widgets now (the Worst Frames panel shows after a Retarget, say)."""
    return {"widgets": panel_widgets()}


OPS = {"setup": op_setup, "geometry": op_geometry, "widgets": op_widgets}
