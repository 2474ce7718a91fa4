"""Pictures a person can judge at a glance: a rendered contact sheet and per-frame plots.

Renders use Workbench (works headless with bpy from PyPI); sheets and plots are composed with
matplotlib (a demo-only dependency, not part of the extension).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import bpy
import numpy as np

#: Workbench object colours (linear RGBA): garments stand out from the bodies, wrinkles shade.
GARMENT_COLOR = (0.55, 0.12, 0.08, 1.0)
BODY_COLOR = (0.62, 0.5, 0.42, 1.0)
BACKGROUND = (0.8, 0.8, 0.8)


def render_frame(scene: bpy.types.Scene, frame: int, show: set[str], hide: set[str],
                 size: tuple[int, int], garments: set[str]) -> np.ndarray:
    """Render ``frame`` with objects ``hide`` hidden and ``show`` shown, ``garments`` in the
    garment colour and every other mesh in the body colour; RGBA (H, W, 4) floats."""
    states = {name: bpy.data.objects[name].hide_render for name in show | hide}
    colors = {obj.name: tuple(obj.color) for obj in bpy.data.objects if obj.type == "MESH"}
    try:
        for name in colors:
            bpy.data.objects[name].color = GARMENT_COLOR if name in garments else BODY_COLOR
        for name in show:
            bpy.data.objects[name].hide_render = False
        for name in hide:
            bpy.data.objects[name].hide_render = True
        scene.frame_set(frame)
        render = scene.render
        render.engine = "BLENDER_WORKBENCH"
        render.resolution_x, render.resolution_y = size
        render.resolution_percentage = 100
        render.film_transparent = True  # composited over BACKGROUND below
        shading = scene.display.shading
        shading.light = "STUDIO"
        shading.color_type = "OBJECT"
        shading.show_cavity = True
        shading.cavity_type = "BOTH"
        shading.show_shadows = True
        with tempfile.TemporaryDirectory() as folder:
            path = str(Path(folder) / "frame.png")
            render.filepath = path
            render.image_settings.file_format = "PNG"
            bpy.ops.render.render(write_still=True)
            image = bpy.data.images.load(path)
            pixels = np.empty(size[0] * size[1] * 4, dtype=np.float32)
            image.pixels.foreach_get(pixels)
            bpy.data.images.remove(image)
        rgba = pixels.reshape(size[1], size[0], 4)[::-1]
        alpha = rgba[..., 3:]
        rgba[..., :3] = rgba[..., :3] * alpha + np.asarray(BACKGROUND, dtype=np.float32) * (1 - alpha)
        rgba[..., 3] = 1.0
        return rgba
    finally:
        for name, hidden in states.items():
            bpy.data.objects[name].hide_render = hidden
        for name, color in colors.items():
            bpy.data.objects[name].color = color


def contact_sheet(path: Path, tiles: dict[tuple[int, str], np.ndarray], frames: list[int],
                  columns: list[str], title: str) -> None:
    """Tiles keyed by (frame, column label) in a grid: rows are frames."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    height, width = next(iter(tiles.values())).shape[:2]
    dpi = 100
    figure, axes = plt.subplots(len(frames), len(columns), squeeze=False,
                                figsize=(len(columns) * width / dpi, len(frames) * height / dpi + 0.6),
                                dpi=dpi)
    for row, frame in enumerate(frames):
        for column, label in enumerate(columns):
            axis = axes[row][column]
            axis.imshow(np.clip(tiles[(frame, label)][..., :3], 0, 1))
            axis.set_xticks([])
            axis.set_yticks([])
            axis.set_title(f"{label}, frame {frame}", fontsize=14)
    figure.suptitle(title, fontsize=16)
    figure.tight_layout(rect=(0, 0, 1, 1 - 0.5 / figure.get_figheight()))  # room for the title
    figure.savefig(path)
    plt.close(figure)


def plot_per_frame(path: Path, per_target: dict[str, dict[str, dict[str, list[float]]]],
                   frames: list[int]) -> None:
    """Penetration rate and stretch per frame, a column per target, a line per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    targets = list(per_target)
    figure, axes = plt.subplots(2, len(targets), squeeze=False, figsize=(7 * len(targets), 8), dpi=100)
    for column, target in enumerate(targets):
        for method, series in per_target[target].items():
            axes[0][column].plot(frames, 100 * np.asarray(series["penetration_rate"]), label=method)
            axes[1][column].plot(frames, series["stretch"], label=method)
        first = next(iter(per_target[target].values()))
        axes[1][column].plot(frames, first["source_stretch"], "k--", label="source cloth")
        axes[0][column].set_title(f"{target}: vertices > 1 mm inside the body (%)")
        axes[1][column].set_title(f"{target}: mean edge strain |len/len0 - 1|")
        axes[1][column].set_xlabel("frame")
        axes[1][column].set_yscale("log")
        axes[1][column].set_ylim(bottom=1e-4)  # the rest frame's zero strain would squash the rest
    axes[0][-1].legend(fontsize=8)
    axes[1][-1].legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path)
    plt.close(figure)
