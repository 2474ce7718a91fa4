"""Step 6: resolve the collisions that adding details to the body-oriented cloth can cause.

Each frame on its own: nothing propagates between frames.

- cloth-body: a vertex whose signed distance to the body is below its clearance moves out to
  ``q + clearance n`` (``q`` its nearest body point, ``n`` the body normal there);
- self: a detail vector that would pierce the body-oriented target cloth is shortened.

Nearest-point and ray queries come from outside (Blender's BVH trees in the add-on, the exact
brute-force :class:`BruteForceSurface` for tests), behind the small protocols below.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from . import compiled
from .mesh import closest_points_on_triangles, normalized, vertex_normals


class NearestTriangles(Protocol):
    def __call__(self, points: np.ndarray, hint: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Nearest body triangle (N,) int and barycentric weights (N, 3) of the nearest point.

        ``hint`` (N,), a triangle near each point (last frame's nearest, say), only speeds the
        search up (its distance bounds it); the answer is the same without it.
        """


class FirstHits(Protocol):
    def __call__(self, origins: np.ndarray, vectors: np.ndarray, skip: np.ndarray) -> np.ndarray:
        """Fraction (N,) of each segment ``origin + s vector``, s in (0, 1], at its first hit.

        1.0 where there is none; hits on triangles ``skip`` (N, j) (-1 padded) are ignored.
        """


@dataclass
class BodySurface:
    """A body at one frame: positions (M, 3), triangles (T, 3), its nearest-point query, and unit
    vertex normals (M, 3) (area-weighted ones are computed when none are given).

    The normals are turned to point out of the body (``orient``) whichever way its faces are
    wound: a body modelled inside out, or mirrored by a negative scale, would otherwise tell
    inside from outside the other way round, and the cloth would be pushed into it.
    """

    positions: np.ndarray
    triangles: np.ndarray
    nearest_triangles: NearestTriangles
    vertex_normals: np.ndarray | None = field(default=None, repr=False)
    orient: bool = True

    def __post_init__(self) -> None:
        if self.vertex_normals is None:
            self.vertex_normals = vertex_normals(self.positions, self.triangles)
        if self.orient and facing_in(self.positions, self.vertex_normals):
            self.vertex_normals = -self.vertex_normals

    def sample(self, points: np.ndarray, hint: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Nearest body points (N, 3), body normals there (N, 3), signed distances (N,), and the
        nearest triangles (N,) (good hints for nearby points, see :class:`NearestTriangles`).

        The normal interpolates the vertex normals, so it turns smoothly over edges; the sign
        says on which side of it the point lies (negative: inside the body).
        """
        fused = self.fused("sample")  # a compiled query does it all in one call
        if fused is not None:
            return fused(points, hint, self.vertex_normals)
        return self.locate(points, hint)[:4]

    def fused(self, name: str):
        """The compiled query's own ``name`` (sample, update): the whole of :meth:`sample`, or of
        :meth:`Proximity.update`, in one call; None for a query without it."""
        return getattr(self.nearest_triangles, name, None)

    def locate(self, points: np.ndarray, hint: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`sample`, and the barycentric weights (N, 3) of the nearest points."""
        triangle, barycentric = self.nearest_triangles(points, hint)
        corners = self.triangles.take(triangle, axis=0)
        nearest = np.einsum("nc,nci->ni", barycentric, self.positions.take(corners, axis=0))
        normal = normalized(np.einsum("nc,nci->ni", barycentric, self.vertex_normals.take(corners, axis=0)))
        offset = points - nearest
        distance = np.linalg.norm(offset, axis=1)
        sign = np.where(np.einsum("ij,ij->i", offset, normal) < 0, -1.0, 1.0)
        return nearest, normal, sign * distance, triangle, barycentric


def facing_in(positions: np.ndarray, normals: np.ndarray) -> bool:
    """Whether a body's vertex normals (M, 3) at ``positions`` (M, 3) point into it, on the
    whole: away from its centre more often than towards it (a closed body's outward normals sum
    up to its volume, and so do, near enough, those of a body with holes)."""
    return float(np.einsum("ij,ij->", normals, positions - positions.mean(axis=0))) < 0.0


class BruteForceSurface:
    """Exact nearest triangles by trying all of them: O(N T), for tests and small meshes."""

    def __init__(self, positions: np.ndarray, triangles: np.ndarray):
        self._corners = [positions[triangles[:, i]] for i in range(3)]

    def __call__(self, points: np.ndarray, hint: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        a, b, c = self._corners
        triangle = np.empty(len(points), dtype=np.int64)
        barycentric = np.empty((len(points), 3))
        chunk = max(1, 2**22 // max(len(a), 1))
        for start in range(0, len(points), chunk):
            block = points[start : start + chunk, None, :]
            closest, weights = closest_points_on_triangles(block, a, b, c)
            best = np.argmin(np.sum((closest - block) ** 2, axis=2), axis=1)
            rows = np.arange(len(best))
            triangle[start : start + chunk] = best
            barycentric[start : start + chunk] = weights[rows, best]
        return triangle, barycentric


class Proximity:
    """Signed distances (N,) of a moving cloth to one frame's body, queried only where needed.

    The distance to a fixed surface changes no faster than the point moves (it is 1-Lipschitz),
    so a vertex whose last exact distance, less how far it has moved since, still clears a
    threshold needs no new query (but for one beside a garment, which has no distance):
    :meth:`update` gives exact values wherever they could be below the threshold and certified
    lower bounds elsewhere. ``nearest``, ``normal`` and
    ``exact_distance`` (N,) hold each vertex's last exact query.
    """

    def __init__(self, body: BodySurface, points: np.ndarray, hint: np.ndarray | None = None):
        self.body = body
        self._reference = points.copy()
        self.nearest, self.normal, self.exact_distance, self.triangle = body.sample(points, hint)
        self.signed = self.exact_distance.copy()
        self.queries = len(points)

    def update(self, points: np.ndarray, threshold: np.ndarray | float) -> np.ndarray:
        """Distances of ``points`` (N, 3): exact where below ``threshold``, else lower bounds."""
        fused = self.body.fused("update")  # a compiled query: one call
        if fused is not None:
            state = (self._reference, self.exact_distance, self.nearest, self.normal, self.triangle)
            self.signed, queries = fused(points, threshold, state, self.body.vertex_normals)
            self.queries += queries
            return self.signed
        moved = np.linalg.norm(points - self._reference, axis=1)
        bound = self.exact_distance - moved
        # an unmoved vertex's is exact; one beside a garment (+inf, layers.py) has no bound: any
        # move may take it behind the garment
        stale = np.flatnonzero(((bound < threshold) | np.isinf(bound)) & (moved > 0))
        if len(stale):
            nearest, normal, exact, triangle = self.body.sample(points[stale], self.triangle[stale])
            self._reference[stale] = points[stale]
            self.nearest[stale], self.normal[stale], self.exact_distance[stale] = nearest, normal, exact
            self.triangle[stale] = triangle
            bound[stale] = exact
            self.queries += len(stale)
        self.signed = bound
        return bound


def push_onto_contact_planes(points: np.ndarray, proximity: Proximity, clearance: np.ndarray,
                             margin: float) -> np.ndarray:
    """Cheap push-out between exact ones: keep vertices on the outer side of their contact plane.

    A vertex whose last exact distance was below ``clearance + margin`` has a contact plane
    through its nearest body point ``q`` with the body normal ``n`` there; it is moved along
    ``n`` until ``n . (x - q) >= clearance``. Exact on flat parts of the body; a final
    :func:`push_out_of_body` settles the rest.
    """
    kernels = compiled.load()
    if kernels is not None:
        return kernels.passes.push_onto_contact_planes(
            np.ascontiguousarray(points, dtype=np.float64), proximity.exact_distance, proximity.nearest,
            proximity.normal, np.ascontiguousarray(np.broadcast_to(clearance, len(points)), dtype=np.float64),
            float(margin))
    contact = np.flatnonzero(proximity.exact_distance < clearance + margin)
    if not len(contact):
        return points
    normal = proximity.normal.take(contact, axis=0)
    height = np.einsum("ij,ij->i", points.take(contact, axis=0) - proximity.nearest.take(contact, axis=0),
                       normal)
    lift = clearance[contact] - height
    below = lift > 0
    if not below.any():
        return points
    points = points.copy()
    points[contact[below]] += lift[below, None] * normal[below]
    return points


def push_out_of_body(points: np.ndarray, proximity: Proximity, clearance: np.ndarray) -> np.ndarray:
    """The paper's cloth-body step: vertices closer than ``clearance`` (N,) move out to
    ``q + clearance n`` along the body normal at their nearest point ``q``.

    ``proximity.signed`` holds the distances after the move (re-measured: on a curved body a
    pushed vertex need not land exactly at its clearance).
    """
    signed = proximity.update(points, clearance)
    inside = np.flatnonzero(signed < clearance)
    if not len(inside):
        return points
    moved = points.copy()
    moved[inside] = proximity.nearest[inside] + clearance[inside, None] * proximity.normal[inside]
    proximity.update(moved, clearance)
    return moved


def shorten_piercing_details(
    body_oriented: np.ndarray, details: np.ndarray, first_hits: FirstHits, skip: np.ndarray,
    margin: float,
) -> np.ndarray:
    """The paper's self-collision step: cut each detail vector short of the body-oriented cloth.

    ``body_oriented`` (N, 3) is the target's body-oriented cloth the vectors start from,
    ``details`` (N, 3) the transferred detail vectors, ``skip`` (N, j) the cloth triangles around
    each vertex (its own surface, which every vector starts on). A pierced vector keeps the part
    up to ``margin`` (scene units) before the hit.
    """
    length = np.linalg.norm(details, axis=1)
    fraction = first_hits(body_oriented, details, skip)
    pierced = fraction < 1.0
    if not pierced.any():
        return details
    kept = np.clip(fraction * length - margin, 0.0, None) / np.maximum(length, 1e-12)
    return np.where(pierced[:, None], details * np.minimum(kept, 1.0)[:, None], details)


class BruteForceHits:
    """Exact first hits of segments on a triangle mesh by trying every triangle (Moller-Trumbore)."""

    def __init__(self, positions: np.ndarray, triangles: np.ndarray):
        self._v0 = positions[triangles[:, 0]]
        self._e1 = positions[triangles[:, 1]] - self._v0
        self._e2 = positions[triangles[:, 2]] - self._v0

    def __call__(self, origins: np.ndarray, vectors: np.ndarray, skip: np.ndarray) -> np.ndarray:
        fraction = np.ones(len(origins))
        for i, (origin, vector) in enumerate(zip(origins, vectors)):
            p = np.cross(vector, self._e2)
            det = np.einsum("ij,ij->i", self._e1, p)
            with np.errstate(divide="ignore", invalid="ignore"):
                inv = 1.0 / det
                s = origin - self._v0
                u = np.einsum("ij,ij->i", s, p) * inv
                q = np.cross(s, self._e1)
                v = (q @ vector) * inv
                t = np.einsum("ij,ij->i", self._e2, q) * inv
                hit = (np.abs(det) > 1e-18) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0) & (t <= 1)
            hit[skip[i][skip[i] >= 0]] = False
            if hit.any():
                fraction[i] = t[hit].min()
        return fraction
