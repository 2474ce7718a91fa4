"""The per-frame work compiled with numba, where numba can be imported; otherwise the numpy (and,
in the add-on, mathutils) path runs, with the same results.

Nothing here imports numba until :func:`load` is first called (by a run that needs the
kernels), so the core and the add-on's registration stay free of it. ``$CLOTH_RETARGET_KERNELS``
set to ``numpy`` keeps the kernels off (the fallback, as where numba is missing). The kernels are
compiled on their first call and kept in numba's cache: :func:`compile_all` does that up front,
one kernel at a time, so that a caller can show it as progress.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from types import ModuleType
from typing import Callable, Iterator

import numpy as np

VARIABLE = "CLOTH_RETARGET_KERNELS"


@dataclass(frozen=True)
class Kernels:
    bvh: ModuleType  #: nearest points on a refitted tree (bvh.py)
    dynamics: ModuleType  #: a frame of the guided dynamics pass (dynamics.py)
    passes: ModuleType  #: the passes over the cloth (passes.py)
    version: str  #: numba's


_loaded: dict[str, Kernels | None] = {}  # numba's import, once per process as Python's own imports
_reason: list[str] = []


def switched_off() -> bool:
    """True where ``$CLOTH_RETARGET_KERNELS`` keeps the kernels off."""
    return os.environ.get(VARIABLE, "").strip().lower() == "numpy"


def load() -> Kernels | None:
    """The compiled kernels, or None where they are switched off or numba cannot be imported
    (then :func:`reason` says why). Imports numba on the first call only, keeping its compiled
    kernels where ``$NUMBA_CACHE_DIR`` says (the add-on sets its user folder: blender/kernels.py)."""
    if "kernels" in _loaded:
        return _loaded["kernels"]
    kernels = None
    if switched_off():
        _reason.append(f"switched off by ${VARIABLE}")
    else:
        try:
            import numba

            from . import bvh, dynamics, passes
            kernels = Kernels(bvh, dynamics, passes, numba.__version__)
        except Exception as error:  # noqa: BLE001 - any failure to load means: the fallback runs
            _reason.append(
                f"numba could not be imported ({type(error).__name__}: {error})".replace("\n", " ")
            )
    _loaded["kernels"] = kernels
    return kernels


def tried() -> bool:
    """Whether :func:`load` was called (numba imported, or found missing) in this process."""
    return "kernels" in _loaded


def reason() -> str | None:
    """Why the numpy path runs (None: the kernels do, or :func:`load` was not called yet)."""
    return _reason[-1] if tried() and _loaded["kernels"] is None else None


def status() -> str:
    """One line: which path runs (after :func:`load`)."""
    kernels = _loaded.get("kernels")
    if kernels is not None:
        return f"compiled kernels (numba {kernels.version})"
    return f"numpy path, slower: {reason()}" if tried() else "compiled kernels not loaded yet"


def reset() -> None:
    """Forget the last :func:`load` (tests switch the kernels off and on)."""
    _loaded.clear()


def compile_all() -> Iterator[tuple[int, int]]:
    """Compile (or load from numba's cache) every kernel, one at a time: yields (done, total)
    after each. Nothing to do where :func:`load` gives None."""
    kernels = load()
    steps = _warm_ups(kernels) if kernels is not None else []
    for done, step in enumerate(steps, start=1):
        step()
        yield done, len(steps)


def _warm_ups(kernels: Kernels) -> list[Callable[[], object]]:
    """Each kernel called once on a tiny mesh, with the types the runs give it."""
    bvh, passes = kernels.bvh, kernels.passes
    positions = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.1]])
    triangles = np.array([[0, 1, 2], [1, 3, 2]], dtype=np.int64)
    points = positions + 0.1
    hint = np.full(4, -1, dtype=np.int64)
    tree: list = []
    edges_i, edges_j = np.array([0, 1, 1], dtype=np.int64), np.array([1, 2, 3], dtype=np.int64)
    gain, lengths, column = np.full(4, 0.5), np.ones(3), np.zeros(4)
    offsets = np.array([0, 1, 2, 3, 3], dtype=np.int64)
    kept = np.zeros(4, dtype=bool)
    slots = np.zeros((4, 2), dtype=np.int64)
    coefficients = np.full((4, 2, 4), 0.25)

    def trees() -> None:
        order, first, start, count = bvh.build(positions, triangles)
        low, high, corners = np.empty((len(first), 3)), np.empty((len(first), 3)), np.empty((len(order), 9))
        bvh.refit(positions, triangles, order, first, start, count, low, high, corners)
        tree.extend([order, first, start, count, np.argsort(order), low, high, corners])

    def sampled() -> None:
        nearest, normal, signed, triangle = bvh.sample(points, hint, positions, triangles, positions, *tree)
        bvh.update(
            points + 0.1,
            column,
            points.copy(),
            signed,
            nearest,
            normal,
            triangle,
            np.empty(4),
            positions,
            triangles,
            positions,
            *tree,
        )

    return [
        trees,
        lambda: _dynamics_frame(kernels.dynamics),
        lambda: bvh.nearest(points, hint, *tree),
        sampled,
        lambda: passes.project(points, edges_i, edges_j, lengths, gain, 1),
        lambda: passes.project_accelerated(points, edges_i, edges_j, lengths, gain, 3, 0.9),
        lambda: passes.neighbor_mean(points, offsets, edges_j, gain),
        lambda: passes.smooth(points, 2, offsets, edges_j, gain, kept),
        lambda: passes.push_onto_contact_planes(points, column, positions, positions, column, 0.1),
        lambda: passes.body_oriented(
            positions, triangles, np.array([0, 1], dtype=np.int64), slots, coefficients
        ),
    ]


def _dynamics_frame(dynamics: ModuleType) -> None:
    """The dynamics kernels (a frame, and the bending in it) on a square of two triangles."""
    from .. import dynamics as guided
    from ..dynamics_model import ClothModel
    from ..topology import Topology

    positions = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.1]])
    topology = Topology.of_triangles(4, np.array([[0, 1, 2], [1, 3, 2]], dtype=np.int64))
    model = ClothModel.build(positions, topology, pinned=np.array([True, False, False, False]))
    guided._step(model, guided.start(model, positions), positions, (), 1.0 / 24.0, 0.5, 2, dynamics.frame)
