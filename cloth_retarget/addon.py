"""Registration: classes through ``register_classes_factory``, settings on the scene, the file
handlers that keep a run safe (operators.py), the CLI command."""

from __future__ import annotations

import bpy

from . import cli, operators, panel, properties

_register_classes, _unregister_classes = bpy.utils.register_classes_factory((*operators.CLASSES, *panel.CLASSES))
_settings: type[bpy.types.PropertyGroup] | None = None
_cli_handle = None


def register() -> None:
    global _cli_handle, _settings
    _settings = properties.settings_class()
    bpy.utils.register_class(_settings)
    _register_classes()
    bpy.types.Scene.cloth_retarget = bpy.props.PointerProperty(type=_settings)
    operators.register_handlers()
    _cli_handle = bpy.utils.register_cli_command(cli.PROG, cli.main)


def unregister() -> None:
    global _cli_handle, _settings
    if _cli_handle is not None:
        bpy.utils.unregister_cli_command(_cli_handle)
        _cli_handle = None
    operators.unregister_handlers()
    del bpy.types.Scene.cloth_retarget
    _unregister_classes()
    bpy.utils.unregister_class(_settings)
    _settings.__annotations__.clear()  # its properties must not outlive it: see properties.settings_class
    _settings = None
