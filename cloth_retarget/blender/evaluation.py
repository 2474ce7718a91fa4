"""Evaluating only what a retarget reads, frame by frame, and putting everything back after.

``scene.frame_set`` evaluates everything in the user's scene: other characters, other cloth
simulations, and the Collision modifiers that rebuild a BVH tree of each body every frame (on
the demo scene that is 20 ms a frame, against 1.6 ms for the four inputs alone). So when every
simulation among the inputs is baked, the inputs are evaluated in a temporary scene of their own:

- a body with a Collision modifier is evaluated as a copy of the object without it (the copy
  shares its mesh, modifiers before and after, parent and animation: the same evaluated mesh);
  an object with a simulation of its own (a cloth that others collide with) is evaluated itself,
  Collision modifier and all: a copy would not read its bake, but simulate again;
- a baked cloth simulation reads its bake whatever its colliders do, so its collision is
  switched off for the time of the run (put back afterwards: a bake is never reset by that).

With an unbaked simulation among the inputs the user's scene itself is stepped through, every
frame in order from the simulation's start, as the solver needs.

The cloths are read as simulated (modifier_stack.py): our own Mesh Cache modifier on a target
cloth, and the modifiers after a cloth's motion that change its topology, are switched off in
viewports for the time of the run: a cloth is read as the user made or simulated it, not as the
last retarget played it, nor as its render smoothing makes it.

Nothing of this outlives the run: the temporary scene and copies are removed, the settings put
back, the frame restored. :meth:`Evaluation.suspend` does the same in the middle of a run (while
the user saves the .blend, say) and :meth:`Evaluation.resume` sets it up again.
"""

from __future__ import annotations

from typing import Iterable

import bpy

from . import mesh_cache, modifier_stack, session

SIMULATIONS = {"CLOTH", "SOFT_BODY"}
#: Modifiers that only feed simulations (no effect on the evaluated mesh).
SIMULATION_ONLY = {"COLLISION"}
SCENE_NAME = ".Cloth Retarget evaluation"


def unbaked_simulation_start(objects: list[bpy.types.Object]) -> int | None:
    """First frame of the earliest unbaked simulation among ``objects`` (None: all baked)."""
    starts = [
        modifier.point_cache.frame_start
        for obj in objects for modifier in obj.modifiers
        if modifier.type in SIMULATIONS and modifier.show_viewport and not modifier.point_cache.is_baked
    ]
    return min(starts) if starts else None


class Evaluation(session.Participant):
    """Use as a context manager: :meth:`go` to a frame, then read :meth:`object` of an input.

    ``objects`` the inputs, each once; ``cloths`` those of them read as simulated (see the
    module's notes): :attr:`left_out` names, by object name, their modifiers left out of what
    is read.
    """

    def __init__(self, scene: bpy.types.Scene, objects: Iterable[bpy.types.Object],
                 cloths: Iterable[bpy.types.Object] = ()):
        self.user_scene = scene
        self._objects = list(dict.fromkeys(objects))
        self._cloths = tuple(cloths)
        self.left_out: dict[str, list[str]] = {}
        self._simulation_start = unbaked_simulation_start(self._objects)
        self.lean = self._simulation_start is None
        self._evaluated: dict[str, bpy.types.Object] = {obj.name: obj for obj in self._objects}
        self._scene: bpy.types.Scene | None = None
        self._copies: list[bpy.types.Object] = []
        self._switched: list[bpy.types.ClothCollisionSettings] = []
        self._unmuted: list[bpy.types.Modifier] = []
        self._last: int | None = None
        self._current: tuple[int, bpy.types.Depsgraph] | None = None  # the frame evaluated last
        self._user_frame = (scene.frame_current, scene.frame_subframe)
        self.suspended = False

    def __enter__(self) -> Evaluation:
        try:
            self._set_up()
        except BaseException:
            self._clean_up()
            raise
        return self

    def __exit__(self, *exc_info) -> None:
        self._clean_up()
        if not self.lean:  # the user's scene was stepped through: put it back on its frame
            frame, subframe = self._user_frame
            self.user_scene.frame_set(frame, subframe=subframe)

    def suspend(self) -> None:
        """Put the user's data back as the user had it, in the middle of a run. (Stepping an
        unbaked simulation through the user's scene keeps its frame: going back would reset
        the simulation.)"""
        if not self.suspended:
            self._clean_up()
            self.suspended = True

    def resume(self) -> None:
        """Set the run's evaluation up again after :meth:`suspend`."""
        if self.suspended:
            self.suspended = False
            self._set_up()

    def _set_up(self) -> None:
        for obj in self._cloths:
            own = mesh_cache.find_modifier(obj)
            left_out = modifier_stack.left_out(obj, ignore=own)
            self.left_out[obj.name] = [modifier.name for modifier in left_out]
            for modifier in (own, *left_out):
                if modifier is not None and modifier.show_viewport:
                    modifier.show_viewport = False
                    self._unmuted.append(modifier)
        if self.lean:
            self._make_scene()

    def _make_scene(self) -> None:
        user = self.user_scene
        scene = self._scene = bpy.data.scenes.new(SCENE_NAME)
        scene.frame_start, scene.frame_end = user.frame_start, user.frame_end
        scene.render.fps, scene.render.fps_base = user.render.fps, user.render.fps_base
        scene.render.frame_map_old, scene.render.frame_map_new = (user.render.frame_map_old,
                                                                  user.render.frame_map_new)
        for user in self._objects:
            obj = user
            if any(m.type in SIMULATION_ONLY for m in obj.modifiers) and not any(
                    m.type in SIMULATIONS for m in obj.modifiers):
                copy = obj.copy()
                for modifier in [m for m in copy.modifiers if m.type in SIMULATION_ONLY]:
                    copy.modifiers.remove(modifier)
                self._copies.append(copy)
                obj = copy
            scene.collection.objects.link(obj)
            self._evaluated[user.name] = obj
            for modifier in obj.modifiers:
                if modifier.type == "CLOTH" and modifier.collision_settings.use_collision:
                    modifier.collision_settings.use_collision = False
                    self._switched.append(modifier.collision_settings)

    def _clean_up(self) -> None:
        for settings in self._switched:
            settings.use_collision = True
        self._switched.clear()
        for copy in self._copies:
            bpy.data.objects.remove(copy)
        self._copies.clear()
        if self._scene is not None:
            bpy.data.scenes.remove(self._scene)
            self._scene = None
        self._evaluated = {obj.name: obj for obj in self._objects}
        self._current = None
        for modifier in self._unmuted:
            modifier.show_viewport = True
        self._unmuted.clear()

    def object(self, user: bpy.types.Object) -> bpy.types.Object:
        """The object to read for the input ``user`` at the current frame (maybe a copy: read,
        never edit)."""
        return self._evaluated[user.name]

    def go(self, frame: int) -> bpy.types.Depsgraph:
        """Evaluate ``frame``; returns the depsgraph to read the objects from."""
        self.resume()
        if self._current is not None and self._current[0] == frame:
            return self._current[1]
        if self._scene is not None:
            self._scene.frame_set(frame)
            depsgraph = self._scene.view_layers[0].depsgraph
        else:
            scene, start = self.user_scene, self._simulation_start
            if frame > start:
                resume = start if self._last is None or self._last >= frame else self._last + 1
                for previous in range(max(resume, start), frame):
                    scene.frame_set(previous)
            scene.frame_set(frame)
            self._last = frame
            depsgraph = bpy.context.evaluated_depsgraph_get()
        self._current = (frame, depsgraph)
        return depsgraph
