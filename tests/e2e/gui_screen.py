"""The X display the GUI scenarios drive (inside the Blender chroot, under xvfb-run): real input
with xdotool, screenshots with ImageMagick, and the boxes of the theme's button colours in them.
Blender ignores key presses until its window has had a first click (tests/e2e/NOTES.md)."""

from __future__ import annotations

import hashlib
import subprocess
import time

import numpy as np


class Failure(Exception):
    """A check of the GUI failed: its scenario stops here."""


_size: tuple[int, int] | None = None


def run(*args: str) -> str:
    return subprocess.run(args, check=True, capture_output=True, text=True).stdout


def size() -> tuple[int, int]:
    """The display's width and height in pixels."""
    global _size
    if _size is None:
        width, height = (int(value) for value in run("xdotool", "getdisplaygeometry").split())
        _size = (width, height)
    return _size


def xdo(*args: str) -> None:
    subprocess.run(["xdotool", *args], check=True)


def grab(tries: int = 3) -> np.ndarray:
    """The whole screen now (height, width, 3) uint8 (a few tries: a grab may fail while the X
    server is busy)."""
    width, height = size()
    for attempt in range(tries):
        done = subprocess.run(["import", "-window", "root", "-depth", "8", "rgb:-"], capture_output=True)
        if done.returncode == 0 and len(done.stdout) == width * height * 3:
            return np.frombuffer(done.stdout, np.uint8).reshape(height, width, 3)
        time.sleep(0.5)
    raise Failure(f"no screenshot in {tries} tries: import exited {done.returncode}, "
                  f"{done.stderr.decode(errors='replace').strip()}")


def wait_stable(what: str, timeout: float = 60.0, interval: float = 0.5) -> np.ndarray:
    """Until two grabs ``interval`` apart are equal and the screen is not one flat colour."""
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
