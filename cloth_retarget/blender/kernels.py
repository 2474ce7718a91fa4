"""The compiled kernels (core/compiled/) in Blender: a frame's compiled nearest-point query on a
tree of the body's own fan triangles, built once per body and refitted per frame, where numba
loads (proximity.py falls back to Blender's BVH tree); where numba keeps its cache (the
extension's user folder, set before numba is imported); and the one line that says the slower
path runs."""

from __future__ import annotations

import functools
import importlib.util
import os
from pathlib import Path

import bpy
import numpy as np

from ..core import compiled
from ..core.collision import NearestTriangles
from ..core.compiled.surface import SurfaceTree
from ..core.topology import Topology
from .stages import Progress, Steps

#: Trees kept, by body topology (a crowd has one per target body); the oldest is let go first.
KEPT_TREES = 32
_trees: dict[int, tuple[np.ndarray, SurfaceTree]] = {}
_compiled: list[bool] = []


def cache_folder() -> str:
    """numba's cache: the extension's user folder, else ``~/.cache/cloth_retarget/numba`` (run
    from a checkout)."""
    try:
        # the extension's package is its first three components (bl_ext.REPOSITORY.cloth_retarget)
        return bpy.utils.extension_path_user(".".join(__package__.split(".")[:3]), path="numba", create=True)
    except (ValueError, RuntimeError, TypeError, AttributeError):  # not installed as an extension
        return str(Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "cloth_retarget"
                   / "numba")


def load() -> compiled.Kernels | None:
    """The compiled kernels (core/compiled's load), numba's cache in :func:`cache_folder` unless
    ``$NUMBA_CACHE_DIR`` names another: set before numba is first imported."""
    os.environ.setdefault("NUMBA_CACHE_DIR", cache_folder())
    return compiled.load()


def compiled_query(topology: Topology, positions: np.ndarray) -> NearestTriangles | None:
    """The compiled nearest-triangle query on a mesh of ``topology`` at this frame's ``positions``
    (M, 3), on its tree built once and refitted; None where numba does not load."""
    kernels = load()
    if kernels is None:
        return None
    key = id(topology.triangles)
    kept = _trees.get(key)
    if kept is None or kept[0] is not topology.triangles:  # (the array is kept, so its id is not reused)
        if len(_trees) >= KEPT_TREES:
            del _trees[next(iter(_trees))]
        kept = _trees[key] = (topology.triangles, SurfaceTree(kernels, positions, topology.triangles))
    return kept[1].at(positions)


def compile_kernels() -> Steps[None]:
    """The kernels made ready as a stage, one at a time (compiled at a first run, then loaded from
    numba's cache; nothing to do where numba is missing or in a process that did it already):
    the first stage of every run and fit."""
    if not _compiled:
        load()
        for done, total in compiled.compile_all():
            yield Progress("compile", done, total, "kernel")
        _compiled.append(True)


def warnings() -> list[str]:
    """The line a run's report gives when the slower path runs (none with the kernels)."""
    return [] if load() is not None else [f"Slower path (no compiled kernels): {compiled.reason()}"]


def panel_line() -> str | None:
    """What the panel says about the kernels, without importing numba: why the slower path runs,
    or None (the kernels are used, or will be at the first run)."""
    if compiled.tried():
        return (warnings() or [None])[0]
    if compiled.switched_off():
        return f"Slower path (no compiled kernels): switched off by ${compiled.VARIABLE}"
    if not _numba_installed():
        return "Slower path (no compiled kernels): numba is not installed"
    return None


@functools.cache
def _numba_installed() -> bool:
    return importlib.util.find_spec("numba") is not None
