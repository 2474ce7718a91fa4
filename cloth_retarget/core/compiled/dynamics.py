"""Compiled frame of the guided dynamics pass (core/dynamics.py): XPBD small steps over Blender's
mass-spring cloth. core/dynamics_solver.py is the numpy twin: the same arithmetic in the same
order (a colour's springs, which share no vertex, one after the other here, all at once there;
a vertex's bending forces added in the hinges' order), so both give the same positions."""

from __future__ import annotations

import numpy as np
from numba import njit

TINY = 1e-12  # as core.mesh.TINY


@njit(cache=True, error_model="numpy")
def bend_shape(x, hinges, rest_sin, rest_cos, stiffness, grads, turning):
    """Each hinge's angle gradient ``grads`` (H, 4, 3) 1/m at ``x`` (N, 3) and its torque
    ``turning`` (H,) ``-K sin(angle - rest)`` (the energy K (1 - cos): Blender's linear torque
    where it matters, at small turns), into those arrays (dynamics_solver.bend_shape);
    ``rest_sin``, ``rest_cos`` (H,) of the rest angles."""
    for h in range(len(hinges)):
        a, b, c, d = hinges[h, 0], hinges[h, 1], hinges[h, 2], hinges[h, 3]
        ex, ey, ez = x[b, 0] - x[a, 0], x[b, 1] - x[a, 1], x[b, 2] - x[a, 2]
        px, py, pz = x[c, 0] - x[a, 0], x[c, 1] - x[a, 1], x[c, 2] - x[a, 2]
        qx, qy, qz = x[d, 0] - x[a, 0], x[d, 1] - x[a, 1], x[d, 2] - x[a, 2]
        squared = ex * ex + ey * ey + ez * ez
        length = np.sqrt(squared)
        nax, nay, naz = ey * pz - ez * py, ez * px - ex * pz, ex * py - ey * px
        nbx, nby, nbz = qy * ez - qz * ey, qz * ex - qx * ez, qx * ey - qy * ex
        cx, cy, cz = nay * nbz - naz * nby, naz * nbx - nax * nbz, nax * nby - nay * nbx
        na2 = max(nax * nax + nay * nay + naz * naz, 1e-24)
        nb2 = max(nbx * nbx + nby * nby + nbz * nbz, 1e-24)
        norms = 1.0 / np.sqrt(na2 * nb2)  # the turn's sine from the normals, without atan2
        sine = (cx * ex + cy * ey + cz * ez) * norms / max(length, TINY)
        cosine = (nax * nbx + nay * nby + naz * nbz) * norms
        turning[h] = -stiffness[h] * (sine * rest_cos[h] - cosine * rest_sin[h])
        fa = -length / na2
        fb = -length / nb2
        inverse = 1.0 / max(squared, 1e-24)
        ta = (px * ex + py * ey + pz * ez) * inverse
        tb = (qx * ex + qy * ey + qz * ez) * inverse
        gax, gay, gaz = fa * nax, fa * nay, fa * naz
        gbx, gby, gbz = fb * nbx, fb * nby, fb * nbz
        grads[h, 0, 0] = -(1.0 - ta) * gax - (1.0 - tb) * gbx
        grads[h, 0, 1] = -(1.0 - ta) * gay - (1.0 - tb) * gby
        grads[h, 0, 2] = -(1.0 - ta) * gaz - (1.0 - tb) * gbz
        grads[h, 1, 0], grads[h, 1, 1], grads[h, 1, 2] = -ta * gax - tb * gbx, -ta * gay - tb * gby, \
            -ta * gaz - tb * gbz
        grads[h, 2, 0], grads[h, 2, 1], grads[h, 2, 2] = gax, gay, gaz
        grads[h, 3, 0], grads[h, 3, 1], grads[h, 3, 2] = gbx, gby, gbz


#: The most a hinge's bending may turn it over an update, relative to explicit Euler's limit of 2
#: (of its damping's ``c S dt`` plus its stiffness's ``K S dt^2``, S its corners' sum of
#: ``|g|^2 / m``): above it, as where a fold squashes a triangle flat and its gradient grows
#: without bound, the hinge's force is scaled down to it.
BEND_LOAD = 2.0


@njit(cache=True, error_model="numpy")
def bend_forces(v, hinges, damping, stiffness, inverse_mass, interval, grads, turning, force):
    """Each vertex's bending force (N, 3) kg m/frame2 into ``force``: each hinge's ``turning``
    (H,) less its damping times its rate of turning at the velocities ``v`` (N, 3), along its
    ``grads`` (H, 4, 3), added hinge by hinge (dynamics_solver.bend_forces); no hinge's more than
    :data:`BEND_LOAD` allows over the ``interval`` (frames) it acts for."""
    force[:] = 0.0
    for h in range(len(hinges)):
        rate = 0.0
        spread = 0.0
        for r in range(4):
            corner = hinges[h, r]
            g = grads[h, r]
            rate += g[0] * v[corner, 0] + g[1] * v[corner, 1] + g[2] * v[corner, 2]
            spread += (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]) * inverse_mass[corner]
        scale = turning[h] - damping[h] * rate
        load = (damping[h] * interval + stiffness[h] * interval * interval) * spread
        if load > BEND_LOAD:
            scale *= BEND_LOAD / load
        for r in range(4):
            corner = hinges[h, r]
            force[corner, 0] += scale * grads[h, r, 0]
            force[corner, 1] += scale * grads[h, r, 1]
            force[corner, 2] += scale * grads[h, r, 2]


@njit(cache=True, error_model="numpy")
def keep_above(i, position, left, contact_offsets, contact_points, contact_normals, contact_floor,
               contact_start):
    """Vertex ``i`` lifted onto each of its contact planes it is below, in their order (in place);
    ``left`` is the share of the frame still to go (of the start depth still allowed)."""
    for p in range(contact_offsets[i], contact_offsets[i + 1]):
        n0, n1, n2 = contact_normals[p, 0], contact_normals[p, 1], contact_normals[p, 2]
        height = ((position[i, 0] - contact_points[p, 0]) * n0 + (position[i, 1] - contact_points[p, 1]) * n1
                  + (position[i, 2] - contact_points[p, 2]) * n2)
        floor = contact_floor[p] + contact_start[p] * left
        if height < floor:
            lift = floor - height
            position[i, 0] += lift * n0
            position[i, 1] += lift * n1
            position[i, 2] += lift * n2


@njit(cache=True, error_model="numpy")
def frame(x, v, guide_before, guide, held, guide_stiffness, masses, gravity, air, substeps, bend_updates,
          springs, rest_lengths, stretch_flex, compress_flex, stretch_c, compress_c,
          spring_color_offsets, tether_anchors, tether_lengths, hinges, rest_sin, rest_cos, bend_k, bend_c,
          contact_offsets, contact_points, contact_normals, contact_floor, contact_start):
    """One frame of ``substeps`` XPBD steps from positions ``x`` (N, 3) m and velocities ``v``
    (N, 3) m/frame: the new positions and velocities (new arrays). See core/dynamics.py.

    The guide goes from ``guide_before`` to ``guide`` (N, 3) over the frame; ``held`` (N,)
    vertices are on it, the others pulled to it by ``guide_stiffness`` (N,) kg/frame2. The
    springs, colour by colour, give way by ``stretch_flex`` and ``compress_flex`` (S,) (1 / their
    stiffness; inf: no spring that way). A vertex with a ``tether_anchors`` (N,) (-1: none) is kept
    within ``tether_lengths`` (N,) of it. Bending is recomputed ``bend_updates`` times per frame.
    Contact planes, vertex i's ``contact_offsets[i]:contact_offsets[i + 1]``: the vertex keeps
    above the plane through ``contact_points`` (P, 3) of normal ``contact_normals`` (P, 3) by
    ``contact_floor`` (P,), less ``contact_start`` (P,) (<= 0: how deep it began the frame) in a
    share shrinking over the frame."""
    n = len(x)
    h = 1.0 / substeps
    position = x.copy()
    velocity = v.copy()
    start = np.empty_like(position)
    free = np.empty_like(position)  # where each vertex is before its contacts lift it
    force = np.zeros((n, 3))
    grads = np.zeros((len(hinges), 4, 3))
    turning = np.zeros(len(hinges))
    inverse_mass = np.empty(n)
    keep = np.empty(n)  # what the air leaves of a velocity over a step
    pull = np.zeros(n)  # the share of its way to the guide a vertex is pulled in a step
    for i in range(n):
        inverse_mass[i] = 0.0 if held[i] else 1.0 / masses[i]
        keep[i] = 1.0 / (1.0 + h * air / masses[i])
        if not held[i] and guide_stiffness[i] > 0.0:
            pull[i] = inverse_mass[i] / (inverse_mass[i] + 1.0 / (guide_stiffness[i] * h * h))
    for step in range(1, substeps + 1):
        share = step / substeps
        if _due(step, bend_updates, substeps):
            bend_shape(position, hinges, rest_sin, rest_cos, bend_k, grads, turning)
            bend_forces(velocity, hinges, bend_c, bend_k, inverse_mass, 1.0 / bend_updates, grads, turning,
                        force)
        for i in range(n):
            for axis in range(3):
                start[i, axis] = position[i, axis]
                if held[i]:
                    before = guide_before[i, axis]
                    position[i, axis] = before + share * (guide[i, axis] - before)
                else:
                    accelerated = velocity[i, axis] + h * (gravity[axis] + force[i, axis] * inverse_mass[i])
                    position[i, axis] = position[i, axis] + h * (accelerated * keep[i])
        _project_springs(position, start, inverse_mass, h, springs, rest_lengths, stretch_flex, compress_flex,
                         stretch_c, compress_c)
        for i in range(n):
            if held[i]:
                for axis in range(3):
                    free[i, axis] = position[i, axis]
                continue
            anchor = tether_anchors[i]
            if anchor >= 0:
                d0 = position[i, 0] - position[anchor, 0]
                d1 = position[i, 1] - position[anchor, 1]
                d2 = position[i, 2] - position[anchor, 2]
                reach = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
                if reach > tether_lengths[i]:
                    shrink = tether_lengths[i] / reach
                    position[i, 0] = position[anchor, 0] + d0 * shrink
                    position[i, 1] = position[anchor, 1] + d1 * shrink
                    position[i, 2] = position[anchor, 2] + d2 * shrink
            if pull[i] > 0.0:
                for axis in range(3):
                    before = guide_before[i, axis]
                    goal = before + share * (guide[i, axis] - before)
                    position[i, axis] = position[i, axis] + pull[i] * (goal - position[i, axis])
            for axis in range(3):
                free[i, axis] = position[i, axis]
            keep_above(i, position, 1.0 - share, contact_offsets, contact_points, contact_normals,
                       contact_floor, contact_start)
        for i in range(n):
            _contact_velocity(i, position, free, start, h, velocity)
    return position, velocity


@njit(cache=True, error_model="numpy")
def _contact_velocity(i, position, free, start, h, velocity):
    """Vertex ``i``'s velocity after a step (in place): where it got to before its contacts lifted
    it, less what of that goes on into them. A contact's lift is no speed: a vertex squeezed between
    two planes it cannot keep above both (cloth between an arm and the torso) would otherwise be
    flung from one to the other at its lift over a step's time."""
    l0, l1, l2 = position[i, 0] - free[i, 0], position[i, 1] - free[i, 1], position[i, 2] - free[i, 2]
    for axis in range(3):
        velocity[i, axis] = (free[i, axis] - start[i, axis]) / h
    lift = np.sqrt(l0 * l0 + l1 * l1 + l2 * l2)
    if lift > 0.0:
        n0, n1, n2 = l0 / lift, l1 / lift, l2 / lift
        into = velocity[i, 0] * n0 + velocity[i, 1] * n1 + velocity[i, 2] * n2
        if into < 0.0:
            velocity[i, 0] -= into * n0
            velocity[i, 1] -= into * n1
            velocity[i, 2] -= into * n2


@njit(cache=True, error_model="numpy")
def _due(step, updates, substeps):
    """Whether step ``step`` (1 to ``substeps``) of a frame is one of ``updates`` evenly spread."""
    return step == 1 or (step - 1) * updates // substeps != (step - 2) * updates // substeps


@njit(cache=True, error_model="numpy")
def _project_springs(position, start, inverse_mass, h, springs, rest_lengths, stretch_flex, compress_flex,
                     stretch_c, compress_c):
    """Every spring, colour by colour, as a compliant distance constraint damped by its damping
    (XPBD's eq. 26, one pass, its multiplier from 0), in place."""
    per_step = 1.0 / (h * h)
    for e in range(len(springs)):
        i, j = springs[e, 0], springs[e, 1]
        wi, wj = inverse_mass[i], inverse_mass[j]
        d0 = position[j, 0] - position[i, 0]
        d1 = position[j, 1] - position[i, 1]
        d2 = position[j, 2] - position[i, 2]
        length = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        stretched = length >= rest_lengths[e]
        flex = stretch_flex[e] if stretched else compress_flex[e]
        if flex == np.inf or wi + wj == 0.0 or length < TINY:
            continue
        damping = stretch_c[e] if stretched else compress_c[e]
        inverse = 1.0 / length
        u0, u1, u2 = d0 * inverse, d1 * inverse, d2 * inverse
        compliance = flex * per_step
        gamma = compliance * damping * h
        rate = (u0 * ((position[j, 0] - start[j, 0]) - (position[i, 0] - start[i, 0]))
                + u1 * ((position[j, 1] - start[j, 1]) - (position[i, 1] - start[i, 1]))
                + u2 * ((position[j, 2] - start[j, 2]) - (position[i, 2] - start[i, 2])))
        change = (-(length - rest_lengths[e]) - gamma * rate) / ((1.0 + gamma) * (wi + wj) + compliance)
        ci, cj = wi * change, wj * change
        position[i, 0] -= ci * u0
        position[i, 1] -= ci * u1
        position[i, 2] -= ci * u2
        position[j, 0] += cj * u0
        position[j, 1] += cj * u1
        position[j, 2] += cj * u2
