"""The artist's loop in the sidebar: Live Preview and Worst Frames (operators and panels).

**Live Preview** turns the preview on and off (blender/preview.py): the target cloth shows the
retarget of the current frame, coloured by the chosen measure at its scale (settings on the
scene). **Worst Frames**, after a Retarget, lists the frames with the most vertices inside the
body before correction, the most stretch and the most jitter, each a button that goes there.
"""

from __future__ import annotations

import bpy

from ..blender import preview, worst_frames_store
from ..blender.errors import RetargetError
from ..core.vertex_quality import measure
from ..core.worst_frames import WORST_MEASURES
from .operators import inputs_missing, report_failure, run_going_on
from .panel import _Sidebar


class CLOTHRETARGET_OT_preview(bpy.types.Operator):
    """Show the retarget of the current frame on the target cloth while you scrub or play, with
    its quality in colours (nothing is baked, written or saved); click again to turn it off"""

    bl_idname = "cloth_retarget.preview"
    bl_label = "Live Preview"
    bl_options = {"REGISTER"}  # no undo step: it changes nothing the user keeps

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return preview.active() is not None or not inputs_missing(cls, context)

    def execute(self, context: bpy.types.Context) -> set[str]:
        if preview.active() is not None:
            preview.stop()
            self.report({"INFO"}, "Live preview off: the scene is as it was")
            return {"FINISHED"}
        try:
            shown = preview.start(context.scene)
        except RetargetError as error:
            return report_failure(self, error)
        if shown.problem:
            self.report({"WARNING"}, shown.problem)
        else:
            self.report({"INFO"}, f"Live preview on: frame {shown.frame} in {1000 * shown.seconds:.0f} ms")
        return {"FINISHED"}


class CLOTHRETARGET_OT_jump_to_frame(bpy.types.Operator):
    """Go to this frame"""

    bl_idname = "cloth_retarget.jump_to_frame"
    bl_label = "Jump to Frame"
    bl_options = {"REGISTER"}

    frame: bpy.props.IntProperty(name="Frame")
    target: bpy.props.StringProperty(name="Target Cloth",
                                     description="The target cloth worst there (a crowd's)")

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return not run_going_on(cls)

    @classmethod
    def description(cls, context: bpy.types.Context, properties) -> str:
        return f"Go to frame {properties.frame}" + (f" ({properties.target})" if properties.target else "")

    def execute(self, context: bpy.types.Context) -> set[str]:
        context.scene.frame_set(self.frame)
        return {"FINISHED"}


class CLOTHRETARGET_PT_preview(_Sidebar, bpy.types.Panel):
    """The live preview: on and off, the measure its colours show, and their scale."""

    bl_idname = "CLOTHRETARGET_PT_preview"
    bl_label = "Live Preview"
    bl_parent_id = "CLOTHRETARGET_PT_main"

    def draw(self, context: bpy.types.Context) -> None:
        layout = self.layout
        settings = context.scene.cloth_retarget
        shown = preview.active()
        on = shown is not None and shown.scene == context.scene
        layout.operator("cloth_retarget.preview", text="Live Preview On" if on else "Live Preview",
                        icon="HIDE_OFF" if on else "HIDE_ON", depress=on)
        if preview.problem():  # a frame it cannot show, or why it is off
            layout.label(text=preview.problem(), icon="ERROR" if on else "INFO")
        layout.row().prop(settings, "preview_measure", expand=True)
        item = measure(settings.preview_measure)
        scale = layout.column()
        scale.use_property_split = True
        scale.use_property_decorate = False
        scale.prop(settings, item.setting)
        legend = layout.column(align=True)
        for line in item.legend(getattr(settings, item.setting)):
            legend.label(text=line)
        if on and shown.frame is not None:
            layout.label(text=f"Frame {shown.frame} in {1000 * shown.seconds:.0f} ms", icon="TIME")


class CLOTHRETARGET_PT_worst_frames(_Sidebar, bpy.types.Panel):
    """The last Retarget's worst frames, each a button that jumps there."""

    bl_idname = "CLOTHRETARGET_PT_worst_frames"
    bl_label = "Worst Frames"
    bl_parent_id = "CLOTHRETARGET_PT_main"

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return any(worst_frames_store.load(context.scene).values())

    def draw(self, context: bpy.types.Context) -> None:
        found = worst_frames_store.load(context.scene)
        for worst in WORST_MEASURES:
            frames = found[worst.name]
            if not frames:
                continue
            self.layout.label(text=worst.label)
            row = self.layout.row()
            for entry in frames:
                text = f"{entry.frame}: {worst.text(entry.value)}"
                jump = row.operator("cloth_retarget.jump_to_frame", text=text)
                jump.frame, jump.target = entry.frame, entry.target


CLASSES = (CLOTHRETARGET_OT_preview, CLOTHRETARGET_OT_jump_to_frame, CLOTHRETARGET_PT_preview,
           CLOTHRETARGET_PT_worst_frames)
