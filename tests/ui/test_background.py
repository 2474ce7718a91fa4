"""What goes on when the user's file changes under it: Retarget in Background's headless run and
the operators' modal runs, each stopped by an undo, a redo, loading a file and the add-on going
off, leaving nothing running, tracked or shown, and every button usable.

bpy as a module runs no other Blender (the button refuses) and has no event loop (Blender makes
no modal operator here): the headless run is made with a stand-in child process, a modal run is
the operator's state as its invoke leaves it; each event is what Blender calls then (the session's
handlers, a real file load, the add-on's unregister)."""

import signal
import sys

import bpy
import pytest

from cloth_retarget.blender import evaluation, runs, session
from cloth_retarget.blender.settings import job_from_scene
from cloth_retarget.blender.stages import Driver
from cloth_retarget.ui import operators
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


class SteppedRun(session.Participant):
    """A modal run of the operators' (Bind, Bake, Retarget, Fit, Retarget to Selected) as
    ``_Stepped.invoke`` leaves it: its driver stepped, its timer, progress and status text."""

    cancel = operators._Stepped.cancel
    _stop = operators._Stepped._stop
    _interrupted = ""

    def __init__(self, driver: Driver):
        manager = bpy.context.window_manager
        self._driver, self._window = driver, bpy.context.window
        manager.progress_begin(0, 12)
        self._timer = manager.event_timer_add(0.01, window=self._window)
        operators.status_text_set(self._window, "Cloth Retarget: retarget frame 3/12 (Esc to stop)")
        session.track(self)


@pytest.mark.parametrize("event", EVENTS)
def test_each_event_cancels_a_modal_run_and_takes_its_timer_and_status_text(scene, status, addon, tmp_path,
                                                                              event):
    scenes = sorted(s.name for s in bpy.data.scenes)
    driver = Driver(runs.retarget(job_from_scene(bpy.context.scene)))
    while not session.participants():  # until the run's evaluation goes on
        assert driver.step()
    assert evaluation.SCENE_NAME in bpy.data.scenes
    stepped = SteppedRun(driver)

    happen(event, addon, tmp_path)
    assert stepped._interrupted == event and not session.participants()
    assert stepped._timer is None and status[-1] is None, f"{event}: its timer or status text left"
    assert sorted(s.name for s in bpy.data.scenes) == scenes, f"{event}: the evaluation's scene left"
    assert not (tmp_path / "skirt.pc2").exists()
    assert bpy.ops.cloth_retarget.retarget.poll()
