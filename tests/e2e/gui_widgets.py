"""The Cloth Retarget tab's widgets found on screen and clicked (inside the Blender chroot): the
agent tells which widgets the open panels draw, in reading order (it runs their draw() on a
recording layout); the boxes of the theme's button colours in a screenshot are those widgets."""

from __future__ import annotations

import os
import time
from typing import Callable

import gui_session as gs
import numpy as np
from gui_screen import Failure, centre, find_widgets, grab, save_png, wait_stable, xdo


def locate(ui: dict, setup: dict, widgets: list[dict], what: str
           ) -> tuple[list[tuple[dict, dict]], np.ndarray]:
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
    save_png(image, os.path.join(gs.OUT, "widgets_not_found.png"))
    raise Failure(f"found {len(boxes)} boxes of the button colours in the sidebar {ui}, but the panels "
                  f"draw {len(widgets)} widgets {widgets}: {boxes} (the screen: widgets_not_found.png)")


def button(located: list[tuple[dict, dict]], name: str) -> dict:
    """The box of the enabled button of operator ``name`` among the located widgets."""
    found = next((box for widget, box in located if widget.get("name") == name), None)
    if found is None:
        raise Failure(f"no enabled {name} button among {[widget for widget, _ in located]}")
    return found


def click_widget(setup: dict, ui: dict, park: tuple[int, int], match: Callable[[dict], bool],
                 done: Callable[[dict], bool], what: str, tries: int = 3) -> dict:
    """Find the widget ``match`` accepts in a fresh screenshot and click it, until ``done`` (a
    state predicate) holds: on a busy machine Blender may let a click pass unseen, so after a
    few seconds with no effect it is clicked again. The widget's record, with its box."""
    for attempt in range(1, tries + 1):
        xdo("mousemove", str(park[0]), str(park[1]))
        located, _ = locate(ui, setup, gs.ask("widgets")["widgets"], "the panels before a click")
        found = [(widget, box) for widget, box in located if match(widget)]
        if not found:
            raise Failure(f"no widget to click for {what} among {[widget for widget, _ in located]}")
        widget, box = found[0]
        if click_at(*centre(box), park, done, what, f"{widget}, try {attempt}", attempt == tries):
            return {**widget, "box": box}
    raise AssertionError("unreachable")


def click_at(x: int, y: int, park: tuple[int, int], done: Callable[[dict], bool], what: str, label: str,
             last: bool = True) -> bool:
    """Hover (x, y), click, park the pointer; whether ``done`` holds within 8 s (else, if
    ``last``, a Failure)."""
    xdo("mousemove", str(x), str(y))
    time.sleep(0.5)  # hovered first, as a user's pointer is
    xdo("click", "1")
    time.sleep(0.6)  # Blender takes the click in its own time (a preview frame, a redraw)
    xdo("mousemove", str(park[0]), str(park[1]))  # no tooltip over the panels
    gs.log(f"clicked {label} at {x},{y} ({what})")
    try:
        gs.wait_for(what, done, 8)
        return True
    except Failure:
        if last:
            raise
        return False


def type_into(setup: dict, ui: dict, park: tuple[int, int], name: str, text: str,
              done: Callable[[dict], bool], what: str) -> None:
    """Click the number field of setting ``name``, type ``text`` over its value, press Return."""
    located, _ = locate(ui, setup, gs.ask("widgets")["widgets"], "the panels before typing")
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
    gs.log(f"typed {text!r} into {name} at {x},{y}")
    gs.wait_for(what, done, 10)


def click_run(x: int, y: int, operator: str, progress_png: str | None,
              done: Callable[[dict], bool] = lambda s: True, timeout: float = 180) -> dict:
    """Hover (x, y) and click the button that starts the modal run ``operator`` (its class name,
    CLOTH_RETARGET_OT_...); until it has finished (and ``done`` holds): whether it was seen
    running, and whether OUT_DIR/``progress_png``, the screen with its progress in the status
    bar, was caught (best effort; None: not looked for)."""
    xdo("mousemove", str(x), str(y))
    time.sleep(0.4)  # hover highlight, as a user would
    status_bar = grab()[-24:].copy()  # the status bar before: progress shows there
    xdo("click", "1")
    clicked = time.monotonic()
    seen_running, progress_shot = False, progress_png is None
    while True:
        gs.check_alive()
        current = gs.state()
        running = operator in current.get("modal", [])
        seen_running |= running
        if running and not progress_shot:
            image = grab()
            if operator in gs.state().get("modal", []) and not np.array_equal(image[-24:], status_bar):
                save_png(image, os.path.join(gs.OUT, progress_png))
                progress_shot = True
                gs.log(f"{progress_png}: the status bar changed while {operator} ran "
                       f"({time.monotonic() - clicked:.2f} s after the click)")
        if not running and current.get("last_operator") == operator and done(current):
            return {"seen_running": seen_running, "progress_shot": progress_shot and progress_png is not None,
                    "seconds": round(time.monotonic() - clicked, 2)}
        if time.monotonic() > clicked + timeout:
            raise Failure(f"{operator} did not finish within {timeout:.0f} s of the click; last state "
                          f"{current}")
        if not seen_running and time.monotonic() > clicked + 20:
            raise Failure(f"the click at {x},{y} started no {operator} within 20 s; last state {current}")
        time.sleep(0.05)
