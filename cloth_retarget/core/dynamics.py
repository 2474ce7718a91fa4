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

#: XPBD steps per frame per step of Blender's quality: 20 at its default 5, where the benches'
#: skirt stretches 1.0 % (Blender 0.2 %), 0.5 % at 40 steps for 1.25x the cost, 1.9 % at 10 for
#: 0.7x (docs/measurements-dynamics.md).
STEPS_PER_QUALITY = 4
#: A vertex gets a contact plane for the frame if the obstacle is within its clearance, plus
#: this (m), plus how far it is expected to move in the frame.
CONTACT_MARGIN = 0.01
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
class State:
    """A cloth at the end of a frame: ``positions`` (N, 3) m, ``velocities`` (N, 3) m/s, and the
    ``guide`` (N, 3) m it was stepped to (the next step moves the guide on from there over its
    steps, as Blender moves pinned vertices)."""

    positions: np.ndarray
    velocities: np.ndarray
    guide: np.ndarray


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
    proximities, contacts = _contacts(x, predicted, before, guide, obstacles, n)
    material = model.material
    gravity = 0.001 * np.asarray(material.gravity, dtype=float)  # Blender's: m/frame2
    positions, velocities = solve(
        x, v, before, guide, held, pull, model.masses, gravity, 0.01 * material.air_damping, substeps,
        min(model.bend_updates, substeps), model.springs,
        model.rest_lengths, *model.flexibility, model.stretch_damping, model.compress_damping,
        model.spring_color_offsets, model.tether_anchors, model.tether_lengths, model.hinges,
        *model.rest_turns, model.bend_stiffness, model.bend_damping, *contacts)
    positions, velocities = _push_out(positions, velocities, proximities, obstacles, held, guide)
    velocities = velocities / dt
    _check_diverged(positions, velocities)
    return State(positions, velocities, guide)


def _contacts(x: np.ndarray, predicted: np.ndarray, guide_before: np.ndarray, guide: np.ndarray,
              obstacles: Sequence[Obstacle], n: int) -> tuple[list[Proximity], tuple[np.ndarray, ...]]:
    """Each obstacle's proximity at the ``predicted`` positions (N, 3), and the contact planes of
    the vertices near it (the kernels' contact arguments, vertex by vertex, obstacle by obstacle).

    Near is within the clearance and a margin, plus how far the vertex is expected to move and how
    far its guide moved in the frame (a limb swinging into the cloth moves the guide with it). A
    vertex predicted inside an obstacle takes the plane of the obstacle's point nearest to its
    ``guide`` (N, 3), which is outside it: from inside a limb that has moved into the cloth, the
    nearest point can lie on the limb's far side, and its plane would lift the vertex through."""
    proximities, rows = [], []
    moving = np.linalg.norm(predicted - x, axis=1) + np.linalg.norm(guide - guide_before, axis=1)
    for surface, clearance in obstacles:
        clearance = np.ascontiguousarray(np.broadcast_to(clearance, (n,)), dtype=np.float64)
        proximity = Proximity(surface, predicted)
        near = np.flatnonzero(proximity.exact_distance < clearance + CONTACT_MARGIN + moving)
        point, normal = proximity.nearest[near], proximity.normal[near]
        inside = np.flatnonzero(proximity.exact_distance[near] < 0.0)
        if len(inside):
            guide_point, guide_normal, guide_signed, _ = surface.sample(guide[near[inside]])
            outside = guide_signed > 0.0
            point[inside[outside]], normal[inside[outside]] = guide_point[outside], guide_normal[outside]
        depth = np.einsum("ij,ij->i", x[near] - point, normal) - clearance[near]
        rows.append((near, point, normal, clearance[near], np.minimum(depth, 0.0)))
        proximities.append(proximity)
    vertex = np.concatenate([r[0] for r in rows]) if rows else np.zeros(0, dtype=np.int64)
    order = np.argsort(vertex, kind="stable")
    offsets = np.concatenate([[0], np.cumsum(np.bincount(vertex, minlength=n))]).astype(np.int64)

    def gathered(part: int, shape: tuple[int, ...]) -> np.ndarray:
        if not rows:
            return np.zeros(shape)
        return np.ascontiguousarray(np.concatenate([r[part] for r in rows])[order], dtype=np.float64)

    planes = (gathered(1, (0, 3)), gathered(2, (0, 3)), gathered(3, (0,)), gathered(4, (0,)))
    return proximities, (offsets, *planes)


def _push_out(positions: np.ndarray, velocities: np.ndarray, proximities: list[Proximity],
              obstacles: Sequence[Obstacle], held: np.ndarray, guide: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    """The exact push-out of each obstacle in turn (held vertices stay on their guide); a pushed
    vertex keeps no speed into the obstacle."""
    for proximity, (surface, clearance) in zip(proximities, obstacles):
        clearance = np.broadcast_to(clearance, (len(positions),)).astype(np.float64)
        positions = _onto_guide_side(positions, proximity, surface, clearance, guide)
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


def _onto_guide_side(positions: np.ndarray, proximity: Proximity, surface: BodySurface, clearance: np.ndarray,
                     guide: np.ndarray) -> np.ndarray:
    """``positions`` (N, 3) with each vertex still inside the obstacle lifted onto the plane of the
    obstacle's point nearest to its guide (N, 3), where the guide is outside: the exact push-out
    after it then finds the near side, not a limb's far side."""
    inside = np.flatnonzero(proximity.update(positions, clearance) < 0.0)
    if not len(inside):
        return positions
    point, normal, signed, _ = surface.sample(guide[inside])
    outside = signed > 0.0
    inside, point, normal = inside[outside], point[outside], normal[outside]
    height = np.einsum("ij,ij->i", positions[inside] - point, normal)
    lifted = positions.copy()
    lifted[inside] += (clearance[inside] - height)[:, None] * normal
    return lifted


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
