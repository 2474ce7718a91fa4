"""Compiled nearest points on a triangle mesh: a bounding volume hierarchy built once from the
mesh's triangles, refitted to each frame's positions, and queried point by point.

Triangles (T, 3) index positions (M, 3); a tree is the arrays of :func:`build`. Nodes are made
parents before children, so one backward sweep refits them all. Exact in double precision:
the answer is the nearest of all triangles (equally near ones by the lowest index, as a brute
force's argmin), whatever the positions the tree was built from.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Triangles per leaf: fewer means more boxes to test, more means more triangles.
LEAF_SIZE = 4
#: Deep enough for any tree of median splits (about log2(T / LEAF_SIZE) levels, two per level).
STACK_SIZE = 128
TINY = 1e-12  # as core.mesh.TINY: a zero normal stays zero


@njit(cache=True, error_model="numpy")
def build(positions, triangles):
    """The tree of ``triangles`` at ``positions``: ``order`` (T,) the triangles leaf by leaf, and
    per node (K,) its ``first`` child (-1 for a leaf; the second is ``first + 1``), its leaf's
    ``start`` in ``order`` and ``count``. Median splits along the centroids' longest extent."""
    count_triangles = len(triangles)
    centroids = np.empty((count_triangles, 3))
    for t in range(count_triangles):
        for axis in range(3):
            centroids[t, axis] = (positions[triangles[t, 0], axis] + positions[triangles[t, 1], axis]
                                  + positions[triangles[t, 2], axis]) / 3.0
    order = np.arange(count_triangles)
    capacity = max(1, 2 * count_triangles)
    first = np.full(capacity, -1, dtype=np.int64)
    start = np.zeros(capacity, dtype=np.int64)
    count = np.zeros(capacity, dtype=np.int64)
    pending = np.empty((capacity, 3), dtype=np.int64)  # (node, lo, hi) still to split
    pending[0, 0], pending[0, 1], pending[0, 2] = 0, 0, count_triangles
    todo, nodes = 1, 1
    while todo:
        todo -= 1
        node, lo, hi = pending[todo, 0], pending[todo, 1], pending[todo, 2]
        if hi - lo <= LEAF_SIZE:
            start[node], count[node] = lo, hi - lo
            continue
        low = np.full(3, np.inf)
        high = np.full(3, -np.inf)
        for i in range(lo, hi):
            for axis in range(3):
                value = centroids[order[i], axis]
                low[axis] = min(low[axis], value)
                high[axis] = max(high[axis], value)
        axis = int(np.argmax(high - low))
        keys = np.empty(hi - lo)
        for i in range(lo, hi):
            keys[i - lo] = centroids[order[i], axis]
        order[lo:hi] = order[lo:hi][np.argsort(keys, kind="mergesort")]
        middle = (lo + hi) // 2
        first[node] = nodes
        pending[todo, 0], pending[todo, 1], pending[todo, 2] = nodes + 1, middle, hi
        pending[todo + 1, 0], pending[todo + 1, 1], pending[todo + 1, 2] = nodes, lo, middle
        todo += 2
        nodes += 2
    return order, first[:nodes].copy(), start[:nodes].copy(), count[:nodes].copy()


@njit(cache=True, error_model="numpy")
def refit(positions, triangles, order, first, start, count, low, high, corners):
    """The nodes' boxes ``low``, ``high`` (K, 3), filled in, for ``positions`` (M, 3), and the
    ``corners`` (T, 9) of the triangles in leaf order (read in sequence by the queries)."""
    for i in range(len(order)):
        for corner in range(3):
            for axis in range(3):
                corners[i, 3 * corner + axis] = positions[triangles[order[i], corner], axis]
    for node in range(len(first) - 1, -1, -1):
        if first[node] < 0:
            for axis in range(3):
                low[node, axis], high[node, axis] = np.inf, -np.inf
            for i in range(start[node], start[node] + count[node]):
                for corner in range(3):
                    vertex = triangles[order[i], corner]
                    for axis in range(3):
                        value = positions[vertex, axis]
                        low[node, axis] = min(low[node, axis], value)
                        high[node, axis] = max(high[node, axis], value)
        else:
            left, right = first[node], first[node] + 1
            for axis in range(3):
                low[node, axis] = min(low[left, axis], low[right, axis])
                high[node, axis] = max(high[left, axis], high[right, axis])


@njit(cache=True, error_model="numpy", inline="always")
def _fraction(numerator, denominator):
    return numerator / denominator if denominator != 0.0 else 0.0


@njit(cache=True, error_model="numpy", inline="always")
def closest_on_triangle(px, py, pz, corners, i):
    """Barycentric weights (v, w) of corners 1 and 2 at the point of triangle ``corners[i]``
    (a, b, c: 9 coordinates) nearest to ``p``, and its squared distance. Ericson, Real-Time
    Collision Detection, 5.1.5, as core.mesh.closest_points_on_triangles."""
    ax, ay, az = corners[i, 0], corners[i, 1], corners[i, 2]
    bx, by, bz = corners[i, 3], corners[i, 4], corners[i, 5]
    cx, cy, cz = corners[i, 6], corners[i, 7], corners[i, 8]
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        v, w = 0.0, 0.0
    else:
        bpx, bpy, bpz = px - bx, py - by, pz - bz
        d3 = abx * bpx + aby * bpy + abz * bpz
        d4 = acx * bpx + acy * bpy + acz * bpz
        cpx, cpy, cpz = px - cx, py - cy, pz - cz
        d5 = abx * cpx + aby * cpy + abz * cpz
        d6 = acx * cpx + acy * cpy + acz * cpz
        vc = d1 * d4 - d3 * d2
        vb = d5 * d2 - d1 * d6
        va = d3 * d6 - d5 * d4
        if d3 >= 0.0 and d4 <= d3:
            v, w = 1.0, 0.0
        elif vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:  # (a zero-length edge: its first end)
            v, w = _fraction(d1, d1 - d3), 0.0
        elif d6 >= 0.0 and d5 <= d6:
            v, w = 0.0, 1.0
        elif vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
            v, w = 0.0, _fraction(d2, d2 - d6)
        elif va <= 0.0 and d4 - d3 >= 0.0 and d5 - d6 >= 0.0:
            w = _fraction(d4 - d3, (d4 - d3) + (d5 - d6))
            v = 1.0 - w
        else:
            denominator = va + vb + vc
            if denominator != 0.0:
                v, w = vb / denominator, vc / denominator
            else:
                v, w = 0.0, 0.0
    dx = ax + abx * v + acx * w - px
    dy = ay + aby * v + acy * w - py
    dz = az + abz * v + acz * w - pz
    return v, w, dx * dx + dy * dy + dz * dz


@njit(cache=True, error_model="numpy", inline="always")
def _box_distance(px, py, pz, low, high, node):
    """Squared distance from ``p`` to ``node``'s box."""
    dx = max(low[node, 0] - px, 0.0, px - high[node, 0])
    dy = max(low[node, 1] - py, 0.0, py - high[node, 1])
    dz = max(low[node, 2] - pz, 0.0, pz - high[node, 2])
    return dx * dx + dy * dy + dz * dz


@njit(cache=True, error_model="numpy")
def nearest_one(px, py, pz, hint, slot, order, first, start, count, low, high, corners):
    """The triangle nearest to ``p`` and the weights (v, w) of its corners 1 and 2 there;
    ``hint`` (-1: none), any triangle, bounds the search by its distance; ``slot`` (T,) is each
    triangle's place in ``order``."""
    best, best_v, best_w, best_distance = -1, 0.0, 0.0, np.inf
    if hint >= 0:
        best = hint
        best_v, best_w, best_distance = closest_on_triangle(px, py, pz, corners, slot[hint])
    stack = np.empty(STACK_SIZE, dtype=np.int64)
    stack[0] = 0
    todo = 1
    while todo:
        todo -= 1
        node = stack[todo]
        if _box_distance(px, py, pz, low, high, node) > best_distance:
            continue
        child = first[node]
        if child < 0:
            for i in range(start[node], start[node] + count[node]):
                t = order[i]
                v, w, distance = closest_on_triangle(px, py, pz, corners, i)
                if distance < best_distance or (distance == best_distance and t < best):
                    best, best_v, best_w, best_distance = t, v, w, distance
            continue
        near = _box_distance(px, py, pz, low, high, child)
        far = _box_distance(px, py, pz, low, high, child + 1)
        if near <= far:  # the nearer box popped first: its triangles tighten the bound sooner
            if far <= best_distance:
                stack[todo] = child + 1
                todo += 1
            if near <= best_distance:
                stack[todo] = child
                todo += 1
        else:
            if near <= best_distance:
                stack[todo] = child
                todo += 1
            if far <= best_distance:
                stack[todo] = child + 1
                todo += 1
    return best, best_v, best_w


@njit(cache=True, error_model="numpy")
def nearest(points, hint, order, first, start, count, slot, low, high, corners):
    """Nearest triangle (N,) of each of ``points`` (N, 3) and its barycentric weights (N, 3);
    ``hint`` (N,) a triangle near each (-1: none): speed only."""
    n = len(points)
    triangle = np.empty(n, dtype=np.int64)
    barycentric = np.empty((n, 3))
    for i in range(n):
        t, v, w = nearest_one(points[i, 0], points[i, 1], points[i, 2], hint[i], slot, order, first, start,
                              count, low, high, corners)
        triangle[i] = t
        barycentric[i, 0], barycentric[i, 1], barycentric[i, 2] = 1.0 - v - w, v, w
    return triangle, barycentric


@njit(cache=True, error_model="numpy")
def sample_one(i, points, hint, positions, triangles, normals, order, first, start, count, slot, low, high,
               corners, nearest_out, normal_out, signed_out, triangle_out):
    """Row ``i`` of :func:`sample`, written into the four outputs at ``i``."""
    px, py, pz = points[i, 0], points[i, 1], points[i, 2]
    t, v, w = nearest_one(px, py, pz, hint, slot, order, first, start, count, low, high, corners)
    u = 1.0 - v - w
    a, b, c = triangles[t, 0], triangles[t, 1], triangles[t, 2]
    qx = u * positions[a, 0] + v * positions[b, 0] + w * positions[c, 0]
    qy = u * positions[a, 1] + v * positions[b, 1] + w * positions[c, 1]
    qz = u * positions[a, 2] + v * positions[b, 2] + w * positions[c, 2]
    nx = u * normals[a, 0] + v * normals[b, 0] + w * normals[c, 0]
    ny = u * normals[a, 1] + v * normals[b, 1] + w * normals[c, 1]
    nz = u * normals[a, 2] + v * normals[b, 2] + w * normals[c, 2]
    length = max(np.sqrt(nx * nx + ny * ny + nz * nz), TINY)
    nx, ny, nz = nx / length, ny / length, nz / length
    ox, oy, oz = px - qx, py - qy, pz - qz
    distance = np.sqrt(ox * ox + oy * oy + oz * oz)
    nearest_out[i, 0], nearest_out[i, 1], nearest_out[i, 2] = qx, qy, qz
    normal_out[i, 0], normal_out[i, 1], normal_out[i, 2] = nx, ny, nz
    signed_out[i] = -distance if ox * nx + oy * ny + oz * nz < 0.0 else distance
    triangle_out[i] = t


@njit(cache=True, error_model="numpy")
def sample(points, hint, positions, triangles, normals, order, first, start, count, slot, low, high, corners):
    """Nearest body points (N, 3), unit normals there interpolated from vertex ``normals`` (M, 3),
    signed distances (N,) (negative inside) and nearest triangles (N,): BodySurface.sample."""
    n = len(points)
    nearest_out, normal_out = np.empty((n, 3)), np.empty((n, 3))
    signed_out, triangle_out = np.empty(n), np.empty(n, dtype=np.int64)
    for i in range(n):
        sample_one(i, points, hint[i], positions, triangles, normals, order, first, start, count, slot, low,
                   high, corners, nearest_out, normal_out, signed_out, triangle_out)
    return nearest_out, normal_out, signed_out, triangle_out


@njit(cache=True, error_model="numpy")
def update(points, threshold, reference, exact_distance, nearest_points, normal, triangle, signed,
           positions, triangles, normals, order, first, start, count, slot, low, high, corners):
    """Proximity.update in place: a vertex of ``points`` (N, 3) whose last exact distance, less
    how far it moved since ``reference``, is below its ``threshold`` (N,) is queried again (its
    last triangle the hint); ``signed`` gets exact values there, lower bounds elsewhere. Returns
    the number of queries."""
    queries = 0
    for i in range(len(points)):
        dx = points[i, 0] - reference[i, 0]
        dy = points[i, 1] - reference[i, 1]
        dz = points[i, 2] - reference[i, 2]
        moved = np.sqrt(dx * dx + dy * dy + dz * dz)
        bound = exact_distance[i] - moved
        if bound < threshold[i] and moved > 0.0:
            sample_one(i, points, triangle[i], positions, triangles, normals, order, first, start, count,
                       slot, low, high, corners, nearest_points, normal, exact_distance, triangle)
            reference[i, 0], reference[i, 1], reference[i, 2] = points[i, 0], points[i, 1], points[i, 2]
            bound = exact_distance[i]
            queries += 1
        signed[i] = bound
    return queries
