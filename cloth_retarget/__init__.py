"""Cloth Retarget: move a cloth animation from one character to another without re-simulating.

Importing this package does not import ``bpy``: the core (``cloth_retarget.core``) runs anywhere.
"""

__version__ = "0.2.0"


def register() -> None:
    from . import addon

    addon.register()


def unregister() -> None:
    from . import addon

    addon.unregister()
