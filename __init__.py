# The extension's root, which Blender loads as a package next to blender_manifest.toml. pytest imports
# this file too (the checkout holds it), as a module of no package where the checkout's folder name is no
# Python name ("cloth-retarget"): there it has nothing to import.
if __package__:
    from .cloth_retarget import register, unregister  # noqa: F401
