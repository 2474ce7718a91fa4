"""Vertex Block Descent (Chen et al. 2024, "Vertex Block Descent") over the same cloth model,
contact planes and guide as the product's XPBD (core/dynamics.py), for the benches that chose
between them (docs/measurements-dynamics.md): ``substeps`` implicit-Euler steps per frame, each
``iterations`` Gauss-Seidel sweeps over a vertex colouring, every vertex moved by one Newton
step on its share of the step's energy (inertia, air drag, the guide, Blender's springs and
their damping; bending a force, as in the product), then lifted onto its contact planes.
Compiled only (numba), one thread.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cloth_retarget.core import dynamics
from cloth_retarget.core.compiled.dynamics import TINY, _due, bend_forces, bend_shape, keep_above
from cloth_retarget.core.dynamics_model import ClothModel, coloring, spring_incidence


@njit(cache=True, error_model="numpy")
def frame(x, v, guide_before, guide, held, guide_stiffness, masses, gravity, air, substeps, iterations,
          bend_updates, rest_lengths, stretch_k, compress_k, stretch_c, compress_c, hinges,
          rest_sin, rest_cos, bend_k, bend_c, color_order, color_offsets, spring_offsets, spring_slots,
          spring_others, contact_offsets, contact_points, contact_normals, contact_floor, contact_start):
    """One frame (the arguments as core.compiled.dynamics.frame's, and the vertex colouring and
    each vertex's springs, see :class:`Vertices`)."""
    n = len(x)
    h = 1.0 / substeps
    position = x.copy()
    velocity = v.copy()
    inverse_mass = np.where(held, 0.0, 1.0 / masses)
    start = np.empty_like(position)
    target = np.empty_like(position)
    goal = np.empty_like(position)
    force = np.zeros((n, 3))
    grads = np.zeros((len(hinges), 4, 3))
    turning = np.zeros(len(hinges))
    for step in range(1, substeps + 1):
        share = step / substeps
        if _due(step, bend_updates, substeps):
            bend_shape(position, hinges, rest_sin, rest_cos, bend_k, grads, turning)
            bend_forces(velocity, hinges, bend_c, bend_k, inverse_mass, 1.0 / bend_updates, grads, turning,
                        force)
        for i in range(n):
            for axis in range(3):
                start[i, axis] = position[i, axis]
                goal[i, axis] = guide_before[i, axis] + share * (guide[i, axis] - guide_before[i, axis])
                target[i, axis] = position[i, axis] + h * velocity[i, axis] + h * h * (
                    gravity[axis] + force[i, axis] / masses[i])
                position[i, axis] = goal[i, axis] if held[i] else start[i, axis] + h * velocity[i, axis]
        for _ in range(iterations):
            for color in range(len(color_offsets) - 1):
                for slot in range(color_offsets[color], color_offsets[color + 1]):
                    i = color_order[slot]
                    if held[i]:
                        continue
                    _solve_vertex(i, position, start, target, goal, masses[i] / (h * h), air / h,
                                  guide_stiffness[i], h, rest_lengths, stretch_k, compress_k, stretch_c,
                                  compress_c, spring_offsets, spring_slots, spring_others)
                    keep_above(i, position, 1.0 - share, contact_offsets, contact_points, contact_normals,
                               contact_floor, contact_start)
        for i in range(n):
            for axis in range(3):
                velocity[i, axis] = (position[i, axis] - start[i, axis]) / h
    return position, velocity


@njit(cache=True, error_model="numpy")
def _solve_vertex(i, position, start, target, goal, inertia, drag, pull, h, rest_lengths, stretch_k,
                  compress_k, stretch_c, compress_c, spring_offsets, spring_slots, spring_others):
    """Vertex ``i`` moved by one Newton step on its part of the step's energy (in place)."""
    xi0, xi1, xi2 = position[i, 0], position[i, 1], position[i, 2]
    s0 = s1 = s2 = 0.0
    h0 = h1 = h2 = h3 = h4 = h5 = 0.0
    for k in range(spring_offsets[i], spring_offsets[i + 1]):
        e, j = spring_slots[k], spring_others[k]
        d0, d1, d2 = position[j, 0] - xi0, position[j, 1] - xi1, position[j, 2] - xi2
        length = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        inverse = 1.0 / max(length, TINY)
        u0, u1, u2 = d0 * inverse, d1 * inverse, d2 * inverse
        rest = rest_lengths[e]
        if length >= rest:
            stiffness, damping = stretch_k[e], stretch_c[e] / h
        else:
            stiffness, damping = compress_k[e], compress_c[e] / h
        r0 = (position[j, 0] - start[j, 0]) - (xi0 - start[i, 0])
        r1 = (position[j, 1] - start[j, 1]) - (xi1 - start[i, 1])
        r2 = (position[j, 2] - start[j, 2]) - (xi2 - start[i, 2])
        along_pull = stiffness * (length - rest) + damping * (u0 * r0 + u1 * r1 + u2 * r2)
        s0 += along_pull * u0
        s1 += along_pull * u1
        s2 += along_pull * u2
        across = stiffness * max(0.0, 1.0 - rest * inverse)  # the Hessian kept positive (VBD's clamp)
        along = stiffness + damping - across
        h0 += along * u0 * u0 + across
        h1 += along * u1 * u1 + across
        h2 += along * u2 * u2 + across
        h3 += along * u0 * u1
        h4 += along * u0 * u2
        h5 += along * u1 * u2
    f0 = inertia * (target[i, 0] - xi0) + drag * (start[i, 0] - xi0) + pull * (goal[i, 0] - xi0) + s0
    f1 = inertia * (target[i, 1] - xi1) + drag * (start[i, 1] - xi1) + pull * (goal[i, 1] - xi1) + s1
    f2 = inertia * (target[i, 2] - xi2) + drag * (start[i, 2] - xi2) + pull * (goal[i, 2] - xi2) + s2
    diagonal = inertia + drag + pull
    a00, a11, a22 = diagonal + h0, diagonal + h1, diagonal + h2
    a01, a02, a12 = h3, h4, h5
    m00 = a11 * a22 - a12 * a12  # the symmetric 3x3 solve by its adjugate
    m01 = a02 * a12 - a01 * a22
    m02 = a01 * a12 - a02 * a11
    m11 = a00 * a22 - a02 * a02
    m12 = a01 * a02 - a00 * a12
    m22 = a00 * a11 - a01 * a01
    determinant = a00 * m00 + a01 * m01 + a02 * m02
    position[i, 0] = xi0 + (m00 * f0 + m01 * f1 + m02 * f2) / determinant
    position[i, 1] = xi1 + (m01 * f0 + m11 * f1 + m12 * f2) / determinant
    position[i, 2] = xi2 + (m02 * f0 + m12 * f1 + m22 * f2) / determinant


class Vertices:
    """What VBD needs of a model beyond XPBD's: a vertex colouring (no spring or hinge joins two
    vertices of a colour) and each vertex's springs with their other ends."""

    def __init__(self, model: ClothModel):
        pairs = [model.springs] + [model.hinges[:, [a, b]] for a in range(4) for b in range(a + 1, 4)]
        self.order, self.offsets = coloring(model.num_vertices, np.concatenate(pairs))
        self.spring_offsets, self.spring_slots, self.spring_others = spring_incidence(model.num_vertices,
                                                                                      model.springs)


def step(model: ClothModel, vertices: Vertices, state: dynamics.State, guide: np.ndarray, obstacles,
         dt: float, guide_time=np.inf, iterations: int = 4, substeps: int | None = None) -> dynamics.State:
    """core.dynamics.step with VBD's ``substeps`` (Blender's quality by default) x ``iterations``."""
    substeps = int(model.material.quality) if substeps is None else substeps

    def solve(x, v, before, guide_, held, pull, masses, gravity, air, _substeps, _updates, springs, *rest):
        (rest_lengths, _stretch_flex, _compress_flex, stretch_c, compress_c, _offsets, _anchors, _reach,
         hinges, rest_sin, rest_cos, bend_k, bend_c, *contacts) = rest
        # bending recomputed every step (VBD's few sweeps diverge on bending held over steps), no
        # tethers (they hold XPBD's pinned cloth, which its passes do not converge)
        return frame(x, v, before, guide_, held, pull, masses, gravity, air, substeps, iterations,
                     substeps, rest_lengths, model.stretch_stiffness,
                     model.compress_stiffness, stretch_c, compress_c, hinges, rest_sin, rest_cos, bend_k,
                     bend_c, vertices.order, vertices.offsets, vertices.spring_offsets, vertices.spring_slots,
                     vertices.spring_others, *contacts)

    return dynamics._step(model, state, guide, obstacles, dt, guide_time, substeps, solve)
