"""The retargeting method as numpy arrays in, arrays out (Lee & Jung 2009, see docs/method.md).

Nothing in this package imports ``bpy``: every step runs, and is tested, without Blender.
Positions are world-space float64 arrays in scene units (metres), shape ``(N, 3)``.
"""
