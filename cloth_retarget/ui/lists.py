"""The sidebar's lists: the Outfit (the garments the source wears over the source cloth, inner to
outer, each with its target cloth and pin group) and More Targets (the crowd: each a body with its
cloth of every garment), with the operators that add, remove and order their entries. Every
target keeps a cloth slot per garment: adding, removing or moving a garment does the same to
every target's slots."""

from __future__ import annotations

import bpy

from .panel import _Sidebar


def _entries_fit(settings) -> None:
    """Each further target's outfit slots as many as the further garments (a file made with an
    older list, or a script, may have others)."""
    for target in settings.more_targets:
        while len(target.outfit) < len(settings.more_garments):
            target.outfit.add()
        while len(target.outfit) > len(settings.more_garments):
            target.outfit.remove(len(target.outfit) - 1)


def _selected(operator: type[bpy.types.Operator], index: int, entries, what: str) -> bool:
    """Whether ``index`` picks one of ``entries``; if not, the greyed-out button says why."""
    if 0 <= index < len(entries):
        return True
    operator.poll_message_set(f"Select a {what} in the list first")
    return False


class CLOTHRETARGET_OT_garment_add(bpy.types.Operator):
    """Add a garment to the outfit, over the ones before it (kept outside them)"""

    bl_idname = "cloth_retarget.garment_add"
    bl_label = "Add Garment"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context: bpy.types.Context) -> set[str]:
        settings = context.scene.cloth_retarget
        settings.more_garments.add()
        _entries_fit(settings)
        settings.active_garment = len(settings.more_garments) - 1
        return {"FINISHED"}


class CLOTHRETARGET_OT_garment_remove(bpy.types.Operator):
    """Remove the selected garment from the outfit (and each target's cloth of it)"""

    bl_idname = "cloth_retarget.garment_remove"
    bl_label = "Remove Garment"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        settings = context.scene.cloth_retarget
        return _selected(cls, settings.active_garment, settings.more_garments, "garment")

    def execute(self, context: bpy.types.Context) -> set[str]:
        settings = context.scene.cloth_retarget
        index = settings.active_garment
        settings.more_garments.remove(index)
        for target in settings.more_targets:
            if index < len(target.outfit):
                target.outfit.remove(index)
        _entries_fit(settings)
        settings.active_garment = min(index, max(len(settings.more_garments) - 1, 0))
        return {"FINISHED"}


class CLOTHRETARGET_OT_garment_move(bpy.types.Operator):
    """Move the selected garment one place in (up) or out (down): the order is inner to outer"""

    bl_idname = "cloth_retarget.garment_move"
    bl_label = "Move Garment"
    bl_options = {"REGISTER", "UNDO"}

    direction: bpy.props.EnumProperty(items=[("UP", "Up", "One place in"), ("DOWN", "Down", "One place out")])

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        settings = context.scene.cloth_retarget
        if not _selected(cls, settings.active_garment, settings.more_garments, "garment"):
            return False
        if len(settings.more_garments) < 2:
            cls.poll_message_set("One garment over the source cloth has no other to move past")
            return False
        return True

    def execute(self, context: bpy.types.Context) -> set[str]:
        settings = context.scene.cloth_retarget
        index = settings.active_garment
        to = index - 1 if self.direction == "UP" else index + 1
        if not 0 <= to < len(settings.more_garments):
            return {"CANCELLED"}
        _entries_fit(settings)
        settings.more_garments.move(index, to)
        for target in settings.more_targets:
            target.outfit.move(index, to)
        settings.active_garment = to
        return {"FINISHED"}


class CLOTHRETARGET_OT_target_add(bpy.types.Operator):
    """Add a target to the crowd: another body wearing the same source cloth (and outfit)"""

    bl_idname = "cloth_retarget.target_add"
    bl_label = "Add Target"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context: bpy.types.Context) -> set[str]:
        settings = context.scene.cloth_retarget
        settings.more_targets.add()
        _entries_fit(settings)
        settings.active_target = len(settings.more_targets) - 1
        return {"FINISHED"}


class CLOTHRETARGET_OT_target_remove(bpy.types.Operator):
    """Remove the selected target from the crowd"""

    bl_idname = "cloth_retarget.target_remove"
    bl_label = "Remove Target"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        settings = context.scene.cloth_retarget
        return _selected(cls, settings.active_target, settings.more_targets, "target")

    def execute(self, context: bpy.types.Context) -> set[str]:
        settings = context.scene.cloth_retarget
        settings.more_targets.remove(settings.active_target)
        settings.active_target = min(settings.active_target, max(len(settings.more_targets) - 1, 0))
        return {"FINISHED"}


class CLOTHRETARGET_UL_garments(bpy.types.UIList):
    """The outfit's further garments: the source's cloth, the target's, and the pin group."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_property, index=0, flt_flag=0):
        row = layout.row(align=True)
        row.prop(item, "source_cloth", text="")
        row.prop(item, "target_cloth", text="")
        if item.source_cloth is not None:
            row.prop_search(item, "pin_group", item.source_cloth, "vertex_groups", text="")


class CLOTHRETARGET_UL_targets(bpy.types.UIList):
    """A crowd's further targets: a body and its cloth per row."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_property, index=0, flt_flag=0):
        row = layout.row(align=True)
        row.prop(item, "body", text="")
        row.prop(item, "cloth", text="")


def _list(layout: bpy.types.UILayout, name: str, settings, entries: str, active: str,
          operators: list[tuple[str, str]]
          ) -> None:
    row = layout.row()
    row.template_list(name, "", settings, entries, settings, active, rows=3)
    buttons = row.column(align=True)
    for operator, icon in operators:
        if operator == "cloth_retarget.garment_move":
            buttons.operator(operator, icon=icon, text="").direction = "UP" if icon == "TRIA_UP" else "DOWN"
        else:
            buttons.operator(operator, icon=icon, text="")


class CLOTHRETARGET_PT_outfit(_Sidebar, bpy.types.Panel):
    """Garments the source wears over the source cloth, inner to outer: one run retargets them all,
    each kept outside the ones before it."""

    bl_idname = "CLOTHRETARGET_PT_outfit"
    bl_label = "Outfit"
    bl_parent_id = "CLOTHRETARGET_PT_main"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context: bpy.types.Context) -> None:
        settings = context.scene.cloth_retarget
        self.layout.label(text="Over the source cloth, inner to outer: source's, target's, pin group")
        _list(self.layout, "CLOTHRETARGET_UL_garments", settings, "more_garments", "active_garment",
              [("cloth_retarget.garment_add", "ADD"), ("cloth_retarget.garment_remove", "REMOVE"),
               ("cloth_retarget.garment_move", "TRIA_UP"), ("cloth_retarget.garment_move", "TRIA_DOWN")])


class CLOTHRETARGET_PT_targets(_Sidebar, bpy.types.Panel):
    """More targets wearing the same source cloth (and outfit): Retarget then makes a PC2 per
    target cloth."""

    bl_idname = "CLOTHRETARGET_PT_targets"
    bl_label = "More Targets"
    bl_parent_id = "CLOTHRETARGET_PT_main"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context: bpy.types.Context) -> None:
        settings, layout = context.scene.cloth_retarget, self.layout
        _list(layout, "CLOTHRETARGET_UL_targets", settings, "more_targets", "active_target",
              [("cloth_retarget.target_add", "ADD"), ("cloth_retarget.target_remove", "REMOVE")])
        if 0 <= settings.active_target < len(settings.more_targets) and len(settings.more_garments):
            target = settings.more_targets[settings.active_target]
            column = layout.column(align=True)
            column.label(text="Its cloths of the outfit:")
            for garment, worn in zip(settings.more_garments, target.outfit):
                column.prop(worn, "cloth",
                            text=garment.source_cloth.name if garment.source_cloth else "Garment")
        if len(settings.more_targets) or len(settings.more_garments):
            layout.label(text="Each target cloth's PC2: <its name>.pc2 beside the Output", icon="INFO")


OPERATORS = (CLOTHRETARGET_OT_garment_add, CLOTHRETARGET_OT_garment_remove, CLOTHRETARGET_OT_garment_move,
             CLOTHRETARGET_OT_target_add, CLOTHRETARGET_OT_target_remove, CLOTHRETARGET_UL_garments,
             CLOTHRETARGET_UL_targets)
#: Registered after the main panel and before the options (the sidebar's order).
PANELS = (CLOTHRETARGET_PT_outfit, CLOTHRETARGET_PT_targets)
