"""The "Cloth Retarget" tab in the 3D viewport's sidebar (N-panel)."""

from __future__ import annotations

import bpy

from .blender import binding_store, mesh_cache


class CLOTHRETARGET_PT_main(bpy.types.Panel):
    bl_idname = "CLOTHRETARGET_PT_main"
    bl_label = "Cloth Retarget"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Cloth Retarget"

    def draw(self, context: bpy.types.Context) -> None:
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        settings = context.scene.cloth_retarget

        objects = layout.column(align=True)
        for name in ("source_body", "source_cloth", "target_body", "target_cloth"):
            objects.prop(settings, name)

        frames = layout.column(align=True)
        frames.prop(settings, "frame_start", text="Frames Start")
        frames.prop(settings, "frame_end", text="End")
        frames.prop(settings, "rest_frame")

        layout.prop(settings, "output_path")

        layout.operator("cloth_retarget.bind", icon="CONSTRAINT")
        layout.operator("cloth_retarget.bake", icon="SHAPEKEY_DATA")
        layout.operator("cloth_retarget.retarget", icon="MOD_CLOTH")
        layout.operator("cloth_retarget.clear", icon="TRASH")

        bound = binding_store.describe(context.scene)
        status = layout.column(align=True)
        if bound is None:
            status.label(text="Not bound", icon="INFO")
        else:
            status.label(text=f"Bound at frame {bound[0]}: {bound[1]} cloth vertices", icon="CHECKMARK")
        target = settings.target_cloth
        if target is not None and mesh_cache.find_modifier(target) is not None:
            status.label(text=f"Playing on '{target.name}'", icon="PLAY")


class CLOTHRETARGET_PT_options(bpy.types.Panel):
    bl_idname = "CLOTHRETARGET_PT_options"
    bl_label = "Options"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Cloth Retarget"
    bl_parent_id = "CLOTHRETARGET_PT_main"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context: bpy.types.Context) -> None:
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        settings = context.scene.cloth_retarget
        binding = layout.column(align=True)
        binding.prop(settings, "control_faces")
        binding.prop(settings, "max_distance")
        transfer = layout.column(align=True)
        transfer.prop(settings, "detail_mode")
        transfer.prop(settings, "scale_details")
        transfer.prop(settings, "body_oriented_smoothing")
        collision = layout.column(align=True)
        collision.prop(settings, "collision_offset")
        collision.prop(settings, "self_collision")
        collision.prop(settings, "smoothing_passes")
        collision.prop(settings, "strain_passes")
        if settings.source_cloth is not None:
            layout.prop_search(settings, "pin_group", settings.source_cloth, "vertex_groups")
        else:
            layout.prop(settings, "pin_group")


CLASSES = (CLOTHRETARGET_PT_main, CLOTHRETARGET_PT_options)
