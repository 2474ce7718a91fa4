"""Retarget to Selected in the real Blender GUI (run.py's scenario "GUI retarget to selected"),
inside the Blender chroot under xvfb-run:

    gui_selected.py gui_selected SELECTED.blend OUT_DIR

1. starts Blender on SELECTED.blend (make_scenes.py: Ada the source, picked in the settings; Bo
   and Cy undressed, Di in her own skirt, listed under More Targets) with the agent in
   OUT_DIR/gui_selected, and opens the Cloth Retarget tab (gui_session.open_tab);
2. a front view of the three; a click on Bo's body, shift+clicks on Cy's armature (drawn in front
   of its body) and on Di's body, each handled by Blender before the next, until the agent sees
   exactly those three selected; screenshot
   OUT_DIR/selected_panel.png (the panel names the characters);
3. a click on Retarget to Selected, found as every button is (gui_widgets); waits for the modal
   run to finish (OUT_DIR/selected_progress.png while it runs, best effort);
4. the agent checks every cloth that plays our Mesh Cache: Bo's and Cy's fitted, Di's own skirt,
   each playing its PC2 in OUT_DIR/selected/: its vertices the PC2's at frames 1, 8 and 16, and
   moving; it saves a copy as OUT_DIR/selected_result.blend (run.py plays each headless with
   check_playback.py); screenshot OUT_DIR/selected_after.png;
5. ctrl+z: the fitted cloths and the Mesh Caches are gone (the run is one undo step).
Writes OUT_DIR/gui_selected_result.json; exit 0 only if all passed.
"""

from __future__ import annotations

import os
import time

import gui_session as gs
from gui_screen import Failure, centre, save_png, wait_stable, xdo
from gui_widgets import button, click_run, locate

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
    since = gs.state().get("t", 0.0)
    return gs.wait_for("Blender to handle the click", lambda s: s.get("t", 0.0) > since + 1.5, 60)


def select_by_clicks(points: dict[str, list[int]], park: tuple[int, int]) -> int:
    """A click on the first of :data:`CLICKED`, shift+clicks on the others, each handled before
    the next, until the agent sees exactly them selected (from the start again, if a click was
    lost); the tries it took."""
    for attempt in (1, 2, 3):
        for index, name in enumerate(CLICKED):
            x, y = points[name]
            xdo("mousemove", str(x), str(y))
            time.sleep(0.4)
            if index == 0:
                xdo("click", "1")
            else:  # shift held well before and after the click
                xdo("keydown", "shift", "sleep", "0.8", "mousedown", "1", "sleep", "0.2", "mouseup", "1",
                       "sleep", "0.8", "keyup", "shift")
            selected = settled().get("selected")
            gs.log(f"clicked {name} at {x},{y}{' with shift' if index else ''} (try {attempt}): "
                   f"selected {selected}")
            if selected != sorted(CLICKED[:index + 1]):
                break
        else:
            xdo("mousemove", str(park[0]), str(park[1]))
            return attempt
    raise Failure(f"three tries of clicks on {CLICKED} did not select exactly them: {selected}")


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
        expected = os.path.join(gs.OUT, "selected", f"{name}.pc2")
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
    setup, ui, park = gs.open_tab()
    t = time.monotonic()
    framed = gs.ask("frame_characters", names=list(CLICKED))
    wait_stable("the characters framed")
    points = gs.ask("character_points", names=list(CLICKED))["points"]
    region = framed["region"]
    for name, point in points.items():
        if point is None or not (region["left"] < point[0] < ui["left"] and
                                 region["top"] < point[1] < region["top"] + region["height"]):
            raise Failure(f"'{name}' is not in the viewport left of the sidebar: {point}, {region}, {ui}")
    gs.result["points"] = points
    gs.result["selection_tries"] = select_by_clicks(points, park)
    t = gs.mark("select_by_clicks", t)

    located, panel = locate(ui, setup, gs.ask("widgets")["widgets"], "the panel with the characters selected")
    save_png(panel, os.path.join(gs.OUT, "selected_panel.png"))
    x, y = centre(button(located, BUTTON))
    gs.result["click"] = [x, y]
    gs.result["run"] = run = click_run(x, y, OPERATOR, "selected_progress.png")
    gs.log(f"Retarget to Selected clicked at {x},{y}: done in {run['seconds']} s (seen running: "
           f"{run['seen_running']}, progress shot: {run['progress_shot']})")
    t = gs.mark("click_and_retarget_selected", t)

    verify = gs.ask("verify_selected", timeout=60, save_as=os.path.join(gs.OUT, "selected_result.blend"))
    gs.result["verify"] = verify
    problems = check_playing(verify)
    if problems:
        raise Failure("; ".join(problems))
    xdo("mousemove", str(park[0]), str(park[1]))
    save_png(wait_stable("the characters at frame 8"), os.path.join(gs.OUT, "selected_after.png"))
    t = gs.mark("verify", t)

    xdo("key", "ctrl+z")
    deadline = time.monotonic() + 20
    nothing = {"fitted": [], "playing": []}
    while (left := {key: gs.ask("leftovers")[key] for key in ("fitted", "playing")}) != nothing:
        if time.monotonic() > deadline:
            raise Failure(f"ctrl+z after Retarget to Selected left {left}")
        time.sleep(0.5)
    gs.result["undone"] = left
    gs.log("ctrl+z took the fitted cloths and the Mesh Caches away")
    gs.mark("undo", t)


if __name__ == "__main__":
    gs.main({"gui_selected": drive})
