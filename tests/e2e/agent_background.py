"""The agent's requests about Retarget in Background's life in the real Blender GUI: its headless
run while it goes on, another file opened (File > Open), Blender quit, and what is left after.

Two observers, installed by ``bg_watch``: every status bar text set is recorded (Python's
WorkSpace.status_text_set, which the add-on calls; Blender has no getter), and a probe, a modal
operator of the agent's own, counts the TIMER events the window gets that no running operator
owns: a timer left behind by one that is gone (Blender hands a timer's events to its owner while
it runs). ``bg_control`` shows the probe sees such a timer in this Blender."""

from __future__ import annotations

import time

import bpy
from agent_scene import addon_module, mesh_cache, window

_status: list[str | None] = []  #: the status bar texts set since bg_watch, in order
_probe = {"events": 0}
_control: list[bpy.types.Timer] = []


class E2E_OT_timer_probe(bpy.types.Operator):
    """Counts the TIMER events no running operator owns (see the module's notes)"""

    bl_idname = "e2e.timer_probe"
    bl_label = "Timer probe"

    def invoke(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
        context.window_manager.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
        if event.type == "TIMER":
            _probe["events"] += 1
        return {"PASS_THROUGH"}


def probe_start() -> None:
    """A probe counting from now (a file loaded took the one before it away)."""
    _probe["events"] = 0
    with bpy.context.temp_override(window=window()):
        bpy.ops.e2e.timer_probe("INVOKE_DEFAULT")


def op_bg_watch() -> dict:
    """Record the status bar's texts from now on; the probe's operator registered."""
    original = bpy.types.WorkSpace.status_text_set
    if not hasattr(original, "recorded"):
        def recorded(workspace, text):
            _status.append(text if text is None or isinstance(text, str) else "(a draw function)")
            original(workspace, text)
        recorded.recorded = True
        bpy.types.WorkSpace.status_text_set = recorded
        bpy.utils.register_class(E2E_OT_timer_probe)
    return {"file": bpy.data.filepath, "dirty": bpy.data.is_dirty}


def op_bg_control_start() -> dict:
    """A timer of the agent's own that nothing owns, and the probe counting."""
    _control.append(bpy.context.window_manager.event_timer_add(0.1, window=window()))
    probe_start()
    return {}


def op_bg_control_end() -> dict:
    """The control timer's events the probe counted; the timer removed."""
    bpy.context.window_manager.event_timer_remove(_control.pop())
    return {"events": _probe["events"]}


def headless_runs() -> list:
    return [p for p in addon_module("blender.session").participants()
            if isinstance(p, addon_module("ui.background").HeadlessRun)]


def op_bg_run() -> dict:
    """The headless runs going on: each one's process, job folder and last progress; the status text."""
    runs = [{"pid": run.process.pid, "alive": run.process.poll() is None, "folder": run.folder,
             "progress": run.last("progress"), "stopped_by": run.stopped_by} for run in headless_runs()]
    return {"runs": runs, "status": _status[-1] if _status else None}


def op_bg_open(path: str, load_ui: bool) -> dict:
    """File > Open ``path`` (with its UI or not), from the window as the menu does."""
    started = time.monotonic()
    with bpy.context.temp_override(window=window()):
        bpy.ops.wm.open_mainfile(filepath=path, load_ui=load_ui)
    return {"seconds": round(time.monotonic() - started, 2), "file": bpy.data.filepath}


def op_bg_probe_start() -> dict:
    probe_start()
    return {}


def op_bg_after() -> dict:
    """What is left now: the add-on's participants, the last status text, the TIMER events no
    operator owns since the probe started, the modal operators, the file and what plays in it,
    and whether Retarget and Retarget in Background can run."""
    shown = window()
    return {
        "participants": [type(p).__name__ for p in addon_module("blender.session").participants()],
        "status": _status[-1] if _status else None,
        "statuses": len(_status),
        "timer_events": _probe["events"],
        "modal": [op.bl_idname for op in shown.modal_operators],
        "file": bpy.data.filepath, "dirty": bpy.data.is_dirty,
        "mesh_caches": sorted(obj.name for obj in bpy.data.objects if mesh_cache(obj) is not None),
        "retarget_poll": bpy.ops.cloth_retarget.retarget.poll(),
        "background_poll": bpy.ops.cloth_retarget.retarget_background.poll(),
    }


def op_bg_quit() -> dict:
    """Quit Blender, as File > Quit does (a file unchanged since it was opened: no question)."""
    with bpy.context.temp_override(window=window()):
        bpy.ops.wm.quit_blender()
    return {}


OPS = {"bg_watch": op_bg_watch, "bg_control_start": op_bg_control_start, "bg_control_end": op_bg_control_end,
       "bg_run": op_bg_run, "bg_open": op_bg_open, "bg_probe_start": op_bg_probe_start,
       "bg_after": op_bg_after, "bg_quit": op_bg_quit}
