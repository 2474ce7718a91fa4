"""Operators behind the N-panel buttons: Bind, Bake body-oriented cloth, Retarget, Clear.

Bake and Retarget run frame by frame from a timer, with progress in the status bar and ESC to
stop (nothing half-made is kept); ``execute()`` runs them to the end, as in background mode.
"""

from __future__ import annotations

import time

import bpy

from .blender import pipeline
from .blender.pipeline import RetargetError, Task

#: Seconds of work per timer tick: keeps the UI responsive during a long bake.
TICK_SECONDS = 0.1


def _report_failure(operator: bpy.types.Operator, error: Exception) -> set[str]:
    message = str(error) if isinstance(error, RetargetError) else f"{type(error).__name__}: {error}"
    operator.report({"ERROR"}, message)
    return {"CANCELLED"}


class CLOTHRETARGET_OT_bind(bpy.types.Operator):
    """Register both cloths to their bodies at the rest frame (stored in the .blend)"""

    bl_idname = "cloth_retarget.bind"
    bl_label = "Bind"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context: bpy.types.Context) -> set[str]:
        try:
            summary = pipeline.bind(pipeline.job_from_scene(context.scene))
        except Exception as error:  # noqa: BLE001 - reported to the user, nothing changed
            return _report_failure(self, error)
        far = sum(summary.out_of_reach.values())
        note = f", {far} vertices beyond max distance use their nearest face" if far else ""
        if summary.corresponding_faces:
            note += "; the bodies share their mesh: the target follows the source's triangles"
        self.report({"INFO"}, f"Bound {summary.vertices} cloth vertices at frame "
                              f"{summary.rest_frame} in {summary.seconds:.2f} s{note}")
        return {"FINISHED"}


class _FrameByFrame(bpy.types.Operator):
    """Shared modal driver: subclasses say which pipeline stage to run and what to say after."""

    bl_options = {"REGISTER", "UNDO"}
    _task: Task | None = None
    _timer = None

    def make_task(self, context: bpy.types.Context) -> Task:
        raise NotImplementedError

    def done_message(self, report: pipeline.RetargetReport) -> str:
        raise NotImplementedError

    def execute(self, context: bpy.types.Context) -> set[str]:
        try:
            report = self.make_task(context).run()
        except Exception as error:  # noqa: BLE001
            return _report_failure(self, error)
        self.report({"INFO"}, self.done_message(report))
        return {"FINISHED"}

    def invoke(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
        if context.window is None:  # background: no event loop to be modal in
            return self.execute(context)
        try:
            self._task = self.make_task(context)
            if not self._task.step():
                return self._finish(context)
        except Exception as error:  # noqa: BLE001
            return _report_failure(self, error)
        manager = context.window_manager
        manager.progress_begin(0, self._task.progress.total)
        self._timer = manager.event_timer_add(0.01, window=context.window)
        manager.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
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
            return _report_failure(self, error)
        progress = self._task.progress
        context.window_manager.progress_update(progress.done)
        context.workspace.status_text_set(
            f"Cloth Retarget: {progress.stage} frame {progress.done}/{progress.total} (Esc to stop)")
        return {"RUNNING_MODAL"}

    def _stop(self, context: bpy.types.Context) -> None:
        manager = context.window_manager
        if self._timer is not None:
            manager.event_timer_remove(self._timer)
            self._timer = None
        manager.progress_end()
        context.workspace.status_text_set(None)

    def _finish(self, context: bpy.types.Context) -> set[str]:
        self.report({"INFO"}, self.done_message(self._task.result))
        for area in context.screen.areas if context.screen else ():
            area.tag_redraw()
        return {"FINISHED"}


class CLOTHRETARGET_OT_bake(_FrameByFrame):
    """Bake the body-oriented source and target cloth as shape-key caches, to scrub and inspect"""

    bl_idname = "cloth_retarget.bake"
    bl_label = "Bake Body-Oriented Cloth"

    def make_task(self, context: bpy.types.Context) -> Task:
        job = pipeline.job_from_scene(context.scene)
        pipeline.prepare(job, write_cloth=False)
        return Task(pipeline.run(job, write_cloth=False, bake_caches=True))

    def done_message(self, report: pipeline.RetargetReport) -> str:
        first, last = report.frames
        return f"Baked body-oriented cloth, frames {first}-{last}, in {report.seconds['total']:.1f} s"


class CLOTHRETARGET_OT_retarget(_FrameByFrame):
    """Retarget the source cloth's motion onto the target cloth (PC2 + Mesh Cache modifier)"""

    bl_idname = "cloth_retarget.retarget"
    bl_label = "Retarget"

    def make_task(self, context: bpy.types.Context) -> Task:
        job = pipeline.job_from_scene(context.scene)
        pipeline.prepare(job, write_cloth=True)
        return Task(pipeline.run(job))

    def done_message(self, report: pipeline.RetargetReport) -> str:
        quality = report.quality
        return (f"Retargeted {report.frames[1] - report.frames[0] + 1} frames to {report.output}: "
                f"{100 * quality['penetration_rate']:.3f} % vertex-frames inside the body, "
                f"{report.seconds['total']:.1f} s")


class CLOTHRETARGET_OT_clear(bpy.types.Operator):
    """Remove the binding, shape-key caches and Mesh Cache modifier (the PC2 file stays on disk)"""

    bl_idname = "cloth_retarget.clear"
    bl_label = "Clear"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context: bpy.types.Context) -> set[str]:
        removed = pipeline.clear(context.scene, pipeline.job_from_scene(context.scene))
        self.report({"INFO"}, "Removed " + ", ".join(removed) if removed else "Nothing to clear")
        return {"FINISHED"}


CLASSES = (CLOTHRETARGET_OT_bind, CLOTHRETARGET_OT_bake, CLOTHRETARGET_OT_retarget,
           CLOTHRETARGET_OT_clear)
