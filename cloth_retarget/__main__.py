"""``python -m cloth_retarget SCENE.blend --source-body ...``, with Blender as a Python module."""

import os
import sys


def main(argv: list[str]) -> int:
    if not argv or argv[0].startswith("-"):
        print("cloth_retarget: error: usage: python -m cloth_retarget SCENE.blend [flags as for "
              "blender -c cloth_retarget]", file=sys.stderr)
        return 2
    if not os.path.isfile(argv[0]):
        print(f"cloth_retarget: error: no .blend file at '{argv[0]}'", file=sys.stderr)
        return 2
    import bpy

    from . import cli, register, unregister

    bpy.ops.wm.open_mainfile(filepath=os.path.abspath(argv[0]))
    register()
    try:
        return cli.main(argv[1:])
    finally:
        unregister()  # bpy 4.2 as a module crashes at exit with a CLI command still registered


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
