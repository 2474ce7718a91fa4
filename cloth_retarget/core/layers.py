"""Outfits (beyond the paper): each garment kept outside the retargeted garments beneath it.

Garments are ordered inner to outer. At every frame a garment is resolved against the body and
against the garments beneath it as they were retargeted at that frame (step 6, as against the
body: retarget.py): a vertex nearer to them than its *layer clearance* moves out along their
normal, the move smoothed and the edge lengths restored. The clearance is the distance the
vertex keeps from those garments in the source at rest, where that is less than the collision
offset: a top that lies on the skirt's waistband in the source may lie on it on the target too.

An open garment has no inside: a point counts as inside the garments beneath only where its
nearest point on them lies within them, not on their border (a top's shoulders are beside the
skirt, not inside it). The side is taken from their vertex normals interpolated there, each
garment's turned to point away from the body.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .collision import BodySurface, NearestTriangles
from .mesh import vertex_normals
from .quality import PENETRATION_TOLERANCE
from .topology import Topology

#: A barycentric weight at most this is zero: the nearest point lies on the opposite edge.
ON_EDGE = 1e-9


@dataclass(frozen=True)
class Layers:
    """The garments beneath one, as one mesh: their triangles (T, 3) into their vertices stacked
    in order, each garment's wound so that its normals point away from the body, and which
    triangle edges are the mesh's border (T, 3) bool: the edge opposite each corner."""

    triangles: np.ndarray
    border_edges: np.ndarray
    border_vertices: np.ndarray  #: (M,) bool

    @cached_property
    def topology(self) -> Topology:
        """The triangles as a mesh (for the nearest-point queries on it)."""
        return Topology.of_triangles(len(self.border_vertices), self.triangles)

    @classmethod
    def of(cls, garments: list[tuple[np.ndarray, np.ndarray]], body: BodySurface) -> Layers:
        """The layers of ``garments`` (positions (N_i, 3) at rest and triangles (T_i, 3), inner
        to outer) on ``body`` at rest, which says which way each one's outside is."""
        stacked, offset = [], 0
        for positions, triangles in garments:
            nearest = body.sample(positions)[0]
            outward = np.einsum("ij,ij->", vertex_normals(positions, triangles), positions - nearest)
            stacked.append((triangles if outward >= 0 else triangles[:, ::-1]) + offset)
            offset += len(positions)
        triangles = np.concatenate(stacked)
        edges = np.sort(np.stack([triangles[:, [1, 2]], triangles[:, [2, 0]], triangles[:, [0, 1]]], axis=1),
                        axis=2)
        pairs, inverse, uses = np.unique(edges.reshape(-1, 2), axis=0, return_inverse=True,
                                         return_counts=True)
        border_edges = (uses[inverse.ravel()] == 1).reshape(-1, 3)
        border_vertices = np.zeros(offset, dtype=bool)
        border_vertices[pairs[uses == 1].ravel()] = True
        return cls(triangles, border_edges, border_vertices)

    def surface(self, positions: np.ndarray, query: NearestTriangles) -> LayerSurface:
        """The layers at one frame: their vertices (M, 3) stacked, and the nearest-point query on
        them (their :attr:`triangles`)."""
        return LayerSurface(positions, self.triangles, query, layers=self)


class LayerSurface(BodySurface):
    """The garments beneath one at one frame. Signed distances as a body's, but ``+inf`` for a
    point beside them (its nearest point on their border): it is neither inside nor near."""

    def __init__(self, positions: np.ndarray, triangles: np.ndarray, nearest_triangles: NearestTriangles,
                 layers: Layers):
        super().__init__(positions, triangles, nearest_triangles, orient=False)  # each wound so already
        self._layers = layers

    def fused(self, name: str):
        return None  # a compiled sample or update would not know what is beside the garments

    def sample(self, points: np.ndarray, hint: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        nearest, normal, signed, triangle, weights = self.locate(points, hint)
        layers = self._layers
        on_border_edge = ((weights <= ON_EDGE) & layers.border_edges[triangle]).any(axis=1)
        at_border_vertex = ((weights >= 1.0 - ON_EDGE)
                            & layers.border_vertices[self.triangles[triangle]]).any(axis=1)
        return nearest, normal, np.where(on_border_edge | at_border_vertex, np.inf, signed), triangle


def layer_clearance(source_distance: np.ndarray, offset: float) -> np.ndarray:
    """The distance (N,) each vertex of a garment keeps from the garments beneath it: the
    collision ``offset``, or less where the source at rest keeps less (``source_distance`` (N,),
    its signed distances to them; never below zero)."""
    return np.clip(source_distance, 0.0, offset)


def layer_penetration(signed_distance: np.ndarray) -> int:
    """Vertices (of an outer garment, by their signed distances (N,) to the garments beneath
    it) more than the penetration tolerance inside them (beside them counts as outside)."""
    return int(np.count_nonzero(signed_distance < -PENETRATION_TOLERANCE))

