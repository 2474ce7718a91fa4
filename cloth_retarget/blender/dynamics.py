"""The dynamics pass in a run: each target cloth's own simulation, guided by its geometric
retarget (core/guided.py over core/segments.py, the solver core/dynamics.py), for the targets
whose options ask for it.

The material is the source cloth's Cloth modifier's (mass, stiffness, damping, quality, gravity
as the scene and the cloth's effector weights give it), else the solver's defaults, which are
Blender's. Each frame, a target's garments go inner to outer: each running segment's simulation
of a garment keeps out of the body and of the garments beneath as that same segment's
simulations have them; the cloth written is then pushed out of the body and of the garments
beneath as written (retarget.Retargeter.settle).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Sequence

import bpy
import numpy as np

from ..core import dynamics as solver
from ..core.collision import BodySurface
from ..core.dynamics_model import ClothModel, Material
from ..core.fit import support
from ..core.guided import GuidedPass, Obstacle
from ..core.retarget import FrameResult, Retargeter
from .drape_scene import cloth_modifier
from .errors import RetargetError
from .inputs import CellInputs
from .jobs import Job, who
from .outfits import Beneath

#: Where a cloth vertex rests on the body at rest (m): held to its guide quickly up to ``near``,
#: left to its own swing from ``far`` on (core/dynamics.py guide_times).
RESTING_NEAR, RESTING_FAR = 0.01, 0.05


def material_of(cloth: bpy.types.Object, scene: bpy.types.Scene) -> Material:
    """The material of ``cloth``'s Cloth modifier, in the scene's gravity; the defaults without one."""
    gravity = tuple(scene.gravity) if scene.use_gravity else (0.0, 0.0, 0.0)
    modifier = cloth_modifier(cloth)
    if modifier is None:
        return Material(gravity=gravity)
    settings = modifier.settings
    return Material(
        mass=settings.mass, tension_stiffness=settings.tension_stiffness,
        compression_stiffness=settings.compression_stiffness, shear_stiffness=settings.shear_stiffness,
        bending_stiffness=settings.bending_stiffness, tension_damping=settings.tension_damping,
        compression_damping=settings.compression_damping, shear_damping=settings.shear_damping,
        bending_damping=settings.bending_damping, air_damping=settings.air_damping, quality=settings.quality,
        gravity=tuple(settings.effector_weights.gravity * np.asarray(gravity)))


class CellSolver:
    """The solver of one cell's cloth, as core/guided.py's ``Solver``: its model, each vertex's
    guide time, the frame's seconds."""

    def __init__(self, model: ClothModel, guide_time: np.ndarray, frame_seconds: float):
        self.model, self.guide_time, self.frame_seconds = model, guide_time, frame_seconds

    def start(self, positions: np.ndarray, velocities: np.ndarray) -> solver.State:
        return solver.State(positions, velocities, positions)

    def step(self, state: solver.State, guide: np.ndarray, obstacles: Sequence[Obstacle]) -> solver.State:
        return solver.step(self.model, state, guide, obstacles, self.frame_seconds, self.guide_time)

    def positions(self, state: solver.State) -> np.ndarray:
        return state.positions


def frame_seconds(scene: bpy.types.Scene) -> float:
    """The time from one of ``scene``'s frames to the next (s)."""
    return scene.render.fps_base / scene.render.fps


def cell_solver(job: Job, cell: CellInputs, retargeter: Retargeter) -> CellSolver:
    """The solver of ``cell``'s target cloth: its rest shape as bound, the source cloth's
    material, held to its guide where it rests on the body; refused naming the source cloth where
    its material is unusable."""
    source_cloth = job.objects(cell.cell)["source_cloth"]
    resting = support(retargeter.rest.target_rest_distance, RESTING_NEAR, RESTING_FAR)
    try:
        model = ClothModel.build(cell.target_shapes.bound.world, cell.meshes["target_cloth"].topology,
                                 material_of(source_cloth, job.scene), cell.pinned)
    except ValueError as error:
        raise RetargetError(f"{who('source_cloth', source_cloth)}: {error}") from None
    return CellSolver(model, solver.guide_times(resting), frame_seconds(job.scene))


def passes(run, indices: list[int]) -> dict[int, GuidedPass]:
    """A pass for each of the cells ``indices`` whose target's options ask for the dynamics
    (none: the run is geometric)."""
    job = run.inputs.job
    return {index: GuidedPass(cell_solver(job, run.inputs.cells[index], run.retargeters[index]), run.segments,
                              job.rest_frame, frame_seconds(job.scene))
            for index in indices if job.options(run.inputs.cells[index].cell).dynamics}


def obstacles(retargeter: Retargeter, body: BodySurface, beneath: Beneath | None,
              inner: dict[int, np.ndarray]) -> list[Obstacle]:
    """What a garment's simulation keeps out of: the garments beneath (``inner``: their cloths
    (N_i, 3) by cell index, as this simulation has them), then the body."""
    if beneath is None:
        return [(body, retargeter.clearance)]
    return [(beneath.surface(inner), retargeter.rest.layer_clearance), (body, retargeter.clearance)]


def carry_on(run, frame: int, indices: list[int], passes: dict[int, GuidedPass],
             surfaces: dict[int, BodySurface], results: list[FrameResult]) -> list[FrameResult | None]:
    """The cells' results of ``frame`` (their geometric ones) carried on by their passes (a cell
    without one keeps its own): the cloth each writes, pushed out of what is beneath it as
    written, with its distances; None at a frame only read for what follows."""
    job = run.inputs.job
    written: dict[int, np.ndarray] = {}
    carried: list[FrameResult | None] = []
    for index, result in zip(indices, results):
        if index not in passes:
            written[index] = result.cloth
            carried.append(result)
            continue
        retargeter, beneath = run.retargeters[index], run.beneath.get(index)
        body = surfaces[run.inputs.cells[index].cell.target]

        def simulated(segment: int, beneath=beneath, retargeter=retargeter, body=body) -> list[Obstacle]:
            inner = {} if beneath is None else {i: passes[i].positions(segment) for i in beneath.cells}
            return obstacles(retargeter, body, beneath, inner)

        try:
            cloth = passes[index].advance(frame, result.cloth, simulated)
        except solver.DynamicsDiverged as error:
            raise RetargetError(f"{job.name(run.inputs.cells[index].cell, 'target_cloth')}: {error} at frame "
                                f"{frame}") from None
        if cloth is None or (beneath is not None and any(i not in written for i in beneath.cells)):
            carried.append(None)
            continue
        layers = beneath.surface(written) if beneath is not None else None
        cloth, signed, layer_distance = retargeter.settle(cloth, body, layers)
        written[index] = cloth
        carried.append(replace(result, cloth=cloth, signed_distance=signed, layer_distance=layer_distance))
    return carried
