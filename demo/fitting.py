"""Garments fitted onto a character's body at rest: the skirt (:func:`fit_skirt`) and the top
(:func:`fit_top`) shaped on that body, their skin weights carried through the subdivision, then
pushed out of the body where closer than ``REST_CLEARANCE`` (:class:`BodyDistance`, the signed
distance to the body with Blender's BVH tree, from ``mathutils``: no scene, no ``bpy`` objects).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np
from mathutils.bvhtree import BVHTree

from cloth_retarget.core.mesh import unique_edges
from demo import makehuman as mh
from demo import skirt, top

#: Minimum rest distance garment -> body after fitting (m); above the cloth's collision distance.
REST_CLEARANCE = 0.006


@dataclass
class FittedGarment:
    """A garment fitted at rest: vertices (N,3) on a (rows, cols) periodic grid (the skirt; None
    for the top), quads (F,4), the skin weights (bone -> (indices, weights)), the pin weights (N,)
    and the rest distances to the body (N,)."""

    vertices: np.ndarray
    faces: np.ndarray
    grid_shape: tuple[int, int] | None
    weights: dict[str, tuple[np.ndarray, np.ndarray]]
    pin: np.ndarray
    clearance: np.ndarray


class BodyDistance:
    """Signed distance to a closed body mesh (positive outside) with Blender's BVH tree."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray) -> None:
        self.tree = BVHTree.FromPolygons(vertices.tolist(), faces.tolist(), all_triangles=False)

    def signed_distance(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N,) signed distances and (N,3) outward normals at the nearest surface points."""
        near = np.empty((len(points), 3))
        normal = np.empty((len(points), 3))
        find = self.tree.find_nearest
        for i, p in enumerate(points.tolist()):  # one BVH query per point; there is no bulk call
            hit = find(p)
            near[i] = hit[0]
            normal[i] = hit[1]
        offset = points - near
        dist = np.linalg.norm(offset, axis=1)
        sign = np.where(np.einsum("ij,ij->i", offset, normal) < 0.0, -1.0, 1.0)
        return sign * dist, normal


def fit_skirt(
    character: mh.Character,
    topology: skirt.SkirtTopology,
    subdivisions: int,
    body: BodyDistance | None = None,
    *,
    flare: float = skirt.FLARE,
    clearance: float = REST_CLEARANCE,
) -> FittedGarment:
    """The skirt on ``character`` at rest: cut, flared, subdivided, pushed out of its body."""
    rows, cols = topology.shape
    grid = skirt.flare(character.skirt.vertices[topology.rings], flare)
    bones, dense = _dense_weights(character.skirt_weights, character.skirt.n_verts)
    # positions, skin weights and the pin ring parameter all follow the same subdivision
    pin_row = np.broadcast_to((np.arange(rows, dtype=float))[:, None, None], (rows, cols, 1))
    fine = skirt.subdivide(np.concatenate([grid, dense[topology.rings], pin_row], axis=-1), subdivisions)
    shape = fine.shape[:2]
    verts = fine[..., :3].reshape(-1, 3)
    weights = fine[..., 3:-1].reshape(len(verts), -1)
    pin = (fine[..., -1].ravel() <= skirt.PIN_RINGS + 1e-9).astype(float)

    if body is None:
        body = BodyDistance(character.body.vertices, character.body.faces)
    def smooth(push: np.ndarray) -> np.ndarray:
        return skirt.smooth_grid(push.reshape(*shape, 3), 2).reshape(-1, 3)

    verts, dist = _pushed_out(verts, body, clearance, smooth, "skirt")
    return FittedGarment(verts, skirt.grid_faces(*shape), shape, _skin(weights, bones), pin, dist)


def fit_top(
    character: mh.Character,
    topology: top.TopTopology,
    subdivisions: int,
    body: BodyDistance | None = None,
    *,
    scale: float = 1.0,
    offset: tuple[float, float] = top.TOP_OFFSET,
    clearance: float = REST_CLEARANCE,
) -> FittedGarment:
    """The top on ``character`` at rest: its tights vertices loosened along the body normals by
    ``offset`` (shoulders, hem) x ``scale`` (:func:`demo.top.loosened`); subdivided; pushed out
    of the body where closer than ``clearance``."""
    if body is None:
        body = BodyDistance(character.body.vertices, character.body.faces)
    verts = character.tights.vertices[topology.vertices]
    _, normal = body.signed_distance(verts)
    verts = top.loosened(verts, normal, topology, scale=scale, offset=offset)

    bones, dense = _dense_weights(character.tights_weights, character.tights.n_verts)
    values = np.concatenate([verts, dense[topology.vertices], topology.pin[:, None]], axis=1)
    faces = topology.faces
    for _ in range(subdivisions):
        values, faces = top.catmull_clark(values, faces)
    verts = values[:, :3]
    weights_fine = values[:, 3:-1]
    pin = (values[:, -1] >= 0.5).astype(float)
    edges = unique_edges(faces)

    verts, dist = _pushed_out(verts, body, clearance, lambda push: top.smooth_mesh(push, edges, 2), "top")
    return FittedGarment(verts, faces, None, _skin(weights_fine, bones), pin, dist)


def _dense_weights(weights: Mapping[str, tuple[np.ndarray, np.ndarray]], count: int
                   ) -> tuple[list[str], np.ndarray]:
    """The bones with any weight, and their weights as a dense (count, bones) array."""
    bones = [b for b, (idx, _) in weights.items() if len(idx)]
    dense = np.zeros((count, len(bones)))
    for k, bone in enumerate(bones):
        idx, w = weights[bone]
        dense[idx, k] = w
    return bones, dense


def _skin(weights: np.ndarray, bones: list[str]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Dense (N, bones) weights, tiny ones dropped and renormalised, back to per-bone groups."""
    weights = np.where(weights > 1e-4, weights, 0.0)
    weights /= weights.sum(axis=1, keepdims=True)
    skin = {}
    for k, bone in enumerate(bones):
        idx = np.flatnonzero(weights[:, k] > 0)
        if len(idx):
            skin[bone] = (idx, weights[idx, k])
    return skin


def _pushed_out(verts: np.ndarray, body: BodyDistance, clearance: float,
                smooth: Callable[[np.ndarray], np.ndarray], what: str) -> tuple[np.ndarray, np.ndarray]:
    """``verts`` (N, 3) pushed out of the body to ``clearance``: exactly where too close, by the
    ``smooth``-ed push around; the vertices and their signed distances (N,)."""
    dist, normal = body.signed_distance(verts)
    for _ in range(50):
        need = clearance + 5e-4 - dist
        if (dist >= clearance).all():
            break
        push = np.maximum(need, 0.0)[:, None] * normal
        verts = verts + np.where((need > 0)[:, None], push, smooth(push))
        dist, normal = body.signed_distance(verts)
    if dist.min() < clearance - 1e-4:
        raise RuntimeError(f"could not push the {what} out of the body (min clearance {dist.min():.4f} m)")
    return verts, dist
