"""Shared fixtures. The Blender tests (test_blender_*) need bpy; the core tests do not."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))  # shapes.py, blender_scene.py


@pytest.fixture(scope="session")
def addon():
    """The add-on registered in this Blender (bpy module) for the whole session."""
    import cloth_retarget

    cloth_retarget.register()
    yield cloth_retarget
    cloth_retarget.unregister()
