"""``python -m cloth_retarget SCENE.blend --source-body ...``, with Blender as a Python module.

``--help`` (``-h``) and ``--version`` need no scene: they print to stdout and exit 0."""

import os
import sys

#: The flags that print and exit, scene or not.
ASKING = ("-h", "--help", "--version")


def main(argv: list[str]) -> int:
    if argv[:1] and argv[0] in ASKING:
        from .cli import command

        return command.main(argv[:1], prog=command.MODULE_PROG)
    if not argv or argv[0].startswith("-"):
        print("cloth_retarget: error: usage: python -m cloth_retarget SCENE.blend [flags as for "
              "blender -c cloth_retarget; --help lists them]", file=sys.stderr)
        return 2
    if not os.path.isfile(argv[0]):
        print(f"cloth_retarget: error: no .blend file at '{argv[0]}'", file=sys.stderr)
        return 2
    import bpy

    from . import cli, register, unregister

    bpy.ops.wm.open_mainfile(filepath=os.path.abspath(argv[0]))
    register()
    try:
        return cli.command.main(argv[1:], prog=cli.command.MODULE_PROG)
    finally:
        unregister()  # bpy 4.2 as a module crashes at exit with a CLI command still registered


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
