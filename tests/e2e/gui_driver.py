"""Drives the real Blender GUI under Xvfb with real input (xdotool) and screenshots (ImageMagick).

Runs INSIDE the Blender chroot, under xvfb-run (see run.sh), with its python3 and numpy:

    gui_driver.py GUI.blend OUT_DIR

1. starts `blender GUI.blend --python gui_agent.py -- OUT_DIR/gui` (HOME is the isolated one with
   the extension installed), waits for the first full, stable draw;
2. one throwaway click on the status bar (Blender ignores keys until a first click);
3. the agent shows the sidebar and frames the scene; ctrl+Tab over the sidebar's tabs until the
   agent says the active tab is "Cloth Retarget" (Region.active_panel_category is read-only);
4. screenshot OUT_DIR/panel.png, then finds the Retarget button in it: the full-width operator
   buttons of the panel are the bands of the theme's button colour that start at the panel's left
   edge; the agent tells their order (it runs the panel's draw() on a recording layout);
5. xdotool moves there and clicks; waits until the modal operator has finished and the target
   cloth has its Mesh Cache modifier (the agent reports it);
6. the agent checks modifier, PC2 and playback; selects and isolates the target objects at frame 8;
   screenshot OUT_DIR/after.png. Writes OUT_DIR/gui_result.json; exit 0 only if all passed.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
SCENE, OUT = os.path.abspath(sys.argv[1]), os.path.abspath(sys.argv[2])
AGENT_DIR = os.path.join(OUT, "gui")
CATEGORY = "Cloth Retarget"
RETARGET = "cloth_retarget.retarget"
T0 = time.monotonic()
timings: dict[str, float] = {}
result: dict = {"ok": False, "timings": timings}


def log(message: str) -> None:
    print(f"gui_driver [{time.monotonic() - T0:6.1f} s] {message}", flush=True)


class Failure(Exception):
    pass


def run(*args: str) -> str:
    return subprocess.run(args, check=True, capture_output=True, text=True).stdout


def xdo(*args: str) -> None:
    subprocess.run(["xdotool", *args], check=True)


def grab() -> np.ndarray:
    raw = subprocess.run(["import", "-window", "root", "-depth", "8", "rgb:-"], check=True,
                         capture_output=True).stdout
    return np.frombuffer(raw, np.uint8).reshape(SCREEN[1], SCREEN[0], 3)


def wait_stable(what: str, timeout: float = 60.0, interval: float = 0.5) -> np.ndarray:
    """Until two grabs `interval` apart are equal and the screen is not one flat colour."""
    deadline = time.monotonic() + timeout
    previous = None
    while time.monotonic() < deadline:
        image = grab()
        digest = hashlib.md5(image.tobytes()).hexdigest()
        if digest == previous and image.std() > 5:
            return image
        previous = digest
        time.sleep(interval)
    raise Failure(f"the screen did not settle within {timeout:.0f} s ({what})")


def save_png(image: np.ndarray, path: str) -> None:
    subprocess.run(["convert", "-size", f"{image.shape[1]}x{image.shape[0]}", "-depth", "8",
                    "rgb:-", path], input=image.tobytes(), check=True)


def state() -> dict:
    try:
        with open(os.path.join(AGENT_DIR, "state.json")) as file:
            return json.load(file)
    except (OSError, ValueError):
        return {}


_seq = 0


def ask(op: str, timeout: float = 30.0, **args) -> dict:
    """Have the agent (inside Blender) run op (with ``args``) and return its answer."""
    global _seq
    _seq += 1
    path = os.path.join(AGENT_DIR, "cmd.json")
    with open(path + ".tmp", "w") as file:
        json.dump({"seq": _seq, "op": op, "args": args}, file)
    os.replace(path + ".tmp", path)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        check_alive()
        try:
            with open(os.path.join(AGENT_DIR, "resp.json")) as file:
                response = json.load(file)
            if response.get("seq") == _seq:
                if not response.get("ok"):
                    raise Failure(f"agent op {op} failed:\n{response.get('error')}")
                return response
        except (OSError, ValueError):
            pass
        time.sleep(0.1)
    raise Failure(f"the agent did not answer '{op}' within {timeout:.0f} s")


def check_alive() -> None:
    if BLENDER.poll() is not None:
        raise Failure(f"Blender exited with code {BLENDER.returncode} (see {OUT}/gui.log)")


def wait_for(what: str, predicate, timeout: float) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        check_alive()
        current = state()
        if predicate(current):
            return current
        time.sleep(0.1)
    raise Failure(f"timed out after {timeout:.0f} s waiting for {what}; last state {state()}")


def find_buttons(image: np.ndarray, ui: dict, color: list[int], unit: float) -> list[dict]:
    """Full-width operator buttons in the sidebar, top to bottom: bands of rows that are mostly
    the theme's button colour in both their left and right parts (whatever the label and icon);
    split properties (number fields) have their label, on the panel background, on the left."""
    left, top, width, height = ui["left"], ui["top"], ui["width"], ui["height"]
    # leave out the region's border columns and the tab strip on its right
    x0, x1 = left + int(0.03 * width), left + int(0.88 * width)
    crop = image[top:top + height, x0:x1].astype(int)
    mask = np.all(np.abs(crop - np.array(color)) <= 3, axis=2)
    part = int(0.4 * mask.shape[1])
    rows = (mask[:, :part].mean(axis=1) >= 0.15) & (mask[:, -part:].mean(axis=1) >= 0.15)
    bands, y = [], 0
    while y < len(rows):
        if not rows[y]:
            y += 1
            continue
        end = y
        while end + 1 < len(rows) and rows[end + 1]:
            end += 1
        if 0.6 * unit <= end - y + 1 <= 1.6 * unit:
            columns = np.nonzero(mask[y:end + 1].sum(axis=0) >= 0.5 * (end - y + 1))[0]
            bands.append({"top": top + y, "bottom": top + end,
                          "left": x0 + int(columns.min()), "right": x0 + int(columns.max())})
        y = end + 1
    return bands


def main() -> None:
    global SCREEN, BLENDER
    os.makedirs(AGENT_DIR, exist_ok=True)
    SCREEN = tuple(int(v) for v in run("xdotool", "getdisplaygeometry").split())
    log(f"display {os.environ.get('DISPLAY')} {SCREEN[0]}x{SCREEN[1]}, HOME={os.environ.get('HOME')}")
    gui_log = open(os.path.join(OUT, "gui.log"), "w")
    BLENDER = subprocess.Popen(
        [os.environ.get("E2E_BLENDER_EXE", "blender"), SCENE,
         "--python", os.path.join(HERE, "gui_agent.py"), "--", AGENT_DIR],
        stdout=gui_log, stderr=subprocess.STDOUT)
    try:
        drive()
        result["ok"] = True
    except Failure as failure:
        result["error"] = str(failure)
        log(f"FAIL: {failure}")
        try:
            save_png(grab(), os.path.join(OUT, "failure.png"))
            log(f"screen at failure: {OUT}/failure.png")
        except Exception:  # noqa: BLE001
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
        with open(os.path.join(OUT, "gui_result.json"), "w") as file:
            json.dump(result, file, indent=1)
    sys.exit(0 if result["ok"] else 1)


def mark(name: str, since: float) -> float:
    now = time.monotonic()
    timings[name] = round(now - since, 2)
    return now


def drive() -> None:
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
    t = mark("start_to_first_draw", t)
    log(f"Blender window {window} at {wx},{wy}; first full draw")

    # Blender ignores key presses until a first click, which it swallows: click the status bar.
    xdo("mousemove", str(wx + SCREEN[0] // 2), str(wy + SCREEN[1] - 8), "click", "1")
    time.sleep(0.3)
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

    # Switch the sidebar to our tab with ctrl+Tab over its tab strip, the agent telling the tab.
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
    panel = wait_stable("Cloth Retarget tab")
    save_png(panel, os.path.join(OUT, "panel.png"))
    t = mark("show_panel", t)
    log("panel.png")

    unit = 20 * setup["ui_scale"] * setup["pixel_size"]
    bands = find_buttons(panel, ui, setup["button_color"], unit)
    result["buttons"] = bands
    operators = setup["operators"]
    if len(bands) != len(operators):
        raise Failure(f"found {len(bands)} full-width buttons of colour {setup['button_color']} in the "
                      f"sidebar {ui}, but the panel draws {len(operators)} operators {operators}: {bands}")
    button = bands[operators.index(RETARGET)]
    x = (button["left"] + button["right"]) // 2
    y = (button["top"] + button["bottom"]) // 2
    result["click"] = [x, y]
    subprocess.run(["convert", os.path.join(OUT, "panel.png"), "-fill", "none", "-stroke", "red",
                    "-draw", f"rectangle {button['left'] - 2},{button['top'] - 2} "
                    f"{button['right'] + 2},{button['bottom'] + 2}",
                    "-draw", f"circle {x},{y} {x + 3},{y}", os.path.join(OUT, "panel_click.png")], check=True)
    log(f"buttons {[(b['top'], b['bottom']) for b in bands]} for {operators}: Retarget at {x},{y}")

    # The real click.
    xdo("mousemove", str(x), str(y))
    time.sleep(0.4)  # hover highlight, as a user would
    status_bar = grab()[-24:].copy()  # the status bar before: progress shows there
    xdo("click", "1")
    clicked = time.monotonic()
    seen_running = progress_shot = False
    deadline = clicked + 180
    while True:
        check_alive()
        current = state()
        running = "CLOTH_RETARGET_OT_retarget" in current.get("modal", [])
        seen_running |= running
        if running and not progress_shot:
            image = grab()
            still = "CLOTH_RETARGET_OT_retarget" in state().get("modal", [])
            if still and not np.array_equal(image[-24:], status_bar):
                save_png(image, os.path.join(OUT, "progress.png"))
                progress_shot = True
                log(f"progress.png: the status bar changed while the retarget ran "
                    f"({time.monotonic() - clicked:.2f} s after the click)")
        if (current.get("has_modifier") and not running
                and current.get("last_operator") == "CLOTH_RETARGET_OT_retarget"):
            break
        if time.monotonic() > deadline:
            raise Failure(f"the retarget did not finish within 180 s of the click; last state {current}")
        if not seen_running and time.monotonic() > clicked + 20:
            raise Failure(f"the click at {x},{y} started no retarget within 20 s; last state {current}")
        time.sleep(0.05)
    done = current
    result["seen_running"], result["progress_shot"] = seen_running, progress_shot
    timings["retarget_click_to_done"] = round(time.monotonic() - clicked, 2)
    t = mark("click_and_retarget", t)
    log(f"retarget done (modal seen running: {seen_running}, progress.png: {progress_shot}): {done}")

    verify = ask("verify")
    result["verify"] = verify
    problems = []
    if not verify.get("has_modifier"):
        problems.append(f"no Mesh Cache modifier 'Cloth Retarget' on {verify.get('target')}: {verify.get('modifiers')}")
    if verify.get("last_operator") != "CLOTH_RETARGET_OT_retarget":
        problems.append(f"last operator {verify.get('last_operator')}, not Retarget")
    if not verify.get("cache_exists"):
        problems.append(f"the modifier's PC2 {verify.get('cache_file')} does not exist")
    elif os.path.abspath(verify["cache_file"]) != os.path.abspath(verify["output_path"]):
        problems.append(f"the modifier plays {verify['cache_file']}, the settings say {verify['output_path']}")
    if not verify.get("modifier_last", False):
        problems.append("the modifier is not last in the stack")
    errors = verify.get("playback_error", {})
    if not errors or max(errors.values()) > 1e-5:
        problems.append(f"playback differs from the PC2: {errors}")
    if problems:
        raise Failure("; ".join(problems))
    t = mark("verify", t)

    save_and_undo_during_a_run(x, y, park)
    t = mark("save_and_undo_during_a_run", t)

    targets = ask("targets")
    result["targets"] = targets
    xdo("mousemove", str(park[0]), str(park[1]))
    time.sleep(0.5)  # local view's smooth-view animation
    after = wait_stable("target objects framed")
    save_png(after, os.path.join(OUT, "after.png"))
    if np.array_equal(after, panel):
        raise Failure("after.png is identical to panel.png")
    mark("verify_and_after", t)
    log(f"after.png: {targets}")


def start_long_run(x: int, y: int, output: str, save_as: str = "") -> None:
    """Make the next Retarget long, click it, and wait until it runs (the button greyed out)."""
    ask("long_run", timeout=60, output=output, save_as=save_as)
    xdo("mousemove", str(x), str(y))
    time.sleep(0.3)
    xdo("click", "1")
    wait_for("the long retarget to run", lambda s: "CLOTH_RETARGET_OT_retarget" in s.get("modal", []), 20)
    wait_for("the Retarget button to be greyed out while it runs", lambda s: s.get("retarget_enabled") is False, 5)


def save_and_undo_during_a_run(x: int, y: int, park: tuple[int, int]) -> None:
    """Ctrl+S while a retarget runs saves the user's scene and the run goes on; Ctrl+Z cancels it
    cleanly. (run.sh checks the saved file in a headless Blender: check_saved.py.)"""
    saved = os.path.join(OUT, "mid_run.blend")
    start_long_run(x, y, os.path.join(OUT, "long.pc2"), save_as=saved)
    before = os.stat(saved).st_mtime_ns
    xdo("mousemove", str(park[0]), str(park[1]), "key", "ctrl+s")
    deadline = time.monotonic() + 30
    while os.stat(saved).st_mtime_ns == before:
        if time.monotonic() > deadline:
            raise Failure("ctrl+s during the run did not save mid_run.blend within 30 s")
        time.sleep(0.1)
    if "CLOTH_RETARGET_OT_retarget" not in state().get("modal", []):
        raise Failure("the run stopped when the user saved; it should go on")
    log("ctrl+s during the run saved mid_run.blend; the run goes on")
    wait_for("the long retarget to finish", lambda s: "CLOTH_RETARGET_OT_retarget" not in s.get("modal", []), 300)
    after_save = ask("inspect")
    samples = np.frombuffer(open(os.path.join(OUT, "long.pc2"), "rb").read()[28:32], "<i4")[0]
    if samples != 240 or after_save["scenes"] != ["Scene"] or not after_save["collision"]:
        raise Failure(f"after the run that was saved in the middle: {samples} samples, {after_save}")
    result["save_during_run"] = {"samples": int(samples), **after_save}

    start_long_run(x, y, os.path.join(OUT, "undone.pc2"))
    xdo("mousemove", str(park[0]), str(park[1]), "key", "ctrl+z")
    wait_for("ctrl+z to cancel the run", lambda s: "CLOTH_RETARGET_OT_retarget" not in s.get("modal", []), 20)
    undone = ask("inspect")
    leftovers = [name for name in os.listdir(OUT) if name.startswith(".") or name == "undone.pc2"]
    if undone["scenes"] != ["Scene"] or leftovers or not undone["collision"] or undone["caches"]:
        raise Failure(f"ctrl+z during a run left {leftovers} on disk and {undone} in the session")
    result["undo_during_run"] = undone
    log("ctrl+z during the run cancelled it: nothing written, nothing left in the session")


if __name__ == "__main__":
    main()
