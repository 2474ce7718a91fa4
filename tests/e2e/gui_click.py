"""The panel and a real click on Retarget, in the real Blender GUI (run.py's scenario "GUI panel and
click"), inside the Blender chroot under xvfb-run:

    gui_click.py gui GUI.blend OUT_DIR

1. Blender on GUI.blend with the agent, the sidebar's Cloth Retarget tab opened by ctrl+Tab
   (gui_session.open_tab); screenshot OUT_DIR/panel.png;
2. the Retarget button found in it (gui_widgets.locate; OUT_DIR/panel_click.png marks it) and
   clicked; until the modal run has finished and the target cloth has its Mesh Cache modifier
   (OUT_DIR/progress.png while it runs, best effort);
3. the agent checks modifier, PC2, playback and the kernels the run used;
4. the target objects selected, isolated and framed at frame 8: OUT_DIR/after.png;
5. the scene "Outfit" shown, Retarget clicked there: both garments retargeted in one run, each
   target cloth playing its PC2 (OUT_DIR/outfit.png).
Writes OUT_DIR/gui_result.json; exit 0 only if all passed.
"""

from __future__ import annotations

import os
import subprocess
import time

import gui_session as gs
import numpy as np
from gui_screen import Failure, centre, save_png, wait_stable, xdo
from gui_widgets import button, click_run, locate

OPERATOR = "CLOTH_RETARGET_OT_retarget"


def retarget_clicked(located: list[tuple[dict, dict]], progress_png: str | None
                     ) -> tuple[tuple[int, int], dict]:
    """Click Retarget among the located widgets; where, and the run as click_run saw it (done
    once the target cloth plays its Mesh Cache)."""
    x, y = centre(button(located, gs.RETARGET))
    run = click_run(x, y, OPERATOR, progress_png, done=lambda s: s.get("has_modifier"))
    shot = f", {progress_png}: {run['progress_shot']}" if progress_png else ""
    gs.log(f"Retarget clicked at {x},{y}: done in {run['seconds']} s (seen running: "
           f"{run['seen_running']}{shot})")
    return (x, y), run


def verify_problems(verify: dict) -> list[str]:
    """What is wrong with the Retarget's result as the agent found it (nothing: [])."""
    problems = []
    if not verify.get("has_modifier"):
        problems.append(f"no Mesh Cache modifier 'Cloth Retarget' on {verify.get('target')}: "
                        f"{verify.get('modifiers')}")
    if verify.get("last_operator") != OPERATOR:
        problems.append(f"last operator {verify.get('last_operator')}, not Retarget")
    if not verify.get("cache_exists"):
        problems.append(f"the modifier's PC2 {verify.get('cache_file')} does not exist")
    elif os.path.abspath(verify["cache_file"]) != os.path.abspath(verify["output_path"]):
        problems.append(f"the modifier plays {verify['cache_file']}, the settings say "
                        f"{verify['output_path']}")
    if not str(verify.get("kernels")).startswith("compiled kernels (numba"):
        problems.append(f"the GUI's retarget did not run the bundled numba's kernels: "
                        f"{verify.get('kernels')}")
    if not verify.get("modifier_last", False):
        problems.append("the modifier is not last in the stack")
    errors = verify.get("playback_error", {})
    if not errors or max(errors.values()) > 1e-5:
        problems.append(f"playback differs from the PC2: {errors}")
    return problems


def panel_and_click() -> None:
    setup, ui, park = gs.open_tab()
    t = time.monotonic()
    located, panel = locate(ui, setup, setup["widgets"], "Cloth Retarget tab")
    save_png(panel, os.path.join(gs.OUT, "panel.png"))
    gs.result["buttons"] = [box for _, box in located]
    box = button(located, gs.RETARGET)
    x, y = centre(box)
    frame = f"rectangle {box['left'] - 2},{box['top'] - 2} {box['right'] + 2},{box['bottom'] + 2}"
    subprocess.run(["convert", os.path.join(gs.OUT, "panel.png"), "-fill", "none", "-stroke", "red",
                    "-draw", frame, "-draw", f"circle {x},{y} {x + 3},{y}",
                    os.path.join(gs.OUT, "panel_click.png")], check=True)
    t = gs.mark("show_panel", t)
    gs.log(f"panel.png; widgets {[(w['name'], b['top'], b['left']) for w, b in located]}: Retarget at "
           f"{x},{y}")

    gs.result["click"], run = retarget_clicked(located, "progress.png")
    gs.result["seen_running"], gs.result["progress_shot"] = run["seen_running"], run["progress_shot"]
    gs.timings["retarget_click_to_done"] = run["seconds"]
    t = gs.mark("click_and_retarget", t)

    verify = gs.ask("verify")
    gs.result["verify"] = verify
    problems = verify_problems(verify)
    if problems:
        raise Failure("; ".join(problems))
    t = gs.mark("verify", t)

    gs.result["targets"] = targets = gs.ask("targets")
    xdo("mousemove", str(park[0]), str(park[1]))
    time.sleep(0.5)  # local view's smooth-view animation
    after = wait_stable("target objects framed")
    save_png(after, os.path.join(gs.OUT, "after.png"))
    if np.array_equal(after, panel):
        raise Failure("after.png is identical to panel.png")
    t = gs.mark("after", t)
    gs.log(f"after.png: {targets}")

    outfit(setup, ui, park)
    gs.mark("outfit", t)


def outfit(setup: dict, ui: dict, park: tuple[int, int]) -> None:
    """The scene "Outfit" shown, a real click on Retarget there: both garments retargeted in one
    run, each target cloth playing its own PC2 (screenshot OUT_DIR/outfit.png)."""
    shown = gs.ask("outfit_scene")
    xdo("mousemove", str(park[0]), str(park[1]))
    wait_stable("the outfit's scene shown")
    located, _ = locate(ui, setup, shown["widgets"], "the outfit's panel")
    (x, y), run = retarget_clicked(located, None)
    gs.timings["outfit_click_to_done"] = run["seconds"]
    verify = gs.ask("outfit_verify")
    gs.result["outfit"] = verify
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
    gs.shot("outfit.png", park)
    gs.log(f"outfit retargeted by a click at {x},{y} in {run['seconds']} s: {verify}")


if __name__ == "__main__":
    gs.main({"gui": panel_and_click})
