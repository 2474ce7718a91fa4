"""How deep cloth vertices are inside a surface, frame by frame: a body (closed) or the garment
beneath (open: beside its rims counts as outside). The nearest point on the surface comes from
mathutils' BVH tree; the side from the surface's vertex normals interpolated there (METHOD.md's
side of a surface), which stays right at edges and corners where a face normal would not. A
body, though, is closed, and its skin folds over itself where a joint bends far (a hip sitting
down), where the nearest point's normal can face inwards: a vertex is inside a body where a ray
from it crosses the body an odd number of times, whatever the normals say."""

from __future__ import annotations

import numpy as np
from mathutils import Vector
from mathutils.bvhtree import BVHTree

from .measures import vertex_normals

#: Deeper than this counts as inside (METHOD.md's 1 mm).
INSIDE = 1e-3
#: A nearest point this close to a rim edge is beside the rim (the tree works in single precision).
ON_RIM = 1e-5
#: The directions of the rays counting a body's crossings (along no axis a mesh lines up with): a
#: ray through an edge or a corner can count a crossing twice or not at all, so an odd count is
#: taken when two of the three rays say so.
RAYS = [Vector(d).normalized() for d in ((0.3106, 0.5715, 0.7596), (-0.6421, 0.2113, -0.7368),
                                         (0.5237, -0.8116, 0.2589))]
#: No point of a body is deeper inside it than this (m): further from its surface is outside.
THICKEST = 0.25


def barycentric(points: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """The barycentric weights (N, 3) of points (N, 3) in their triangles (N, 3, 3)."""
    a = corners[:, 0]
    v0, v1, v2 = corners[:, 1] - a, corners[:, 2] - a, points - a
    d00, d01, d11 = (np.einsum("ni,ni->n", x, y) for x, y in ((v0, v0), (v0, v1), (v1, v1)))
    d20, d21 = np.einsum("ni,ni->n", v2, v0), np.einsum("ni,ni->n", v2, v1)
    denominator = np.maximum(d00 * d11 - d01 * d01, 1e-30)
    w1, w2 = (d11 * d20 - d01 * d21) / denominator, (d00 * d21 - d01 * d20) / denominator
    return np.stack([1 - w1 - w2, w1, w2], axis=1)


def rim_edges(triangles: np.ndarray) -> np.ndarray:
    """Whether each triangle's edge i (corner i to corner i+1) is on one triangle only (T, 3)."""
    pairs = np.sort(np.stack([triangles, np.roll(triangles, -1, axis=1)], axis=2), axis=2)  # (T, 3, 2)
    _, inverse, counts = np.unique(pairs.reshape(-1, 2), axis=0, return_inverse=True, return_counts=True)
    return (counts[inverse.ravel()] == 1).reshape(-1, 3)


class Surface:
    """One surface's triangles (and rims, for an open one), outward as ``outward`` (+1 with the
    triangles' winding, -1 against it)."""

    def __init__(self, triangles: np.ndarray, open_surface: bool, outward: float = 1.0):
        self.triangles = triangles
        self.rims = rim_edges(triangles) if open_surface else None
        if open_surface:  # a triangle may touch a rim at a corner only
            on_rim = np.zeros(triangles.max() + 1, dtype=bool)
            rim_pairs = [triangles[:, [i, (i + 1) % 3]][self.rims[:, i]] for i in range(3)]
            on_rim[np.concatenate(rim_pairs).ravel()] = True
            self.rim_corners = on_rim[triangles]
        self.outward = outward

    def depths(self, vertices: np.ndarray, points_sets: list[np.ndarray]) -> list[np.ndarray]:
        """How deep (m, 0 outside) each point of each set (N, 3) is behind the surface at
        ``vertices`` (V, 3): one tree for all the sets at this frame."""
        tree = BVHTree.FromPolygons(vertices.tolist(), self.triangles.tolist())
        normals = self.outward * vertex_normals(vertices, self.triangles) if self.rims is not None else None
        out = []
        for points in points_sets:
            hits = [tree.find_nearest(Vector(p)) for p in points.tolist()]
            nearest = np.array([hit[0] for hit in hits])
            index = np.array([hit[2] for hit in hits])
            corners = vertices[self.triangles[index]]
            # the depth the distance to the nearest point; the side from the normal there, or a
            # closed surface's crossings
            distance = np.linalg.norm(points - nearest, axis=1)
            if self.rims is not None:
                weights = barycentric(nearest, corners)
                normal = np.einsum("nc,nci->ni", weights, normals[self.triangles[index]])
                behind = np.einsum("ni,ni->n", points - nearest, normal) < 0
                behind &= ~self._beside_rim(nearest, corners, self.rims[index], self.rim_corners[index])
            else:
                behind = np.zeros(len(points), dtype=bool)
                for i in np.flatnonzero(distance < THICKEST):
                    odd = [self._crossings(tree, points[i], ray) % 2 for ray in RAYS[:1]]
                    if odd[0]:  # most points are outside: the other rays only where the first says inside
                        odd += [self._crossings(tree, points[i], ray) % 2 for ray in RAYS[1:]]
                    behind[i] = sum(odd) >= 2
            out.append(np.where(behind, distance, 0.0))
        return out

    @staticmethod
    def _crossings(tree: BVHTree, point: np.ndarray, ray: Vector, most: int = 64) -> int:
        """How many times a ray from ``point`` along ``ray`` crosses the surface."""
        origin, count = Vector(point), 0
        while count < most:
            hit = tree.ray_cast(origin, ray)[0]
            if hit is None:
                break
            count += 1
            origin = hit + 1e-5 * ray
        return count

    @staticmethod
    def _beside_rim(nearest: np.ndarray, corners: np.ndarray, rims: np.ndarray, rim_corners: np.ndarray
                    ) -> np.ndarray:
        beside = (rim_corners & (np.linalg.norm(corners - nearest[:, None], axis=2) < ON_RIM)).any(axis=1)
        for i in range(3):
            start, edge = corners[:, i], corners[:, (i + 1) % 3] - corners[:, i]
            along = np.einsum("ni,ni->n", nearest - start, edge) / np.einsum("ni,ni->n", edge, edge)
            t = np.clip(along, 0, 1)
            beside |= rims[:, i] & (np.linalg.norm(start + t[:, None] * edge - nearest, axis=1) < ON_RIM)
        return beside


def outward_sign(vertices: np.ndarray, triangles: np.ndarray, body: np.ndarray, body_triangles: np.ndarray
                 ) -> float:
    """+1 where a garment's triangles (at rest) wind with their normals away from the body, else -1."""
    tree = BVHTree.FromPolygons(body.tolist(), body_triangles.tolist())
    corners = vertices[triangles]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    centres = corners.mean(axis=1)
    nearest = np.array([tree.find_nearest(Vector(c))[0] for c in centres.tolist()])
    return 1.0 if np.einsum("ti,ti->t", normals, centres - nearest).sum() > 0 else -1.0


def inside(surface: Surface, rows: dict[str, tuple[np.ndarray, np.ndarray]]) -> dict[str, dict[str, float]]:
    """For each row's points (F, N, 3) behind the surface moving as that row's surface frames
    (F, V, 3): the share of vertex-frames deeper than :data:`INSIDE` and the worst depth (m).
    Rows behind the same surface frames (the same array) share one tree per frame."""
    groups: dict[int, list[str]] = {}
    for name, (_, frames) in rows.items():
        groups.setdefault(id(frames), []).append(name)
    depths: dict[str, list[np.ndarray]] = {name: [] for name in rows}
    for names in groups.values():
        frames = rows[names[0]][1]
        for frame in range(len(frames)):
            for name, depth in zip(names, surface.depths(frames[frame], [rows[n][0][frame] for n in names])):
                depths[name].append(depth)
    return {name: {"rate": float(np.mean(np.array(d) > INSIDE)), "worst": float(np.max(d))}
            for name, d in depths.items()}
