"""The Blender layer: reads evaluated meshes, runs the core, writes shape keys, PC2 and modifiers."""
