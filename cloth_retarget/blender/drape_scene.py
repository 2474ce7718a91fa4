"""The drape's solver: one cloth settled on a still body by Blender's cloth solver, in a temporary
scene of its own, a frame at a time.

:class:`DrapeScene` makes that scene (a copy of the cloth at the positions given, its pinned
vertices held as a cloth's pin group holds them, and a still copy of its body, a collider), steps
the solver one frame per :meth:`~DrapeScene.step` and reads where the cloth came to rest. The
cloth settings are the source cloth's cloth modifier's where it has one, else the drape options'
(:class:`DrapeSettings`); a body with a Collision modifier keeps its thickness and friction.

It is a session participant while it is there: a save in the middle takes all of it out of the
user's data (the file holds the user's scene as it was), and the next step makes it anew and
steps the solver from its start again (new objects: a freed cache would keep serving its old
frames from memory; the solver gives the same frames again). Leaving it removes everything it
made, whatever happened; the user's scene is not touched. What an undo step taken, or a file
autosaved, in the middle of a drape brings back of it is swept after the undo or the load
(:func:`sweep`).
"""

from __future__ import annotations

from dataclasses import dataclass

import bpy
import numpy as np

from ..core.topology import Topology
from . import session
from .mesh_io import new_mesh

SCENE_NAME = ".Cloth Retarget drape"
PIN_GROUP = ".cloth_retarget_pin"
#: Outer thickness (scene units) of a body that has no Collision modifier of its own.
BODY_THICKNESS = 0.001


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
            values += [(p.identifier, getattr(settings, p.identifier)) for p in copyable(settings)]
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
    return DrapeSettings(options.drape_frames, options.drape_quality, options.drape_mass,
                         options.drape_stiffness,
                         options.drape_bending, options.drape_distance, cloth_modifier(cloth))


def copyable(settings: bpy.types.bpy_struct) -> list:
    """The settings' plain properties (numbers, flags, choices) that can be set."""
    return [p for p in settings.bl_rna.properties
            if not p.is_readonly and p.type in {"BOOLEAN", "INT", "FLOAT", "ENUM"}
            and p.identifier != "rna_type"
            and not getattr(p, "is_array", False)]


class DrapeScene(session.Participant):
    """Use as a context manager: :meth:`step` until :meth:`done`, then :meth:`settled`.

    A cloth at ``positions`` (N, 3, world space) with ``topology`` on a still body at ``body``
    (M, 3, world) with ``body_topology``, for ``settings.frames`` frames; ``pin_weights`` (N,)
    pin vertices as a pin group does; the cloth's springs are as long as its edges in ``natural``
    (N, 3) where given (its mesh as made), else as in ``positions`` (see drape.settle)."""

    def __init__(self, scene: bpy.types.Scene, positions: np.ndarray, topology: Topology, body: np.ndarray,
                 body_topology: Topology, settings: DrapeSettings, pin_weights: np.ndarray | None = None,
                 body_collision: bpy.types.CollisionSettings | None = None,
                 natural: np.ndarray | None = None):
        self.user_scene, self.settings = scene, settings
        self._cloth_shape = (positions, topology, pin_weights, natural)
        self._body_shape = (body, body_topology, body_collision)
        self.frame = 0  #: the frames the solver stepped since its start
        self._scene: bpy.types.Scene | None = None
        self._cloth: bpy.types.Object | None = None
        self._made: list[bpy.types.ID] = []

    def __enter__(self) -> DrapeScene:
        session.track(self)
        try:
            self._make()
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc_info) -> None:
        self._remove()
        session.untrack(self)

    def suspend(self) -> None:
        """Before a save: none of it in the user's data (the next step makes it anew)."""
        self._remove()

    def done(self) -> bool:
        """Whether the solver has stepped every frame (False again after a save took it away)."""
        return self._scene is not None and self.frame == self.settings.frames

    def step(self) -> int:
        """Step the solver one frame, from its start again after a save; the frames stepped."""
        if self._scene is None:
            self._make()
        self.frame += 1
        self._scene.frame_set(self.frame + 1)  # the solver steps frame after frame from its start
        return self.frame

    def settled(self) -> np.ndarray:
        """Where the cloth is now (N, 3, world space)."""
        evaluated = self._cloth.evaluated_get(self._scene.view_layers[0].depsgraph)
        buffer = np.empty(len(self._cloth.data.vertices) * 3, dtype=np.float32)
        evaluated.data.attributes["position"].data.foreach_get("vector", buffer)
        return buffer.reshape(-1, 3).astype(np.float64)  # the objects stand at the origin: world space

    def _make(self) -> None:
        (positions, topology, pin_weights, natural), (body, body_topology, body_collision) = (
            self._cloth_shape, self._body_shape)
        user, settings = self.user_scene, self.settings
        scene = self._scene = bpy.data.scenes.new(SCENE_NAME)
        scene.frame_start, scene.frame_end = 1, settings.frames + 1
        scene.render.fps, scene.render.fps_base = user.render.fps, user.render.fps_base
        scene.gravity = user.gravity
        scene.use_gravity = user.use_gravity
        scene.unit_settings.scale_length = user.unit_settings.scale_length
        collider = self._object("body", body, body_topology)
        collider.modifiers.new("Collision", "COLLISION")
        _copy_collision(body_collision, collider.collision)
        cloth = self._cloth = self._object("cloth", positions, topology)
        modifier = cloth.modifiers.new("Cloth", "CLOTH")
        _configure(modifier, settings, cloth, pin_weights)
        if natural is not None and not np.array_equal(natural, positions):
            cloth.shape_key_add(name="Basis")  # the start: the positions given
            rest = cloth.shape_key_add(name="Natural", from_mix=False)
            rest.data.foreach_set("co", natural.astype(np.float32).ravel())
            modifier.settings.rest_shape_key = rest  # the springs' lengths
        scene.frame_set(1)  # the solver's start
        self.frame = 0

    def _object(self, name: str, positions: np.ndarray, topology: Topology) -> bpy.types.Object:
        """A mesh object of ``topology`` at ``positions`` (world space), linked into the scene."""
        mesh = new_mesh(f"{SCENE_NAME} {name}", topology, positions)
        self._made.append(mesh)
        obj = bpy.data.objects.new(f"{SCENE_NAME} {name}", mesh)
        self._made.insert(0, obj)  # objects go before their meshes
        self._scene.collection.objects.link(obj)
        return obj

    def _remove(self) -> None:
        for datablock in self._made:
            if isinstance(datablock, bpy.types.Object):
                bpy.data.objects.remove(datablock)
        for datablock in self._made:
            if isinstance(datablock, bpy.types.Mesh):
                bpy.data.meshes.remove(datablock)
        self._made.clear()
        self._cloth = None
        if self._scene is not None:
            bpy.data.scenes.remove(self._scene)
            self._scene = None


def sweep(_why: str = "") -> list[str]:
    """Remove what a drape left in the data (an undo step or an autosave taken in the middle of
    one holds its scene: none goes on after an undo or a load, session.AFTER_RESTORE); the names
    removed."""
    removed = []
    for collection in (bpy.data.scenes, bpy.data.objects, bpy.data.meshes):  # the scene before what it holds
        for block in [block for block in collection if block.name.startswith(SCENE_NAME)]:
            removed.append(block.name)
            collection.remove(block)
    return removed


def _copy(source: bpy.types.bpy_struct, target: bpy.types.bpy_struct) -> None:
    for prop in copyable(source):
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
