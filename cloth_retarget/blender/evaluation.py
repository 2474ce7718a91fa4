"""Evaluating only what a retarget reads, frame by frame.

``scene.frame_set`` evaluates everything in the user's scene: other characters, other cloth
simulations, and the Collision modifiers that rebuild a BVH tree of each body every frame (on
the demo scene that is 20 ms a frame, against 1.6 ms for the four inputs alone). So when every
simulation among the inputs is baked, the inputs are evaluated in a temporary scene of their own:

- a body with a Collision modifier is evaluated as a copy of the object without it (the copy
  shares its mesh, modifiers before and after, parent and animation: the same evaluated mesh);
- a baked cloth simulation reads its bake whatever its colliders do, so its collision is
  switched off for the time of the run (put back afterwards: a bake is never reset by that).

With an unbaked simulation among the inputs the user's scene itself is stepped through, every
frame in order from the simulation's start, as the solver needs. Nothing of this outlives the
run: the temporary scene and copies are removed, the settings put back, the frame restored.
"""

from __future__ import annotations

import bpy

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


class Evaluation:
    """Use as a context manager: :meth:`go` to a frame, then read :meth:`object` for a role."""

    def __init__(self, scene: bpy.types.Scene, objects: dict[str, bpy.types.Object]):
        self.user_scene = scene
        self._objects = objects
        self._simulation_start = unbaked_simulation_start(list(objects.values()))
        self.lean = self._simulation_start is None
        self._evaluated: dict[str, bpy.types.Object] = dict(objects)
        self._scene: bpy.types.Scene | None = None
        self._copies: list[bpy.types.Object] = []
        self._switched: list[bpy.types.ClothCollisionSettings] = []
        self._last: int | None = None
        self._user_frame = (scene.frame_current, scene.frame_subframe)

    def __enter__(self) -> Evaluation:
        if self.lean:
            try:
                self._make_scene()
            except BaseException:
                self._clean_up()
                raise
        return self

    def __exit__(self, *exc_info) -> None:
        self._clean_up()

    def _make_scene(self) -> None:
        user = self.user_scene
        scene = self._scene = bpy.data.scenes.new(SCENE_NAME)
        scene.frame_start, scene.frame_end = user.frame_start, user.frame_end
        scene.render.fps, scene.render.fps_base = user.render.fps, user.render.fps_base
        scene.render.frame_map_old, scene.render.frame_map_new = user.render.frame_map_old, user.render.frame_map_new
        for role, obj in self._objects.items():
            if any(m.type in SIMULATION_ONLY for m in obj.modifiers):
                copy = obj.copy()
                for modifier in [m for m in copy.modifiers if m.type in SIMULATION_ONLY]:
                    copy.modifiers.remove(modifier)
                self._copies.append(copy)
                obj = copy
            scene.collection.objects.link(obj)
            self._evaluated[role] = obj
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
        if not self.lean:  # the user's scene was stepped through: put it back on its frame
            frame, subframe = self._user_frame
            self.user_scene.frame_set(frame, subframe=subframe)

    def object(self, role: str) -> bpy.types.Object:
        """The object to read for ``role`` at the current frame (maybe a copy: read, never edit)."""
        return self._evaluated[role]

    def go(self, frame: int) -> bpy.types.Depsgraph:
        """Evaluate ``frame``; returns the depsgraph to read the objects from."""
        if self._scene is not None:
            self._scene.frame_set(frame)
            return self._scene.view_layers[0].depsgraph
        scene, start = self.user_scene, self._simulation_start
        if frame > start:
            resume = start if self._last is None or self._last >= frame else self._last + 1
            for previous in range(max(resume, start), frame):
                scene.frame_set(previous)
        scene.frame_set(frame)
        self._last = frame
        return bpy.context.evaluated_depsgraph_get()
