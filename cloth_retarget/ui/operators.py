"""Operators behind the N-panel buttons: Bind, Bake body-oriented cloth, Retarget, Retarget to
Selected, Export Alembic / USD, Clear, and Fit Target Cloth (Retarget in Background is
background.py's).

Bind, Bake, Retarget and Fit Target Cloth run their stage (blender/stages.py) a step at a time
from a timer: the kernels' compile, the drape's frames, a fit's steps, the run's frames, with
progress in the status bar and Esc to stop (nothing half-made is kept); ``execute()`` runs them
to the end, as in background mode. While one runs it is a participant of the session
(blender/session.py), so the user's file stays safe: saving writes the scene as the user had it
(the run's evaluation and the drape's scene are suspended around the save), and an undo, or
loading another file, first cancels the run cleanly. The buttons are greyed out while their
inputs are missing or a run is going on.
"""

from __future__ import annotations

import time

import bpy

from ..blender import bindings, dressing, export, fitting, mesh_cache, runs, session, worst_frames_store
from ..blender.binding_store import StoredBinding
from ..blender.errors import one_line
from ..blender.reports import RunReport
from ..blender.settings import job_from_scene
from ..blender.stages import Driver
from ..core.options import ROLE_NAMES

#: Seconds of work per timer tick: keeps the UI responsive during a long bake.
TICK_SECONDS = 0.1


def report_failure(operator: bpy.types.Operator, error: Exception) -> set[str]:
    operator.report({"ERROR"}, one_line(error))
    return {"CANCELLED"}


def status_text_set(window: bpy.types.Window | None, text: str | None) -> None:
    """The status bar's text in ``window`` (None: Blender's own again), from wherever it is called:
    a handler's context may have no window (a file opened by a script) or another one (the add-on
    disabled in the Preferences' window)."""
    if window is None or window not in bpy.context.window_manager.windows[:]:
        return
    with bpy.context.temp_override(window=window):
        bpy.context.workspace.status_text_set(text)


def run_going_on(cls) -> bool:
    """True (and the reason shown on the greyed-out button) while a run goes on."""
    if session.run_going_on():
        cls.poll_message_set("A Cloth Retarget run is going on: wait, or press Esc to stop it")
        return True
    return False


def inputs_missing(cls, context: bpy.types.Context, roles: tuple[str, ...] = ROLE_NAMES) -> bool:
    """True (and the reason shown on the greyed-out button) unless a run of ``roles`` can start."""
    if run_going_on(cls):
        return True
    settings = context.scene.cloth_retarget
    missing = [name.replace("_", " ") for name in roles if getattr(settings, name) is None]
    if missing:
        cls.poll_message_set(f"Pick the {', '.join(missing)} first")
        return True
    return False


class _Stepped(session.Participant, bpy.types.Operator):
    """Shared modal driver of a stage: subclasses say which stage to run and what to say after."""

    bl_options = {"REGISTER", "UNDO"}
    _driver: Driver | None = None
    _timer = None
    _window: bpy.types.Window | None = None  #: whose status bar shows the progress
    _interrupted: str = ""
    _total: int = 0  #: what the progress bar counts to now

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return not inputs_missing(cls, context)

    def make_driver(self, context: bpy.types.Context) -> Driver:
        raise NotImplementedError

    def say_done(self, context: bpy.types.Context, result: object) -> None:
        """Report what the stage's ``result`` is (its warnings, then one line)."""
        raise NotImplementedError

    def execute(self, context: bpy.types.Context) -> set[str]:
        try:
            result = self.make_driver(context).run()
        except Exception as error:  # noqa: BLE001
            return report_failure(self, error)
        self.say_done(context, result)
        return {"FINISHED"}

    def invoke(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
        if context.window is None:  # background: no event loop to be modal in
            return self.execute(context)
        try:
            self._driver = self.make_driver(context)
            if not self._driver.step():
                return self._finish(context)
        except Exception as error:  # noqa: BLE001
            return report_failure(self, error)
        manager = context.window_manager
        manager.progress_begin(0, self._driver.progress.total)
        self._total = self._driver.progress.total
        self._window = context.window
        self._timer = manager.event_timer_add(0.01, window=context.window)
        manager.modal_handler_add(self)
        session.track(self)
        return {"RUNNING_MODAL"}

    def cancel(self, why: str | bpy.types.Context) -> None:
        """Cancel the run now, cleanly: the session's call (``why``) before an undo, a redo or a file
        load changes the data under it, or the add-on goes off; Blender's own (with the context)
        when it drops the modal handler (its window closed, Blender quitting). Its timer, progress
        and status text go at once: the modal may not be called again (a load, or the add-on going
        off, drops its handler)."""
        if self._driver is not None and not self._interrupted:
            self._driver.cancel()
            self._interrupted = why if isinstance(why, str) else "its window closing"
        self._stop()  # untracked at once: after the undo, what its step holds of a drape is swept

    def modal(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
        if self._interrupted:  # by the session, which ended it already
            self.report({"WARNING"}, f"Cancelled by {self._interrupted}: nothing was written")
            return {"CANCELLED"}
        if event.type == "ESC":
            self._driver.cancel()
            self._stop()
            self.report({"WARNING"}, "Cancelled: nothing was written")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        deadline = time.perf_counter() + TICK_SECONDS
        try:
            while time.perf_counter() < deadline:
                if not self._driver.step():
                    self._stop()
                    return self._finish(context)
        except Exception as error:  # noqa: BLE001
            self._stop()
            return report_failure(self, error)
        progress = self._driver.progress
        if progress.total != self._total:  # the kernels' compile first, then the frames
            context.window_manager.progress_end()
            context.window_manager.progress_begin(0, progress.total)
            self._total = progress.total
        context.window_manager.progress_update(progress.done)
        status_text_set(self._window, f"Cloth Retarget: {progress.text()} (Esc to stop)")
        return {"RUNNING_MODAL"}

    def _stop(self) -> None:
        """Untracked, its timer, progress and status text gone (once: it may be called again)."""
        session.untrack(self)
        if self._timer is not None:
            manager = bpy.context.window_manager
            manager.event_timer_remove(self._timer)
            self._timer = None
            manager.progress_end()
            status_text_set(self._window, None)

    def _finish(self, context: bpy.types.Context) -> set[str]:
        self.say_done(context, self._driver.result)
        for area in context.screen.areas if context.screen else ():
            area.tag_redraw()
        return {"FINISHED"}


class CLOTHRETARGET_OT_bind(_Stepped):
    """Register both cloths to their bodies at the rest frame (stored in the .blend)"""

    bl_idname = "cloth_retarget.bind"
    bl_label = "Bind"
    _started: float = 0.0  #: when the bind started (the report says how long it took)

    def make_driver(self, context: bpy.types.Context) -> Driver:
        self._started = time.perf_counter()
        return Driver(bindings.bind(job_from_scene(context.scene)))

    def say_done(self, context: bpy.types.Context, stored: StoredBinding) -> None:
        far = sum(stored.out_of_reach.values())
        note = f", {far} vertices beyond max distance use their nearest face" if far else ""
        if stored.corresponding_faces:
            note += "; the bodies share their mesh: the target follows the source's triangles"
        for warning in stored.warnings:
            self.report({"WARNING"}, warning)
        self.report({"INFO"}, f"Bound {stored.source.num_vertices} cloth vertices at frame "
                              f"{stored.rest_frame} in {time.perf_counter() - self._started:.2f} s{note}")


class CLOTHRETARGET_OT_fit(_Stepped):
    bl_idname = "cloth_retarget.fit"
    bl_description = ("Make the target cloth from the source cloth, the source body and the target body at "
                      "the rest frame (a new object, or the fitted one remade)")
    bl_label = "Fit Target Cloth"

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return not inputs_missing(cls, context, fitting.FIT_ROLES)

    def make_driver(self, context: bpy.types.Context) -> Driver:
        return Driver(fitting.fit_from_scene(context.scene))

    def say_done(self, context: bpy.types.Context,
                 fitted: tuple[bpy.types.Object, fitting.FitReport]) -> None:
        obj, report = fitted
        facts = report.facts
        for warning in report.warnings:
            self.report({"WARNING"}, warning)
        pins = f"{facts['pinned']} pinned by '{report.pin_group}'" if report.pin_group else "none pinned"
        self.report({"INFO"}, f"Fitted '{obj.name}' ({report.vertices} vertices, {pins}, "
                              f"{report.correspondence}) in {report.seconds:.1f} s: at least "
                              f"{1000 * facts['min_distance']:.1f} mm from the body, stretch "
                              f"{100 * facts['stretch']:.2f} %")


def _say_run_done(operator: bpy.types.Operator, report: RunReport, message: str) -> None:
    for warning in report.warnings:
        operator.report({"WARNING"}, warning)
    operator.report({"INFO"}, message)


class CLOTHRETARGET_OT_bake(_Stepped):
    """Bake the body-oriented source and target cloth as shape-key caches, to scrub and inspect"""

    bl_idname = "cloth_retarget.bake"
    bl_label = "Bake Body-Oriented Cloth"

    def make_driver(self, context: bpy.types.Context) -> Driver:
        return Driver(runs.bake(job_from_scene(context.scene)))

    def say_done(self, context: bpy.types.Context, report: RunReport) -> None:
        first, last = report.frames
        _say_run_done(self, report, f"Baked body-oriented cloth, frames {first}-{last}, in "
                                    f"{report.seconds['total']:.1f} s")


class CLOTHRETARGET_OT_retarget(_Stepped):
    """Retarget the source cloth's motion onto the target cloth (PC2 + Mesh Cache modifier)"""

    bl_idname = "cloth_retarget.retarget"
    bl_label = "Retarget"

    def make_driver(self, context: bpy.types.Context) -> Driver:
        job = job_from_scene(context.scene)
        self._exported = [path for _, path in job.exports.items()]
        return Driver(runs.retarget(job))

    def say_done(self, context: bpy.types.Context, report: RunReport) -> None:
        worst_frames_store.remember(context.scene, report.as_dict())  # for the Worst Frames panel
        exported = f"; wrote {' and '.join(self._exported)}" if self._exported else ""
        _say_run_done(self, report, _retargeted(report) + exported)


def _retargeted(report: RunReport) -> str:
    rows = report.rows
    inside = max(row.quality["penetration_rate"] for row in rows)
    where = rows[0].output if len(rows) == 1 else f"{len({row.target for row in rows})} targets"
    return (f"Retargeted {rows[0].frames[1] - rows[0].frames[0] + 1} frames to {where}: "
            f"{100 * inside:.3f} % vertex-frames inside the body at most, {report.seconds['total']:.1f} s")


class CLOTHRETARGET_OT_retarget_selected(_Stepped):
    bl_idname = "cloth_retarget.retarget_selected"
    bl_label = "Retarget to Selected"
    bl_description = ("Retarget the source cloth to every selected character (its body or armature) in one "
                      "run, first fitting a target cloth to each that has none (Fit Target Cloth)")

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        if inputs_missing(cls, context, ("source_body", "source_cloth")):
            return False
        resolution = dressing.resolve_selected(context.scene, getattr(context, "selected_objects", []))
        if not resolution.characters:
            cls.poll_message_set(dressing.nothing_to_retarget(resolution.skipped))
            return False
        return True

    def make_driver(self, context: bpy.types.Context) -> Driver:
        return Driver(dressing.retarget_selected(context.scene, context.selected_objects))

    def say_done(self, context: bpy.types.Context, report: RunReport) -> None:
        worst_frames_store.remember(context.scene, report.as_dict())
        for skipped in report.skipped:
            self.report({"WARNING"}, f"skipped '{skipped['object']}': {skipped['reason']}")
        hows = [worn["how"] for character in report.characters for worn in character["cloths"]]
        fitted = hows.count(dressing.FITTED)
        skipped = f"; {len(report.skipped)} skipped (see the warnings)" if report.skipped else ""
        _say_run_done(self, report,
                      f"{_retargeted(report)}; {len(report.characters)} characters: {fitted} cloths "
                                    f"fitted, {len(hows) - fitted} reused{skipped}")


class CLOTHRETARGET_OT_export(bpy.types.Operator):
    bl_idname = "cloth_retarget.export"
    bl_label = "Export Alembic / USD"
    bl_description = ("Write the Alembic and USD files of the result every target cloth plays now, without "
                      "retargeting again")
    bl_options = {"REGISTER"}  # writes files only: the scene is as it was (nothing to undo)

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        if run_going_on(cls):
            return False
        settings = context.scene.cloth_retarget
        if not (settings.alembic_path or settings.usd_path):
            cls.poll_message_set("Set the Alembic or USD file first")
            return False
        if settings.target_cloth is None or mesh_cache.find_modifier(settings.target_cloth) is None:
            cls.poll_message_set("Retarget first: the target cloth plays no result")
            return False
        return True

    def execute(self, context: bpy.types.Context) -> set[str]:
        try:
            job = job_from_scene(context.scene)
            export.export_played(job)
        except Exception as error:  # noqa: BLE001 - reported to the user, nothing written
            return report_failure(self, error)
        self.report({"INFO"}, f"Wrote {' and '.join(path for _, path in job.exports.items())}: "
                              f"{len(job.cells)} target cloths, frames {job.frame_start}-{job.frame_end}")
        return {"FINISHED"}


class CLOTHRETARGET_OT_clear(bpy.types.Operator):
    """Remove the binding, shape-key caches and Mesh Cache modifier (the PC2 file stays on disk)"""

    bl_idname = "cloth_retarget.clear"
    bl_label = "Clear"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return not run_going_on(cls)

    def execute(self, context: bpy.types.Context) -> set[str]:
        removed = runs.clear(job_from_scene(context.scene))
        self.report({"INFO"}, "Removed " + ", ".join(removed) if removed else "Nothing to clear")
        return {"FINISHED"}


CLASSES = (CLOTHRETARGET_OT_bind, CLOTHRETARGET_OT_bake, CLOTHRETARGET_OT_retarget,
           CLOTHRETARGET_OT_retarget_selected, CLOTHRETARGET_OT_export,
           CLOTHRETARGET_OT_clear, CLOTHRETARGET_OT_fit)
