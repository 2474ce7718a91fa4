"""The numpy twin of the compiled frame (core/compiled/dynamics.py), where numba is missing or
switched off: the same XPBD steps, arithmetic and order, vectorised: a colour's springs share no
vertex, so they are projected at once; a vertex's bending forces are bincounts in the order the
kernel adds them. Arguments and results as the kernel's ``frame``."""

from __future__ import annotations

import itertools

import numpy as np

TINY = 1e-12  # as core.mesh.TINY
BEND_LOAD = 2.0  # as the kernels' (compiled/dynamics.py)


def bend_shape(x: np.ndarray, hinges: np.ndarray, rest_sin: np.ndarray, rest_cos: np.ndarray,
               stiffness: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each hinge's angle gradient (H, 4, 3) and torque (H,) (the kernel's ``bend_shape``)."""
    a, b, c, d = (hinges[:, k] for k in range(4))
    ex, ey, ez = (x[b] - x[a]).T
    px, py, pz = (x[c] - x[a]).T
    qx, qy, qz = (x[d] - x[a]).T
    squared = ex * ex + ey * ey + ez * ez
    length = np.sqrt(squared)
    nax, nay, naz = ey * pz - ez * py, ez * px - ex * pz, ex * py - ey * px
    nbx, nby, nbz = qy * ez - qz * ey, qz * ex - qx * ez, qx * ey - qy * ex
    cx, cy, cz = nay * nbz - naz * nby, naz * nbx - nax * nbz, nax * nby - nay * nbx
    na2 = np.maximum(nax * nax + nay * nay + naz * naz, 1e-24)
    nb2 = np.maximum(nbx * nbx + nby * nby + nbz * nbz, 1e-24)
    norms = 1.0 / np.sqrt(na2 * nb2)
    sine = (cx * ex + cy * ey + cz * ez) * norms / np.maximum(length, TINY)
    cosine = (nax * nbx + nay * nby + naz * nbz) * norms
    turning = -stiffness * (sine * rest_cos - cosine * rest_sin)
    fa = -length / na2
    fb = -length / nb2
    inverse = 1.0 / np.maximum(squared, 1e-24)
    ta = (px * ex + py * ey + pz * ez) * inverse
    tb = (qx * ex + qy * ey + qz * ez) * inverse
    grads = np.empty((len(hinges), 4, 3))
    grads[:, 2] = np.stack([fa * nax, fa * nay, fa * naz], axis=1)
    grads[:, 3] = np.stack([fb * nbx, fb * nby, fb * nbz], axis=1)
    grads[:, 0] = -(1.0 - ta)[:, None] * grads[:, 2] - (1.0 - tb)[:, None] * grads[:, 3]
    grads[:, 1] = -ta[:, None] * grads[:, 2] - tb[:, None] * grads[:, 3]
    return grads, turning


def bend_forces(v: np.ndarray, hinges: np.ndarray, damping: np.ndarray, stiffness: np.ndarray,
                inverse_mass: np.ndarray, interval: float, grads: np.ndarray, turning: np.ndarray
                ) -> np.ndarray:
    """Each vertex's bending force (N, 3) (the kernel's ``bend_forces``, BEND_LOAD its limit)."""
    rate = np.zeros(len(hinges))
    spread = np.zeros(len(hinges))
    for r in range(4):  # the kernel's order: corner by corner, x + y + z
        g, corner = grads[:, r], v[hinges[:, r]]
        rate = rate + (g[:, 0] * corner[:, 0] + g[:, 1] * corner[:, 1] + g[:, 2] * corner[:, 2])
        size = g[:, 0] * g[:, 0] + g[:, 1] * g[:, 1] + g[:, 2] * g[:, 2]
        spread = spread + size * inverse_mass[hinges[:, r]]
    scale = turning - damping * rate
    load = (damping * interval + stiffness * interval * interval) * spread
    over = load > BEND_LOAD
    scale = np.where(over, scale * (BEND_LOAD / np.where(over, load, 1.0)), scale)
    terms = (scale[:, None, None] * grads).reshape(-1, 3)  # hinge by hinge, as the kernel adds them
    owner = hinges.ravel()
    return np.stack([np.bincount(owner, terms[:, axis], len(v)) for axis in range(3)], axis=1)


def frame(x, v, guide_before, guide, held, guide_stiffness, masses, gravity, air, substeps, bend_updates,
          springs, rest_lengths, stretch_flex, compress_flex, stretch_c, compress_c,
          spring_color_offsets, tether_anchors, tether_lengths, hinges, rest_sin, rest_cos, bend_k, bend_c,
          contact_offsets, contact_points, contact_normals, contact_floor, contact_start
          ) -> tuple[np.ndarray, np.ndarray]:
    """One frame of ``substeps`` XPBD steps (the kernel's ``frame``)."""
    h = 1.0 / substeps
    per_step = 1.0 / (h * h)
    position, velocity = x.copy(), v.copy()
    inverse_mass = np.where(held, 0.0, 1.0 / masses)
    keep = (1.0 / (1.0 + h * air / masses))[:, None]
    pulled = np.flatnonzero(~held & (guide_stiffness > 0.0))
    weight = inverse_mass[pulled]
    pull = (weight / (weight + 1.0 / (guide_stiffness[pulled] * h * h)))[:, None]
    colors = [_Color(np.arange(lo, hi), springs, inverse_mass, rest_lengths, stretch_flex, compress_flex,
                     stretch_c, compress_c) for lo, hi in itertools.pairwise(spring_color_offsets)]
    ranks = _contact_ranks(contact_offsets, ~held)
    tethered = np.flatnonzero(~held & (tether_anchors >= 0))
    anchors, reach = tether_anchors[tethered], tether_lengths[tethered]
    force = np.zeros_like(position)
    for step in range(1, substeps + 1):
        share = step / substeps
        if _due(step, bend_updates, substeps):
            grads, turning = bend_shape(position, hinges, rest_sin, rest_cos, bend_k)
            force = bend_forces(velocity, hinges, bend_c, bend_k, inverse_mass, 1.0 / bend_updates, grads,
                                turning)
        start = position
        goal = guide_before + share * (guide - guide_before)
        speed = (velocity + h * (gravity + force * inverse_mass[:, None])) * keep
        position = np.where(held[:, None], goal, position + h * speed)
        for color in colors:
            color.project(position, start, h, per_step)
        if len(tethered):  # anchors are pinned, so held: each tether moves its own vertex only
            d = position[tethered] - position[anchors]
            length = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])
            far = length > reach
            shrink = reach[far] / length[far]
            position[tethered[far]] = position[anchors[far]] + d[far] * shrink[:, None]
        if len(pulled):
            position[pulled] = position[pulled] + pull * (goal[pulled] - position[pulled])
        free = position.copy()
        for vertex, plane in ranks:
            _keep_above(position, vertex, plane, 1.0 - share, contact_points, contact_normals, contact_floor,
                        contact_start)
        velocity = _contact_velocity(position, free, start, h)
    return position, velocity


def _contact_velocity(position: np.ndarray, free: np.ndarray, start: np.ndarray, h: float) -> np.ndarray:
    """The kernel's ``_contact_velocity`` of every vertex: (N, 3) m/frame."""
    velocity = (free - start) / h
    lift = position - free
    size = np.sqrt(lift[:, 0] * lift[:, 0] + lift[:, 1] * lift[:, 1] + lift[:, 2] * lift[:, 2])
    lifted = np.flatnonzero(size > 0.0)
    normal = lift[lifted] / size[lifted, None]
    v = velocity[lifted]
    into = v[:, 0] * normal[:, 0] + v[:, 1] * normal[:, 1] + v[:, 2] * normal[:, 2]
    velocity[lifted] = v - np.minimum(into, 0.0)[:, None] * normal
    return velocity


def _due(step: int, updates: int, substeps: int) -> bool:
    return step == 1 or (step - 1) * updates // substeps != (step - 2) * updates // substeps


class _Color:
    """One colour of springs (none shares a vertex with another), projected at once."""

    def __init__(self, members, springs, inverse_mass, rest_lengths, stretch_flex, compress_flex, stretch_c,
                 compress_c):
        self.i, self.j = springs[members, 0], springs[members, 1]
        self.wi, self.wj = inverse_mass[self.i], inverse_mass[self.j]
        self.rest = rest_lengths[members]
        self.stretch_flex, self.compress_flex = stretch_flex[members], compress_flex[members]
        self.stretch_c, self.compress_c = stretch_c[members], compress_c[members]

    def project(self, position: np.ndarray, start: np.ndarray, h: float, per_step: float) -> None:
        """The kernel's spring projection for every spring of the colour (in place)."""
        d = position[self.j] - position[self.i]
        length = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])
        stretched = length >= self.rest
        flex = np.where(stretched, self.stretch_flex, self.compress_flex)
        active = np.flatnonzero((flex != np.inf) & (self.wi + self.wj != 0.0) & (length >= TINY))
        if not len(active):
            return
        i, j, wi, wj = self.i[active], self.j[active], self.wi[active], self.wj[active]
        d, length = d[active], length[active]
        damping = np.where(stretched, self.stretch_c, self.compress_c)[active]
        inverse = 1.0 / length
        u = d * inverse[:, None]
        compliance = flex[active] * per_step
        gamma = compliance * damping * h
        moved = (position[j] - start[j]) - (position[i] - start[i])
        rate = u[:, 0] * moved[:, 0] + u[:, 1] * moved[:, 1] + u[:, 2] * moved[:, 2]
        change = (-(length - self.rest[active]) - gamma * rate) / ((1.0 + gamma) * (wi + wj) + compliance)
        position[i] = position[i] - (wi * change)[:, None] * u
        position[j] = position[j] + (wj * change)[:, None] * u


def _contact_ranks(contact_offsets: np.ndarray, free: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The free vertices' contact planes by rank: every vertex's first plane, then every second
    one, ... (the kernel's order for each vertex): a (vertices, planes) pair per rank."""
    count = np.where(free, np.diff(contact_offsets), 0)
    return [(vertex, contact_offsets[vertex] + rank)
            for rank in range(int(count.max(initial=0))) for vertex in [np.flatnonzero(count > rank)]]


def _keep_above(position, vertex, plane, left, contact_points, contact_normals, contact_floor,
                contact_start) -> None:
    """The kernel's ``keep_above`` of ``vertex`` (K,) onto one ``plane`` each (K,) (in place)."""
    normal = contact_normals[plane]
    offset = position[vertex] - contact_points[plane]
    height = offset[:, 0] * normal[:, 0] + offset[:, 1] * normal[:, 1] + offset[:, 2] * normal[:, 2]
    floor = contact_floor[plane] + contact_start[plane] * left
    below = height < floor
    if below.any():
        lift = (floor - height)[below]
        position[vertex[below]] = position[vertex[below]] + lift[:, None] * normal[below]
