"""Fitting's step 2 (fit.py): at each cloth vertex, the affine map that best takes the source body
near it onto its image on the target body (moving least squares over its nearest body vertices),
and the whole-garment fits and stretches made of such maps. Smooth: a body moved, scaled or turned
gives the maps moved, scaled or turned alike. numpy in and out; world space, scene units."""

from __future__ import annotations

import numpy as np

from .steps import NamedSteps, finished

#: Source body vertices whose images define the map at a cloth vertex (the nearest ones).
MAP_NEIGHBOURS = 48
#: How strongly a map's linear part is held to a rotation and uniform scale, relative to the
#: mean spread of its neighbourhood: decides the directions a flat patch of body cannot (its
#: normal), and barely moves the others.
MAP_REGULARISATION = 0.05
#: Bytes of the (rows, body vertices) distance blocks of the neighbour search.
_CHUNK_BYTES = 32 * 2**20


def _chunk_rows(positions: int) -> int:
    """Points per block of the neighbour search among ``positions`` vertices."""
    return max(1, _CHUNK_BYTES // (8 * max(positions, 1)))


def neighbour_steps(points: int, positions: int) -> int:
    """How many times :func:`nearest_vertices` yields for ``points`` among ``positions`` vertices."""
    return -(-points // _chunk_rows(positions))


def nearest_vertices(points: np.ndarray, positions: np.ndarray, count: int
                     ) -> NamedSteps[tuple[np.ndarray, np.ndarray]]:
    """The ``count`` vertices of ``positions`` (M, 3) nearest to each point (N, 3), nearest first:
    indices (N, count) and distances (N, count); yields after each block of points."""
    count = min(count, len(positions))
    indices = np.empty((len(points), count), dtype=np.int64)
    distances = np.empty((len(points), count))
    squared = np.einsum("ij,ij->i", positions, positions)
    rows = _chunk_rows(len(positions))
    for start in range(0, len(points), rows):
        block = points[start:start + rows]
        # |p - q|^2 from one matrix product: no (rows, M, 3) temporary
        d2 = np.maximum(np.einsum("ij,ij->i", block, block)[:, None] + squared[None, :] - 2.0 * block
                        @ positions.T, 0.0)
        part = (np.argpartition(d2, count - 1, axis=1)[:, :count] if count < len(positions)
                else np.broadcast_to(np.arange(len(positions)), d2.shape))
        near = np.take_along_axis(d2, part, axis=1)
        order = np.argsort(near, axis=1, kind="stable")
        indices[start:start + rows] = np.take_along_axis(part, order, axis=1)
        distances[start:start + rows] = np.sqrt(np.take_along_axis(near, order, axis=1))
        yield "find the nearest body vertices"
    return indices, distances


def map_neighbours(points: np.ndarray, anchors: np.ndarray, neighbours: int = MAP_NEIGHBOURS
                   ) -> NamedSteps[tuple[np.ndarray, np.ndarray]]:
    """The anchors (N, K) that define the map at each point, and their weights (N, K) (see
    :func:`local_maps`); yields as :func:`nearest_vertices` does."""
    index, distance = yield from nearest_vertices(points, anchors, neighbours + 1)
    far = distance[:, -1:]
    index, distance = index[:, :-1], distance[:, :-1]
    weight = (1.0 - (distance / np.maximum(far, 1e-12)) ** 2) ** 2
    weight = weight + 1e-9 * (weight.sum(axis=1, keepdims=True) == 0)  # all equally far: equal weights
    return index, weight / weight.sum(axis=1, keepdims=True)


def local_maps(points: np.ndarray, anchors: np.ndarray, images: np.ndarray, neighbours: int = MAP_NEIGHBOURS,
               regularisation: float = MAP_REGULARISATION,
               near: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """At each of ``points`` (N, 3), the affine map (N, 3, 4) nearest (weighted least squares)
    to taking its ``neighbours`` nearest ``anchors`` (M, 3) (the source body's vertices) to their
    ``images`` (M, 3): ``x' = map[:, :, :3] @ x + map[:, :, 3]``.

    The anchors weigh ``(1 - (d / d_far)^2)^2``, ``d_far`` the distance of the next nearest
    anchor (so the map changes continuously when the neighbours do); the linear part is held
    towards the neighbourhood's best rotation and uniform scale by ``regularisation`` (which
    decides the directions a flat neighbourhood leaves open). A similarity (rotation, uniform
    scale, move) of the anchors is reproduced exactly, any other affine map up to the
    regularisation. ``near``: :func:`map_neighbours`, when already known.
    """
    index, weight = near if near is not None else finished(map_neighbours(points, anchors, neighbours))
    source, target = anchors[index], images[index]  # (N, K, 3)
    source_mean = np.einsum("nk,nki->ni", weight, source)
    target_mean = np.einsum("nk,nki->ni", weight, target)
    x, y = source - source_mean[:, None], target - target_mean[:, None]
    cxx = np.einsum("nk,nki,nkj->nij", weight, x, x)
    cyx = np.einsum("nk,nki,nkj->nij", weight, y, x)
    # the best rotation and uniform scale (Umeyama), towards which the linear part is held
    u, sigma, vt = np.linalg.svd(cyx)
    flip = np.ones((len(points), 3))
    flip[:, 2] = np.sign(np.linalg.det(u @ vt))
    rotation = u @ (flip[:, :, None] * vt)
    spread = np.trace(cxx, axis1=1, axis2=2)
    scale = np.einsum("ni,ni->n", sigma, flip) / np.maximum(spread, 1e-24)
    damping = (regularisation * spread / 3.0 + 1e-24)[:, None, None]
    linear = (cyx + damping * scale[:, None, None] * rotation) @ np.linalg.inv(cxx + damping * np.eye(3))
    offset = target_mean - np.einsum("nij,nj->ni", linear, source_mean)
    return np.concatenate([linear, offset[:, :, None]], axis=2)


def apply_maps(maps: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Each point (N, 3) through its own affine map (N, 3, 4)."""
    return np.einsum("nij,nj->ni", maps[:, :, :3], points) + maps[:, :, 3]


def polar_stretch(linear: np.ndarray) -> np.ndarray:
    """The symmetric stretch ``S`` (..., 3, 3) of linear maps ``L = R S`` (..., 3, 3), ``R`` a
    rotation: what a map does to lengths and angles, without its turn."""
    _, sigma, vt = np.linalg.svd(linear)
    return np.einsum("...ji,...j,...jk->...ik", vt, sigma, vt)


def affine_fit(anchors: np.ndarray, images: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """The linear part (3, 3) of the affine map that best takes ``anchors`` (M, 3) to ``images``
    (M, 3), weighted by ``weights`` (M,) (least squares)."""
    total = max(float(weights.sum()), 1e-300)
    source_mean, target_mean = weights @ anchors / total, weights @ images / total
    x, y = anchors - source_mean, images - target_mean
    cxx, cyx = (x * weights[:, None]).T @ x, (y * weights[:, None]).T @ x
    return cyx @ np.linalg.pinv(cxx, rcond=1e-9)
