"""What goes on when the user's file changes under it: Retarget in Background's headless run,
stopped by an undo, a redo, loading a file and the add-on going off, leaving nothing running,
tracked or shown, and every button usable.

bpy as a module runs no other Blender (the button refuses): the headless run is made with a
stand-in child process; each event is what Blender calls then (the session's handlers, a real
file load, the add-on's unregister)."""

import signal
import sys

import bpy
import pytest

from cloth_retarget.blender import session
from cloth_retarget.ui.background import HeadlessRun

import blender_scene

#: A child that would run for a minute, as a long headless run does.
SLEEPER = [sys.executable, "-c", "import time; time.sleep(60)"]
EVENTS = ("undo", "redo", "loading another file", "the add-on going off")


@pytest.fixture
def scene(addon, tmp_path):
    objects = blender_scene.build(simulated=False, cache_dir=str(tmp_path))
    blender_scene.configure(objects, str(tmp_path / "skirt.pc2"))
    yield objects
    for left in session.participants():  # a failed test's: not the next one's
        session.untrack(left)
        if isinstance(left, HeadlessRun):
            left.process.kill()
            left.process.wait()


@pytest.fixture
def status(monkeypatch) -> list:
    """Every status bar text set (None: Blender's own again), in order."""
    shown = []
    original = bpy.types.WorkSpace.status_text_set

    def recorded(workspace, text):
        shown.append(text)
        original(workspace, text)
    monkeypatch.setattr(bpy.types.WorkSpace, "status_text_set", recorded)
    return shown


def happen(event: str, addon, tmp_path) -> None:
    """What Blender does on ``event`` that reaches the session."""
    if event == "undo":
        session.HANDLERS["undo_pre"]()
    elif event == "redo":
        session.HANDLERS["redo_pre"]()
    elif event == "loading another file":
        path = str(tmp_path / "other.blend")
        bpy.ops.wm.save_as_mainfile(filepath=path, copy=True)
        bpy.ops.wm.open_mainfile(filepath=path)
    else:
        addon.unregister()
        addon.register()


@pytest.mark.parametrize("event", EVENTS)
def test_each_event_stops_a_headless_run_and_leaves_nothing(scene, status, addon, tmp_path, event):
    folder = tmp_path / "job"
    folder.mkdir()
    (folder / "job.toml").write_text("")
    run = HeadlessRun(SLEEPER, str(folder), bpy.context.window)
    run.messages.append({"progress": {"stage": "retarget", "done": 80, "total": 400, "unit": "frame",
                                      "subject": "", "detail": ""}})
    run.show_progress()
    assert status == ["Cloth Retarget in background: retarget frame 80/400 (Esc to stop)"]
    assert session.participants() == [run]
    assert not bpy.ops.cloth_retarget.retarget.poll(), "the buttons wait while it runs"

    happen(event, addon, tmp_path)
    assert run.process.returncode == -signal.SIGTERM, f"{event}: its Blender goes on"
    assert run.stopped_by == event
    assert not session.participants(), f"{event}: still tracked"
    assert run.timer is None and status[-1] is None, f"{event}: its timer or status text left"
    assert not folder.exists(), f"{event}: its job's folder left"
    assert bpy.ops.cloth_retarget.retarget.poll(), f"{event}: the buttons still wait"


def test_a_headless_run_that_ended_itself_and_then_is_cancelled_plays_nothing(scene, status, addon, tmp_path):
    run = HeadlessRun([sys.executable, "-c", "pass"], str(tmp_path), bpy.context.window)
    run.process.wait()
    session.HANDLERS["undo_pre"]()
    assert run.stopped_by == "undo", "the modal would play it into the undone scene"
    assert run.process.returncode == 0
    assert not session.participants() and run.timer is None
