"""Registration: classes through ``register_classes_factory``, settings on the scene, the
session's handlers that keep the user's file safe (blender/session.py), the CLI command."""

from __future__ import annotations

import bpy

from . import cli
from .blender import drape_scene, preview, session
from .ui import background, lists, operators, panel, properties
from .ui import preview as preview_ui

_register_classes, _unregister_classes = bpy.utils.register_classes_factory(
    (*operators.CLASSES, *background.CLASSES, *lists.OPERATORS, panel.CLOTHRETARGET_PT_main, *lists.PANELS,
     panel.CLOTHRETARGET_PT_options, *preview_ui.CLASSES))
_groups: tuple[type[bpy.types.PropertyGroup], ...] = ()
_cli_handle = None


def register() -> None:
    global _cli_handle, _groups
    _groups = properties.property_groups()
    for group in _groups:
        bpy.utils.register_class(group)
    _register_classes()
    bpy.types.Scene.cloth_retarget = bpy.props.PointerProperty(type=_groups[-1])
    session.register()
    session.AFTER_RESTORE.append(preview.after_restore)
    session.AFTER_RESTORE.append(drape_scene.sweep)
    _cli_handle = bpy.utils.register_cli_command(cli.PROG, cli.main)


def unregister() -> None:
    global _cli_handle, _groups
    if _cli_handle is not None:
        bpy.utils.unregister_cli_command(_cli_handle)
        _cli_handle = None
    session.unregister()  # turns the preview off and cancels what goes on first
    session.AFTER_RESTORE.remove(preview.after_restore)
    session.AFTER_RESTORE.remove(drape_scene.sweep)
    del bpy.types.Scene.cloth_retarget
    _unregister_classes()
    for group in reversed(_groups):
        bpy.utils.unregister_class(group)
        group.__annotations__.clear()  # its properties must not outlive it: see properties.property_groups
    _groups = ()
