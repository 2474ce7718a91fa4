"""Keys pressed during a long Retarget in the real Blender GUI (run.py's scenarios "GUI save during
run" and "GUI undo during run"), inside the Blender chroot under xvfb-run:

    gui_long_runs.py gui_save GUI.blend OUT_DIR     ctrl+s while it runs saves the user's scene
                                                    (OUT_DIR/mid_run.blend, checked headless by
                                                    run.py: check_saved.py) and the run goes on
    gui_long_runs.py gui_undo GUI.blend OUT_DIR     ctrl+z while it runs cancels it: nothing
                                                    written, nothing left in the session

Each makes the next Retarget long (240 frames, slow strain passes, the source cloth baked), clicks
it and presses the key while it runs; before the save, a Retarget clicked first makes the target
cloth play its Mesh Cache, which a run mutes and a save must not. Writes OUT_DIR/NAME_result.json;
exit 0 only if all passed.
"""

from __future__ import annotations

import os
import time

import gui_session as gs
import numpy as np
from gui_click import retarget_clicked
from gui_screen import Failure, centre, xdo
from gui_widgets import button, locate

OPERATOR = "CLOTH_RETARGET_OT_retarget"
#: The scenes gui.blend holds (make_scenes.py): no run may leave another behind.
GUI_SCENES = ["Outfit", "Scene"]


def start_long_run(output: str, save_as: str = "", retarget_first: bool = False) -> tuple[int, int]:
    """The Cloth Retarget tab opened (a Retarget clicked first, if ``retarget_first``), the next
    Retarget made long, clicked, and running (its button greyed out); where the pointer parks."""
    setup, ui, park = gs.open_tab()
    located, _ = locate(ui, setup, setup["widgets"], "Cloth Retarget tab")
    if retarget_first:
        gs.result["retarget"] = retarget_clicked(located, None)[1]
        xdo("mousemove", str(park[0]), str(park[1]))  # a hovered button has other colours
        located, _ = locate(ui, setup, gs.ask("widgets")["widgets"], "the panel after Retarget")
    x, y = centre(button(located, gs.RETARGET))
    gs.result["long_run"] = gs.ask("long_run", timeout=60, output=output, save_as=save_as)
    xdo("mousemove", str(x), str(y))
    time.sleep(0.3)
    xdo("click", "1")
    gs.wait_for("the long retarget to run", lambda s: OPERATOR in s.get("modal", []), 20)
    gs.wait_for("the Retarget button to be greyed out while it runs",
                lambda s: s.get("retarget_enabled") is False, 5)
    gs.log(f"the long Retarget clicked at {x},{y} runs")
    return park


def save_during_run() -> None:
    """Ctrl+S while a retarget runs saves the user's scene and the run goes on to its end."""
    saved = os.path.join(gs.OUT, "mid_run.blend")
    park = start_long_run(os.path.join(gs.OUT, "long.pc2"), save_as=saved, retarget_first=True)
    t = time.monotonic()
    before = os.stat(saved).st_mtime_ns
    xdo("mousemove", str(park[0]), str(park[1]), "key", "ctrl+s")
    deadline = time.monotonic() + 30
    while os.stat(saved).st_mtime_ns == before:
        if time.monotonic() > deadline:
            raise Failure("ctrl+s during the run did not save mid_run.blend within 30 s")
        time.sleep(0.1)
    if OPERATOR not in gs.state().get("modal", []):
        raise Failure("the run stopped when the user saved; it should go on")
    gs.log("ctrl+s during the run saved mid_run.blend; the run goes on")
    gs.wait_for("the long retarget to finish", lambda s: OPERATOR not in s.get("modal", []), 300)
    t = gs.mark("saved_and_finished", t)
    after_save = gs.ask("inspect")
    samples = np.frombuffer(open(os.path.join(gs.OUT, "long.pc2"), "rb").read()[28:32], "<i4")[0]
    if samples != 240 or after_save["scenes"] != GUI_SCENES or not after_save["collision"]:
        raise Failure(f"after the run that was saved in the middle: {samples} samples, {after_save}")
    gs.result["save_during_run"] = {"samples": int(samples), **after_save}


def undo_during_run() -> None:
    """Ctrl+Z while a retarget runs cancels it cleanly."""
    park = start_long_run(os.path.join(gs.OUT, "undone.pc2"))
    t = time.monotonic()
    xdo("mousemove", str(park[0]), str(park[1]), "key", "ctrl+z")
    gs.wait_for("ctrl+z to cancel the run", lambda s: OPERATOR not in s.get("modal", []), 20)
    gs.mark("undone", t)
    undone = gs.ask("inspect")
    leftovers = [name for name in os.listdir(gs.OUT) if name.startswith(".") or name == "undone.pc2"]
    if undone["scenes"] != GUI_SCENES or leftovers or not undone["collision"] or undone["caches"]:
        raise Failure(f"ctrl+z during a run left {leftovers} on disk and {undone} in the session")
    gs.result["undo_during_run"] = undone
    gs.log("ctrl+z during the run cancelled it: nothing written, nothing left in the session")


if __name__ == "__main__":
    gs.main({"gui_save": save_during_run, "gui_undo": undo_during_run})
