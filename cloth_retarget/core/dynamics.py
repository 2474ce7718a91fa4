"""The guided dynamics pass: a target cloth moved frame by frame by its own inertia, stretch and
bending (its material: dynamics_model.py, Blender's mass-spring cloth), pulled towards a guide
(the geometric retarget of each frame) and kept out of the body and the garments beneath it.

One :func:`step` is one frame of XPBD small steps (Macklin et al. 2016, "XPBD: position-based
simulation of compliant constrained dynamics"; Macklin et al. 2019, "Small steps in physics
simulation"): :data:`STEPS_PER_QUALITY` times Blender's quality steps a frame (20 at its default
5), each: gravity, air and bending as forces (bending as Blender's, without a Jacobian); one
Gauss-Seidel pass over Blender's springs as compliant distance constraints (compliance 1 /
stiffness, damped as XPBD's eq. 26 with the springs' damping), colour by colour; the guide as a
compliant zero-length constraint; the contact planes. Pinned cloth is also tethered to its pins
(dynamics_model.py): a few passes per step would not hold a long garment's weight.

XPBD won against Vertex Block Descent (Chen et al. 2024, bench/dynamics_vbd.py), both measured
against Blender's own bake of a skirt pinned to a swaying, turning body, free (no guide but
the pins; docs/measurements-dynamics.md): Blender's springs are so stiff and so damped (a
frame's steps move the whole skirt with its pins) that VBD's few Gauss-Seidel sweeps per
implicit step leave each step far from its solution, and the skirt trails and swings far too
much (117 mm mean from Blender's at Blender's 5 steps x 4 sweeps, 45 mm at 20 x 1), where XPBD's
small steps carry the pins' motion through the cloth every step (24 mm at 20 steps, 21 mm at
40) for less; it stretches more (1.0 % at 20 steps, 0.5 % at 40; Blender 0.2 %) and swings
1.6-1.8x as far as Blender, whose implicit steps damp the swing with the springs' damping over
the whole skirt at once, where XPBD applies it spring by spring (bench/blender_step.py).

Obstacles are queried twice per frame: once at the frame's predicted positions, giving each
vertex near one a contact plane (the obstacle linearised) for the frame's steps, and after them,
where the exact push-out (collision.push_out_of_body) leaves nothing inside. A vertex that began
the frame deeper than its clearance is lifted out over the frame's steps, not at once (a body
moving into the cloth pushes it at its own speed).

Units: positions m, velocities m/s, ``dt`` the frame's seconds; the material's forces are
Blender's, per frame (dynamics_model.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from . import compiled, dynamics_solver
from .collision import BodySurface, Proximity, push_out_of_body
from .dynamics_model import ClothModel
from .mesh import closest_points_on_triangles

#: XPBD steps per frame per step of Blender's quality: 20 at its default 5, where the benches'
#: skirt stretches 1.0 % (Blender 0.2 %), 0.5 % at 40 steps for 1.25x the cost, 1.9 % at 10 for
#: 0.7x (docs/measurements-dynamics.md).
STEPS_PER_QUALITY = 4
#: A vertex gets a contact plane for the frame if the obstacle is within its clearance, plus
#: this (m), plus how far it is expected to move in the frame.
CONTACT_MARGIN = 0.01
#: How far (m) a vertex predicted behind its guide's contact plane may be from the guide's point
#: for that plane to be the body's surface it belongs on: about a limb's thickness.
LIMB = 0.15
#: A vertex that ends a frame this near an obstacle (m) keeps its contact plane on it, moved with
#: it, through the next frame.
RIDING = 0.05
#: A vertex within its clearance and TOUCHING (m) of an obstacle at the end of a frame touches it,
#: and its speed relative to its guide loses CONTACT_DAMPING of itself (core/dynamics.py _rubbed).
TOUCHING, CONTACT_DAMPING = 0.002, 0.5
#: A vertex faster than CALM_FACTOR times its guide's speed plus CALM_SPEED (m/s) is put back on
#: its guide (core/dynamics.py _calmed): cloth swings faster than the body, not this much faster.
CALM_FACTOR, CALM_SPEED = 3.0, 3.0
#: More than this share of a cloth's vertices that fast in one frame is a divergence, not a throw.
CALM_SHARE = 0.1
#: A vertex faster than this (m/s) means the step diverged (cloth never moves so fast).
MAX_SPEED = 100.0
#: Default guide time constants (s), see :func:`guide_times`.
RESTING_TIME, HANGING_TIME = 0.1, 0.5


class DynamicsDiverged(RuntimeError):
    """A step whose result is not finite, or moves a vertex faster than :data:`MAX_SPEED`."""

    def __init__(self, vertex: int, reason: str):
        super().__init__(f"the cloth's dynamics diverged at vertex {vertex} ({reason})")
        self.vertex = vertex


@dataclass(frozen=True)
class Contact:
    """Where the vertices ``vertices`` (K,) near an obstacle were on it at the end of a frame: the
    obstacle's triangles (K,) and the barycentric weights (K, 3) of their nearest points there."""

    vertices: np.ndarray
    triangles: np.ndarray
    barycentric: np.ndarray

    def planes(self, surface: BodySurface) -> tuple[np.ndarray, np.ndarray]:
        """The same points of the obstacle at this frame (K, 3) and its normals there (K, 3): the
        contact planes moved with the obstacle's surface."""
        corners = surface.triangles[self.triangles]
        point = np.einsum("kc,kci->ki", self.barycentric, surface.positions[corners])
        normal = np.einsum("kc,kci->ki", self.barycentric, surface.vertex_normals[corners])
        return point, normal / np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)


@dataclass(frozen=True)
class Side:
    """The side of an obstacle each cloth vertex belongs on at a frame: a point (N, 3) of it and
    its normal there (N, 3), where ``known`` (N,): where the vertex touched it last frame, moved
    with it, else the point nearest to its guide where that is near (the retarget keeps the
    guide outside)."""

    point: np.ndarray
    normal: np.ndarray
    known: np.ndarray

    def overrules(self, points: np.ndarray, proximity: Proximity) -> np.ndarray:
        """Which of ``points`` (N, 3) the obstacle's query (``proximity``, at them) has on the far
        side of a thin part of it (N,) bool: its nearest point faces away from the side's, within
        :data:`LIMB` of the side's point (a limb moved into the cloth, or through it, by more than
        half its thickness in a frame)."""
        offset = points - self.point
        close = np.einsum("ij,ij->i", offset, offset) < LIMB * LIMB
        facing_away = np.einsum("ij,ij->i", proximity.normal, self.normal) < 0.0
        return self.known & close & facing_away


@dataclass(frozen=True)
class State:
    """A cloth at the end of a frame: ``positions`` (N, 3) m, ``velocities`` (N, 3) m/s, the
    ``guide`` (N, 3) m it was stepped to (the next step moves the guide on from there over its
    steps, as Blender moves pinned vertices), and where it touched each obstacle (``contacts``,
    in the obstacles' order; none at a start)."""

    positions: np.ndarray
    velocities: np.ndarray
    guide: np.ndarray
    contacts: tuple[Contact, ...] = ()


Obstacle = tuple[BodySurface, np.ndarray]  #: a surface at this frame and each vertex's clearance (N,) m


def start(model: ClothModel, guide: np.ndarray, guide_previous: np.ndarray | None = None,
          dt: float | None = None) -> State:
    """The cloth on its first ``guide`` (N, 3), moving as the guide did from ``guide_previous``
    (N, 3) ``dt`` seconds before (at rest without it)."""
    guide = _finite("guide position", guide, model.num_vertices)
    if guide_previous is None:
        return State(guide, np.zeros_like(guide), guide)
    if dt is None or not dt > 0.0:
        raise ValueError(f"a frame's duration dt must be positive seconds, not {dt}")
    before = _finite("previous guide position", guide_previous, model.num_vertices)
    return State(guide, (guide - before) / dt, guide)


def guide_strength(model: ClothModel, guide_time: float | np.ndarray, dt: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Which vertices are held on the guide (N,) bool (pinned, or a time of 0) and the others'
    pull to it (N,) kg/frame2: a spring of stiffness m / tau^2, tau the ``guide_time`` (s, per
    vertex or one for all) in frames. Undamped, a vertex let go at rest beside a still guide
    reaches it in (pi/2) tau; the cloth's own damping (air, springs) settles it. ``inf``: free."""
    tau = np.broadcast_to(np.asarray(guide_time, dtype=float), (model.num_vertices,))
    if np.isnan(tau).any() or (tau < 0).any():
        bad = int(np.flatnonzero(np.isnan(tau) | (tau < 0))[0])
        raise ValueError(f"guide time of cloth vertex {bad} is {tau[bad]}: it must be 0 (held), positive "
                         "seconds or inf (free)")
    held = model.pinned | (tau == 0.0)
    frames = np.where(held, 1.0, tau / dt)
    return held, np.where(held, 0.0, model.masses / frames**2)


def guide_times(resting: np.ndarray, resting_time: float = RESTING_TIME,
                hanging_time: float = HANGING_TIME) -> np.ndarray:
    """Guide time constants (N,) s from how much each vertex rests on the body (N,), 0 to 1 (e.g.
    fit.support of the guide's distance to it): ``resting_time`` where it rests, where the
    body and the guide hold it anyway, ``hanging_time`` where it hangs, slow enough to leave
    the swing to the cloth's own dynamics (a guide of time constant tau swings with a period of
    2 pi tau: 3 s at 0.5 s, twice a skirt's) while holding where it hangs from the body."""
    share = np.clip(np.asarray(resting, dtype=float), 0.0, 1.0)
    return np.exp(share * np.log(resting_time) + (1.0 - share) * np.log(hanging_time))


def step(model: ClothModel, state: State, guide: np.ndarray, obstacles: Sequence[Obstacle], dt: float,
         guide_time: float | np.ndarray = np.inf, substeps: int | None = None) -> State:
    """The cloth one frame of ``dt`` seconds on from ``state``: its guide (N, 3) at the end of
    the frame (pinned vertices are on it), ``obstacles`` inner to outer (a body surface at this
    frame, any with BodySurface's queries, and each vertex's clearance (N,) to it), each vertex's
    ``guide_time`` (:func:`guide_strength`), ``substeps`` XPBD steps (by default
    :data:`STEPS_PER_QUALITY` times the material's quality, or the updates its bending needs to
    stay stable where more: ClothModel's ``bend_updates``). A new state; raises
    :class:`DynamicsDiverged`."""
    if substeps is None:
        substeps = steps_per_frame(model)
    kernels = compiled.load()
    if kernels is not None:
        return _step(model, state, guide, obstacles, dt, guide_time, int(substeps), kernels.dynamics.frame)
    return _step(model, state, guide, obstacles, dt, guide_time, int(substeps), dynamics_solver.frame)


def steps_per_frame(model: ClothModel) -> int:
    """The XPBD steps :func:`step` takes per frame by default: :data:`STEPS_PER_QUALITY` times the
    material's quality, or as many as its bending needs to stay stable where more."""
    return max(STEPS_PER_QUALITY * int(model.material.quality), model.bend_updates)


def _step(model: ClothModel, state: State, guide: np.ndarray, obstacles: Sequence[Obstacle], dt: float,
          guide_time: float | np.ndarray, substeps: int, solve: Callable[..., tuple[np.ndarray, np.ndarray]]
          ) -> State:
    """:func:`step` with the frame's steps taken by ``solve`` (the kernels' frame, its numpy twin,
    or a bench's solver, all given the same arguments)."""
    if not dt > 0.0:
        raise ValueError(f"a frame's duration dt must be positive seconds, not {dt}")
    if substeps < 1:
        raise ValueError(f"a frame needs at least one step, not {substeps}")
    n = model.num_vertices
    guide = _finite("guide position", guide, n)
    held, pull = guide_strength(model, guide_time, dt)
    x = _finite("cloth position", state.positions, n)
    v = _finite("cloth velocity", state.velocities, n) * dt  # m/frame
    before = _finite("previous guide position", state.guide, n)
    predicted = np.where(held[:, None], guide, x + v)
    proximities, sides, contacts = _contacts(x, predicted, before, guide, obstacles, state.contacts, n)
    material = model.material
    gravity = 0.001 * np.asarray(material.gravity, dtype=float)  # Blender's: m/frame2
    positions, velocities = solve(
        x, v, before, guide, held, pull, model.masses, gravity, 0.01 * material.air_damping, substeps,
        min(model.bend_updates, substeps), model.springs,
        model.rest_lengths, *model.flexibility, model.stretch_damping, model.compress_damping,
        model.spring_color_offsets, model.tether_anchors, model.tether_lengths, model.hinges,
        *model.rest_turns, model.bend_stiffness, model.bend_damping, *contacts)
    positions, velocities = _push_out(positions, velocities, proximities, sides, obstacles, held, guide)
    velocities = velocities / dt
    guide_velocities = (guide - before) / dt
    positions, velocities = _calmed(positions, velocities, guide, guide_velocities)
    _check_diverged(positions, velocities)
    velocities = _rubbed(velocities, guide_velocities, proximities, obstacles)
    return State(positions, velocities, guide, tuple(
        _touching(proximity, surface) for proximity, (surface, _) in zip(proximities, obstacles)))


def _calmed(positions: np.ndarray, velocities: np.ndarray, guide: np.ndarray, guide_velocities: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    """The cloth with each vertex that moves far faster than its guide (m/s) put back on the guide,
    moving as it does: where a body's skin folds through itself (a sitting pose's hips) its
    nearest points can throw a vertex from one fold to the other, and the springs then fling it;
    a vertex is never faster than :data:`CALM_FACTOR` times its guide plus :data:`CALM_SPEED`."""
    limit = CALM_FACTOR * np.linalg.norm(guide_velocities, axis=1) + CALM_SPEED
    speed = np.einsum("ij,ij->i", velocities, velocities)
    wild = speed > limit * limit
    if not wild.any():
        return positions, velocities
    if np.count_nonzero(wild) > CALM_SHARE * len(wild):  # not a fold's throw: the cloth blew up
        fastest = int(np.argmax(np.where(wild, speed, -1.0)))
        raise DynamicsDiverged(fastest, f"{np.count_nonzero(wild)} of {len(wild)} vertices far faster than "
                                        "their guide")
    return (np.where(wild[:, None], guide, positions), np.where(wild[:, None], guide_velocities, velocities))


def _rubbed(velocities: np.ndarray, guide_velocities: np.ndarray, proximities: list[Proximity],
            obstacles: Sequence[Obstacle]) -> np.ndarray:
    """The velocities (N, 3) m/s of the vertices touching an obstacle at the end of the frame
    (within their clearance and :data:`TOUCHING` of it) brought :data:`CONTACT_DAMPING` of the
    way to their guide's, which moves with the obstacle's surface there: cloth rubs on a body (the
    friction of Blender's body collisions) rather than bouncing off it from frame to frame."""
    touching = np.zeros(len(velocities), dtype=bool)
    for proximity, (_, clearance) in zip(proximities, obstacles):
        touching |= proximity.signed < np.broadcast_to(clearance, (len(velocities),)) + TOUCHING
    if not touching.any():
        return velocities
    rubbed = velocities + CONTACT_DAMPING * (guide_velocities - velocities)
    return np.where(touching[:, None], rubbed, velocities)


def _touching(proximity: Proximity, surface: BodySurface) -> Contact:
    """The vertices within :data:`RIDING` of an obstacle at the end of a frame, and where on it."""
    vertices = np.flatnonzero(proximity.signed < RIDING)
    triangles = proximity.triangle[vertices]
    corners = surface.positions[surface.triangles[triangles]]
    _, barycentric = closest_points_on_triangles(proximity.nearest[vertices], corners[:, 0], corners[:, 1],
                                                 corners[:, 2])
    return Contact(vertices, triangles, barycentric)


def _contacts(x: np.ndarray, predicted: np.ndarray, guide_before: np.ndarray, guide: np.ndarray,
              obstacles: Sequence[Obstacle], last: tuple[Contact, ...], n: int
              ) -> tuple[list[Proximity], list[Side], tuple[np.ndarray, ...]]:
    """Each obstacle's proximity at the ``predicted`` positions (N, 3), the side of it each vertex
    belongs on (:class:`Side`), and the contact planes of the vertices near it (the kernels'
    contact arguments, vertex by vertex, obstacle by obstacle).

    A vertex that ended the last frame near an obstacle (``last``) keeps its contact there, moved
    with the obstacle (the same point of the same triangle now, which a limb carries along however
    fast it moves), where the obstacle's query has it inside or far behind that plane: a leg
    kicking through a hem moves further in a frame than it is thick.

    Near is within the clearance and a margin, plus how far the vertex is expected to move and how
    far its guide moved in the frame (a limb swinging into the cloth moves the guide with it), at
    the predicted position or at the ``guide`` (N, 3). A vertex whose guide is near, or which is
    predicted inside, takes the plane of the obstacle's point nearest to its guide, which is
    outside: a limb that moved into the cloth (or through it, in a kick) by more than half its
    thickness in a frame leaves the predicted position nearer its far side, whose plane would lift
    the vertex through; the guide, kept outside by the retarget, knows the near side."""
    proximities, sides, rows = [], [], []
    moving = np.linalg.norm(predicted - x, axis=1) + np.linalg.norm(guide - guide_before, axis=1)
    for index, (surface, clearance) in enumerate(obstacles):
        clearance = np.ascontiguousarray(np.broadcast_to(clearance, (n,)), dtype=np.float64)
        proximity = Proximity(surface, predicted)
        # the side the vertex belongs on: where it touched the obstacle last frame, moved with it,
        # else the obstacle's point nearest to its guide, which the retarget keeps outside
        at_guide = Proximity(surface, guide, proximity.triangle)
        side_point, side_normal = at_guide.nearest.copy(), at_guide.normal.copy()
        reach = clearance + CONTACT_MARGIN + moving
        known = (at_guide.exact_distance > 0.0) & (at_guide.exact_distance < reach)
        if index < len(last):
            side_point[last[index].vertices], side_normal[last[index].vertices] = last[index].planes(surface)
            known[last[index].vertices] = True
        side = Side(side_point, side_normal, known)
        flipped = side.overrules(predicted, proximity)
        near = np.flatnonzero(flipped | (proximity.exact_distance < reach))
        point = np.where(flipped[near, None], side_point[near], proximity.nearest[near])
        normal = np.where(flipped[near, None], side_normal[near], proximity.normal[near])
        depth = np.einsum("ij,ij->i", x[near] - point, normal) - clearance[near]
        rows.append((near, point, normal, clearance[near], np.minimum(depth, 0.0)))
        proximities.append(proximity)
        sides.append(side)
    vertex = np.concatenate([r[0] for r in rows]) if rows else np.zeros(0, dtype=np.int64)
    order = np.argsort(vertex, kind="stable")
    offsets = np.concatenate([[0], np.cumsum(np.bincount(vertex, minlength=n))]).astype(np.int64)

    def gathered(part: int, shape: tuple[int, ...]) -> np.ndarray:
        if not rows:
            return np.zeros(shape)
        return np.ascontiguousarray(np.concatenate([r[part] for r in rows])[order], dtype=np.float64)

    planes = (gathered(1, (0, 3)), gathered(2, (0, 3)), gathered(3, (0,)), gathered(4, (0,)))
    return proximities, sides, (offsets, *planes)


def _push_out(positions: np.ndarray, velocities: np.ndarray, proximities: list[Proximity], sides: list[Side],
              obstacles: Sequence[Obstacle], held: np.ndarray, guide: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    """The exact push-out of each obstacle in turn (held vertices stay on their guide), each
    vertex the query finds on the wrong side of a thin part lifted onto its side's plane first; a
    pushed vertex keeps no speed into the obstacle."""
    for proximity, side, (_, clearance) in zip(proximities, sides, obstacles):
        clearance = np.broadcast_to(clearance, (len(positions),)).astype(np.float64)
        proximity.update(positions, clearance)
        flipped = np.flatnonzero(side.overrules(positions, proximity))
        if len(flipped):
            height = np.einsum("ij,ij->i", positions[flipped] - side.point[flipped], side.normal[flipped])
            positions = positions.copy()
            positions[flipped] += np.maximum(clearance[flipped] - height, 0.0)[:, None] * side.normal[flipped]
        pushed = push_out_of_body(positions, proximity, clearance)
        pushed = np.where(held[:, None], guide, pushed)
        moved = np.flatnonzero(np.any(pushed != positions, axis=1))
        if len(moved):
            normal = proximity.normal[moved]
            into = np.minimum(np.einsum("ij,ij->i", velocities[moved], normal), 0.0)
            velocities = velocities.copy()
            velocities[moved] -= into[:, None] * normal
        positions = pushed
    return positions, velocities


def _finite(label: str, values: np.ndarray, n: int) -> np.ndarray:
    values = np.ascontiguousarray(values, dtype=np.float64)
    if values.shape != (n, 3):
        raise ValueError(f"{label}s must be ({n}, 3), not {values.shape}")
    bad = np.flatnonzero(~np.isfinite(values).all(axis=1))
    if len(bad):
        raise ValueError(f"{label} of cloth vertex {int(bad[0])} is not finite")
    return values


def _check_diverged(positions: np.ndarray, velocities: np.ndarray) -> None:
    bad = np.flatnonzero(~(np.isfinite(positions).all(axis=1) & np.isfinite(velocities).all(axis=1)))
    if len(bad):
        raise DynamicsDiverged(int(bad[0]), "not finite")
    speed = np.einsum("ij,ij->i", velocities, velocities)
    fastest = int(np.argmax(speed)) if len(speed) else 0
    if len(speed) and speed[fastest] > MAX_SPEED**2:
        raise DynamicsDiverged(fastest, f"{np.sqrt(speed[fastest]):.0f} m/s")
