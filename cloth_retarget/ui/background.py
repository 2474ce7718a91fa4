"""Retarget in Background: the command (cli/command.py) run on the saved .blend in a headless Blender of
its own, the frames shared among the Jobs setting's processes, while the artist goes on working.
Its progress, warnings and error arrive as JSON lines (``--progress json``); when it is done, the
result plays here. Esc stops it (the command stops cleanly on SIGTERM: nothing written)."""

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
from .operators import inputs_missing, report_failure


class CLOTHRETARGET_OT_retarget_background(session.Participant, bpy.types.Operator):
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
        try:
            self._job = job_from_scene(context.scene)
            check_job(self._job, writes_output=True)
        except RetargetError as error:
            return report_failure(self, error)
        self._report_path = os.path.splitext(self._job.output(self._job.cells[0]))[0] + ".json"
        self._folder = tempfile.mkdtemp(prefix="cloth_retarget_job_")  # the job as a file, for the run
        job_file = os.path.join(self._folder, "job.toml")
        write_job_file(spec_of_job(self._job, self._report_path), job_file)
        command = [bpy.app.binary_path, "-b", bpy.data.filepath, "-c", PROG, "--job", job_file,
                   "--progress", "json"]
        self._messages: list[dict] = []  # the run's JSON lines: progress, warnings, its error
        self._process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                         stdin=subprocess.DEVNULL)
        threading.Thread(target=self._read_messages, daemon=True).start()
        manager = context.window_manager
        self._timer = manager.event_timer_add(0.25, window=context.window)
        manager.modal_handler_add(self)
        session.track(self)
        return {"RUNNING_MODAL"}

    def _read_messages(self) -> None:
        for line in iter(self._process.stdout.readline, ""):
            if line.startswith("{"):  # Blender's own lines are not JSON
                try:
                    self._messages.append(json.loads(line))
                except json.JSONDecodeError:
                    pass

    def _last(self, kind: str) -> dict | str | None:
        return next((message[kind] for message in reversed(self._messages) if kind in message), None)

    def modal(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
        if event.type == "ESC":
            self._process.terminate()  # the command stops cleanly on SIGTERM: nothing written
            self._process.wait()
            self._stop(context)
            self.report({"WARNING"}, "Cancelled: nothing was written")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        progress = self._last("progress")
        if progress is not None:
            context.workspace.status_text_set(f"Cloth Retarget in background: {Progress(**progress).text()} "
                                              "(Esc to stop)")
        if self._process.poll() is None:
            return {"RUNNING_MODAL"}
        self._stop(context)
        if self._process.returncode != 0:
            error = self._last("error")
            self.report({"ERROR"}, error or f"the headless run failed (exit {self._process.returncode})")
            return {"CANCELLED"}
        for notes in runs.play_results(self._job):
            for note in notes:
                self.report({"WARNING"}, note)
        report = json.loads(open(self._report_path).read())
        worst_frames_store.remember(context.scene, report)
        seconds = report.get("seconds", {}).get("total", 0.0)
        self.report({"INFO"}, f"Retargeted in the background in {seconds:.1f} s; the result plays")
        return {"FINISHED"}

    def _stop(self, context: bpy.types.Context) -> None:
        session.untrack(self)
        shutil.rmtree(self._folder, ignore_errors=True)
        context.window_manager.event_timer_remove(self._timer)
        if context.workspace is not None:
            context.workspace.status_text_set(None)


CLASSES = (CLOTHRETARGET_OT_retarget_background,)
