"""The live preview in the real Blender GUI (run.py's scenario "GUI preview"), inside the Blender
chroot under xvfb-run:

    gui_preview.py gui_preview GUI.blend OUT_DIR

Retarget clicked first (the Worst Frames panel lists its frames); then the target side shown
alone, Live Preview clicked on, three frames clicked in the timeline (screenshots
OUT_DIR/preview_frame{3,7,11}.png: the cloth moved, the distance measure's colours on it, counted
in pixels of its box on screen; the scale typed in moves their hues, preview_scale.png), Stretch
and Push clicked (their colours replace the distance's: preview_stretch.png, preview_push.png), a
worst frame's button clicked (the frame and the preview go there: preview_worst_frame.png), off by
a click and by ctrl+z with it on (the session as before); OUT_DIR/preview_readme.png is the
README's picture. Writes OUT_DIR/gui_preview_result.json; exit 0 only if all passed.
"""

from __future__ import annotations

import os
import subprocess
import time

import gui_session as gs
import numpy as np
from gui_click import retarget_clicked
from gui_screen import Failure, save_png, xdo
from gui_widgets import click_at, click_widget, locate, type_into

PREVIEW = "cloth_retarget.preview"
JUMP = "cloth_retarget.jump_to_frame"
FRAMES = (3, 7, 11)


def hsv(pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hue (degrees), saturation and value (0..1) of RGB pixels (..., 3) uint8."""
    rgb = pixels.astype(float) / 255.0
    value, low = rgb.max(axis=-1), rgb.min(axis=-1)
    span = value - low
    saturation = np.where(value > 0, span / np.maximum(value, 1e-9), 0.0)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    safe = np.maximum(span, 1e-9)
    hue = np.where(value == r, (g - b) / safe % 6,
                   np.where(value == g, (b - r) / safe + 2, (r - g) / safe + 4))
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


def median_hue(image: np.ndarray, box: list[int]) -> float:
    """The median hue (degrees) of the distance colours' pixels in ``box``."""
    left, top, right, bottom = box
    h, s, v = hsv(image[top:bottom + 1, left:right + 1])
    return float(np.median(h[CLASSES["distance"](h, s, v)]))


def preview_state(current: dict) -> dict:
    return current.get("preview") or {}


def live_preview() -> None:
    setup, ui, park = gs.open_tab()
    t = time.monotonic()
    located, _ = locate(ui, setup, setup["widgets"], "Cloth Retarget tab")
    gs.result["retarget"] = retarget_clicked(located, None)[1]  # its worst frames, for the panel
    t = gs.mark("retarget", t)
    previewed: dict = {"frames": {}}
    gs.result["preview"] = previewed
    gs.ask("preview_view")
    toggle = click_widget(setup, ui, park, lambda w: w.get("name") == PREVIEW,
                          lambda s: preview_state(s).get("frame") is not None, "the preview to be on")
    images, infos = frames_clicked(setup, ui, park, previewed)
    t = gs.mark("frames", t)
    readme_picture(images[FRAMES[1]], infos[FRAMES[1]]["box"], toggle["box"], ui)
    measures_clicked(setup, ui, park, previewed, infos[FRAMES[-1]]["box"])
    worst_frame_clicked(setup, ui, park, previewed)
    t = gs.mark("measures_and_worst_frame", t)
    turned_off(setup, ui, park, previewed)
    gs.mark("off", t)


def frames_clicked(setup: dict, ui: dict, park: tuple[int, int], previewed: dict) -> tuple[dict, dict]:
    """Three frames by clicks in the timeline, each showing the retargeted cloth in the distance
    measure's colours (its scale typed in at the first: the hues move); the screenshots and the
    agent's facts of each, the cloth seen moving between the first and the last."""
    images, infos = {}, {}
    for frame in FRAMES:
        where = gs.ask("timeline", frame=frame)
        for attempt in (1, 2, 3):
            if click_at(where["x"], where["y"], park,
                        lambda s, f=frame: s.get("frame") == f and preview_state(s).get("frame") == f,
                        f"the timeline to go to frame {frame} and the preview to follow",
                        f"the timeline, try {attempt}", attempt == 3):
                break
        images[frame] = gs.shot(f"preview_frame{frame}.png", park)
        infos[frame] = info = gs.ask("preview_info")
        if info["problem"] or not info["target_hidden"]:
            raise Failure(f"frame {frame}: {info}")
        counts = colour_counts(images[frame], info["box"])
        previewed["frames"][frame] = {"box": info["box"], "ms": info["ms"], "counts": counts}
        gs.log(f"frame {frame}: the preview in {info['ms']:.0f} ms, pixel classes in {info['box']}: {counts}")
        area = (info["box"][2] - info["box"][0] + 1) * (info["box"][3] - info["box"][1] + 1)
        if counts["distance"] < max(200, 0.05 * area):
            raise Failure(f"frame {frame}: only {counts['distance']} pixels of the distance colours on the "
                          "cloth")
        if frame == FRAMES[0]:  # a wider scale: the same distances further from blue, towards yellow
            before = median_hue(images[frame], info["box"])
            type_into(setup, ui, park, "preview_distance_scale", "0.06",
                      lambda s: abs(preview_state(s).get("display", [None, 0])[1] - 0.06) < 1e-6,
                      "the distance scale to be 6 cm")
            for _ in range(6):  # the viewport redraws with the new colours in its own time
                after = median_hue(gs.shot("preview_scale.png", park), info["box"])
                if after <= before - 15:
                    break
                time.sleep(1.0)
            previewed["scale_hue"] = [before, after]
            gs.log(f"distance scale 3 -> 6 cm: the median hue on the cloth {before:.0f} -> {after:.0f} "
                   "degrees")
            if after > before - 15:
                raise Failure(f"a distance scale of 6 cm moved the cloth's median hue from {before:.0f} to "
                              f"{after:.0f} degrees only (towards yellow, 60, is expected)")
    first, last = FRAMES[0], FRAMES[-1]
    moved = float(np.linalg.norm(np.subtract(infos[last]["centroid"], infos[first]["centroid"])))
    left, top = min(infos[f]["box"][0] for f in FRAMES), min(infos[f]["box"][1] for f in FRAMES)
    right, bottom = max(infos[f]["box"][2] for f in FRAMES), max(infos[f]["box"][3] for f in FRAMES)
    changed = int(np.count_nonzero(np.abs(images[first][top:bottom + 1, left:right + 1].astype(int)
                                          - images[last][top:bottom + 1, left:right + 1]).max(axis=2) > 40))
    previewed["moved_m"], previewed["pixels_changed"] = moved, changed
    if moved < 1e-3 or changed < 200:
        raise Failure(f"the cloth did not move between frames {first} and {last}: its centroid by "
                      f"{moved:.4f} m, {changed} pixels of its box")
    return images, infos


def measures_clicked(setup: dict, ui: dict, park: tuple[int, int], previewed: dict, box: list[int]) -> None:
    """Stretch and Push by clicks on the measure's buttons, their colours replacing the distance's."""
    distance = previewed["frames"][FRAMES[-1]]["counts"]["distance"]
    for name in ("STRETCH", "PUSH"):
        click_widget(setup, ui, park, lambda w, n=name: w.get("kind") == "enum" and w.get("value") == n,
                     lambda s, n=name: preview_state(s).get("display", [None])[0] == n,
                     f"the colours of {name}")
        counts = colour_counts(gs.shot(f"preview_{name.lower()}.png", park), box)
        previewed[name.lower()] = counts
        gs.log(f"{name}: pixel classes {counts}")
        own = counts[name.lower()]
        if counts["distance"] > 0.1 * distance or own < 200:
            raise Failure(f"after choosing {name}: {counts['distance']} pixels of the distance colours are "
                          f"left (of {distance}), {own} of {name}'s")


def worst_frame_clicked(setup: dict, ui: dict, park: tuple[int, int], previewed: dict) -> None:
    """A worst frame's button jumps there, and the preview follows."""
    worst = [w for w in gs.ask("widgets")["widgets"]
             if w.get("name") == JUMP and w["props"]["frame"] != FRAMES[-1]]
    if not worst:
        raise Failure("the Worst Frames panel lists no frame to go to")
    target = worst[0]["props"]["frame"]
    click_widget(setup, ui, park, lambda w: w.get("name") == JUMP and w["props"]["frame"] == target,
                 lambda s: s.get("frame") == target and preview_state(s).get("frame") == target,
                 f"the worst frame's button to go to frame {target}")
    previewed["worst_frame_clicked"] = target
    gs.shot("preview_worst_frame.png", park)
    gs.log(f"the worst frame's button went to frame {target}; the preview followed")


def turned_off(setup: dict, ui: dict, park: tuple[int, int], previewed: dict) -> None:
    """Off again with a click leaves the session as it was, and so does ctrl+z with it on."""
    click_widget(setup, ui, park, lambda w: w.get("name") == PREVIEW, lambda s: s.get("preview") is None,
                 "the preview to be off")
    inspected = gs.ask("preview_inspect")
    if not inspected["same"]:
        raise Failure(f"turning the preview off left the session changed: {inspected}")
    click_widget(setup, ui, park, lambda w: w.get("name") == PREVIEW,
                 lambda s: preview_state(s).get("frame") is not None, "the preview to be on again")
    xdo("mousemove", str(park[0]), str(park[1]), "key", "ctrl+z")
    gs.wait_for("ctrl+z to turn the preview off", lambda s: s.get("preview") is None, 20)
    time.sleep(0.5)
    undone = gs.ask("preview_inspect")
    if not undone["same"] or "undo" not in undone["problem"]:
        raise Failure(f"ctrl+z with the preview on left the session changed: {undone}")
    previewed["off"] = previewed["undo"] = "the session as before"
    gs.log("Live Preview off by a click, and by ctrl+z: the session as before")


def readme_picture(image: np.ndarray, box: list[int], toggle: dict, ui: dict) -> None:
    """OUT_DIR/preview_readme.png: the previewed cloth beside the Live Preview panel, small."""
    panel = image[toggle["top"] - 30:toggle["top"] + 360, ui["left"]:ui["left"] + ui["width"] - 30]
    left, top, right, bottom = box
    margin, middle = int(0.3 * (right - left)), (top + bottom) // 2
    first = min(max(middle - len(panel) // 2, 0), len(image) - len(panel))
    cloth = image[first:first + len(panel), max(left - margin, 0):right + margin]
    raw = os.path.join(gs.OUT, "preview_readme_full.png")
    save_png(np.ascontiguousarray(np.concatenate([cloth, panel], axis=1)), raw)
    readme = os.path.join(gs.OUT, "preview_readme.png")
    subprocess.run(["convert", raw, "-resize", "75%", "-colors", "128", readme], check=True)
    os.remove(raw)


if __name__ == "__main__":
    gs.main({"gui_preview": live_preview})
