"""Bakes a per-frame motion as a shape-key cache: one shape key per frame, keyframed to play.

The cache lives on an object of its own (linked in the "Cloth Retarget" collection), so the
user's meshes are untouched; re-baking replaces the previous cache of the same role and cloth.
"""

from __future__ import annotations

import bpy
import numpy as np

COLLECTION_NAME = "Cloth Retarget"
ROLE_KEY = "cloth_retarget_role"
CLOTH_KEY = "cloth_retarget_cloth"


def cache_objects(cloth: bpy.types.Object | None = None) -> list[bpy.types.Object]:
    """Every shape-key cache object made by us (for ``cloth``, if given)."""
    return [
        obj for obj in bpy.data.objects
        if obj.get(ROLE_KEY) and (cloth is None or obj.get(CLOTH_KEY) == cloth)
    ]


def remove_object(obj: bpy.types.Object) -> None:
    mesh = obj.data
    key = mesh.shape_keys if mesh is not None else None
    action = key.animation_data.action if key is not None and key.animation_data else None
    bpy.data.objects.remove(obj)
    if mesh is not None and mesh.users == 0:
        bpy.data.meshes.remove(mesh)
    if action is not None and action.users == 0:
        bpy.data.actions.remove(action)


def _collection(scene: bpy.types.Scene) -> bpy.types.Collection:
    collection = bpy.data.collections.get(COLLECTION_NAME)
    if collection is None:
        collection = bpy.data.collections.new(COLLECTION_NAME)
    if collection.name not in scene.collection.children:
        scene.collection.children.link(collection)
    return collection


def _fcurves(key: bpy.types.Key, name: str):
    """The F-curve collection of a new action on ``key``: channelbags where they exist (4.4+)."""
    animation = key.animation_data_create()
    action = bpy.data.actions.new(name)
    animation.action = action
    if hasattr(action, "slots") and hasattr(animation, "action_slot"):
        from bpy_extras import anim_utils

        slot = animation.action_slot or action.slots.new(id_type="KEY", name=name)
        animation.action_slot = slot
        return anim_utils.action_ensure_channelbag_for_slot(action, slot).fcurves
    return action.fcurves


class ShapeKeyCache:
    """Build a cache object frame by frame; :meth:`finish` links it into the scene."""

    def __init__(self, scene: bpy.types.Scene, name: str, role: str, cloth: bpy.types.Object,
                 template: bpy.types.Mesh, rest_positions: np.ndarray):
        """``template``, a new mesh this cache takes over, gives topology, UVs and materials;
        ``rest_positions`` (N, 3) in world space (the cache object has no transform)."""
        self._scene, self._name, self._role, self._cloth = scene, name, role, cloth
        mesh = template
        if mesh.shape_keys is not None:
            raise ValueError("template mesh must not have shape keys")
        mesh.attributes["position"].data.foreach_set("vector", _floats(rest_positions))
        mesh.update()
        self.object = bpy.data.objects.new(name, mesh)
        self.object.shape_key_add(name="Rest", from_mix=False)
        self.frames: list[int] = []
        self.finished = False

    def add_frame(self, frame: int, positions: np.ndarray) -> None:
        key_block = self.object.shape_key_add(name=f"frame {frame}", from_mix=False)
        key_block.data.foreach_set("co", _floats(positions))
        self.frames.append(frame)

    def finish(self) -> bpy.types.Object:
        """Keyframe every shape key to play at its frame, link the object, replace the old cache."""
        key = self.object.data.shape_keys
        fcurves = _fcurves(key, f"{self._name} frames")
        first, last = self.frames[0], self.frames[-1]
        for frame in self.frames:
            points = [(frame - 1, 0.0)] if frame > first else []
            points.append((frame, 1.0))
            if frame < last:
                points.append((frame + 1, 0.0))
            curve = fcurves.new(data_path=f'key_blocks["frame {frame}"].value')
            curve.keyframe_points.add(len(points))
            curve.keyframe_points.foreach_set("co", [c for point in points for c in point])
            for keyframe in curve.keyframe_points:
                keyframe.interpolation = "LINEAR"
            curve.update()
        for old in cache_objects(self._cloth):
            if old.get(ROLE_KEY) == self._role:
                remove_object(old)
        self.object[ROLE_KEY] = self._role
        self.object[CLOTH_KEY] = self._cloth
        _collection(self._scene).objects.link(self.object)
        self.object.name = self._name
        self.object.data.name = self._name
        self.finished = True
        return self.object

    def discard_unless_finished(self) -> None:
        """Drop a cache that was not finished (cancelled or failed): no half result is left."""
        if not self.finished:
            remove_object(self.object)


def _floats(positions: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(positions, dtype=np.float32).ravel()
