"""Drives the real Blender GUI under Xvfb with real input (xdotool) and screenshots (ImageMagick).

Runs INSIDE the Blender chroot, under xvfb-run (see run.sh), with its python3 and numpy:

    gui_driver.py GUI.blend OUT_DIR

1. starts `blender GUI.blend --python gui_agent.py -- OUT_DIR/gui` (HOME is the isolated one with
   the extension installed), waits for the first full, stable draw;
2. one throwaway click on the status bar (Blender ignores keys until a first click);
3. the agent shows the sidebar and frames the scene; ctrl+Tab over the sidebar's tabs until the
   agent says the active tab is "Cloth Retarget" (Region.active_panel_category is read-only);
4. screenshot OUT_DIR/panel.png, then finds the Retarget button in it: the boxes of the theme's
   button colours in the sidebar (buttons, number fields, enum items: find_widgets) are the
   widgets the open panels draw, in reading order, which the agent tells (it runs the panels'
   draw() on a recording layout);
5. xdotool moves there and clicks; waits until the modal operator has finished and the target
   cloth has its Mesh Cache modifier (the agent reports it);
6. the agent checks modifier, PC2 and playback;
7. the live preview (live_preview): the target side shown alone, Live Preview clicked on, three
   frames clicked in the timeline (screenshots OUT_DIR/preview_frame{3,7,11}.png: the cloth moved,
   the distance measure's colours on it, counted in pixels of its box on screen; the scale typed
   in moves their hues, preview_scale.png), Stretch and Push clicked (their colours replace the
   distance's: preview_stretch.png, preview_push.png), a worst frame's button clicked (the frame
   and the preview go there), off by a click and by ctrl+z with it on (the session as before);
   OUT_DIR/preview_readme.png is the README's picture;
8. ctrl+s and ctrl+z during long runs; selects and isolates the target objects at frame 8;
   screenshot OUT_DIR/after.png;
9. the scene "Outfit" shown, Retarget clicked there: both garments of the outfit retargeted in
   one run, each target cloth playing its PC2 (OUT_DIR/outfit.png).
Writes OUT_DIR/gui_result.json; exit 0 only if all passed.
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
AGENT_DIR = ""  #: the agent's folder, OUT_DIR/<name> (main)
CATEGORY = "Cloth Retarget"
RETARGET = "cloth_retarget.retarget"
#: The scenes gui.blend holds (make_scenes.py): no run may leave another behind.
GUI_SCENES = ["Outfit", "Scene"]
PREVIEW = "cloth_retarget.preview"
JUMP = "cloth_retarget.jump_to_frame"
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


def find_widgets(image: np.ndarray, ui: dict, colors: list[list[int]], unit: float) -> list[dict]:
    """The boxes drawn in the theme's button colours (plain or selected) in the sidebar, in
    reading order: buttons, number fields, the items of an expanded enum. A band is a run of rows
    with at least 1.5 units of those colours, about one unit high; its boxes are the runs of
    columns that have them, split where a column has none over the band (the space between two
    buttons, the outline between two aligned ones), at least 1.5 units wide (icon buttons and
    checkboxes are left out). Text inside a box leaves colour above and below it: no split."""
    left, top, width, height = ui["left"], ui["top"], ui["width"], ui["height"]
    x0, x1 = left + int(0.03 * width), left + int(0.88 * width)  # not the borders and the tab strip
    crop = image[top:top + height, x0:x1].astype(int)
    mask = np.zeros(crop.shape[:2], dtype=bool)
    for color in colors:
        mask |= np.all(np.abs(crop - np.array(color)) <= 3, axis=2)
    rows = mask.sum(axis=1) >= 1.5 * unit
    boxes, y = [], 0
    while y < len(rows):
        if not rows[y]:
            y += 1
            continue
        end = y
        while end + 1 < len(rows) and rows[end + 1]:
            end += 1
        if 0.6 * unit <= end - y + 1 <= 1.6 * unit:
            columns = mask[y:end + 1].any(axis=0)
            x = 0
            while x < len(columns):
                if not columns[x]:
                    x += 1
                    continue
                stop = x
                while stop + 1 < len(columns) and columns[stop + 1]:
                    stop += 1
                if stop - x + 1 >= 1.5 * unit:
                    boxes.append({"top": top + y, "bottom": top + end, "left": x0 + x, "right": x0 + stop})
                x = stop + 1
        y = end + 1
    return boxes


def centre(box: dict) -> tuple[int, int]:
    return (box["left"] + box["right"]) // 2, (box["top"] + box["bottom"]) // 2


def locate(ui: dict, setup: dict, widgets: list[dict], what: str) -> tuple[list[tuple[dict, dict]], np.ndarray]:
    """Each widget the panels draw (the agent's list) with its box in a stable screenshot, and
    the screenshot: as many boxes must be found as widgets are drawn, in the same order
    (greyed-out buttons left out). A few tries: Blender may not have redrawn the panels yet."""
    widgets = [widget for widget in widgets if widget.get("enabled", True)]
    unit = 20 * setup["ui_scale"] * setup["pixel_size"]
    for _ in range(6):
        image = wait_stable(what)
        boxes = find_widgets(image, ui, setup["button_colors"], unit)
        if len(boxes) == len(widgets):
            return list(zip(widgets, boxes)), image
        time.sleep(1.0)
    save_png(image, os.path.join(OUT, "widgets_not_found.png"))
    raise Failure(f"found {len(boxes)} boxes of the button colours in the sidebar {ui}, but the panels "
                  f"draw {len(widgets)} widgets {widgets}: {boxes} (the screen: widgets_not_found.png)")


def main(drive, name: str = "gui") -> None:
    """Start Blender on SCENE with the agent in OUT_DIR/NAME, run ``drive`` against it, and write
    OUT_DIR/NAME.log (Blender's output) and OUT_DIR/NAME_result.json; exit 0 only if it passed."""
    global SCREEN, BLENDER, AGENT_DIR
    AGENT_DIR = os.path.join(OUT, name)
    os.makedirs(AGENT_DIR, exist_ok=True)
    SCREEN = tuple(int(v) for v in run("xdotool", "getdisplaygeometry").split())
    log(f"display {os.environ.get('DISPLAY')} {SCREEN[0]}x{SCREEN[1]}, HOME={os.environ.get('HOME')}")
    gui_log = open(os.path.join(OUT, f"{name}.log"), "w")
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
        with open(os.path.join(OUT, f"{name}_result.json"), "w") as file:
            json.dump(result, file, indent=1)
    sys.exit(0 if result["ok"] else 1)


def mark(name: str, since: float) -> float:
    now = time.monotonic()
    timings[name] = round(now - since, 2)
    return now


def open_tab() -> tuple[dict, dict, tuple[int, int]]:
    """Wait for Blender's first draw, wake it with a click, show the sidebar and make "Cloth
    Retarget" its tab with ctrl+Tab: the agent's setup, the sidebar's box (screen pixels) and a
    place to park the pointer over the viewport, away from every button."""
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
    mark("show_tab", t)
    return setup, ui, park


def drive() -> None:
    setup, ui, park = open_tab()
    t = time.monotonic()
    located, panel = locate(ui, setup, setup["widgets"], "Cloth Retarget tab")
    save_png(panel, os.path.join(OUT, "panel.png"))
    t = mark("show_panel", t)
    log("panel.png")

    result["buttons"] = [box for _, box in located]
    button = next(box for widget, box in located if widget.get("name") == RETARGET)
    x, y = centre(button)
    result["click"] = [x, y]
    subprocess.run(["convert", os.path.join(OUT, "panel.png"), "-fill", "none", "-stroke", "red",
                    "-draw", f"rectangle {button['left'] - 2},{button['top'] - 2} "
                    f"{button['right'] + 2},{button['bottom'] + 2}",
                    "-draw", f"circle {x},{y} {x + 3},{y}", os.path.join(OUT, "panel_click.png")], check=True)
    log(f"widgets {[(w['name'], b['top'], b['left']) for w, b in located]}: Retarget at {x},{y}")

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
    if not str(verify.get("kernels")).startswith("compiled kernels (numba"):
        problems.append(f"the GUI's retarget did not run the bundled numba's kernels: {verify.get('kernels')}")
    if not verify.get("modifier_last", False):
        problems.append("the modifier is not last in the stack")
    errors = verify.get("playback_error", {})
    if not errors or max(errors.values()) > 1e-5:
        problems.append(f"playback differs from the PC2: {errors}")
    if problems:
        raise Failure("; ".join(problems))
    t = mark("verify", t)

    live_preview(setup, ui, park)
    t = mark("live_preview", t)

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
    t = mark("verify_and_after", t)
    log(f"after.png: {targets}")

    outfit(setup, ui, park)
    mark("outfit", t)


def outfit(setup: dict, ui: dict, park: tuple[int, int]) -> None:
    """The scene "Outfit" shown, a real click on Retarget there: both garments retargeted in one
    run, each target cloth playing its own PC2 (screenshot OUT_DIR/outfit.png)."""
    shown = ask("outfit_scene")
    xdo("mousemove", str(park[0]), str(park[1]))
    wait_stable("the outfit's scene shown")
    located, _ = locate(ui, setup, shown["widgets"], "the outfit's panel")
    button = next(box for widget, box in located if widget.get("name") == RETARGET)
    x, y = centre(button)
    xdo("mousemove", str(x), str(y))
    time.sleep(0.4)
    xdo("click", "1")
    clicked = time.monotonic()
    current = wait_for("the outfit's retarget to finish", lambda s: s.get("has_modifier")
                       and "CLOTH_RETARGET_OT_retarget" not in s.get("modal", [])
                       and s.get("last_operator") == "CLOTH_RETARGET_OT_retarget", 180)
    timings["outfit_click_to_done"] = round(time.monotonic() - clicked, 2)
    verify = ask("outfit_verify")
    result["outfit"] = verify
    problems = []
    for name, found in verify["cloths"].items():
        errors = found.get("playback_error", {})
        if not found["modifier"] or found["plays"] != found["expected"]:
            problems.append(f"'{name}' plays {found['plays']}, not {found['expected']}")
        elif not errors or max(errors.values()) > 1e-5 or found["moved"] < 1e-3:
            problems.append(f"'{name}' does not play its PC2: {found}")
    if sorted(verify["cloths"]) != sorted(shown["garments"]) or len(shown["garments"]) != 2:
        problems.append(f"the outfit's cloths {sorted(verify['cloths'])}, expected {shown['garments']}")
    if problems:
        raise Failure("; ".join(problems))
    xdo("mousemove", str(park[0]), str(park[1]))
    save_png(wait_stable("the outfit retargeted"), os.path.join(OUT, "outfit.png"))
    log(f"outfit retargeted by a click at {x},{y} in {timings['outfit_click_to_done']} s: {verify} ({current})")


def hsv(pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hue (degrees), saturation and value (0..1) of RGB pixels (..., 3) uint8."""
    rgb = pixels.astype(float) / 255.0
    value, low = rgb.max(axis=-1), rgb.min(axis=-1)
    span = value - low
    saturation = np.where(value > 0, span / np.maximum(value, 1e-9), 0.0)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    safe = np.maximum(span, 1e-9)
    hue = np.where(value == r, (g - b) / safe % 6, np.where(value == g, (b - r) / safe + 2, (r - g) / safe + 4))
    return 60.0 * hue, saturation, value


#: Pixel classes of the measures' ramps (core/vertex_quality.py) as the Solid viewport lights them.
CLASSES = {
    "distance": lambda h, s, v: (h >= 45) & (h <= 250) & (s >= 0.35) & (v >= 0.15),  # yellow..green..blue
    "inside": lambda h, s, v: ((h <= 15) | (h >= 345)) & (s >= 0.5) & (v >= 0.15),  # red
    "stretch": lambda h, s, v: ((((h >= 15) & (h < 45)) | ((h >= 250) & (h < 290))) & (s >= 0.2))
    | ((s < 0.12) & (v >= 0.6)),  # orange, violet, or white
    "push": lambda h, s, v: (h >= 285) & (h <= 345) & (s >= 0.08) & (v >= 0.3),  # pink to magenta
}


def colour_counts(image: np.ndarray, box: list[int]) -> dict[str, int]:
    """Pixels of each class in ``box`` (left, top, right, bottom) of a screenshot."""
    left, top, right, bottom = box
    h, s, v = hsv(image[top:bottom + 1, left:right + 1])
    return {name: int(np.count_nonzero(test(h, s, v))) for name, test in CLASSES.items()}


def preview_state(current: dict) -> dict:
    return current.get("preview") or {}


def click_widget(setup: dict, ui: dict, park: tuple[int, int], match, done, what: str, tries: int = 3) -> dict:
    """Find the widget ``match`` accepts in a fresh screenshot and click it, until ``done`` (a
    state predicate) holds: on a busy machine Blender may let a click pass unseen, so after a
    few seconds with no effect it is clicked again. The widget's record, with its box."""
    for attempt in range(1, tries + 1):
        xdo("mousemove", str(park[0]), str(park[1]))
        located, _ = locate(ui, setup, ask("widgets")["widgets"], "the panels before a click")
        found = [(widget, box) for widget, box in located if match(widget)]
        if not found:
            raise Failure(f"no widget to click for {what} among {[widget for widget, _ in located]}")
        widget, box = found[0]
        if click_at(*centre(box), park, done, what, f"{widget}, try {attempt}", attempt == tries):
            return {**widget, "box": box}
    raise AssertionError("unreachable")


def click_at(x: int, y: int, park: tuple[int, int], done, what: str, label: str, last: bool = True) -> bool:
    """Hover (x, y), click, park the pointer; whether ``done`` holds within 8 s (else, if
    ``last``, a Failure)."""
    xdo("mousemove", str(x), str(y))
    time.sleep(0.5)  # hovered first, as a user's pointer is
    xdo("click", "1")
    time.sleep(0.6)  # Blender takes the click in its own time (a preview frame, a redraw)
    xdo("mousemove", str(park[0]), str(park[1]))  # no tooltip over the panels
    log(f"clicked {label} at {x},{y} ({what})")
    try:
        wait_for(what, done, 8)
        return True
    except Failure:
        if last:
            raise
        return False


def type_into(setup: dict, ui: dict, park: tuple[int, int], name: str, text: str, done, what: str) -> None:
    """Click the number field of setting ``name``, type ``text`` over its value, press Return."""
    located, _ = locate(ui, setup, ask("widgets")["widgets"], "the panels before typing")
    box = next(box for widget, box in located if widget["kind"] == "number" and widget["name"] == name)
    x, y = centre(box)
    xdo("mousemove", str(x), str(y))
    time.sleep(0.5)
    xdo("click", "1")  # a click (no drag) on a number field edits its text, all of it selected
    time.sleep(0.8)
    xdo("key", "ctrl+a")
    xdo("type", "--delay", "80", text)
    xdo("key", "Return")
    time.sleep(0.3)
    xdo("mousemove", str(park[0]), str(park[1]))
    log(f"typed {text!r} into {name} at {x},{y}")
    wait_for(what, done, 10)


def median_hue(image: np.ndarray, box: list[int]) -> float:
    """The median hue (degrees) of the distance colours' pixels in ``box``."""
    left, top, right, bottom = box
    h, s, v = hsv(image[top:bottom + 1, left:right + 1])
    return float(np.median(h[CLASSES["distance"](h, s, v)]))


def shot(name: str, park: tuple[int, int]) -> np.ndarray:
    xdo("mousemove", str(park[0]), str(park[1]))
    image = wait_stable(name)
    save_png(image, os.path.join(OUT, name))
    return image


def live_preview(setup: dict, ui: dict, park: tuple[int, int]) -> None:
    """Live Preview on with a real click; three frames by clicks in the timeline, each showing the
    retargeted cloth in the distance measure's colours (its scale typed in: the hues move);
    Stretch and Push by clicks on the
    measure's buttons, their colours replacing the distance's; a worst frame's button jumps there;
    off again with a click leaves the session as it was, and so does ctrl+z with it on."""
    previewed: dict = {"frames": {}}
    result["preview"] = previewed
    ask("preview_view")
    toggle = click_widget(setup, ui, park, lambda w: w.get("name") == PREVIEW,
                          lambda s: preview_state(s).get("frame") is not None, "the preview to be on")
    frames, images, infos = (3, 7, 11), {}, {}
    for frame in frames:
        where = ask("timeline", frame=frame)
        for attempt in (1, 2, 3):
            if click_at(where["x"], where["y"], park,
                        lambda s, f=frame: s.get("frame") == f and preview_state(s).get("frame") == f,
                        f"the timeline to go to frame {frame} and the preview to follow", f"the timeline, try {attempt}",
                        attempt == 3):
                break
        images[frame] = shot(f"preview_frame{frame}.png", park)
        infos[frame] = info = ask("preview_info")
        if info["problem"] or not info["target_hidden"]:
            raise Failure(f"frame {frame}: {info}")
        counts = colour_counts(images[frame], info["box"])
        previewed["frames"][frame] = {"box": info["box"], "ms": info["ms"], "counts": counts}
        log(f"frame {frame}: the preview in {info['ms']:.0f} ms, pixel classes in {info['box']}: {counts}")
        area = (info["box"][2] - info["box"][0] + 1) * (info["box"][3] - info["box"][1] + 1)
        if counts["distance"] < max(200, 0.05 * area):
            raise Failure(f"frame {frame}: only {counts['distance']} pixels of the distance colours on the cloth")
        if frame == frames[0]:  # a wider scale: the same distances further from blue, towards yellow
            before = median_hue(images[frame], info["box"])
            type_into(setup, ui, park, "preview_distance_scale", "0.06",
                      lambda s: abs(preview_state(s).get("display", [None, 0])[1] - 0.06) < 1e-6,
                      "the distance scale to be 6 cm")
            rescaled = shot("preview_scale.png", park)
            after = median_hue(rescaled, info["box"])
            previewed["scale_hue"] = [before, after]
            log(f"distance scale 3 -> 6 cm: the median hue on the cloth {before:.0f} -> {after:.0f} degrees")
            if after > before - 15:
                raise Failure(f"a distance scale of 6 cm moved the cloth's median hue from {before:.0f} to "
                              f"{after:.0f} degrees only (towards yellow, 60, is expected)")
    moved = float(np.linalg.norm(np.subtract(infos[frames[-1]]["centroid"], infos[frames[0]]["centroid"])))
    union = [min(infos[f]["box"][0] for f in frames), min(infos[f]["box"][1] for f in frames),
             max(infos[f]["box"][2] for f in frames), max(infos[f]["box"][3] for f in frames)]
    left, top, right, bottom = union
    changed = int(np.count_nonzero(np.abs(images[frames[0]][top:bottom + 1, left:right + 1].astype(int)
                                          - images[frames[-1]][top:bottom + 1, left:right + 1]).max(axis=2) > 40))
    previewed["moved_m"], previewed["pixels_changed"] = moved, changed
    if moved < 1e-3 or changed < 200:
        raise Failure(f"the cloth did not move between frames {frames[0]} and {frames[-1]}: its centroid by "
                      f"{moved:.4f} m, {changed} pixels of its box")
    readme_picture(images[frames[1]], infos[frames[1]]["box"], toggle["box"], ui)

    distance = previewed["frames"][frames[-1]]["counts"]["distance"]
    for name in ("STRETCH", "PUSH"):
        click_widget(setup, ui, park, lambda w, n=name: w.get("kind") == "enum" and w.get("value") == n,
                     lambda s, n=name: preview_state(s).get("display", [None])[0] == n, f"the colours of {name}")
        image = shot(f"preview_{name.lower()}.png", park)
        counts = colour_counts(image, infos[frames[-1]]["box"])
        previewed[name.lower()] = counts
        log(f"{name}: pixel classes {counts}")
        own = counts[name.lower()]
        if counts["distance"] > 0.1 * distance or own < 200:
            raise Failure(f"after choosing {name}: {counts['distance']} pixels of the distance colours are left "
                          f"(of {distance}), {own} of {name}'s")

    worst = [w for w in ask("widgets")["widgets"] if w.get("name") == JUMP and w["props"]["frame"] != frames[-1]]
    if not worst:
        raise Failure("the Worst Frames panel lists no frame to go to")
    target = worst[0]["props"]["frame"]
    click_widget(setup, ui, park, lambda w: w.get("name") == JUMP and w["props"]["frame"] == target,
                 lambda s: s.get("frame") == target and preview_state(s).get("frame") == target,
                 f"the worst frame's button to go to frame {target}")
    previewed["worst_frame_clicked"] = target
    shot("preview_worst_frame.png", park)
    log(f"the worst frame's button went to frame {target}; the preview followed")

    click_widget(setup, ui, park, lambda w: w.get("name") == PREVIEW, lambda s: s.get("preview") is None,
                 "the preview to be off")
    inspected = ask("preview_inspect")
    if not inspected["same"]:
        raise Failure(f"turning the preview off left the session changed: {inspected}")
    click_widget(setup, ui, park, lambda w: w.get("name") == PREVIEW,
                 lambda s: preview_state(s).get("frame") is not None, "the preview to be on again")
    xdo("mousemove", str(park[0]), str(park[1]), "key", "ctrl+z")
    wait_for("ctrl+z to turn the preview off", lambda s: s.get("preview") is None, 20)
    time.sleep(0.5)
    undone = ask("preview_inspect")
    if not undone["same"] or "undo" not in undone["problem"]:
        raise Failure(f"ctrl+z with the preview on left the session changed: {undone}")
    previewed["off"] = previewed["undo"] = "the session as before"
    ask("preview_done")
    log("Live Preview off by a click, and by ctrl+z: the session as before")


def readme_picture(image: np.ndarray, box: list[int], toggle: dict, ui: dict) -> None:
    """OUT_DIR/preview_readme.png: the previewed cloth beside the Live Preview panel, small."""
    panel = image[toggle["top"] - 30:toggle["top"] + 360, ui["left"]:ui["left"] + ui["width"] - 30]
    left, top, right, bottom = box
    margin, middle = int(0.3 * (right - left)), (top + bottom) // 2
    first = min(max(middle - len(panel) // 2, 0), len(image) - len(panel))
    cloth = image[first:first + len(panel), max(left - margin, 0):right + margin]
    raw = os.path.join(OUT, "preview_readme_full.png")
    save_png(np.ascontiguousarray(np.concatenate([cloth, panel], axis=1)), raw)
    subprocess.run(["convert", raw, "-resize", "75%", "-colors", "128", os.path.join(OUT, "preview_readme.png")],
                   check=True)
    os.remove(raw)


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
    if samples != 240 or after_save["scenes"] != GUI_SCENES or not after_save["collision"]:
        raise Failure(f"after the run that was saved in the middle: {samples} samples, {after_save}")
    result["save_during_run"] = {"samples": int(samples), **after_save}

    start_long_run(x, y, os.path.join(OUT, "undone.pc2"))
    xdo("mousemove", str(park[0]), str(park[1]), "key", "ctrl+z")
    wait_for("ctrl+z to cancel the run", lambda s: "CLOTH_RETARGET_OT_retarget" not in s.get("modal", []), 20)
    undone = ask("inspect")
    leftovers = [name for name in os.listdir(OUT) if name.startswith(".") or name == "undone.pc2"]
    if undone["scenes"] != GUI_SCENES or leftovers or not undone["collision"] or undone["caches"]:
        raise Failure(f"ctrl+z during a run left {leftovers} on disk and {undone} in the session")
    result["undo_during_run"] = undone
    log("ctrl+z during the run cancelled it: nothing written, nothing left in the session")


if __name__ == "__main__":
    main(drive)
