"""Keeps the rest-frame binding in the .blend: bind once, bake later, survive save and reload.

Stored as ID properties on the scene (``scene["cloth_retarget_binding"]``), arrays as typed
buffers, with the objects and vertex counts it was made for so stale bindings are refused.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import bpy
import numpy as np

from ..core.binding import Binding
from ..core.options import ROLE_NAMES, BindOptions

KEY = "cloth_retarget_binding"
FORMAT_VERSION = 2


@dataclass(frozen=True)
class StoredBinding:
    """Both bindings and what the rest frame fixed."""

    rest_frame: int
    objects: dict[str, bpy.types.Object | None]  #: by role name
    vertex_counts: dict[str, int]  #: by role name
    source: Binding
    target: Binding
    target_rest_distance: np.ndarray  #: (N,) signed distance of the target cloth to its body at rest
    options: BindOptions
    #: the bodies share their mesh, so the target cloth is bound to the source's triangles
    corresponding_faces: bool
    out_of_reach: dict[str, int]  #: cloth vertices with no body triangle within max distance, by side
    warnings: tuple[str, ...]  #: problems of the input meshes that leave the results finite
    draped: bool = False  #: bound to the drape's settled rest shapes (drape.py), not the cloths' own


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


def save(scene: bpy.types.Scene, stored: StoredBinding) -> None:
    scene[KEY] = {
        "version": FORMAT_VERSION,
        "rest_frame": stored.rest_frame,
        "objects": {role: stored.objects[role] for role in ROLE_NAMES},
        "vertex_counts": {role: int(stored.vertex_counts[role]) for role in ROLE_NAMES},
        "source": _pack(stored.source),
        "target": _pack(stored.target),
        "target_rest_distance": np.ascontiguousarray(stored.target_rest_distance, dtype=np.float64),
        "options": dataclasses.asdict(stored.options),
        "corresponding_faces": stored.corresponding_faces,
        "out_of_reach": dict(stored.out_of_reach),
        "warnings": list(stored.warnings),
        "draped": stored.draped,
    }


def load(scene: bpy.types.Scene) -> StoredBinding | None:
    group = scene.get(KEY)
    if group is None or group.get("version") != FORMAT_VERSION:
        return None
    return StoredBinding(
        rest_frame=int(group["rest_frame"]),
        objects={role: group["objects"].get(role) for role in ROLE_NAMES},
        vertex_counts={role: int(group["vertex_counts"][role]) for role in ROLE_NAMES},
        source=_unpack(group["source"]),
        target=_unpack(group["target"]),
        target_rest_distance=_array(group["target_rest_distance"], np.float64),
        options=BindOptions(**group["options"].to_dict()),
        corresponding_faces=bool(group["corresponding_faces"]),
        out_of_reach={side: int(count) for side, count in group["out_of_reach"].items()},
        warnings=tuple(str(line) for line in group["warnings"]),
        draped=bool(group.get("draped", False)),
    )


def describe(scene: bpy.types.Scene) -> tuple[int, int, list[str]] | None:
    """Rest frame, cloth vertex count and warnings of the stored binding, without its arrays."""
    group = scene.get(KEY)
    if group is None or group.get("version") != FORMAT_VERSION:
        return None
    return int(group["rest_frame"]), int(group["vertex_counts"]["source_cloth"]), list(group["warnings"])


def clear(scene: bpy.types.Scene) -> bool:
    """Forget the binding; True if there was one."""
    return scene.pop(KEY, None) is not None
