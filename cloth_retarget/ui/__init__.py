"""The add-on's user interface in Blender: the settings on the scene (properties.py), the sidebar
panels (panel.py, lists.py, preview.py), the buttons (operators.py) and Retarget in Background
(background.py). Only calls the Blender layer (``..blender``); registered by ``..addon``."""
