"""The measures of how simulated a cloth animation looks, in numpy (bpy-free; our own code,
independent of the product's core/quality.py). Positions are (F, N, 3) arrays in metres over
the same frames; "the reference" is the re-simulation of the garment on the target.
"""

from __future__ import annotations

import numpy as np

#: The hem's lag against the reference is searched within this many frames either way.
MAX_LAG = 6


def distance(positions: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Each frame's mean vertex distance (F,) to ``reference``."""
    return np.linalg.norm(positions - reference, axis=2).mean(axis=1)


def edge_strain(positions: np.ndarray, edges: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """Each edge's strain per frame (F, E): its length over its length in ``rest`` (N, 3), less 1."""
    rest_length = np.linalg.norm(rest[edges[:, 1]] - rest[edges[:, 0]], axis=1)
    length = np.linalg.norm(positions[:, edges[:, 1]] - positions[:, edges[:, 0]], axis=2)
    return length / rest_length - 1.0


def stretch(strain: np.ndarray) -> dict[str, float | np.ndarray]:
    """The mean of |strain| over edges and frames, its 99th percentile, and per frame (F,)."""
    magnitude = np.abs(strain)
    return {"mean": float(magnitude.mean()), "p99": float(np.percentile(magnitude, 99)),
            "per_frame": magnitude.mean(axis=1)}


def jitter(positions: np.ndarray) -> float:
    """The mean over vertices and inner frames of |x(t+1) - 2 x(t) + x(t-1)| (m)."""
    return float(np.linalg.norm(positions[2:] - 2 * positions[1:-1] + positions[:-2], axis=2).mean())


def facing_frames(roots: np.ndarray, rest_frame: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """From a root bone's world matrices (F, 4, 4): its head (F, 3) and the character's left
    (F, 3, horizontal, unit) per frame: the rest frame's left (+X, the character facing -Y at
    rest) turned as the root turned since, laid flat."""
    turn = roots[:, :3, :3] @ np.linalg.inv(roots[rest_frame, :3, :3])
    left = turn @ np.array([1.0, 0.0, 0.0])
    left[:, 2] = 0.0
    return roots[:, :3, 3], left / np.linalg.norm(left, axis=1, keepdims=True)


def sideways(points: np.ndarray, heads: np.ndarray, lefts: np.ndarray) -> np.ndarray:
    """How far (F,) each frame's point (F, 3) is to the character's left of its root."""
    return np.einsum("fi,fi->f", points - heads, lefts)


def best_lag(signal: np.ndarray, reference: np.ndarray, max_lag: int = MAX_LAG) -> int:
    """The shift (frames) by which ``signal`` best matches ``reference`` (their normalised
    cross-correlation over the overlap, means removed): positive when it lags behind."""
    signal, reference = signal - signal.mean(), reference - reference.mean()
    scores = []
    for lag in range(-max_lag, max_lag + 1):
        a = signal[lag:] if lag >= 0 else signal[:lag]
        b = reference[: len(reference) - lag] if lag >= 0 else reference[-lag:]
        scores.append(float(a @ b / max(np.linalg.norm(a) * np.linalg.norm(b), 1e-30)))
    return int(np.argmax(scores)) - max_lag


def amplitude_ratio(signal: np.ndarray, reference: np.ndarray) -> float:
    return float(signal.std() / max(reference.std(), 1e-30))


def boundary_loops(faces: np.ndarray) -> list[np.ndarray]:
    """The vertex loops (each in order) of the edges that only one polygon of ``faces`` (F, k)
    has: a garment's openings."""
    corners = faces.shape[1]
    pairs = np.concatenate([faces[:, [i, (i + 1) % corners]] for i in range(corners)])
    keys, counts = np.unique(np.sort(pairs, axis=1), axis=0, return_counts=True)
    following: dict[int, list[int]] = {}
    for a, b in keys[counts == 1].tolist():
        following.setdefault(a, []).append(b)
        following.setdefault(b, []).append(a)
    loops, seen = [], set()
    for start in following:
        if start in seen:
            continue
        loop, previous, current = [start], None, start
        seen.add(start)
        while True:
            step = next((v for v in following[current] if v != previous and v not in seen), None)
            if step is None:
                break
            loop.append(step)
            seen.add(step)
            previous, current = current, step
        loops.append(np.array(loop))
    return loops


def lowest_loop(faces: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """The boundary loop lowest at rest (its mean height): a garment's hem."""
    return min(boundary_loops(faces), key=lambda loop: rest[loop, 2].mean())


def hem_sideways(positions: np.ndarray, hem: np.ndarray, roots: np.ndarray, rest_frame: int = 0
                 ) -> np.ndarray:
    """The hem centroid's sideways motion (F,) relative to the body wearing it, in the body's
    facing frame (its root bone's matrices (F, 4, 4))."""
    heads, lefts = facing_frames(roots, rest_frame)
    return sideways(positions[:, hem].mean(axis=1), heads, lefts)


def hem_timing(ours: np.ndarray, reference: np.ndarray) -> dict[str, float]:
    """The lag (frames) of a hem's sideways motion (F,) behind the reference's, and its
    amplitude (std) over the reference's."""
    return {"lag": best_lag(ours, reference), "amplitude": amplitude_ratio(ours, reference)}


def rest_offset(positions: np.ndarray, dressed: np.ndarray, rest_frame: int = 0) -> float:
    """The largest distance (m) at the rest frame from the cloth as dressed (N, 3)."""
    return float(np.linalg.norm(positions[rest_frame] - dressed, axis=1).max())


# Cloth inside its own garment: a sleeve's vertices behind the torso part, one trouser leg's behind
# the other's. Exact nearest points on the other part's triangles (among those round the point's
# nearest vertices of it), the side from the garment's vertex normals there, beside a part's rim
# counting as outside (a sleeve's first ring lies at the torso's armhole, never behind it).

#: Deeper than this behind another part counts as inside (as for the body: 1 mm).
PART_INSIDE = 1e-3
#: The triangles tried for a point: those round its this many nearest vertices of the other part.
NEAREST_VERTICES = 8
#: Farther than this from a part is outside it: no part of a garment is thicker than 20 cm.
PART_REACH = 0.2
#: A nearest point this close (m) to a part's rim is beside it.
ON_PART_RIM = 1e-7


def closest_on_triangles(points: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray]:
    """The closest points (..., 3) on triangles ``a b c`` (..., 3 each) to ``points`` (...,
    3), and their barycentric weights (..., 3): by the triangle's Voronoi regions (Ericson,
    Real-Time Collision Detection, 5.1.5), all at once."""
    ab, ac, ap = b - a, c - a, points - a
    bp, cp = points - b, points - c

    def dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return np.einsum("...i,...i->...", x, y)

    d1, d2, d3, d4, d5, d6 = dot(ab, ap), dot(ac, ap), dot(ab, bp), dot(ac, bp), dot(ab, cp), dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    total = np.where(np.abs(va + vb + vc) > 0, va + vb + vc, 1.0)
    v, w = vb / total, vc / total  # inside the face
    weights = np.stack([1 - v - w, v, w], axis=-1)

    def region(mask: np.ndarray, values: np.ndarray) -> None:
        weights[mask] = values[mask]

    def on_edge(t: np.ndarray, i: int, j: int) -> np.ndarray:
        out = np.zeros(t.shape + (3,))
        out[..., i], out[..., j] = 1 - t, t
        return out

    with np.errstate(divide="ignore", invalid="ignore"):
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        region((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), on_edge(t_bc, 1, 2))
        region((vb <= 0) & (d2 >= 0) & (d6 <= 0), on_edge(d2 / (d2 - d6), 0, 2))
        region((vc <= 0) & (d1 >= 0) & (d3 <= 0), on_edge(d1 / (d1 - d3), 0, 1))
    corner = np.eye(3)
    region((d6 >= 0) & (d5 <= d6), np.broadcast_to(corner[2], weights.shape))
    region((d3 >= 0) & (d4 <= d3), np.broadcast_to(corner[1], weights.shape))
    region((d1 <= 0) & (d2 <= 0), np.broadcast_to(corner[0], weights.shape))
    closest = weights[..., :1] * a + weights[..., 1:2] * b + weights[..., 2:] * c
    return closest, weights


def triangle_parts(triangles: np.ndarray, parts: np.ndarray) -> np.ndarray:
    """Each triangle's part (T,): the largest label among its corners (the seam's vertices are
    the part sewn onto, labelled lower: a sleeve's first ring of triangles is the sleeve's)."""
    return parts[triangles].max(axis=1)


def vertex_normals(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals (V, 3) of the triangles' winding."""
    corners = vertices[triangles]
    faces = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normals = np.zeros_like(vertices)
    for i in range(3):
        np.add.at(normals, triangles[:, i], faces)
    return normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-30)


def _rims(triangles: np.ndarray) -> np.ndarray:
    """Whether each triangle's edge i (corner i to i+1) is on it alone (T, 3)."""
    pairs = np.sort(np.stack([triangles, np.roll(triangles, -1, axis=1)], axis=2), axis=2).reshape(-1, 2)
    _, inverse, counts = np.unique(pairs, axis=0, return_inverse=True, return_counts=True)
    return (counts[inverse.ravel()] == 1).reshape(-1, 3)


def depths_behind(points: np.ndarray, vertices: np.ndarray, triangles: np.ndarray, normals: np.ndarray
                  ) -> np.ndarray:
    """How deep (P,) each point is behind the open surface ``triangles`` of ``vertices`` (V, 3;
    its unit vertex ``normals`` pointing out): the distance to its nearest point there where the
    normal interpolated at that point faces away from it, 0 where it does not, beside the
    surface's rim or farther than :data:`PART_REACH`."""
    if not len(points) or not len(triangles):
        return np.zeros(len(points))
    used = np.unique(triangles)
    incident = [[] for _ in range(len(vertices))]
    for t, corners in enumerate(triangles.tolist()):
        for corner in corners:
            incident[corner].append(t)
    width = max(len(incident[v]) for v in used)
    around = np.full((len(vertices), width), -1)
    for v in used.tolist():
        around[v, : len(incident[v])] = incident[v]
    nearest_count = min(NEAREST_VERTICES, len(used))
    gaps = np.linalg.norm(points[:, None, :] - vertices[used][None, :, :], axis=2)
    nearest = used[np.argpartition(gaps, nearest_count - 1, axis=1)[:, :nearest_count]]
    candidates = around[nearest].reshape(len(points), -1)  # (P, C), -1 padding
    valid = candidates >= 0
    safe = np.where(valid, candidates, 0)
    corners = vertices[triangles[safe]]  # (P, C, 3, 3)
    closest, weights = closest_on_triangles(points[:, None, :], corners[..., 0, :], corners[..., 1, :],
                                            corners[..., 2, :])
    distance = np.where(valid, np.linalg.norm(closest - points[:, None, :], axis=2), np.inf)
    best = distance.argmin(axis=1)
    rows = np.arange(len(points))
    triangle, near, weight = safe[rows, best], closest[rows, best], weights[rows, best]
    normal = np.einsum("pc,pci->pi", weight, normals[triangles[triangle]])
    behind = np.einsum("pi,pi->p", points - near, normal) < 0
    # beside the rim: the nearest point on a rim edge of its triangle, or at a corner on the rim
    rims = _rims(triangles)
    on_rim_vertex = np.zeros(len(vertices), dtype=bool)
    for i in range(3):
        on_rim_vertex[triangles[:, [i, (i + 1) % 3]][rims[:, i]].ravel()] = True
    tri = triangles[triangle]
    beside = ((weight > 1 - 1e-9) & on_rim_vertex[tri]).any(axis=1)
    for i in range(3):
        beside |= rims[triangle, i] & (weight[:, (i + 2) % 3] < ON_PART_RIM)
    depth = distance[rows, best]
    return np.where(behind & ~beside & (depth < PART_REACH), depth, 0.0)


def part_depths(vertices: np.ndarray, triangles: np.ndarray, parts: np.ndarray, outward: float = 1.0
                ) -> np.ndarray:
    """How deep (N,) each vertex of a garment (``vertices`` (N, 3), ``triangles``, each vertex's
    part (N,)) is behind another part of it (its deepest; 0 where behind none): a sleeve's
    vertices behind the torso's surface, the torso's behind a sleeve's, one leg's behind the other
    leg's or the pelvis'. ``outward``: +1 where the triangles wind with their normals out of the
    garment (away from the body), -1 where against."""
    normals = outward * vertex_normals(vertices, triangles)
    owner = triangle_parts(triangles, parts)
    depth = np.zeros(len(vertices))
    for part in np.unique(parts):
        own = triangles[owner == part]
        touching = np.zeros(len(vertices), dtype=bool)
        touching[own.ravel()] = True  # its own vertices and the seam's lie on it
        others = np.flatnonzero(~touching)
        depth[others] = np.maximum(depth[others], depths_behind(vertices[others], vertices, own, normals))
    return depth


def self_penetration(positions: np.ndarray, triangles: np.ndarray, parts: np.ndarray, outward: float = 1.0
                     ) -> np.ndarray:
    """:func:`part_depths` of every frame of ``positions`` (F, N, 3): (F, N)."""
    return np.stack([part_depths(frame, triangles, parts, outward) for frame in positions])
