"""Bakes a per-frame motion as a shape-key cache: one shape key per frame, played in order.

The cache lives on an object of its own (linked in the "Cloth Retarget" collection), so the
user's meshes are untouched; re-baking replaces the previous cache of the same role and cloth.

The keys are *absolute* (``Key.use_relative = False``): Blender shows the key at the key's
evaluation time, interpolating between the two keys around it, so one F-curve on ``eval_time``
plays them all, about as fast as a Mesh Cache of the same frames (``bench/shape_key_playback.py``).
Relative keys with one F-curve each (0 -> 1 -> 0 around their frame) were 40-300 times slower at
1000 frames: every F-curve looks its ``key_blocks["frame N"]`` up by name, every frame. What is
left grows with the number of keys (the depsgraph has a node per key block, all run again when the
key animates: about twice a Mesh Cache's time at 2000 frames). Each frame is still a shape key of
its own, to inspect alone (pinned) or edit.

Nothing exists in ``bpy.data`` before :meth:`ShapeKeyCache.finish`: a bake is modal in the GUI
and the user may save mid-run, so the frames wait in an unnamed temporary file and the mesh is
kept as arrays.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass

import bpy
import numpy as np

COLLECTION_NAME = "Cloth Retarget"
ROLE_KEY = "cloth_retarget_role"
CLOTH_KEY = "cloth_retarget_cloth"

# What foreach_get/set reads of each attribute data type: (property, dtype, values per element).
# STRING attributes have no bulk access and are not copied.
_ATTRIBUTE_VALUES: dict[str, tuple[str, type, int]] = {
    "FLOAT": ("value", np.float32, 1),
    "FLOAT2": ("vector", np.float32, 2),
    "FLOAT_VECTOR": ("vector", np.float32, 3),
    "FLOAT_COLOR": ("color", np.float32, 4),
    "BYTE_COLOR": ("color", np.float32, 4),
    "QUATERNION": ("value", np.float32, 4),
    "FLOAT4X4": ("value", np.float32, 16),
    "INT": ("value", np.int32, 1),
    "INT8": ("value", np.int32, 1),
    "INT16_2D": ("value", np.int32, 2),
    "INT32_2D": ("value", np.int32, 2),
    "BOOLEAN": ("value", bool, 1),
}
_LINEAR = bpy.types.Keyframe.bl_rna.properties["interpolation"].enum_items["LINEAR"].value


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


def _get(collection, prop: str, dtype: type, count: int) -> np.ndarray:
    values = np.empty(count, dtype=dtype)
    collection.foreach_get(prop, values)
    return values


@dataclass(frozen=True)
class _MeshCopy:
    """A mesh's connectivity, attributes (UV maps, material indices, shading...) and material
    names, as arrays outside ``bpy.data``; :meth:`new_mesh` makes a mesh of them."""

    num_vertices: int
    edges: np.ndarray
    loop_starts: np.ndarray
    corner_vertices: np.ndarray
    corner_edges: np.ndarray
    attributes: tuple[tuple[str, str, str, np.ndarray], ...]  # name, domain, data type, values
    materials: tuple[str | None, ...]
    active_uv: str | None
    render_uv: str | None

    @classmethod
    def read(cls, mesh: bpy.types.Mesh) -> _MeshCopy:
        attributes = []
        for attribute in mesh.attributes:
            if attribute.is_internal or attribute.is_required or attribute.data_type not in _ATTRIBUTE_VALUES:
                continue  # position is the cache's; edges and corners are read below
            prop, dtype, width = _ATTRIBUTE_VALUES[attribute.data_type]
            values = _get(attribute.data, prop, dtype, len(attribute.data) * width)
            attributes.append((attribute.name, attribute.domain, attribute.data_type, values))
        render_uv = next((uv.name for uv in mesh.uv_layers if uv.active_render), None)
        return cls(
            num_vertices=len(mesh.vertices),
            edges=_get(mesh.edges, "vertices", np.int32, 2 * len(mesh.edges)),
            loop_starts=_get(mesh.polygons, "loop_start", np.int32, len(mesh.polygons)),
            corner_vertices=_get(mesh.loops, "vertex_index", np.int32, len(mesh.loops)),
            corner_edges=_get(mesh.loops, "edge_index", np.int32, len(mesh.loops)),
            attributes=tuple(attributes),
            # names, not the materials: a user may delete one while a bake runs
            materials=tuple(material.name if material else None for material in mesh.materials),
            active_uv=mesh.uv_layers.active.name if mesh.uv_layers.active else None,
            render_uv=render_uv,
        )

    def new_mesh(self, name: str, positions: np.ndarray) -> bpy.types.Mesh:
        """A new mesh in ``bpy.data`` with these vertex ``positions`` (flat float32)."""
        mesh = bpy.data.meshes.new(name)
        try:
            mesh.vertices.add(self.num_vertices)
            mesh.edges.add(len(self.edges) // 2)
            mesh.loops.add(len(self.corner_vertices))
            mesh.polygons.add(len(self.loop_starts))
            mesh.vertices.foreach_set("co", positions)
            mesh.edges.foreach_set("vertices", self.edges)
            mesh.loops.foreach_set("vertex_index", self.corner_vertices)
            mesh.loops.foreach_set("edge_index", self.corner_edges)
            mesh.polygons.foreach_set("loop_start", self.loop_starts)
            for attribute_name, domain, data_type, values in self.attributes:
                attribute = mesh.attributes.new(attribute_name, data_type, domain)
                attribute.data.foreach_set(_ATTRIBUTE_VALUES[data_type][0], values)
            for material in self.materials:
                mesh.materials.append(bpy.data.materials.get(material) if material else None)
            if self.active_uv is not None:
                mesh.uv_layers.active = mesh.uv_layers[self.active_uv]
            if self.render_uv is not None:
                mesh.uv_layers[self.render_uv].active_render = True
            mesh.update()
        except BaseException:
            bpy.data.meshes.remove(mesh)
            raise
        return mesh


class ShapeKeyCache:
    """Collect a cache frame by frame; :meth:`finish` makes the object and links it into the scene."""

    def __init__(self, scene: bpy.types.Scene, name: str, role: str, cloth: bpy.types.Object,
                 template: bpy.types.Mesh, rest_positions: np.ndarray):
        """``template`` gives topology, UVs and materials: any mesh (an evaluated one too), read
        here and left to its owner; ``rest_positions`` (N, 3) in world space (the cache object
        has no transform)."""
        self._scene, self._name, self._role, self._cloth = scene, name, role, cloth
        self._mesh = _MeshCopy.read(template)
        self._rest = _floats(rest_positions, self._mesh.num_vertices)
        # Unnamed where the system allows (Linux): gone with the process, even after a crash.
        self._frames_file = tempfile.TemporaryFile(prefix="cloth_retarget_", suffix=".frames")
        self.frames: list[int] = []
        self.finished = False

    def add_frame(self, frame: int, positions: np.ndarray) -> None:
        """``positions`` (N, 3) in world space; frames in increasing order."""
        if self.frames and frame <= self.frames[-1]:
            raise ValueError(f"frame {frame} after frame {self.frames[-1]}")
        self._frames_file.write(_floats(positions, self._mesh.num_vertices))
        self.frames.append(frame)

    def finish(self) -> bpy.types.Object:
        """Make the cache object, link it, replace the old cache of the same role and cloth."""
        if not self.frames:
            raise ValueError("a shape-key cache needs at least one frame")
        try:
            obj = self._build()
        finally:
            self._frames_file.close()
        for old in cache_objects(self._cloth):
            if old.get(ROLE_KEY) == self._role:
                remove_object(old)
        obj[ROLE_KEY] = self._role
        obj[CLOTH_KEY] = self._cloth
        _collection(self._scene).objects.link(obj)
        obj.name = self._name
        obj.data.name = self._name
        self.finished = True
        return obj

    def discard_unless_finished(self) -> None:
        """Drop a cache that was not finished (cancelled or failed): nothing of it is left."""
        self._frames_file.close()

    def _build(self) -> bpy.types.Object:
        """The object with its keys and their F-curve, all at once; removed again on failure."""
        obj = bpy.data.objects.new(self._name, self._mesh.new_mesh(self._name, self._rest))
        try:
            # Added while the key is still relative, Blender spaces the keys 10 eval-time units
            # apart in this order (added to an absolute key, a key goes at the current eval time).
            obj.shape_key_add(name="Rest", from_mix=False)
            positions = np.empty_like(self._rest)
            self._frames_file.seek(0)
            for frame in self.frames:
                self._frames_file.readinto(positions)
                # points, not data: the same coordinates, set in one copy (data goes point by point)
                obj.shape_key_add(name=f"frame {frame}", from_mix=False).points.foreach_set("co", positions)
            key = obj.data.shape_keys
            key.use_relative = False
            for block in key.key_blocks:
                block.interpolation = "KEY_LINEAR"  # the default; a B-spline would blur every frame
            self._keyframe_eval_time(key)
        except BaseException:
            remove_object(obj)
            raise
        return obj

    def _keyframe_eval_time(self, key: bpy.types.Key) -> None:
        """Scene frame N -> the evaluation time of key "frame N", linear in between; before the
        first and after the last frame the F-curve holds (constant extrapolation)."""
        times = _get(key.key_blocks, "frame", np.float32, len(key.key_blocks))[1:]  # Rest not played
        curve = _fcurves(key, f"{self._name} frames").new(data_path="eval_time")
        curve.keyframe_points.add(len(self.frames))
        curve.keyframe_points.foreach_set(
            "co", np.column_stack([self.frames, times]).astype(np.float32).ravel())
        curve.keyframe_points.foreach_set(
            "interpolation", np.full(len(self.frames), _LINEAR, dtype=np.int32))
        curve.update()


def _floats(positions: np.ndarray, count: int) -> np.ndarray:
    """``positions`` (count, 3) as the flat float32 array that foreach_set and files take."""
    array = np.ascontiguousarray(positions, dtype=np.float32)
    if array.shape != (count, 3):
        raise ValueError(f"expected ({count}, 3) positions, got {array.shape}")
    return array.ravel()
