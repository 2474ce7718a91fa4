"""The live preview: the main target shows the retarget of the current frame, with its quality.

Turning it on does the rest frame's work once, as a run would (inputs.Inputs at the rest frame,
the scene's binding or new ones kept in memory, the core's Retargeter per garment, each kept
outside the garments beneath it as a run keeps it, outfits.py), and releases
the evaluation. From then on every frame change (scrubbing, playback, a jump) reads the source
body, the source cloths and the target body from the user's own evaluated depsgraph (a frame
handler may not change the user's frame) and retargets that frame onto the preview objects
(preview_display.py): no bake, no file. Every garment the main target wears is shown. With the
dynamics pass on, playing on from a frame steps each garment's simulation on from the last
frame's; any other frame change (a scrub, a jump) shows the retargeted cloth at once and starts
the simulation again from it, so that it settles as the frames play.

It is a participant of the session (session.py): a setting changed reaches it through the
properties' ``update`` callbacks (another option makes new Retargeters, another measure or
scale new colours, other objects, rest frame, pin group or binding or drape options a new
start); before a save everything is put back as the user had it and removed, and set up again
after; an undo, a redo or loading a file turns it off first, and the session's sweep removes
what an undo step or an autosave brought back of it.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import NamedTuple

import bpy
import numpy as np

from ..core.collision import BodySurface
from ..core.dynamics import DynamicsDiverged
from ..core.options import RetargetOptions, option_specs
from ..core.retarget import FrameResult, Retargeter
from ..core.vertex_quality import VertexQuality, rest_length_scale
from . import dynamics, outfits, preview_display, session, settings
from .bindings import bindings_for
from .errors import RetargetError
from .inputs import CellInputs, Inputs, read_checked
from .jobs import Job, who
from .mesh_io import MeshSample, evaluated_mesh, world_normals
from .preview_display import NAME, Display, evaluated_in
from .proximity import body_surface
from .run import make_retargeter
from .stages import Driver


class SettingsKey(NamedTuple):
    """What the preview depends on, in three parts that each need less work when they change."""

    restart: tuple  #: objects, rest frame, pin groups, binding and drape options: the rest frame again
    options: RetargetOptions  #: new Retargeters
    display: tuple  #: measure and its scale: new colours


def main_target_job(scene: bpy.types.Scene) -> Job:
    """The job the preview shows: the scene's settings, on the main target."""
    return settings.job_from_scene(scene).of_target(0)


def settings_key(scene: bpy.types.Scene) -> SettingsKey:
    given = settings.read(scene)  # checks the options' values
    job = settings.job_of(scene, given).of_target(0)
    options = job.targets[0].options
    drape = tuple(getattr(options, spec.name) for spec in option_specs() if spec.step == "drape")
    objects = (job.source_body, job.garments, job.targets[0].body, job.targets[0].cloths)
    return SettingsKey((objects, job.rest_frame, job.bind_options, drape), options,
                       (given.preview_measure, given.preview_scale))


class Preview(session.Participant):
    """The preview of ``scene``'s settings; raises :class:`RetargetError` naming what is wrong.

    :meth:`update` retargets the frame a depsgraph has evaluated and shows it; :attr:`results`,
    :attr:`qualities`, :attr:`frame` and :attr:`seconds` are the last frame's (per garment).
    """

    is_run = False
    follows_frames = True

    def __init__(self, scene: bpy.types.Scene):
        self.scene = scene
        self.key = settings_key(scene)
        self.job = main_target_job(scene)
        with Inputs(self.job, writes_output=False) as inputs:
            self.bindings, _ = Driver(bindings_for(inputs, rebind=False)).run()  # new ones are not stored
            self.cells: tuple[CellInputs, ...] = inputs.cells
            self.beneath, _ = outfits.beneath(self.job, self.cells)
        self.retargeters = self._retargeters(self.key.options)
        self.solvers = self._solvers(self.key.options)
        self._simulated: tuple[int, list] | None = None  # the last frame the pass showed, its states
        self._length_scales = [rest_length_scale(cell.source_shapes.read.world, cell.target_shapes.read.world,
                                                 cell.meshes["target_cloth"].topology.edges)
                               for cell in self.cells]
        self.results: list[FrameResult | None] = [None] * len(self.cells)
        self.qualities: list[VertexQuality | None] = [None] * len(self.cells)
        self.frame: int | None = None
        self.seconds = 0.0
        self.problem = ""
        self.suspended = False
        self._displays: list[Display] = []
        self._show_on(scene)

    @property
    def object(self) -> bpy.types.Object | None:
        """The (first garment's) preview object (None while suspended)."""
        return self._displays[0].object if self._displays else None

    @property
    def result(self) -> FrameResult | None:
        return self.results[0]

    @property
    def quality(self) -> VertexQuality | None:
        return self.qualities[0]

    def _retargeters(self, options: RetargetOptions) -> list[Retargeter]:
        return [make_retargeter(cell, binding, options, layer_clearance=self.beneath[index].clearance
                                if index in self.beneath else None)
                for index, (cell, binding) in enumerate(zip(self.cells, self.bindings))]

    def _solvers(self, options: RetargetOptions) -> list[dynamics.CellSolver] | None:
        """Each garment's solver where the options ask for the dynamics pass (None: geometric)."""
        if not options.dynamics:
            return None
        return [dynamics.cell_solver(self.job, cell, retargeter)
                for cell, retargeter in zip(self.cells, self.retargeters)]

    def _carried(self, frame: int, surface: BodySurface) -> None:
        """The results of ``frame`` carried on by the dynamics pass: stepped on from the last
        frame's simulation when ``frame`` follows it (playing on), else started again from the
        retargeted cloth (a jump, a scrub): it then settles as the frames play."""
        last = self._simulated[1] if self._simulated is not None and self._simulated[0] == frame - 1 else None
        states: list = []
        written: dict[int, np.ndarray] = {}
        for index, (cell_solver, result, retargeter) in enumerate(
            zip(self.solvers, self.results, self.retargeters)
        ):
            beneath = self.beneath.get(index)
            if last is None:
                states.append(cell_solver.start(result.cloth, np.zeros_like(result.cloth)))
            else:
                inner = (
                    {}
                    if beneath is None
                    else {i: self.solvers[i].positions(states[i]) for i in beneath.cells}
                )
                states.append(
                    cell_solver.step(
                        last[index], result.cloth, dynamics.obstacles(retargeter, surface, beneath, inner)
                    )
                )
            layers = beneath.surface(written) if beneath is not None else None
            cloth, signed, layer_distance = retargeter.settle(
                cell_solver.positions(states[-1]), surface, layers
            )
            written[index] = cloth
            self.results[index] = replace(
                result, cloth=cloth, signed_distance=signed, layer_distance=layer_distance
            )
        self._simulated = (frame, states)

    def _show_on(self, scene: bpy.types.Scene) -> None:
        target = self.job.targets[0]
        try:
            for index, cell in enumerate(self.cells):
                garment = self.job.garments[cell.cell.garment]
                name = NAME if len(self.cells) == 1 else f"{NAME} ({target.cloths[cell.cell.garment].name})"
                self._displays.append(
                    Display(
                        scene,
                        name,
                        target.cloths[cell.cell.garment],
                        cell.meshes["target_cloth"].topology,
                        garment.cloth,
                        shading=index == 0,
                    )
                )
        except BaseException:
            self._remove()
            raise
        self._show()

    def _remove(self) -> None:
        for display in self._displays:
            display.remove()
        self._displays.clear()

    def update(self, depsgraph: bpy.types.Depsgraph) -> None:
        """Retarget the frame ``depsgraph`` has evaluated and show it; a problem with the inputs
        at that frame is kept in :attr:`problem` (the last good frame stays shown)."""
        started = time.perf_counter()
        frame = self.scene.frame_current
        job, first = self.job, self.cells[0]
        try:
            source_body = self._sample("source_body", job.source_body, first, depsgraph, frame)
            body = self._sample("target_body", job.targets[0].body, first, depsgraph, frame)
            source_cloths = [
                self._sample("source_cloth", job.garments[cell.cell.garment].cloth, cell, depsgraph, frame)
                for cell in self.cells
            ]
        except RetargetError as error:
            self.problem = str(error)
            return
        surface = body_surface(
            first.meshes["target_body"].topology,
            body,
            world_normals(evaluated_mesh(job.targets[0].body, depsgraph), body.matrix),
        )
        turn = first.turn_at(first.source_facing.turned(source_body.world),  # one target: every garment's
                             first.target_facing.turned(body.world))
        clothes = {}  # by cell index, inner garments first: what the garments beneath are this frame
        for index, (retargeter, source_cloth) in enumerate(zip(self.retargeters, source_cloths)):
            layers = self.beneath[index].surface(clothes) if index in self.beneath else None
            source = retargeter.source.frame(source_body.world, source_cloth.world)
            result = self.results[index] = retargeter.frame_from(source, surface, layers, turn)
            clothes[index] = result.cloth
        if self.solvers is not None:
            try:
                self._carried(frame, surface)
            except DynamicsDiverged as error:
                self._simulated = None
                self.problem = (
                    f"{self.job.name(self.cells[0].cell, 'target_cloth')}: {error} at frame {frame}"
                )
                return
        for index, (result, source_cloth) in enumerate(zip(self.results, source_cloths)):
            # The run's distances are exact only near the body (lower bounds further out, which is
            # all penetration needs): the colours need them all.
            distance = surface.sample(result.cloth, result.nearest_triangle)[2]
            self.qualities[index] = VertexQuality.of(
                result.cloth,
                distance,
                result.transferred,
                source_cloth.world,
                self.cells[index].meshes["target_cloth"].topology.edges,
                self._length_scales[index],
            )
        self.frame, self.problem = frame, ""
        self._show()
        self.seconds = time.perf_counter() - started

    def _sample(
        self, role: str, obj: bpy.types.Object, cell: CellInputs, depsgraph: bpy.types.Depsgraph, frame: int
    ) -> MeshSample:
        if not evaluated_in(obj, depsgraph.view_layer):
            raise RetargetError(
                f"{who(role, obj)} is disabled in viewports, or not in view layer "
                f"'{depsgraph.view_layer.name}': the preview reads what the viewport "
                "evaluates (hidden with the eye is fine)"
            )
        return read_checked(obj, depsgraph, who(role, obj), frame, len(cell.meshes[role].sample.world))

    def _show(self) -> None:
        name, scale = self.key.display
        for display, cell, result, quality in zip(self._displays, self.cells, self.results, self.qualities):
            positions = cell.target_shapes.read.world if result is None else result.cloth
            display.write(positions, quality, name, scale)

    # --- the session's protocol ---------------------------------------------------------------

    def settings_changed(self, scene: bpy.types.Scene) -> None:
        """Follow the settings: new colours, new Retargeters, or a new start."""
        if scene != self.scene:
            return
        try:
            key = settings_key(scene)
        except RetargetError as error:  # a value the options refuse: the panel says why
            stop(str(error))
            return
        if key.restart != self.key.restart:
            try:
                start(scene)
            except RetargetError:
                pass  # start() says why in the panel
        elif key.options != self.key.options:
            self.key = key
            self.retargeters = self._retargeters(key.options)
            self.solvers, self._simulated = self._solvers(key.options), None
            if bpy.context.scene == scene:
                self.update(bpy.context.evaluated_depsgraph_get())
        elif key.display != self.key.display:
            self.key = key
            self._show()

    def frame_changed(self, scene: bpy.types.Scene, depsgraph: bpy.types.Depsgraph, edited: bool) -> None:
        """A frame change, or an input edited without one (a pose, a shape key), is previewed."""
        if scene != self.scene or (edited and (self.suspended or not self._inputs_updated(depsgraph))):
            return
        try:
            self.resume()
            self.update(depsgraph)
        except ReferenceError:
            stop("an input object was deleted")

    def _inputs_updated(self, depsgraph: bpy.types.Depsgraph) -> bool:
        """Whether ``depsgraph``'s last update changed an input's shape or place."""
        job = self.job
        inputs = [job.source_body, job.targets[0].body, *(garment.cloth for garment in job.garments)]
        return any(
            update.id.original in inputs and (update.is_updated_geometry or update.is_updated_transform)
            for update in depsgraph.updates
            if isinstance(update.id, bpy.types.Object)
        )

    def suspend(self) -> None:
        """Put the user's data back as the user had it (before a save)."""
        self._remove()
        self.suspended = True

    def resume(self) -> None:
        if self.suspended:
            self.suspended = False
            self._show_on(self.scene)

    def cancel(self, why: str) -> None:
        stop(f"turned off by {why}")


# --- the one preview of the session -----------------------------------------------------------

_preview: Preview | None = None
_problem = ""  # why the preview could not start or went off, for the panel


def active() -> Preview | None:
    return _preview


def problem() -> str:
    """What keeps the preview from showing the current frame (empty when nothing does)."""
    return _preview.problem if _preview is not None else _problem


def start(scene: bpy.types.Scene) -> Preview:
    """Turn the preview on for ``scene`` (off first, if it was on) and show the current frame."""
    global _preview, _problem
    stop()
    try:
        shown = Preview(scene)
    except RetargetError as error:
        _problem = str(error)
        raise
    _preview, _problem = shown, ""
    session.track(shown)
    if bpy.context.scene == scene:
        shown.update(bpy.context.evaluated_depsgraph_get())
    return shown


def stop(why: str = "") -> None:
    """Turn the preview off: the scene as it was before (``why``: the panel says why it went off)."""
    global _preview, _problem
    shown, _preview, _problem = _preview, None, why
    if shown is not None:
        session.untrack(shown)
        shown.suspend()


def after_restore(why: str) -> None:
    """After an undo, a redo or a load (``why``): what a preview left in the data is swept; after
    a load, why the last file's preview went off is no news."""
    global _problem
    if why == "load":
        _problem = ""
    preview_display.sweep()
