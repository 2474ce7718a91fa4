"""Keeps the rest-frame binding in the .blend: bind once, bake later, survive save and reload.

Stored as ID properties on the scene (``scene["cloth_retarget_binding"]``), arrays as typed
buffers, with the objects and vertex counts it was made for so stale bindings are refused.
"""

from __future__ import annotations

from dataclasses import dataclass

import bpy
import numpy as np

from ..core.binding import Binding

KEY = "cloth_retarget_binding"
FORMAT_VERSION = 1
ROLES = ("source_body", "source_cloth", "target_body", "target_cloth")


@dataclass(frozen=True)
class StoredBinding:
    """Both bindings and what the rest frame fixed, as read back from the scene."""

    rest_frame: int
    objects: dict[str, bpy.types.Object | None]
    vertex_counts: dict[str, int]
    source: Binding
    target: Binding
    target_rest_distance: np.ndarray
    k: int
    max_distance: float


def _pack(binding: Binding) -> dict:
    n, k = binding.slots.shape
    return {
        "shape": [n, k],
        "control_faces": np.ascontiguousarray(binding.control_faces, dtype=np.int32),
        "slots": np.ascontiguousarray(binding.slots.ravel(), dtype=np.int32),
        "coords": np.ascontiguousarray(binding.coords.ravel(), dtype=np.float64),
        "weights": np.ascontiguousarray(binding.weights.ravel(), dtype=np.float64),
    }


def _array(prop, dtype) -> np.ndarray:
    """A copy of an ID property array: a view would point into memory Blender frees on reload."""
    return np.array(prop, dtype=dtype, copy=True)


def _unpack(group) -> Binding:
    n, k = group["shape"]
    return Binding(
        control_faces=_array(group["control_faces"], np.int64),
        slots=_array(group["slots"], np.int64).reshape(n, k),
        coords=_array(group["coords"], np.float64).reshape(n, k, 3),
        weights=_array(group["weights"], np.float64).reshape(n, k),
    )


def save(scene: bpy.types.Scene, rest_frame: int, objects: dict[str, bpy.types.Object],
         vertex_counts: dict[str, int], source: Binding, target: Binding,
         target_rest_distance: np.ndarray, k: int, max_distance: float) -> None:
    scene[KEY] = {
        "version": FORMAT_VERSION,
        "rest_frame": rest_frame,
        "objects": {role: objects[role] for role in ROLES},
        "vertex_counts": {role: int(vertex_counts[role]) for role in ROLES},
        "source": _pack(source),
        "target": _pack(target),
        "target_rest_distance": np.ascontiguousarray(target_rest_distance, dtype=np.float64),
        "k": k,
        "max_distance": max_distance,
    }


def load(scene: bpy.types.Scene) -> StoredBinding | None:
    group = scene.get(KEY)
    if group is None or group.get("version") != FORMAT_VERSION:
        return None
    return StoredBinding(
        rest_frame=int(group["rest_frame"]),
        objects={role: group["objects"].get(role) for role in ROLES},
        vertex_counts={role: int(group["vertex_counts"][role]) for role in ROLES},
        source=_unpack(group["source"]),
        target=_unpack(group["target"]),
        target_rest_distance=_array(group["target_rest_distance"], np.float64),
        k=int(group["k"]),
        max_distance=float(group["max_distance"]),
    )


def describe(scene: bpy.types.Scene) -> tuple[int, int] | None:
    """Rest frame and cloth vertex count of the stored binding, without reading its arrays."""
    group = scene.get(KEY)
    if group is None or group.get("version") != FORMAT_VERSION:
        return None
    return int(group["rest_frame"]), int(group["vertex_counts"]["source_cloth"])


def clear(scene: bpy.types.Scene) -> bool:
    """Forget the binding; True if there was one."""
    return scene.pop(KEY, None) is not None
