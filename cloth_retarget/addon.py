"""Registration: classes through ``register_classes_factory``, settings on the scene, CLI command."""

from __future__ import annotations

import bpy

from . import cli, operators, panel, properties

_register_classes, _unregister_classes = bpy.utils.register_classes_factory(
    (*properties.CLASSES, *operators.CLASSES, *panel.CLASSES)
)
_cli_handle = None


def register() -> None:
    global _cli_handle
    _register_classes()
    bpy.types.Scene.cloth_retarget = bpy.props.PointerProperty(type=properties.CLOTHRETARGET_PG_settings)
    _cli_handle = bpy.utils.register_cli_command(cli.PROG, cli.main)


def unregister() -> None:
    global _cli_handle
    if _cli_handle is not None:
        bpy.utils.unregister_cli_command(_cli_handle)
        _cli_handle = None
    del bpy.types.Scene.cloth_retarget
    _unregister_classes()
