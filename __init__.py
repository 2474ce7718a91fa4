from .cloth_retarget import register, unregister  # noqa: F401  (the extension root Blender loads)
