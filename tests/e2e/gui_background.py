"""Retarget in Background's life in the real Blender GUI (run.py's scenario "GUI background run
lifecycle"), inside the Blender chroot under xvfb-run:

    gui_background.py gui_background BACKGROUND.blend OUT_DIR

BACKGROUND.blend (make_scenes.py) holds a long run (20000 frames, slow strain passes, two processes)
writing into OUT_DIR/background/out/, and OTHER.blend (OUT_DIR/other.blend) the same scene under
another name. First the probe's control: a timer nothing owns is seen (agent_background.py).
Then three times, Retarget in Background clicked in the Cloth Retarget tab and, once its
headless Blender retargets frames, the run's file goes:

1. File > Open OTHER.blend with Load UI off (the window, its workspace and timers are kept);
2. File > Open OTHER.blend as by default (BACKGROUND.blend opened with its UI again first);
3. File > Quit (BACKGROUND.blend opened again first).

After 1 and 2: no ``-c cloth_retarget`` process of the run is left (its Blender and its
workers), its job folder is gone, nothing was written, the session tracks nothing, the status
text is cleared and no timer of it is left (the probe counts none in 2 s), OTHER.blend is the
file, unchanged on disk, not dirty, with no Mesh Cache added, and Retarget and Retarget in
Background can run. After 3: Blender has quit, and no process of the run is left, nothing written.
Screenshots OUT_DIR/background_running.png, background_opened.png. Writes
OUT_DIR/gui_background_result.json; exit 0 only if all passed.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import time

import gui_session as gs
from gui_screen import Failure, centre, xdo
from gui_widgets import button, locate

sys.path.insert(0, os.path.join(gs.HERE, ".."))
import processes  # noqa: E402  (tests/processes.py)

BUTTON = "cloth_retarget.retarget_background"
OPERATOR = "CLOTH_RETARGET_OT_retarget_background"
#: Frames the headless run has retargeted before its file goes (of 20000).
FRAMES_FIRST = 5


def paths() -> tuple[str, str, str]:
    """BACKGROUND.blend, OTHER.blend and the run's output folder."""
    return (os.path.abspath(sys.argv[2]), os.path.join(gs.OUT, "other.blend"),
            os.path.join(gs.OUT, "background", "out"))


def commands_of(blend: str) -> list[int]:
    """The ``-c cloth_retarget`` processes on ``blend`` (a headless run and its workers; a
    finished one's zombie has no arguments left)."""
    found = []
    for pid in processes.running():
        args = processes.arguments(pid)
        if blend in args and any(a == "-c" and b == "cloth_retarget" for a, b in zip(args, args[1:])):
            found.append(pid)
    return found


def digest(path: str) -> str:
    with open(path, "rb") as file:
        return hashlib.sha256(file.read()).hexdigest()


def start_by_click(setup: dict, ui: dict, park: tuple[int, int], blend: str) -> dict:
    """Click Retarget in Background; until its headless Blender has retargeted FRAMES_FIRST frames:
    the run as the agent sees it, with its processes."""
    located, _ = locate(ui, setup, gs.ask("widgets")["widgets"], "the panel before Retarget in Background")
    x, y = centre(button(located, BUTTON))
    xdo("mousemove", str(x), str(y))
    time.sleep(0.4)
    xdo("click", "1")
    clicked = time.monotonic()
    xdo("mousemove", str(park[0]), str(park[1]))
    while True:
        runs = gs.ask("bg_run")["runs"]
        progress = runs[0]["progress"] if runs else None
        if progress and progress["stage"] == "retarget" and progress["done"] >= FRAMES_FIRST:
            break
        if runs and not runs[0]["alive"]:
            raise Failure(f"the headless run ended before {FRAMES_FIRST} frames: {runs}")
        if time.monotonic() > clicked + (180 if runs else 20):
            raise Failure(f"no headless run retargeting {FRAMES_FIRST} frames "
                          f"{time.monotonic() - clicked:.0f} s after the click at {x},{y}: {runs}, "
                          f"state {gs.state()}")
        time.sleep(0.5)
    current = gs.state()
    if OPERATOR not in current.get("modal", []) or current.get("retarget_enabled") is not False:
        raise Failure(f"while the headless run goes on, its operator runs and Retarget waits: {current}")
    run = {**runs[0], "click": [x, y], "seconds_to_frames": round(time.monotonic() - clicked, 2),
           "processes": commands_of(blend)}
    if run["pid"] not in run["processes"]:
        raise Failure(f"the run's Blender {run['pid']} is not among the -c cloth_retarget processes on "
                      f"{blend}: {run['processes']}")
    gs.log(f"Retarget in Background clicked at {x},{y}: {progress['done']}/{progress['total']} frames after "
           f"{run['seconds_to_frames']} s, processes {run['processes']}, status text "
           f"{gs.ask('bg_run')['status']!r}")
    return run


def left_of(run: dict, blend: str, output: str) -> list[str]:
    """What of ``run`` is left on the machine (nothing: [])."""
    problems = []
    alive = commands_of(blend)  # the run's Blender and workers each name it
    if alive:
        problems.append("-c cloth_retarget processes left: "
                        + ", ".join(f"{pid} {' '.join(processes.arguments(pid))}" for pid in alive))
    if os.path.exists(run["folder"]):
        problems.append(f"its job folder {run['folder']} is left")
    if os.listdir(output):
        problems.append(f"it wrote {sorted(os.listdir(output))} into {output}")
    return problems


def opened_while_running(setup: dict, ui: dict, park: tuple[int, int], load_ui: bool) -> dict:
    """A run clicked, then OTHER.blend opened; what is left (see the module's notes)."""
    blend, other, output = paths()
    run = start_by_click(setup, ui, park, blend)
    gs.shot("background_running.png", park)
    before = digest(other)
    opened = gs.ask("bg_open", timeout=90, path=other, load_ui=load_ui)
    problems = left_of(run, blend, output)  # at once: the load waited for the run's end
    gs.ask("bg_probe_start")
    time.sleep(2.0)
    after = gs.ask("bg_after")
    problems += [problem for problem in left_of(run, blend, output) if problem not in problems]
    if after["participants"]:
        problems.append(f"the session still tracks {after['participants']}")
    if after["status"] is not None:
        problems.append(f"the status text is left: {after['status']!r}")
    if after["timer_events"]:
        problems.append(f"{after['timer_events']} TIMER events in 2 s from a timer no operator owns")
    if OPERATOR in after["modal"]:
        problems.append(f"{OPERATOR} still runs: {after['modal']}")
    if after["file"] != other or after["dirty"] or after["mesh_caches"] or digest(other) != before:
        problems.append(f"{other} is not as it was: file {after['file']}, dirty {after['dirty']}, Mesh "
                        f"Caches {after['mesh_caches']}, changed on disk {digest(other) != before}")
    if not (after["retarget_poll"] and after["background_poll"]):
        problems.append(f"Retarget can run: {after['retarget_poll']}, Retarget in Background: "
                        f"{after['background_poll']}")
    if problems:
        raise Failure(f"File > Open (Load UI {'on' if load_ui else 'off'}) during a background run: "
                      + "; ".join(problems))
    gs.shot("background_opened.png", park)
    gs.log(f"File > Open (Load UI {'on' if load_ui else 'off'}) in {opened['seconds']} s during the run: "
           f"nothing left ({after})")
    return {"run": run, "opened": opened, "after": after}


def quit_while_running(setup: dict, ui: dict, park: tuple[int, int]) -> dict:
    """A run clicked, then File > Quit: Blender quits, and nothing of the run is left."""
    blend, _, output = paths()
    run = start_by_click(setup, ui, park, blend)
    gs.tell("bg_quit")
    started = time.monotonic()
    try:
        code = gs.BLENDER.wait(60)
    except subprocess.TimeoutExpired:
        raise Failure("Blender did not quit within 60 s of File > Quit during a background run") from None
    problems = left_of(run, blend, output)
    if problems:
        raise Failure("File > Quit during a background run: " + "; ".join(problems))
    gs.log(f"File > Quit during the run: Blender quit (exit {code}) in {time.monotonic() - started:.1f} s, "
           "nothing left")
    return {"run": run, "exit": code}


def reopened(blend: str) -> tuple[dict, dict, tuple[int, int]]:
    """BACKGROUND.blend opened with its UI, the Cloth Retarget tab shown again."""
    gs.ask("bg_open", timeout=60, path=blend, load_ui=True)
    return gs.show_tab()


def lifecycle() -> None:
    blend, _, output = paths()
    setup, ui, park = gs.open_tab()
    t = time.monotonic()
    watched = gs.ask("bg_watch")
    if watched["dirty"]:
        raise Failure(f"{blend} is dirty once opened: Retarget in Background would refuse ({watched})")
    gs.ask("bg_control_start")
    time.sleep(1.5)
    control = gs.ask("bg_control_end")["events"]
    if control < 3:
        raise Failure(f"the probe saw {control} TIMER events in 1.5 s of a 0.1 s timer nothing owns")
    gs.result["control_timer_events"] = control
    if os.listdir(output):
        raise Failure(f"{output} is not empty before the runs: {os.listdir(output)}")
    t = gs.mark("control", t)
    gs.result["load_ui_off"] = opened_while_running(setup, ui, park, load_ui=False)
    t = gs.mark("open_load_ui_off", t)
    gs.result["load_ui_on"] = opened_while_running(*reopened(blend), load_ui=True)
    t = gs.mark("open_load_ui_on", t)
    gs.result["quit"] = quit_while_running(*reopened(blend))
    gs.mark("quit", t)


if __name__ == "__main__":
    gs.main({"gui_background": lifecycle})
