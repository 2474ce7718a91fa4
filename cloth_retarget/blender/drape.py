"""Drape: a cloth settled on its body at the rest pose by Blender's own cloth solver.

:func:`settle` simulates, in a temporary scene of its own, a copy of the cloth (its positions at
the rest frame, its pinned vertices held) for some frames on a still copy of its body (the body
as it is at the rest frame, a collider), and returns where the cloth came to rest. The cloth
settings are the source cloth's cloth modifier's where it has one, else the drape options'
(the panel shows their defaults); a body with a Collision modifier keeps its thickness and
friction. Everything made is removed again (new objects each time: a freed bake would keep
serving its old frames from memory); the user's scene is not touched. A settled shape is kept,
by everything it was made from (Blender's version included), in memory and on disk
(:func:`cache_folder`): a later run, session or process of the machine reads it instead of
simulating again (each of ``--jobs``, a farm's tasks), and gets the same shape bit for bit.

:func:`settle_cell` is the step of reading a run's inputs (inputs.py): both cloths of a cell
settled, source and target alike, as the rest shapes the binding and the retargeter start
from, so that the details carry only the source's motion and the target keeps its own drape
(all of the drape where a cloth rests on its body, a part of it where it hangs: core/drape.py).
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import bpy
import numpy as np

from ..core.drape import blend_drape, drape_fractions
from ..core.mesh import to_local, to_world
from ..core.topology import Topology
from .checks import group_weights
from .jobs import Cell, Job
from .mesh_io import MeshSample, RestMesh, new_mesh
from .proximity import body_surface

SCENE_NAME = ".Cloth Retarget drape"
PIN_GROUP = ".cloth_retarget_pin"
#: Outer thickness (scene units) of a body that has no Collision modifier of its own.
BODY_THICKNESS = 0.001
#: Settled shapes kept for the inputs they were made from (a Bind and a Retarget in a row).
_SETTLED: dict[str, np.ndarray] = {}
_SETTLED_KEPT = 8
#: The environment variable naming the folder of settled shapes kept on disk (:func:`cache_folder`).
CACHE_VARIABLE = "CLOTH_RETARGET_DRAPE_CACHE"
#: Settled shapes kept on disk (about 100 kB each for a 4k-vertex garment).
CACHE_KEPT = 256


@dataclass(frozen=True)
class DrapeSettings:
    """The cloth solver's settings for a drape: the drape options' or a cloth modifier's."""

    frames: int
    quality: int
    mass: float
    stiffness: float  #: tension, compression and shear
    bending: float
    distance: float  #: the cloth's collision distance
    modifier: bpy.types.ClothModifier | None = None  #: copy every setting of this one instead

    def key(self) -> str:
        """What decides the result (for the cache of settled shapes)."""
        if self.modifier is None:
            return repr((self.frames, self.quality, self.mass, self.stiffness, self.bending, self.distance))
        values = [self.frames]
        for settings in (self.modifier.settings, self.modifier.collision_settings):
            values += [(p.identifier, getattr(settings, p.identifier)) for p in _copyable(settings)]
        return repr(values)


def cloth_modifier(obj: bpy.types.Object) -> bpy.types.ClothModifier | None:
    for modifier in obj.modifiers:
        if modifier.type == "CLOTH":
            return modifier
    return None


def collision_of(body: bpy.types.Object) -> bpy.types.CollisionSettings | None:
    """``body``'s collision settings, where a Collision modifier makes them count."""
    return body.collision if any(modifier.type == "COLLISION" for modifier in body.modifiers) else None


def settings_for(cloth: bpy.types.Object, options) -> DrapeSettings:
    """The drape's settings: ``cloth``'s cloth modifier's if it has one, else ``options``'
    (core.options.RetargetOptions' drape fields)."""
    return DrapeSettings(options.drape_frames, options.drape_quality, options.drape_mass, options.drape_stiffness,
                         options.drape_bending, options.drape_distance, cloth_modifier(cloth))


def settle(scene: bpy.types.Scene, positions: np.ndarray, topology: Topology, body: np.ndarray,
           body_topology: Topology, settings: DrapeSettings, pin_weights: np.ndarray | None = None,
           body_collision: bpy.types.CollisionSettings | None = None, natural: np.ndarray | None = None
           ) -> np.ndarray:
    """Where a cloth at ``positions`` (N, 3, world space) with ``topology`` comes to rest on a
    still body at ``body`` (M, 3, world) after ``settings.frames`` frames of Blender's cloth
    solver; vertices with ``pin_weights`` (N,) are pinned as a cloth's pin group pins them.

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
        settled = _simulate(scene, positions, topology, body, body_topology, settings, pin_weights, body_collision,
                            natural)
        _store(key, settled)
    if len(_SETTLED) >= _SETTLED_KEPT:
        _SETTLED.pop(next(iter(_SETTLED)))
    _SETTLED[key] = settled.copy()
    return settled


def _simulate(scene: bpy.types.Scene, positions: np.ndarray, topology: Topology, body: np.ndarray,
              body_topology: Topology, settings: DrapeSettings, pin_weights: np.ndarray | None,
              body_collision: bpy.types.CollisionSettings | None, natural: np.ndarray | None) -> np.ndarray:
    """The drape itself (see :func:`settle`), in a temporary scene removed again."""
    drape_scene = bpy.data.scenes.new(SCENE_NAME)
    made: list[bpy.types.ID] = []
    try:
        drape_scene.frame_start, drape_scene.frame_end = 1, settings.frames + 1
        drape_scene.render.fps, drape_scene.render.fps_base = scene.render.fps, scene.render.fps_base
        drape_scene.gravity = scene.gravity
        drape_scene.use_gravity = scene.use_gravity
        drape_scene.unit_settings.scale_length = scene.unit_settings.scale_length
        collider = _object(drape_scene, made, "body", body, body_topology)
        collider.modifiers.new("Collision", "COLLISION")
        _copy_collision(body_collision, collider.collision)
        cloth = _object(drape_scene, made, "cloth", positions, topology)
        modifier = cloth.modifiers.new("Cloth", "CLOTH")
        _configure(modifier, settings, cloth, pin_weights)
        if natural is not None and not np.array_equal(natural, positions):
            cloth.shape_key_add(name="Basis")  # the start: the positions given
            rest = cloth.shape_key_add(name="Natural", from_mix=False)
            rest.data.foreach_set("co", natural.astype(np.float32).ravel())
            modifier.settings.rest_shape_key = rest  # the springs' lengths
        for frame in range(1, settings.frames + 2):  # the solver steps frame after frame from its start
            drape_scene.frame_set(frame)
        evaluated = cloth.evaluated_get(drape_scene.view_layers[0].depsgraph)
        buffer = np.empty(len(positions) * 3, dtype=np.float32)
        evaluated.data.attributes["position"].data.foreach_get("vector", buffer)
        settled = buffer.reshape(-1, 3).astype(np.float64)  # the objects stand at the origin: world space
    finally:
        for datablock in made:
            if isinstance(datablock, bpy.types.Object):
                bpy.data.objects.remove(datablock)
        for datablock in made:
            if isinstance(datablock, bpy.types.Mesh):
                bpy.data.meshes.remove(datablock)
        bpy.data.scenes.remove(drape_scene)
    return settled


def cache_folder() -> Path | None:
    """Where settled shapes are kept between sessions and processes (each of ``--jobs``, a
    farm's tasks): ``$CLOTH_RETARGET_DRAPE_CACHE`` if set (empty: nowhere), else the
    extension's user folder, else ``~/.cache/cloth_retarget/drape`` (run from a checkout)."""
    override = os.environ.get(CACHE_VARIABLE)
    if override is not None:
        return Path(override) if override else None
    try:
        return Path(bpy.utils.extension_path_user(".".join(__package__.split(".")[:3]), path="drape", create=True))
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
    cannot be written only means the next run drapes again."""
    folder = cache_folder()
    if folder is None:
        return
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, suffix=".npy.part", delete=False) as file:
            np.save(file, settled, allow_pickle=False)
        os.replace(file.name, folder / f"{key}.npy")
        kept = sorted(folder.glob("*.npy"), key=lambda path: path.stat().st_mtime, reverse=True)
        for old in kept[CACHE_KEPT:]:
            old.unlink(missing_ok=True)
    except OSError:
        pass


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
            digest.update(repr([getattr(part, p.identifier) for p in _copyable(part)]).encode())
        elif part is None:
            digest.update(b"none")
        elif isinstance(part, bpy.types.Scene):
            digest.update(repr((tuple(part.gravity), part.use_gravity, part.render.fps, part.render.fps_base,
                                part.unit_settings.scale_length)).encode())
        else:
            digest.update(repr(part).encode())
    return digest.hexdigest()


def _object(scene: bpy.types.Scene, made: list, name: str, positions: np.ndarray, topology: Topology
            ) -> bpy.types.Object:
    """A mesh object of ``topology`` at ``positions`` (world space), linked into ``scene``."""
    mesh = new_mesh(f"{SCENE_NAME} {name}", topology, positions)
    made.append(mesh)
    obj = bpy.data.objects.new(f"{SCENE_NAME} {name}", mesh)
    made.insert(0, obj)  # objects go before their meshes
    scene.collection.objects.link(obj)
    return obj


def _mesh_positions(mesh: bpy.types.Mesh) -> np.ndarray:
    buffer = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", buffer)
    return buffer.reshape(-1, 3).astype(np.float64)


def _copyable(settings: bpy.types.bpy_struct) -> list:
    """The settings' plain properties (numbers, flags, choices) that can be set."""
    return [p for p in settings.bl_rna.properties
            if not p.is_readonly and p.type in {"BOOLEAN", "INT", "FLOAT", "ENUM"} and p.identifier != "rna_type"
            and not getattr(p, "is_array", False)]


def _copy(source: bpy.types.bpy_struct, target: bpy.types.bpy_struct) -> None:
    for prop in _copyable(source):
        setattr(target, prop.identifier, getattr(source, prop.identifier))


def _copy_collision(source: bpy.types.CollisionSettings | None, target: bpy.types.CollisionSettings) -> None:
    if source is not None:
        _copy(source, target)
    else:
        target.thickness_outer = BODY_THICKNESS


def _configure(modifier: bpy.types.ClothModifier, settings: DrapeSettings, cloth: bpy.types.Object,
               pin_weights: np.ndarray | None) -> None:
    cloth_settings, collision = modifier.settings, modifier.collision_settings
    if settings.modifier is not None:
        _copy(settings.modifier.settings, cloth_settings)
        _copy(settings.modifier.collision_settings, collision)
        cloth_settings.effector_weights.gravity = settings.modifier.settings.effector_weights.gravity
    else:
        cloth_settings.quality = settings.quality
        cloth_settings.mass = settings.mass
        cloth_settings.tension_stiffness = cloth_settings.compression_stiffness = settings.stiffness
        cloth_settings.shear_stiffness = settings.stiffness
        cloth_settings.bending_stiffness = settings.bending
        collision.distance_min = settings.distance
    collision.use_collision = True
    collision.collection = None  # every collider of the drape's scene: the body
    if pin_weights is not None and np.any(pin_weights > 0):
        group = cloth.vertex_groups.new(name=PIN_GROUP)
        for weight in np.unique(pin_weights[pin_weights > 0]):  # one call per distinct weight
            group.add(np.flatnonzero(pin_weights == weight).tolist(), float(weight), "REPLACE")
        cloth_settings.vertex_group_mass = PIN_GROUP
    else:
        cloth_settings.vertex_group_mass = ""
    modifier.point_cache.frame_start = 1
    modifier.point_cache.frame_end = settings.frames + 1


@dataclass(frozen=True)
class Settled:
    """What the drape made of a cell's cloths: their settled rest shapes (None: not draped),
    what it did (for the report) and its warnings."""

    source: MeshSample | None
    target: MeshSample | None
    facts: dict
    warnings: tuple[str, ...] = ()


NOT_DRAPED = Settled(None, None, {})


def settle_cell(job: Job, cell: Cell, meshes: dict[str, RestMesh]) -> Settled:
    """Settle both cloths of ``cell`` (its ``meshes`` by role, read at the rest frame) on their
    bodies, and take as much of each drape as core/drape.py says (all of it where the cloth rests
    on the body, the drape options' fraction where it hangs): the shapes the binding and the
    retarget start from. Its facts: seconds, and how far the cloths moved (mean, max).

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
            f"not draped: nothing holds source cloth '{source_cloth.name}' on its body (no pin group on its cloth "
            "modifier or in the settings)",))
    facts = {"frames": settings.frames, "settings": "source cloth's" if settings.modifier is not None else "options",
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
        settled[side] = settle(job.scene, cloth.sample.world, cloth.topology, body.sample.world, body.topology, settings,
                               pin_weights, collision_of(objects[f"{side}_body"]), natural)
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
