"""The benchmarks' measures use Blender's mathutils, which bpy makes importable."""

import bpy  # noqa: F401
