"""One GUI scenario's Blender session (inside the Blender chroot, under xvfb-run): Blender started on
a .blend with the agent (gui_agent.py) in it, the requests the driver asks it, and the sidebar's
Cloth Retarget tab opened as a user opens it. A scenario module calls :func:`main`:

    python3 gui_click.py NAME SCENE.blend OUT_DIR

starts ``blender SCENE.blend --python gui_agent.py -- OUT_DIR/NAME`` (HOME is the isolated one
with the extension installed), runs the scenario NAME, and writes OUT_DIR/NAME.log (Blender's
output) and OUT_DIR/NAME_result.json; exit 0 only if it passed. The agent never presses a button:
the driver does the clicks and keys with xdotool.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from typing import Callable

import numpy as np
from gui_screen import Failure, grab, run, save_png, size, wait_stable, xdo

HERE = os.path.dirname(os.path.abspath(__file__))
CATEGORY = "Cloth Retarget"
RETARGET = "cloth_retarget.retarget"
OUT = ""  #: OUT_DIR
AGENT_DIR = ""  #: the agent's folder, OUT_DIR/NAME
BLENDER: subprocess.Popen | None = None
_origin = (0, 0)  #: the Blender window's top left on the screen
T0 = time.monotonic()
timings: dict[str, float] = {}
result: dict = {"ok": False, "timings": timings}


def log(message: str) -> None:
    print(f"gui [{time.monotonic() - T0:6.1f} s] {message}", flush=True)


def mark(name: str, since: float) -> float:
    now = time.monotonic()
    timings[name] = round(now - since, 2)
    return now


def state() -> dict:
    """What the agent wrote last (it does every tick)."""
    try:
        with open(os.path.join(AGENT_DIR, "state.json")) as file:
            return json.load(file)
    except (OSError, ValueError):
        return {}


_seq = 0


def tell(op: str, **args) -> int:
    """Have the agent run ``op`` (with ``args``); its request's number."""
    global _seq
    _seq += 1
    path = os.path.join(AGENT_DIR, "cmd.json")
    with open(path + ".tmp", "w") as file:
        json.dump({"seq": _seq, "op": op, "args": args}, file)
    os.replace(path + ".tmp", path)
    return _seq


def ask(op: str, timeout: float = 30.0, **args) -> dict:
    """Have the agent run ``op`` (with ``args``) and return its answer."""
    seq = tell(op, **args)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        check_alive()
        try:
            with open(os.path.join(AGENT_DIR, "resp.json")) as file:
                response = json.load(file)
            if response.get("seq") == seq:
                if not response.get("ok"):
                    raise Failure(f"agent op {op} failed:\n{response.get('error')}")
                return response
        except (OSError, ValueError):
            pass
        time.sleep(0.1)
    raise Failure(f"the agent did not answer '{op}' within {timeout:.0f} s")


def check_alive() -> None:
    if BLENDER.poll() is not None:
        raise Failure(f"Blender exited with code {BLENDER.returncode} (see {AGENT_DIR}.log)")


def wait_for(what: str, predicate: Callable[[dict], bool], timeout: float) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        check_alive()
        current = state()
        if predicate(current):
            return current
        time.sleep(0.1)
    raise Failure(f"timed out after {timeout:.0f} s waiting for {what}; last state {state()}")


def shot(name: str, park: tuple[int, int]) -> np.ndarray:
    """The pointer parked, the screen once stable, saved as OUT_DIR/NAME."""
    xdo("mousemove", str(park[0]), str(park[1]))
    image = wait_stable(name)
    save_png(image, os.path.join(OUT, name))
    return image


def main(scenarios: dict[str, Callable[[], None]]) -> None:
    """Start Blender on the scene with the agent and run the scenario argv names (see the notes)."""
    global BLENDER, OUT, AGENT_DIR
    name, scene, OUT = sys.argv[1], os.path.abspath(sys.argv[2]), os.path.abspath(sys.argv[3])
    AGENT_DIR = os.path.join(OUT, name)
    os.makedirs(AGENT_DIR, exist_ok=True)
    for left in ("cmd.json", "resp.json", "state.json"):  # an earlier session's: not this agent's to answer
        if os.path.exists(os.path.join(AGENT_DIR, left)):
            os.remove(os.path.join(AGENT_DIR, left))
    width, height = size()
    log(f"{name}: display {os.environ.get('DISPLAY')} {width}x{height}, HOME={os.environ.get('HOME')}")
    gui_log = open(os.path.join(OUT, f"{name}.log"), "w")
    BLENDER = subprocess.Popen(
        [os.environ.get("E2E_BLENDER_EXE", "blender"), scene,
         "--python", os.path.join(HERE, "gui_agent.py"), "--", AGENT_DIR],
        stdout=gui_log, stderr=subprocess.STDOUT)
    try:
        scenarios[name]()
        result["ok"] = True
    except Failure as failure:
        result["error"] = str(failure)
        log(f"FAIL: {failure}")
        try:
            save_png(grab(), os.path.join(OUT, "failure.png"))
            log(f"screen at failure: {OUT}/failure.png")
        except Exception:  # noqa: BLE001 - the failure is what is reported
            pass
    finally:
        if BLENDER.poll() is None:
            BLENDER.send_signal(signal.SIGTERM)
            try:
                BLENDER.wait(10)
            except subprocess.TimeoutExpired:
                BLENDER.kill()
                BLENDER.wait()
        gui_log.close()
        timings["total"] = round(time.monotonic() - T0, 2)
        with open(os.path.join(OUT, f"{name}_result.json"), "w") as file:
            json.dump(result, file, indent=1)
    sys.exit(0 if result["ok"] else 1)


def open_tab() -> tuple[dict, dict, tuple[int, int]]:
    """Wait for Blender's first draw, wake it with a click, then :func:`show_tab`."""
    global _origin
    t = time.monotonic()
    try:
        window = subprocess.run(["xdotool", "search", "--sync", "--onlyvisible", "--name", "Blender"],
                                check=True, capture_output=True, text=True, timeout=60).stdout.split()[0]
    except subprocess.TimeoutExpired:
        raise Failure("no Blender window within 60 s") from None
    geometry = run("xdotool", "getwindowgeometry", "--shell", window)
    wx, wy = (int(line.split("=")[1]) for line in geometry.splitlines() if line[:2] in ("X=", "Y="))
    wait_for("the agent's first tick", lambda s: "t" in s, 60)
    wait_stable("first draw", timeout=90)
    mark("start_to_first_draw", t)
    log(f"Blender window {window} at {wx},{wy}; first full draw")
    _origin = (wx, wy)
    # Blender ignores key presses until a first click, which it swallows: click the status bar.
    width, height = size()
    xdo("mousemove", str(wx + width // 2), str(wy + height - 8), "click", "1")
    time.sleep(0.3)
    shown = show_tab()
    mark("show_tab", t)
    return shown


def show_tab() -> tuple[dict, dict, tuple[int, int]]:
    """Show the sidebar (the agent frames the scene) and make "Cloth Retarget" its tab with
    ctrl+Tab, the agent telling the tab (Region.active_panel_category is read-only): the agent's
    setup, the sidebar's box (screen pixels) and a place to park the pointer over the viewport,
    away from every button. Again after a file was loaded with its own UI."""
    wx, wy = _origin
    setup = ask("setup")
    result["setup"] = setup
    if RETARGET not in setup["operators"]:
        raise Failure(f"the panel draws no Retarget button: {setup['operators']}")
    wait_stable("sidebar shown")
    geometry = ask("geometry")
    ui = geometry["ui"]
    if ui["width"] < 50:
        raise Failure(f"the sidebar did not open: {geometry}")
    ui = {**ui, "left": ui["left"] + wx, "top": ui["top"] + wy}
    view = geometry["view3d"]
    park = (wx + view["left"] + (ui["left"] - wx - view["left"]) // 2, wy + view["top"] + view["height"] // 2)

    tabs = (ui["left"] + ui["width"] - 8, ui["top"] + 40)
    seen = [state().get("category")]
    for _ in range(16):
        if state().get("category") == CATEGORY:
            break
        before = state().get("category")
        xdo("mousemove", str(tabs[0]), str(tabs[1]), "key", "ctrl+Tab")
        wait_for("ctrl+Tab to switch the sidebar's tab", lambda s, b=before: s.get("category") != b, 10)
        seen.append(state().get("category"))
    else:
        raise Failure(f"ctrl+Tab never made '{CATEGORY}' the sidebar's tab: saw {seen}")
    result["tabs_seen"] = seen
    log(f"sidebar tabs seen with ctrl+Tab: {seen}")
    xdo("mousemove", str(park[0]), str(park[1]))  # not hovering any button
    return setup, ui, park
