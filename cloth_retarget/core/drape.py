"""The drape's rest shapes: how much of a settled cloth replaces its rest shape, vertex by vertex.

Blender's cloth solver settles both cloths on their bodies at the rest pose (blender/drape.py).
Where a cloth rests on its body (within a few times its closest distance to it, as in the fit:
:func:`~.fit.support`), the settled shape is right: the target keeps its own drape there, and the
source's drape leaves its details. Where it hangs away from the body and swings, the drape the
solver settles at rest is a poorer guess of the shape the cloth swings about (measured on the
demo: swapping all of it moved the child's skirt further from its re-simulation), so only the
fraction ``hanging`` of it is taken there. Source and target take the same fraction at
corresponding vertices, so that a detail means the same on both.

A blend of two shapes is not a cloth shape (where the fraction changes, its edges shrink or
stretch), so the blend is relaxed back to the blend of both shapes' edge lengths, pinned
vertices held, and kept out of the body.
"""

from __future__ import annotations

import numpy as np

from .collision import BodySurface, Proximity, push_onto_contact_planes, push_out_of_body
from .fit import CONTACT_MARGIN, MIN_CLEARANCE, RELAX_ROUNDS, SUPPORT_DISTANCES, support
from .mesh import edge_lengths
from .strain import EdgeLengths

#: Accelerated edge-length passes per round of the relaxation (a blend may be far from a cloth
#: shape: more than the fit needs).
RELAX_PASSES = 40

def resting(signed_distance: np.ndarray) -> np.ndarray:
    """How much (N,) each vertex of a settled cloth rests on its body, by its signed distance to
    it (N,): 1 within :data:`~.fit.SUPPORT_DISTANCES` [0] times the cloth's closest distance,
    0 beyond [1] times, smoothly between."""
    closest = max(float(np.min(signed_distance, initial=np.inf)), MIN_CLEARANCE)
    return support(signed_distance, *(closest * factor for factor in SUPPORT_DISTANCES))


def drape_fractions(source_distance: np.ndarray, target_distance: np.ndarray, hanging: float) -> np.ndarray:
    """The fraction (N,) of each vertex's drape taken, from both settled cloths' signed
    distances to their bodies (N,): all of it where both rest on their bodies, ``hanging``
    where both hang, the mean of the two sides between."""
    rests = 0.5 * (resting(source_distance) + resting(target_distance))
    return hanging + (1.0 - hanging) * rests


def blend_drape(rest: np.ndarray, settled: np.ndarray, fraction: np.ndarray, edges: np.ndarray,
                body: BodySurface | None = None, pinned: np.ndarray | None = None) -> np.ndarray:
    """``rest`` (N, 3) moved the ``fraction`` (N,) of the way to ``settled`` (N, 3), relaxed to the
    blend of both shapes' edge lengths (edges (E, 2)), ``pinned`` (N,) vertices held, and kept
    out of ``body`` at least as far as the nearer of the two shapes (where given)."""
    if np.all(fraction >= 1.0):
        return settled.copy()
    if np.all(fraction <= 0.0):
        return rest.copy()
    blended = rest + fraction[:, None] * (settled - rest)
    along = 0.5 * (fraction[edges[:, 0]] + fraction[edges[:, 1]])
    lengths = (1.0 - along) * edge_lengths(rest, edges) + along * edge_lengths(settled, edges)
    fixed = pinned if pinned is not None and pinned.any() else None
    projection = EdgeLengths(edges, len(rest), fixed)
    if body is None:
        return projection.project_accelerated(blended, lengths, RELAX_ROUNDS * RELAX_PASSES)
    # as the fit relaxes: rounds of passes, each followed by pushes out of the body
    clearance = np.maximum(np.minimum(body.sample(rest)[2], body.sample(settled)[2]), 0.0)
    if fixed is not None:
        clearance[fixed] = -np.inf  # held where they are
    proximity = Proximity(body, blended)
    margin = CONTACT_MARGIN * max(float(np.min(clearance, initial=0.0)), MIN_CLEARANCE)
    blended = push_out_of_body(blended, proximity, clearance)
    for _ in range(RELAX_ROUNDS):
        blended = projection.project_accelerated(blended, lengths, RELAX_PASSES)
        blended = push_onto_contact_planes(blended, proximity, clearance, margin)
        blended = push_out_of_body(blended, proximity, clearance)
    return blended
