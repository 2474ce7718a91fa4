"""Drape: a cloth settled on its body at the rest pose by Blender's own cloth solver.

:func:`settle` is a stage (stages.py): it simulates a copy of the cloth (its positions at the
rest frame, its pinned vertices held) for some frames on a still copy of its body, in a temporary
scene of its own (drape_scene.py), yielding after each frame, and returns where the cloth came to
rest. A settled shape is kept, by everything it was made from (Blender's version included), in
memory and on disk (:func:`cache_folder`): a later run, session or process of the machine reads
it instead of simulating again (each of ``--processes``, a farm's tasks), and gets the same shape bit
for bit. Stopped in the middle, it leaves nothing: no scene, object or mesh of its own, no file.

:func:`settle_cell` is the step of reading a run's inputs (inputs.py): both cloths of a cell
settled, source and target alike, as the rest shapes the binding and the retargeter start
from, so that the details carry only the source's motion and the target keeps its own drape
(all of the drape where a cloth rests on its body, a part of it where it hangs: core/drape.py).
"""

from __future__ import annotations

import hashlib
import os
import time
from dataclasses import dataclass
from pathlib import Path

import bpy
import numpy as np

from ..core.drape import blend_drape, drape_fractions
from ..core.mesh import to_local, to_world
from ..core.topology import Topology
from .checks import group_weights
from .drape_scene import DrapeScene, DrapeSettings, collision_of, copyable, settings_for
from .jobs import Cell, Job
from .mesh_io import MeshSample, RestMesh
from .proximity import body_surface
from .stages import Progress, Steps

#: Settled shapes kept for the inputs they were made from (a Bind and a Retarget in a row).
_SETTLED: dict[str, np.ndarray] = {}
_SETTLED_KEPT = 8
#: The environment variable naming the folder of settled shapes kept on disk (:func:`cache_folder`).
CACHE_VARIABLE = "CLOTH_RETARGET_DRAPE_CACHE"
#: Settled shapes kept on disk (about 100 kB each for a 4k-vertex garment).
CACHE_KEPT = 256


def settle(scene: bpy.types.Scene, positions: np.ndarray, topology: Topology, body: np.ndarray,
           body_topology: Topology, settings: DrapeSettings, pin_weights: np.ndarray | None = None,
           body_collision: bpy.types.CollisionSettings | None = None, natural: np.ndarray | None = None,
           name: str = "") -> Steps[np.ndarray]:
    """Where a cloth at ``positions`` (N, 3, world space) with ``topology`` comes to rest on a
    still body at ``body`` (M, 3, world) after ``settings.frames`` frames of Blender's cloth
    solver; vertices with ``pin_weights`` (N,) are pinned as a cloth's pin group pins them.
    Yields after each frame simulated (none when the shape was kept from before), as the drape
    of ``name``.

    The cloth's springs are as long as its edges in ``natural`` (N, 3) (its mesh as made, before
    any simulation), else as in ``positions``: the solver takes the shape it gets for unstretched
    otherwise, so a cloth that has settled already would sag again. (Through the cloth's rest
    shape key, which Blender 4.2 ignores: there a settled source cloth sags again. A simulation
    whose rest frame is its first, as the demo's, starts from its mesh as made: the same.)"""
    key = _key(bpy.app.version_string, positions, topology, body, body_topology, settings, pin_weights,
               body_collision, scene, natural)
    if key in _SETTLED:
        return _SETTLED[key].copy()
    settled = _load(key, len(positions))
    if settled is None:
        settled = yield from _simulate(scene, positions, topology, body, body_topology, settings, pin_weights,
                                       body_collision, natural, name)
        _store(key, settled)
    if len(_SETTLED) >= _SETTLED_KEPT:
        _SETTLED.pop(next(iter(_SETTLED)))
    _SETTLED[key] = settled.copy()
    return settled


def _simulate(scene: bpy.types.Scene, positions: np.ndarray, topology: Topology, body: np.ndarray,
              body_topology: Topology, settings: DrapeSettings, pin_weights: np.ndarray | None,
              body_collision: bpy.types.CollisionSettings | None, natural: np.ndarray | None, name: str
              ) -> Steps[np.ndarray]:
    """The drape itself (see :func:`settle`), in a temporary scene removed again."""
    with DrapeScene(scene, positions, topology, body, body_topology, settings, pin_weights, body_collision,
                    natural) as solver:
        while not solver.done():
            yield Progress("drape", solver.step(), settings.frames, "frame", name)
        return solver.settled()


def cache_folder() -> Path | None:
    """Where settled shapes are kept between sessions and processes (each of ``--processes``, a
    farm's tasks): ``$CLOTH_RETARGET_DRAPE_CACHE`` if set (empty: nowhere), else the
    extension's user folder, else ``~/.cache/cloth_retarget/drape`` (run from a checkout)."""
    override = os.environ.get(CACHE_VARIABLE)
    if override is not None:
        return Path(override) if override else None
    try:
        return Path(bpy.utils.extension_path_user(".".join(__package__.split(".")[:3]), path="drape",
                                                  create=True))
    except (ValueError, RuntimeError, TypeError, AttributeError):  # not installed as an extension
        return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "cloth_retarget" / "drape"


def _load(key: str, count: int) -> np.ndarray | None:
    """The settled shape (count, 3) kept for ``key``, if any and whole."""
    folder = cache_folder()
    path = folder / f"{key}.npy" if folder is not None else None
    if path is None or not path.is_file():
        return None
    try:
        settled = np.load(path, allow_pickle=False)
    except (OSError, ValueError):
        return None
    if settled.shape != (count, 3) or settled.dtype != np.float64 or not np.isfinite(settled).all():
        return None
    return settled


def _store(key: str, settled: np.ndarray) -> None:
    """Keep ``settled`` for ``key`` (written whole, then renamed: a process reading at the same
    time sees it whole or not at all); the oldest beyond :data:`CACHE_KEPT` go. A folder that
    cannot be written only means the next run drapes again; a write stopped in the middle (a
    signal) leaves no part of the file."""
    folder = cache_folder()
    if folder is None:
        return
    part: Path | None = folder / f".{key}.{os.getpid()}.npy.part"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with open(part, "wb") as file:
            np.save(file, settled, allow_pickle=False)
        os.replace(part, folder / f"{key}.npy")
        part = None
        kept = sorted(folder.glob("*.npy"), key=lambda path: path.stat().st_mtime, reverse=True)
        for old in kept[CACHE_KEPT:]:
            old.unlink(missing_ok=True)
    except OSError:
        pass
    finally:
        if part is not None:
            part.unlink(missing_ok=True)


def _key(*parts) -> str:
    digest = hashlib.sha256()
    for part in parts:
        if isinstance(part, np.ndarray):
            digest.update(np.ascontiguousarray(part).tobytes())
        elif isinstance(part, Topology):
            digest.update(part.corner_vertices.tobytes() + part.polygon_sizes.tobytes())
        elif isinstance(part, DrapeSettings):
            digest.update(part.key().encode())
        elif isinstance(part, bpy.types.CollisionSettings):
            digest.update(repr([getattr(part, p.identifier) for p in copyable(part)]).encode())
        elif part is None:
            digest.update(b"none")
        elif isinstance(part, bpy.types.Scene):
            digest.update(repr((tuple(part.gravity), part.use_gravity, part.render.fps, part.render.fps_base,
                                part.unit_settings.scale_length)).encode())
        else:
            digest.update(repr(part).encode())
    return digest.hexdigest()


@dataclass(frozen=True)
class Settled:
    """What the drape made of a cell's cloths: their settled rest shapes (None: not draped),
    what it did (for the report) and its warnings."""

    source: MeshSample | None
    target: MeshSample | None
    facts: dict
    warnings: tuple[str, ...] = ()


NOT_DRAPED = Settled(None, None, {})


def settle_cell(job: Job, cell: Cell, meshes: dict[str, RestMesh]) -> Steps[Settled]:
    """Settle both cloths of ``cell`` (its ``meshes`` by role, read at the rest frame) on their
    bodies, and take as much of each drape as core/drape.py says (all of it where the cloth rests
    on the body, the drape options' fraction where it hangs): the shapes the binding and the
    retarget start from. Yields after each frame of each drape. Its facts: seconds, and how far
    the cloths moved (mean, max).

    A cloth that nothing pins (no pin group on the source's cloth modifier, none in the
    settings) is not draped: it would slide down its body; a warning says so."""
    started = time.perf_counter()
    options, garment = job.options(cell), job.garments[cell.garment]
    source_cloth = garment.cloth
    settings = settings_for(source_cloth, options)
    count = meshes["source_cloth"].topology.num_vertices
    group = settings.modifier.settings.vertex_group_mass if settings.modifier is not None else ""
    group = group if group in source_cloth.vertex_groups else garment.pin_group
    pin_weights = group_weights(source_cloth, group, count) if group in source_cloth.vertex_groups else None
    held = pin_weights > 0.5 if pin_weights is not None else None  # what the solver held stays put
    if pin_weights is None or not np.any(pin_weights > 0):  # it would slide down its body: left as it is
        return Settled(None, None, {"skipped": "nothing pinned"}, (
            f"not draped: nothing holds source cloth '{source_cloth.name}' on its body (no pin group on its "
            "cloth modifier or in the settings)",))
    facts = {"frames": settings.frames,
             "settings": "source cloth's" if settings.modifier is not None else "options",
             "pin_group": group, "hanging": options.drape_hanging}
    objects = job.objects(cell)
    settled, bodies = {}, {}
    for side in ("source", "target"):
        cloth, body = meshes[f"{side}_cloth"], meshes[f"{side}_body"]
        user_cloth = objects[f"{side}_cloth"]
        natural = None  # the cloth's mesh as made (the springs' rest lengths): when it has the vertices
        if len(user_cloth.data.vertices) == count:
            natural = to_world(_mesh_positions(user_cloth.data), cloth.sample.matrix)
        clock = time.perf_counter()
        settled[side] = yield from settle(job.scene, cloth.sample.world, cloth.topology, body.sample.world,
                                          body.topology, settings, pin_weights,
                                          collision_of(objects[f"{side}_body"]), natural, user_cloth.name)
        facts[f"{side}_seconds"] = time.perf_counter() - clock  # (none when remembered from before)
        bodies[side] = body_surface(body.topology, body.sample)
    fraction = drape_fractions(*(bodies[side].sample(settled[side])[2] for side in ("source", "target")),
                               options.drape_hanging)
    facts["fraction_mean"] = float(fraction.mean())
    shapes = {}
    for side in ("source", "target"):
        cloth = meshes[f"{side}_cloth"]
        sample = cloth.sample
        shape = blend_drape(sample.world, settled[side], fraction, cloth.topology.edges, bodies[side], held)
        moved = np.linalg.norm(shape - sample.world, axis=1)
        facts[f"{side}_moved_mean"], facts[f"{side}_moved_max"] = float(moved.mean()), float(moved.max())
        shapes[side] = MeshSample(to_local(shape, sample.matrix), sample.matrix, shape)
    facts["seconds"] = time.perf_counter() - started
    return Settled(shapes["source"], shapes["target"], facts)


def _mesh_positions(mesh: bpy.types.Mesh) -> np.ndarray:
    buffer = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", buffer)
    return buffer.reshape(-1, 3).astype(np.float64)
