"""Retarget to Selected in the real Blender GUI (run.sh's step 4b), with gui_driver.py's tools.
Runs INSIDE the Blender chroot, under xvfb-run:

    gui_selected.py SELECTED.blend OUT_DIR

1. starts Blender on SELECTED.blend (make_scenes.py: Ada the source, picked in the settings; Bo
   and Cy undressed, Di in her own skirt, listed under More Targets) with the agent in
   OUT_DIR/gui_selected, and opens the Cloth Retarget tab (gui_driver.open_tab);
2. a front view of the three; a click on Bo's body, shift+clicks on Cy's armature (drawn in front
   of its body) and on Di's body, each handled by Blender before the next, until the agent sees
   exactly those three selected; screenshot
   OUT_DIR/selected_panel.png (the panel names the characters);
3. a click on Retarget to Selected, found as gui_driver finds every button; waits for the modal
   run to finish (OUT_DIR/selected_progress.png while it runs, best effort);
4. the agent checks every cloth that plays our Mesh Cache: Bo's and Cy's fitted, Di's own skirt,
   each playing its PC2 in OUT_DIR/selected/: its vertices the PC2's at frames 1, 8 and 16, and
   moving; it saves a copy as OUT_DIR/selected_result.blend (run.sh plays each headless with
   check_playback.py); screenshot OUT_DIR/selected_after.png;
5. ctrl+z: the fitted cloths and the Mesh Caches are gone (the run is one undo step).
Writes OUT_DIR/gui_selected_result.json; exit 0 only if all passed.
"""

from __future__ import annotations

import os
import time

import numpy as np

import gui_driver as gd

#: What is clicked to select the characters: Bo's body, Cy's armature, Di's body.
CLICKED = ("Bo", "Cy rig", "Di")
BUTTON = "cloth_retarget.retarget_selected"
OPERATOR = "CLOTH_RETARGET_OT_retarget_selected"
#: The cloths that then play, and whether each was fitted by the click.
PLAYING = {"Ada Skirt on Bo": True, "Ada Skirt on Cy": True, "Di Skirt": False}
FRAMES = 16


def settled() -> dict:
    """The agent's state once Blender has had 1.5 s of its own time after now: every click sent
    so far is handled (a click sent while Blender still handles the one before it may lose its
    shift)."""
    since = gd.state().get("t", 0.0)
    return gd.wait_for("Blender to handle the click", lambda s: s.get("t", 0.0) > since + 1.5, 60)


def select_by_clicks(points: dict[str, list[int]], park: tuple[int, int]) -> int:
    """A click on the first of :data:`CLICKED`, shift+clicks on the others, each handled before
    the next, until the agent sees exactly them selected (from the start again, if a click was
    lost); the tries it took."""
    for attempt in (1, 2, 3):
        for index, name in enumerate(CLICKED):
            x, y = points[name]
            gd.xdo("mousemove", str(x), str(y))
            time.sleep(0.4)
            if index == 0:
                gd.xdo("click", "1")
            else:  # shift held well before and after the click
                gd.xdo("keydown", "shift", "sleep", "0.8", "mousedown", "1", "sleep", "0.2", "mouseup", "1",
                       "sleep", "0.8", "keyup", "shift")
            selected = settled().get("selected")
            gd.log(f"clicked {name} at {x},{y}{' with shift' if index else ''} (try {attempt}): selected {selected}")
            if selected != sorted(CLICKED[:index + 1]):
                break
        else:
            gd.xdo("mousemove", str(park[0]), str(park[1]))
            return attempt
    raise gd.Failure(f"three tries of clicks on {CLICKED} did not select exactly them: {selected}")


def wait_for_the_run(clicked: float) -> dict:
    """Until the modal run has finished: whether it was seen running, and a screenshot of its
    progress in the status bar if one was caught."""
    seen_running = progress_shot = False
    status_bar = gd.grab()[-24:].copy()
    while True:
        gd.check_alive()
        current = gd.state()
        running = OPERATOR in current.get("modal", [])
        seen_running |= running
        if running and not progress_shot:
            image = gd.grab()
            if OPERATOR in gd.state().get("modal", []) and not np.array_equal(image[-24:], status_bar):
                gd.save_png(image, os.path.join(gd.OUT, "selected_progress.png"))
                progress_shot = True
        if not running and current.get("last_operator") == OPERATOR:
            return {"seen_running": seen_running, "progress_shot": progress_shot,
                    "seconds": round(time.monotonic() - clicked, 2)}
        if time.monotonic() > clicked + 180:
            raise gd.Failure(f"Retarget to Selected did not finish within 180 s of the click; last state {current}")
        if not seen_running and time.monotonic() > clicked + 20:
            raise gd.Failure(f"the click started no Retarget to Selected within 20 s; last state {current}")
        time.sleep(0.05)


def check_playing(verify: dict) -> list[str]:
    """What is wrong with the cloths the agent found playing (nothing: [])."""
    cloths = verify["cloths"]
    problems = []
    if set(cloths) != set(PLAYING):
        problems.append(f"the cloths playing our Mesh Cache are {sorted(cloths)}, not {sorted(PLAYING)}")
    for name, fitted in PLAYING.items():
        cloth = cloths.get(name)
        if cloth is None:
            continue
        expected = os.path.join(gd.OUT, "selected", f"{name}.pc2")
        errors = cloth.get("playback_error", {})
        if cloth["pc2"] != expected or not cloth["exists"]:
            problems.append(f"'{name}' plays {cloth['pc2']} (exists: {cloth['exists']}), not {expected}")
        elif cloth["fitted"] != fitted:
            problems.append(f"'{name}' {'was not' if fitted else 'was'} fitted")
        elif cloth["samples"] != FRAMES or not errors or max(errors.values()) > 1e-5:
            problems.append(f"'{name}': {cloth['samples']} samples, playback against its PC2 {errors}")
        elif not cloth["moved"] > 1e-3:
            problems.append(f"'{name}' does not move: {cloth['moved']:.2e} between the first and last frame")
    return problems


def drive() -> None:
    setup, ui, park = gd.open_tab()
    t = time.monotonic()
    framed = gd.ask("frame_characters", names=list(CLICKED))
    gd.wait_stable("the characters framed")
    points = gd.ask("character_points", names=list(CLICKED))["points"]
    region = framed["region"]
    for name, point in points.items():
        if point is None or not (region["left"] < point[0] < ui["left"] and
                                 region["top"] < point[1] < region["top"] + region["height"]):
            raise gd.Failure(f"'{name}' is not in the viewport left of the sidebar: {point}, {region}, {ui}")
    gd.result["points"] = points
    gd.result["selection_tries"] = select_by_clicks(points, park)
    t = gd.mark("select_by_clicks", t)

    located, panel = gd.locate(ui, setup, gd.ask("widgets")["widgets"], "the panel with the characters selected")
    gd.save_png(panel, os.path.join(gd.OUT, "selected_panel.png"))
    button = next((box for widget, box in located if widget.get("name") == BUTTON), None)
    if button is None:
        raise gd.Failure(f"no enabled Retarget to Selected button among {[widget for widget, _ in located]}")
    x, y = gd.centre(button)
    gd.result["click"] = [x, y]
    gd.xdo("mousemove", str(x), str(y))
    time.sleep(0.4)
    gd.xdo("click", "1")
    gd.result["run"] = run = wait_for_the_run(time.monotonic())
    gd.log(f"Retarget to Selected clicked at {x},{y}: done in {run['seconds']} s (seen running: "
           f"{run['seen_running']}, progress shot: {run['progress_shot']})")
    t = gd.mark("click_and_retarget_selected", t)

    verify = gd.ask("verify_selected", timeout=60, save_as=os.path.join(gd.OUT, "selected_result.blend"))
    gd.result["verify"] = verify
    problems = check_playing(verify)
    if problems:
        raise gd.Failure("; ".join(problems))
    gd.xdo("mousemove", str(park[0]), str(park[1]))
    gd.save_png(gd.wait_stable("the characters at frame 8"), os.path.join(gd.OUT, "selected_after.png"))
    t = gd.mark("verify", t)

    gd.xdo("key", "ctrl+z")
    deadline = time.monotonic() + 20
    while (left := {key: gd.ask("leftovers")[key] for key in ("fitted", "playing")}) != {"fitted": [], "playing": []}:
        if time.monotonic() > deadline:
            raise gd.Failure(f"ctrl+z after Retarget to Selected left {left}")
        time.sleep(0.5)
    gd.result["undone"] = left
    gd.log("ctrl+z took the fitted cloths and the Mesh Caches away")
    gd.mark("undo", t)


if __name__ == "__main__":
    gd.main(drive, "gui_selected")
