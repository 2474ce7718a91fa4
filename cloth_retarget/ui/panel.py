"""The "Cloth Retarget" tab in the 3D viewport's sidebar (N-panel)."""

from __future__ import annotations

import itertools

import bpy

from ..blender import binding_store, dressing, kernels, mesh_cache, modifier_stack
from ..core.options import ROLE_NAMES, option_specs


class _Sidebar:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Cloth Retarget"


class CLOTHRETARGET_PT_main(_Sidebar, bpy.types.Panel):
    bl_idname = "CLOTHRETARGET_PT_main"
    bl_label = "Cloth Retarget"

    def draw(self, context: bpy.types.Context) -> None:
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        settings = context.scene.cloth_retarget

        objects = layout.column(align=True)
        for name in ROLE_NAMES:
            objects.prop(settings, name)
        objects.operator("cloth_retarget.fit", icon="MATCLOTH")  # makes the target cloth when there is none

        frames = layout.column(align=True)
        frames.prop(settings, "frame_start", text="Frames Start")
        frames.prop(settings, "frame_end", text="End")
        frames.prop(settings, "rest_frame")

        files = layout.column(align=True)
        files.prop(settings, "output_path")
        files.prop(settings, "alembic_path")  # every target cloth in one file each (blender/export.py)
        files.prop(settings, "usd_path")

        layout.operator("cloth_retarget.bind", icon="CONSTRAINT")
        layout.operator("cloth_retarget.bake", icon="SHAPEKEY_DATA")
        layout.operator("cloth_retarget.retarget", icon="MOD_CLOTH")
        layout.operator("cloth_retarget.retarget_selected", icon="COMMUNITY")
        _draw_selection(layout, context)
        layout.operator("cloth_retarget.retarget_background", icon="CONSOLE")
        layout.operator("cloth_retarget.export", icon="EXPORT")
        layout.operator("cloth_retarget.clear", icon="TRASH")

        bound = binding_store.describe(context.scene)
        status = layout.column(align=True)
        if bound is None:
            status.label(text="Not bound", icon="INFO")
        else:
            rest_frame, vertices, warnings = bound
            status.label(text=f"Bound at frame {rest_frame}: {vertices} cloth vertices", icon="CHECKMARK")
            for warning in warnings:
                status.label(text=warning, icon="ERROR")
        slower = kernels.panel_line()
        if slower is not None:
            status.label(text=slower, icon="INFO")
        target = settings.target_cloth
        cache = mesh_cache.find_modifier(target) if target is not None else None
        if cache is not None:
            blocking = modifier_stack.blocking(target, cache)
            if blocking:  # the cache meets a mesh of other vertices and plays nothing
                status.label(text=modifier_stack.blocking_note(f"'{target.name}'", blocking[0]), icon="ERROR")
            else:
                status.label(text=f"Playing on '{target.name}'", icon="PLAY")


#: Skipped objects the panel names under Retarget to Selected (the rest counted).
SKIPPED_SHOWN = 3


def _draw_selection(layout: bpy.types.UILayout, context: bpy.types.Context) -> None:
    """What Retarget to Selected would take from the selection: the characters, and each object
    skipped with the reason."""
    settings = context.scene.cloth_retarget
    selected = getattr(context, "selected_objects", [])
    if settings.source_body is None or settings.source_cloth is None or not selected:
        return
    resolution = dressing.resolve_selected(context.scene, selected)
    column = layout.column(align=True)
    if resolution.characters:
        names = ", ".join(character.body.name for character in resolution.characters)
        column.label(text=f"Selected characters: {names}", icon="OUTLINER_OB_ARMATURE")
    for skipped in resolution.skipped[:SKIPPED_SHOWN]:
        column.label(text=skipped.line, icon="ERROR")
    if len(resolution.skipped) > SKIPPED_SHOWN:
        column.label(text=f"... and {len(resolution.skipped) - SKIPPED_SHOWN} more skipped", icon="ERROR")


class CLOTHRETARGET_PT_options(_Sidebar, bpy.types.Panel):
    """Every option, in groups by the step it acts in (core/options.py)."""

    bl_idname = "CLOTHRETARGET_PT_options"
    bl_label = "Options"
    bl_parent_id = "CLOTHRETARGET_PT_main"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context: bpy.types.Context) -> None:
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        settings = context.scene.cloth_retarget
        for _, specs in itertools.groupby(option_specs(), key=lambda spec: spec.step):
            group = layout.column(align=True)
            for spec in specs:
                group.prop(settings, spec.name)
        if settings.source_cloth is not None:
            layout.prop_search(settings, "pin_group", settings.source_cloth, "vertex_groups")
        else:
            layout.prop(settings, "pin_group")

