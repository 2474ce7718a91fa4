"""The MakeHuman skeleton: MPFB's "standard" (default) rig placed on a morphed body, as a rest
armature (Blender edit-bone data).

Deviations from MPFB (deliberate): bones are returned in topological order (parents before
children), not the JSON order.  Roll is taken verbatim from the rig file (``roll_strategy`` is
not used by the default rig).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np

from demo.makehuman_assets import BaseMesh, cached_json, resolve_asset_dir


def load_rig(asset_dir: Path | None = None) -> dict:
    """The raw ``rigs/standard/rig.default.json`` dict (bone name -> info)."""
    return cached_json(str(resolve_asset_dir(asset_dir) / "rigs" / "standard" / "rig.default.json"))


@dataclass
class Skeleton:
    """Rest-pose armature (Blender edit-bone data), topologically ordered.

    names: B bone names; parents: (B,) int64 index into names, -1 = root;
    heads/tails: (B,3) float64 metres; rolls: (B,) float64 radians (Blender
    edit-bone roll); use_connect: (B,) bool.
    """

    names: list[str]
    parents: np.ndarray
    heads: np.ndarray
    tails: np.ndarray
    rolls: np.ndarray
    use_connect: np.ndarray

    def index(self, name: str) -> int:
        """Index of bone ``name``."""
        return self.names.index(name)

    def head(self, name: str) -> np.ndarray:
        """Head position (3,) of bone ``name``."""
        return self.heads[self.index(name)]


def _topological(rig: Mapping[str, dict]) -> list[str]:
    order: list[str] = []
    seen: set[str] = set()

    def visit(name: str, stack: tuple[str, ...] = ()) -> None:
        if name in seen:
            return
        if name in stack:
            raise ValueError(f"cycle in rig parents at {name}")
        parent = rig[name].get("parent") or ""
        if parent:
            visit(parent, stack + (name,))
        seen.add(name)
        order.append(name)

    for n in rig:
        visit(n)
    return order


def compute_bone_positions(
    rig: Mapping[str, dict], vertices: np.ndarray, mesh: BaseMesh
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Bone name -> (head (3,), tail (3,)) with MPFB's ``Rig`` strategies.

    CUBE = mean of the joint cube's vertices, VERTEX = that vertex, MEAN =
    midpoint of two vertices, XYZ = per-axis vertex (rigify heel), otherwise
    ``default_position``.  ``vertices`` are the (N,3) morphed base vertices.
    """
    cube_cache: dict[str, np.ndarray] = {}

    def locate(info: dict) -> np.ndarray:
        s = info.get("strategy")
        if s == "CUBE":
            name = info["cube_name"]
            if name not in cube_cache:
                cube_cache[name] = vertices[mesh.group_vertices(name)].mean(axis=0)
            return cube_cache[name]
        if s == "VERTEX":
            return vertices[int(info["vertex_index"])]
        if s == "MEAN":
            i, j = info["vertex_indices"][:2]
            return (vertices[i] + vertices[j]) / 2
        if s == "XYZ":
            ii = info["vertex_indices"]
            return np.array([vertices[ii[k], k] for k in range(3)])
        return np.asarray(info["default_position"], dtype=np.float64)

    return {n: (np.array(locate(b["head"])), np.array(locate(b["tail"]))) for n, b in rig.items()}


def rest_skeleton(rig: Mapping[str, dict], vertices: np.ndarray, mesh: BaseMesh) -> Skeleton:
    """The rest armature of ``rig`` on the (N,3) morphed base ``vertices`` of ``mesh``."""
    pos = compute_bone_positions(rig, vertices, mesh)
    order = _topological(rig)
    index = {n: i for i, n in enumerate(order)}
    return Skeleton(
        names=order,
        parents=np.array([index[rig[n]["parent"]] if rig[n].get("parent") else -1 for n in order],
                         dtype=np.int64),
        heads=np.array([pos[n][0] for n in order], dtype=np.float64),
        tails=np.array([pos[n][1] for n in order], dtype=np.float64),
        rolls=np.array([float(rig[n].get("roll", 0.0)) for n in order], dtype=np.float64),
        use_connect=np.array([bool(rig[n].get("use_connect", False)) for n in order], dtype=bool),
    )
