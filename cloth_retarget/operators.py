"""Operators behind the N-panel buttons: Bind, Bake body-oriented cloth, Retarget, Clear, and Fit
Target Cloth.

Bake and Retarget run frame by frame from a timer, with progress in the status bar and Esc to
stop (nothing half-made is kept); ``execute()`` runs them to the end, as in background mode.
While one runs, the user's file stays safe: saving writes the scene as the user had it (the run's
evaluation is suspended around the save), and an undo, or loading another file, first cancels
the run cleanly. The buttons are greyed out while their inputs are missing or a run is going on.
"""

from __future__ import annotations

import json
import os
import subprocess
import threading
import time

import bpy
from bpy.app.handlers import persistent

from .blender import fitting, pipeline, worst_frames_store
from .blender.pipeline import RetargetError, Task
from .core.options import ROLE_NAMES

#: Seconds of work per timer tick: keeps the UI responsive during a long bake.
TICK_SECONDS = 0.1

_running: list[_FrameByFrame] = []  # the modal runs in progress (at most one: see poll)


def report_failure(operator: bpy.types.Operator, error: Exception) -> set[str]:
    message = str(error) if isinstance(error, RetargetError) else f"{type(error).__name__}: {error}"
    operator.report({"ERROR"}, message)
    return {"CANCELLED"}


def run_going_on(cls) -> bool:
    """True (and the reason shown on the greyed-out button) while a run goes on."""
    if _running:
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


class CLOTHRETARGET_OT_bind(bpy.types.Operator):
    """Register both cloths to their bodies at the rest frame (stored in the .blend)"""

    bl_idname = "cloth_retarget.bind"
    bl_label = "Bind"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return not inputs_missing(cls, context)

    def execute(self, context: bpy.types.Context) -> set[str]:
        try:
            started = time.perf_counter()
            stored = pipeline.bind(pipeline.job_from_scene(context.scene))
        except Exception as error:  # noqa: BLE001 - reported to the user, nothing changed
            return report_failure(self, error)
        far = sum(stored.out_of_reach.values())
        note = f", {far} vertices beyond max distance use their nearest face" if far else ""
        if stored.corresponding_faces:
            note += "; the bodies share their mesh: the target follows the source's triangles"
        for warning in stored.warnings:
            self.report({"WARNING"}, warning)
        self.report({"INFO"}, f"Bound {stored.source.num_vertices} cloth vertices at frame "
                              f"{stored.rest_frame} in {time.perf_counter() - started:.2f} s{note}")
        return {"FINISHED"}


class CLOTHRETARGET_OT_fit(bpy.types.Operator):
    """Make the target cloth from the source cloth, the source body and the target body at the rest frame (a new object, or the fitted one remade)"""

    bl_idname = "cloth_retarget.fit"
    bl_label = "Fit Target Cloth"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return not inputs_missing(cls, context, fitting.FIT_ROLES)

    def execute(self, context: bpy.types.Context) -> set[str]:
        try:
            obj, report = fitting.fit_from_scene(context.scene)
        except Exception as error:  # noqa: BLE001 - reported to the user, nothing changed
            return report_failure(self, error)
        facts = report.facts
        self.report({"INFO"}, f"Fitted '{obj.name}' ({report.vertices} vertices, {report.correspondence}) in "
                              f"{report.seconds:.1f} s: at least {1000 * facts['min_distance']:.1f} mm from the body, "
                              f"stretch {100 * facts['stretch']:.2f} %")
        return {"FINISHED"}


class _FrameByFrame(bpy.types.Operator):
    """Shared modal driver: subclasses say which pipeline stage to run and what to say after."""

    bl_options = {"REGISTER", "UNDO"}
    _task: Task | None = None
    _timer = None
    _interrupted: str = ""
    _total: int = 0  #: what the progress bar counts to now

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return not inputs_missing(cls, context)

    def make_task(self, context: bpy.types.Context) -> Task:
        raise NotImplementedError

    def done_message(self, report: pipeline.RunReport) -> str:
        raise NotImplementedError

    def execute(self, context: bpy.types.Context) -> set[str]:
        try:
            report = self.make_task(context).run()
        except Exception as error:  # noqa: BLE001
            return report_failure(self, error)
        self._say_done(report)
        return {"FINISHED"}

    def invoke(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
        if context.window is None:  # background: no event loop to be modal in
            return self.execute(context)
        try:
            self._task = self.make_task(context)
            if not self._task.step():
                return self._finish(context)
        except Exception as error:  # noqa: BLE001
            return report_failure(self, error)
        manager = context.window_manager
        manager.progress_begin(0, self._task.progress.total)
        self._total = self._task.progress.total
        self._timer = manager.event_timer_add(0.01, window=context.window)
        manager.modal_handler_add(self)
        _running.append(self)
        return {"RUNNING_MODAL"}

    def interrupt(self, why: str) -> None:
        """Cancel the run now, cleanly (before an undo or a file load changes the data under it)."""
        if self._task is not None and not self._interrupted:
            self._task.cancel()
            self._interrupted = why

    def modal(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
        if self._interrupted:
            self._stop(context)
            self.report({"WARNING"}, f"Cancelled by {self._interrupted}: nothing was written")
            return {"CANCELLED"}
        if event.type == "ESC":
            self._task.cancel()
            self._stop(context)
            self.report({"WARNING"}, "Cancelled: nothing was written")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        deadline = time.perf_counter() + TICK_SECONDS
        try:
            while time.perf_counter() < deadline:
                if not self._task.step():
                    self._stop(context)
                    return self._finish(context)
        except Exception as error:  # noqa: BLE001
            self._stop(context)
            return report_failure(self, error)
        progress = self._task.progress
        if progress.total != self._total:  # the kernels' compile first, then the frames
            context.window_manager.progress_end()
            context.window_manager.progress_begin(0, progress.total)
            self._total = progress.total
        context.window_manager.progress_update(progress.done)
        context.workspace.status_text_set(
            f"Cloth Retarget: {progress.stage} {progress.unit} {progress.done}/{progress.total} (Esc to stop)")
        return {"RUNNING_MODAL"}

    def _stop(self, context: bpy.types.Context) -> None:
        if self in _running:
            _running.remove(self)
        manager = context.window_manager
        if self._timer is not None:
            manager.event_timer_remove(self._timer)
            self._timer = None
        manager.progress_end()
        if context.workspace is not None:
            context.workspace.status_text_set(None)

    def _say_done(self, report: pipeline.RunReport) -> None:
        for warning in report.warnings:
            self.report({"WARNING"}, warning)
        self.report({"INFO"}, self.done_message(report))

    def _finish(self, context: bpy.types.Context) -> set[str]:
        self._say_done(self._task.result)
        for area in context.screen.areas if context.screen else ():
            area.tag_redraw()
        return {"FINISHED"}


class CLOTHRETARGET_OT_bake(_FrameByFrame):
    """Bake the body-oriented source and target cloth as shape-key caches, to scrub and inspect"""

    bl_idname = "cloth_retarget.bake"
    bl_label = "Bake Body-Oriented Cloth"

    def make_task(self, context: bpy.types.Context) -> Task:
        return Task(pipeline.bake(pipeline.job_from_scene(context.scene)))

    def done_message(self, report: pipeline.RunReport) -> str:
        first, last = report.frames
        return f"Baked body-oriented cloth, frames {first}-{last}, in {report.seconds['total']:.1f} s"


class CLOTHRETARGET_OT_retarget(_FrameByFrame):
    """Retarget the source cloth's motion onto the target cloth (PC2 + Mesh Cache modifier)"""

    bl_idname = "cloth_retarget.retarget"
    bl_label = "Retarget"

    def make_task(self, context: bpy.types.Context) -> Task:
        return Task(pipeline.retarget(pipeline.work_from_scene(context.scene)))

    def done_message(self, report: pipeline.RunReport | pipeline.CrowdReport) -> str:
        return _retargeted(report)

    def _say_done(self, report: pipeline.RunReport | pipeline.CrowdReport) -> None:
        worst_frames_store.remember(bpy.context.scene, report.as_dict())  # for the Worst Frames panel
        super()._say_done(report)


def _retargeted(report: pipeline.RunReport | pipeline.CrowdReport) -> str:
    targets = report.targets if isinstance(report, pipeline.CrowdReport) else [report]
    inside = max(target.quality["penetration_rate"] for target in targets)
    where = targets[0].output if len(targets) == 1 else f"{len(targets)} targets"
    return (f"Retargeted {targets[0].frames[1] - targets[0].frames[0] + 1} frames to {where}: "
            f"{100 * inside:.3f} % vertex-frames inside the body at most, {report.seconds['total']:.1f} s")


class CLOTHRETARGET_OT_retarget_background(bpy.types.Operator):
    """Retarget in a headless Blender of its own, the frames shared among the Jobs setting's
    processes, while you go on working; the result plays here when it is done"""

    bl_idname = "cloth_retarget.retarget_background"
    bl_label = "Retarget in Background"
    bl_options = {"REGISTER"}
    _process: subprocess.Popen | None = None
    _timer = None

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        if inputs_missing(cls, context):
            return False
        if not bpy.app.binary_path:
            cls.poll_message_set("Only in Blender itself: it runs another Blender")
            return False
        if not bpy.data.filepath or bpy.data.is_dirty:
            cls.poll_message_set("Save the .blend first: the headless run reads it from disk")
            return False
        return True

    def invoke(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
        from . import cli

        try:
            self._work = pipeline.work_from_scene(context.scene)
            pipeline.check_crowd(pipeline.crowd_of(self._work), writes_output=True)
        except RetargetError as error:
            return report_failure(self, error)
        first = pipeline.crowd_of(self._work).first
        self._report_path = os.path.splitext(first.output_path)[0] + ".json"
        command = [bpy.app.binary_path, "-b", bpy.data.filepath, "-c", cli.PROG,
                   *cli.flags_for(self._work, self._report_path)]
        self._lines: list[str] = []
        self._process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                         stdin=subprocess.DEVNULL)
        threading.Thread(target=lambda: self._lines.extend(iter(self._process.stdout.readline, "")),
                         daemon=True).start()
        manager = context.window_manager
        self._timer = manager.event_timer_add(0.25, window=context.window)
        manager.modal_handler_add(self)
        _running.append(self)
        return {"RUNNING_MODAL"}

    def modal(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
        if event.type == "ESC":
            self._process.terminate()  # the command stops cleanly on SIGTERM: nothing written
            self._process.wait()
            self._stop(context)
            self.report({"WARNING"}, "Cancelled: nothing was written")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        progress = [line for line in self._lines if ": retarget " in line]
        if progress:
            context.workspace.status_text_set(f"Cloth Retarget in background: {progress[-1].split(': ', 1)[1].strip()}"
                                              " (Esc to stop)")
        if self._process.poll() is None:
            return {"RUNNING_MODAL"}
        self._stop(context)
        if self._process.returncode != 0:
            errors = [line.split(": error: ", 1)[1].strip() for line in self._lines if ": error: " in line]
            self.report({"ERROR"}, errors[-1] if errors else f"the headless run failed (exit {self._process.returncode})")
            return {"CANCELLED"}
        pipeline.play_results(pipeline.crowd_of(self._work))
        report = json.loads(open(self._report_path).read())
        worst_frames_store.remember(context.scene, report)
        seconds = report.get("seconds", {}).get("total", 0.0)
        self.report({"INFO"}, f"Retargeted in the background in {seconds:.1f} s; the result plays")
        return {"FINISHED"}

    def _stop(self, context: bpy.types.Context) -> None:
        if self in _running:
            _running.remove(self)
        context.window_manager.event_timer_remove(self._timer)
        if context.workspace is not None:
            context.workspace.status_text_set(None)

    def interrupt(self, why: str) -> None:
        """A background run reads the saved file and writes its own: nothing here to cancel."""


class CLOTHRETARGET_OT_target_add(bpy.types.Operator):
    """Add a target to the crowd: another body wearing the same source cloth"""

    bl_idname = "cloth_retarget.target_add"
    bl_label = "Add Target"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context: bpy.types.Context) -> set[str]:
        settings = context.scene.cloth_retarget
        settings.more_targets.add()
        settings.active_target = len(settings.more_targets) - 1
        return {"FINISHED"}


class CLOTHRETARGET_OT_target_remove(bpy.types.Operator):
    """Remove the selected target from the crowd"""

    bl_idname = "cloth_retarget.target_remove"
    bl_label = "Remove Target"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        settings = context.scene.cloth_retarget
        return 0 <= settings.active_target < len(settings.more_targets)

    def execute(self, context: bpy.types.Context) -> set[str]:
        settings = context.scene.cloth_retarget
        settings.more_targets.remove(settings.active_target)
        settings.active_target = min(settings.active_target, max(len(settings.more_targets) - 1, 0))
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
        removed = pipeline.clear(pipeline.job_from_scene(context.scene))
        self.report({"INFO"}, "Removed " + ", ".join(removed) if removed else "Nothing to clear")
        return {"FINISHED"}


# --- the user's file while a run goes on -----------------------------------------------------


@persistent
def _before_save(*_args) -> None:
    pipeline.suspend_runs()


@persistent
def _after_save(*_args) -> None:
    pipeline.resume_runs()  # had the save failed, the next frame of a run resumes it


def _interrupter(why: str):
    @persistent
    def interrupt(*_args) -> None:
        for operator in list(_running):
            operator.interrupt(why)
    return interrupt


HANDLERS = {
    "save_pre": _before_save,
    "save_post": _after_save,
    "undo_pre": _interrupter("undo"),
    "redo_pre": _interrupter("redo"),
    "load_pre": _interrupter("loading another file"),
}


def register_handlers() -> None:
    for name, handler in HANDLERS.items():
        getattr(bpy.app.handlers, name).append(handler)


def unregister_handlers() -> None:
    for name, handler in HANDLERS.items():
        handlers = getattr(bpy.app.handlers, name)
        if handler in handlers:
            handlers.remove(handler)


CLASSES = (CLOTHRETARGET_OT_bind, CLOTHRETARGET_OT_bake, CLOTHRETARGET_OT_retarget,
           CLOTHRETARGET_OT_retarget_background, CLOTHRETARGET_OT_target_add, CLOTHRETARGET_OT_target_remove,
           CLOTHRETARGET_OT_clear, CLOTHRETARGET_OT_fit)
