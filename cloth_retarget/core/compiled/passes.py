"""Compiled per-frame passes over the cloth: edge lengths, neighbour means, contact planes, and
the body-oriented step. Each is the numpy version's arithmetic in the numpy version's order
(core/strain.py, core/collision.py, core/body_oriented.py), looped over once instead of through
numpy's temporaries."""

from __future__ import annotations

import numpy as np
from numba import njit

TINY = 1e-12  # as core.mesh.TINY


@njit(cache=True, error_model="numpy")
def _project_once(points, i, j, lengths, gain, out):
    """One Jacobi pass of EdgeLengths.project from ``points`` into ``out`` (both (N, 3)); the
    moves are gathered as its bincount does: every edge's first end, then every second end."""
    total = np.zeros(points.shape)
    moves = np.empty((len(i), 3))
    for e in range(len(i)):
        ax = points[j[e], 0] - points[i[e], 0]
        ay = points[j[e], 1] - points[i[e], 1]
        az = points[j[e], 2] - points[i[e], 2]
        length = np.sqrt(ax * ax + ay * ay + az * az)
        factor = 0.5 * (length - lengths[e]) / max(length, TINY)
        moves[e, 0], moves[e, 1], moves[e, 2] = ax * factor, ay * factor, az * factor
    for e in range(len(i)):
        for axis in range(3):
            total[i[e], axis] += moves[e, axis]
    for e in range(len(i)):
        for axis in range(3):
            total[j[e], axis] += -moves[e, axis]
    for v in range(len(points)):
        for axis in range(3):
            out[v, axis] = points[v, axis] + gain[v] * total[v, axis]


@njit(cache=True, error_model="numpy")
def project(points, i, j, lengths, gain, passes):
    """``passes`` plain passes from ``points`` (N, 3) towards edge ``lengths`` (E,) of edges
    (``i``, ``j``) (E,), each vertex moved by its ``gain`` (N,): a new array."""
    current = points.copy()
    following = np.empty_like(current)
    for _ in range(passes):
        _project_once(current, i, j, lengths, gain, following)
        current, following = following, current
    return current


@njit(cache=True, error_model="numpy")
def project_accelerated(points, i, j, lengths, gain, passes, spectral_radius):
    """EdgeLengths.project_accelerated: ``passes`` Chebyshev-accelerated passes (a new array)."""
    before = points.copy()
    current = points.copy()
    projected = np.empty_like(current)
    weight = 1.0
    rho2 = spectral_radius * spectral_radius
    for done in range(1, passes + 1):
        if done == 2:
            weight = 2.0 / (2.0 - rho2)
        elif done > 2:
            weight = 4.0 / (4.0 - rho2 * weight)
        _project_once(current, i, j, lengths, gain, projected)
        for v in range(len(current)):
            for axis in range(3):
                value = before[v, axis] + weight * (projected[v, axis] - before[v, axis])
                before[v, axis] = current[v, axis]
                current[v, axis] = value
    return current


@njit(cache=True, error_model="numpy")
def _neighbor_mean_into(values, offsets, neighbors, inverse_degree, out):
    for v in range(len(out)):
        for column in range(values.shape[1]):
            total = 0.0
            for k in range(offsets[v], offsets[v + 1]):
                total += values[neighbors[k], column]
            out[v, column] = total * inverse_degree[v]


@njit(cache=True, error_model="numpy")
def neighbor_mean(values, offsets, neighbors, inverse_degree):
    """NeighborMean: the mean (N, C) of each vertex's neighbours' ``values`` (N, C); vertex v's
    neighbours are ``neighbors[offsets[v]:offsets[v + 1]]``, summed in that order (the order
    of NeighborMean's bincount: the same numbers)."""
    out = np.empty(values.shape)
    _neighbor_mean_into(values, offsets, neighbors, inverse_degree, out)
    return out


@njit(cache=True, error_model="numpy")
def smooth(values, passes, offsets, neighbors, inverse_degree, kept):
    """``passes`` neighbour means of ``values`` (N, C) in turn, the vertices ``kept`` (N,) bool
    put back to their ``values`` after each (MotionSmoothing's loop)."""
    current = values.copy()
    following = np.empty_like(current)
    for _ in range(passes):
        _neighbor_mean_into(current, offsets, neighbors, inverse_degree, following)
        for v in range(len(values)):
            if kept[v]:
                for column in range(values.shape[1]):
                    following[v, column] = values[v, column]
        current, following = following, current
    return current


@njit(cache=True, error_model="numpy")
def push_onto_contact_planes(points, exact_distance, nearest, normal, clearance, margin):
    """collision.push_onto_contact_planes on the arrays of a Proximity (a new array)."""
    out = points.copy()
    for v in range(len(points)):
        if exact_distance[v] < clearance[v] + margin:
            height = ((points[v, 0] - nearest[v, 0]) * normal[v, 0] + (points[v, 1] - nearest[v, 1])
                      * normal[v, 1]
                      + (points[v, 2] - nearest[v, 2]) * normal[v, 2])
            lift = clearance[v] - height
            if lift > 0.0:
                for axis in range(3):
                    out[v, axis] += lift * normal[v, axis]
    return out


@njit(cache=True, error_model="numpy")
def body_oriented(positions, triangles, control_faces, slots, coefficients):
    """body_oriented_cloth: cloth (N, 3) from the body ``positions`` (M, 3), the binding's
    ``control_faces`` (U,) of ``triangles`` (T, 3), its ``slots`` (N, k) and ``coefficients``
    (N, k, 4) (the factors of each control triangle's v0, e1, e2 and unit normal)."""
    frames = np.empty((len(control_faces), 4, 3))
    for u in range(len(control_faces)):
        a, b, c = (triangles[control_faces[u], 0], triangles[control_faces[u], 1],
                   triangles[control_faces[u], 2])
        for axis in range(3):
            frames[u, 0, axis] = positions[a, axis]
            frames[u, 1, axis] = positions[b, axis] - positions[a, axis]
            frames[u, 2, axis] = positions[c, axis] - positions[a, axis]
        nx = frames[u, 1, 1] * frames[u, 2, 2] - frames[u, 1, 2] * frames[u, 2, 1]
        ny = frames[u, 1, 2] * frames[u, 2, 0] - frames[u, 1, 0] * frames[u, 2, 2]
        nz = frames[u, 1, 0] * frames[u, 2, 1] - frames[u, 1, 1] * frames[u, 2, 0]
        length = max(np.sqrt(nx * nx + ny * ny + nz * nz), TINY)
        frames[u, 3, 0], frames[u, 3, 1], frames[u, 3, 2] = nx / length, ny / length, nz / length
    n, k = slots.shape
    cloth = np.zeros((n, 3))
    for v in range(n):
        for s in range(k):
            u = slots[v, s]
            for part in range(4):
                factor = coefficients[v, s, part]
                for axis in range(3):
                    cloth[v, axis] += factor * frames[u, part, axis]
    return cloth
