"""Retarget in Background: the command (cli/command.py) run on the saved .blend in a headless Blender of
its own, the frames shared among the Processes setting's processes, while the artist goes on working.
Its progress, warnings and error arrive as JSON lines (``--progress json``); when it is done, the
result plays here. Esc stops it (the command stops cleanly on SIGTERM: nothing written).

The headless Blender is a :class:`HeadlessRun`, a participant of the session (blender/session.py)
while it runs: an undo, a redo, loading another file or the add-on going off stop it as Esc does
and take its timer and status text away at once (the operator's modal may never be called again:
a load or the add-on going off drops its handler), so that it neither writes files for a scene
that is gone nor plays its result into one."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import tempfile
import threading

import bpy

from ..blender import runs, session, worst_frames_store
from ..blender.checks import check_job
from ..blender.errors import RetargetError
from ..blender.jobs import spec_of_job
from ..blender.settings import job_from_scene
from ..blender.stages import Progress
from ..cli import PROG
from ..core.job_file import write_job_file
from .operators import inputs_missing, report_failure, status_text_set

#: Seconds between two looks at the headless run's messages.
TICK_SECONDS = 0.25


class HeadlessRun(session.Participant):
    """The headless Blender running ``command``, its job in ``folder`` (removed at the end), its
    progress shown in ``window``'s status bar, the run's JSON lines in :attr:`messages`."""

    def __init__(self, command: list[str], folder: str, window: bpy.types.Window):
        self.folder, self.window = folder, window
        self.messages: list[dict] = []  # the run's JSON lines: progress, warnings, its error
        self.stopped_by = ""  #: why it was stopped before its end ("" while it runs, or ran to its end)
        self.process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                        stdin=subprocess.DEVNULL)
        threading.Thread(target=self._read_messages, daemon=True).start()
        self.timer: bpy.types.Timer | None = bpy.context.window_manager.event_timer_add(TICK_SECONDS,
                                                                                        window=window)
        session.track(self)

    def _read_messages(self) -> None:
        with self.process.stdout:
            for line in iter(self.process.stdout.readline, ""):
                if line.startswith("{"):  # Blender's own lines are not JSON
                    try:
                        self.messages.append(json.loads(line))
                    except json.JSONDecodeError:
                        pass

    def last(self, kind: str) -> dict | str | None:
        return next((message[kind] for message in reversed(self.messages) if kind in message), None)

    def show_progress(self) -> None:
        progress = self.last("progress")
        if progress is not None:
            status_text_set(self.window, f"Cloth Retarget in background: {Progress(**progress).text()} "
                                         "(Esc to stop)")

    def finished(self) -> bool:
        return self.process.poll() is not None

    def stop(self, why: str) -> None:
        """Stop the headless Blender (the command stops cleanly on SIGTERM: nothing written, the
        earlier files as they were) and end the run; its result, if it had just ended, is not played."""
        if not self.stopped_by:
            self.stopped_by = why
            if self.process.poll() is None:
                self.process.terminate()
                self.process.wait()
        self.end()

    def end(self) -> None:
        """Nothing of the run left: untracked, its job's folder, timer and status text gone."""
        session.untrack(self)
        shutil.rmtree(self.folder, ignore_errors=True)
        if self.timer is not None:
            bpy.context.window_manager.event_timer_remove(self.timer)
            self.timer = None
            status_text_set(self.window, None)

    def cancel(self, why: str) -> None:
        self.stop(why)


class CLOTHRETARGET_OT_retarget_background(bpy.types.Operator):
    """Retarget in a headless Blender of its own, the frames shared among the Processes setting's
    processes, while you go on working; the result plays here when it is done"""

    bl_idname = "cloth_retarget.retarget_background"
    bl_label = "Retarget in Background"
    bl_options = {"REGISTER"}
    _run: HeadlessRun | None = None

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
        try:
            self._job = job_from_scene(context.scene)
            check_job(self._job, writes_output=True)
        except RetargetError as error:
            return report_failure(self, error)
        self._report_path = os.path.splitext(self._job.output(self._job.cells[0]))[0] + ".json"
        folder = tempfile.mkdtemp(prefix="cloth_retarget_job_")  # the job as a file, for the run
        job_file = os.path.join(folder, "job.toml")
        write_job_file(spec_of_job(self._job, self._report_path), job_file)
        command = [bpy.app.binary_path, "-b", bpy.data.filepath, "-c", PROG, "--job", job_file,
                   "--progress", "json"]
        self._run = HeadlessRun(command, folder, context.window)
        context.window_manager.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
        run = self._run
        if run.stopped_by:  # by the session (an undo, a redo): it is over already
            written = "nothing was written" if run.process.returncode else "its files are written, not played"
            self.report({"WARNING"}, f"Cancelled by {run.stopped_by}: {written}")
            return {"CANCELLED"}
        if event.type == "ESC":
            run.stop("Esc")
            self.report({"WARNING"}, "Cancelled: nothing was written")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        run.show_progress()
        if not run.finished():
            return {"RUNNING_MODAL"}
        run.end()
        if run.process.returncode != 0:
            error = run.last("error")
            self.report({"ERROR"}, error or f"the headless run failed (exit {run.process.returncode})")
            return {"CANCELLED"}
        for notes in runs.play_results(self._job):
            for note in notes:
                self.report({"WARNING"}, note)
        report = json.loads(open(self._report_path).read())
        worst_frames_store.remember(context.scene, report)
        seconds = report.get("seconds", {}).get("total", 0.0)
        self.report({"INFO"}, f"Retargeted in the background in {seconds:.1f} s; the result plays")
        return {"FINISHED"}

    def cancel(self, context: bpy.types.Context) -> None:
        """Blender's own call when it drops the modal handler: its window closed, Blender quitting, a
        file loaded (the session stopped the run already then)."""
        if self._run is not None:
            self._run.stop("its window closing")


CLASSES = (CLOTHRETARGET_OT_retarget_background,)
