"""Shared fixtures. The tests under core/ need no bpy; the others do."""

import atexit
import os
import shutil
import tempfile
from pathlib import Path

import pytest

# settled drapes kept on disk (blender/drape.py) in a folder of the test run's own, for the
# processes the tests start too: not the user's
os.environ["CLOTH_RETARGET_DRAPE_CACHE"] = tempfile.mkdtemp(prefix="cloth_retarget_drapes_")
atexit.register(shutil.rmtree, os.environ["CLOTH_RETARGET_DRAPE_CACHE"], ignore_errors=True)
# the compiled kernels (core/compiled/), compiled once and kept for later test runs and the
# processes the tests start (out/ is the checkout's, never committed)
os.environ.setdefault("NUMBA_CACHE_DIR", str(Path(__file__).resolve().parents[1] / "out" / "numba-cache"))


@pytest.fixture(scope="session")
def addon():
    """The add-on registered in this Blender (bpy module) for the whole session."""
    import cloth_retarget

    cloth_retarget.register()
    yield cloth_retarget
    cloth_retarget.unregister()
