"""Pictures of one target of a case: a contact sheet (the garments on the body from the front and
the side at four frames; columns the source, each product row and the re-simulation, each in
its body's facing frame, so that folds following the legs show) and a plot per frame of each
row's distance to the re-simulation and its stretch. Drawn with matplotlib from the case's
``motion.npz`` (painter's algorithm over shaded triangles)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import PolyCollection

from .evaluate import RESIM, SOURCE, SPREAD, garment_rows
from .measures import facing_frames

BODY_COLOUR = np.array((0.78, 0.76, 0.74))
LAYER_COLOURS = [np.array(c) for c in ((0.20, 0.42, 0.75), (0.80, 0.35, 0.20), (0.25, 0.60, 0.35))]
#: Each view: the aligned frame's axes drawn across and up, the axis towards the camera and its
#: sign (the front camera stands at -y, the side one at the body's left, +x).
VIEWS = {"front": (0, 2, 1, -1.0), "side": (1, 2, 0, 1.0)}


def aligned(points: np.ndarray, head: np.ndarray, left: np.ndarray) -> np.ndarray:
    """Points (N, 3) in the body's facing frame: x its left, y its back, z up (heights kept)."""
    back = np.cross(np.array([0.0, 0.0, 1.0]), left)
    offset = points - np.array([head[0], head[1], 0.0])
    return np.stack([offset @ left, offset @ back, offset[:, 2]], axis=1)


def _polygons(vertices: np.ndarray, triangles: np.ndarray, colour: np.ndarray, view: str, cull: bool):
    """The triangles' screen corners, depths and shaded colours in ``view``."""
    across, up, axis, sign = VIEWS[view]
    corners = vertices[triangles]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-30)
    facing = sign * normals[:, axis]
    keep = facing > 0 if cull else np.ones(len(triangles), dtype=bool)
    shade = 0.35 + 0.65 * np.abs(facing[keep])
    tint = np.where(facing[keep] > 0, 1.0, 0.6)[:, None]  # a garment's inside darker
    colours = np.clip(colour[None, :] * shade[:, None] * tint, 0, 1)
    depth = sign * corners[keep][:, :, axis].mean(axis=1)  # larger is nearer the camera
    return corners[keep][:, :, [across, up]], depth, colours


def _draw(ax, meshes: list[tuple[np.ndarray, np.ndarray, np.ndarray, bool]], view: str) -> None:
    parts = [_polygons(v, t, c, view, cull) for v, t, c, cull in meshes]
    corners = np.concatenate([p[0] for p in parts])
    depth = np.concatenate([p[1] for p in parts])
    colours = np.concatenate([p[2] for p in parts])
    order = np.argsort(depth)  # far first
    ax.add_collection(PolyCollection(corners[order], facecolors=colours[order], edgecolors="none",
                                     antialiased=False))
    ax.set_aspect("equal")
    ax.set_axis_off()


def contact_sheet(path: Path, motion, facts: dict, target: dict, rows: dict[str, dict[str, np.ndarray]],
                  frames: list[int]) -> None:
    """The contact sheet of ``rows`` (by column name: garment positions (F, N, 3) per layer)."""
    first = facts["frames"][0]
    rest = facts["rest_frame"] - first
    columns = list(rows)
    figure, axes = plt.subplots(len(frames), 2 * len(columns), squeeze=False,
                                figsize=(2.0 * 2 * len(columns), 3.0 * len(frames)))
    wearers = {name: facts["source"] if name == SOURCE else target for name in columns}
    for j, name in enumerate(columns):
        wearer = wearers[name]
        heads, lefts = facing_frames(motion[f"root:{wearer['rig']}"], rest)
        body = motion[f"pos:{wearer['body']}"]
        body_triangles = motion[f"tris:{wearer['body']}"]
        garment_triangles = [motion[f"tris:{g['cloth']}"] for g in target["garments"]]
        for i, frame in enumerate(frames):
            f = frame - first
            meshes = [(aligned(body[f].astype(float), heads[f], lefts[f]), body_triangles, BODY_COLOUR, True)]
            meshes += [(aligned(layer[f], heads[f], lefts[f]), tris, LAYER_COLOURS[k % 3], False)
                       for k, (layer, tris) in enumerate(zip(rows[name], garment_triangles))]
            for v, view in enumerate(VIEWS):
                ax = axes[i, 2 * j + v]
                _draw(ax, meshes, view)
                ax.autoscale_view()
                if i == 0:
                    ax.set_title(f"{name}\n({view})", fontsize=9)
                if j == 0 and v == 0:
                    ax.text(0.0, 0.5, f"frame {frame}", transform=ax.transAxes, rotation=90, va="center",
                            ha="right", fontsize=9)
    title = f"{facts['case']['name']}: {facts['source']['name']} (source) and {target['name']}"
    figure.suptitle(title, fontsize=11)
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    plt.close(figure)


def per_frame_plot(path: Path, facts: dict, target: dict, evaluated: dict) -> None:
    """Each garment's distance to the re-simulation and stretch per frame, every row."""
    frames = np.arange(facts["frames"][0], facts["frames"][1] + 1)
    garments = evaluated["garments"]
    figure, axes = plt.subplots(len(garments), 2, figsize=(11, 3.2 * len(garments)), squeeze=False)
    for k, garment in enumerate(garments):
        for i, (name, row) in enumerate(garment["rows"].items()):  # a row's colour the same in both plots
            style = {"linestyle": "--" if name == SPREAD else "-", "linewidth": 2.0 if name == RESIM else 1.2,
                     "color": f"C{i}"}
            if row.get("distance_per_frame") is not None and name != RESIM:
                axes[k, 0].plot(frames, 100 * row["distance_per_frame"], label=name, **style)
            axes[k, 1].plot(frames, 100 * row["stretch_per_frame"], label=name, **style)
        axes[k, 0].set_title(f"{garment['layer']}: distance to the re-simulation (cm)", fontsize=10)
        axes[k, 1].set_title(f"{garment['layer']}: mean stretch (%)", fontsize=10)
        for ax in axes[k]:
            ax.set_xlabel("frame")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
    figure.suptitle(f"{facts['case']['name']}: {target['name']}", fontsize=11)
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    plt.close(figure)


def draw_target(folder: Path, motion, facts: dict, target: dict, product_rows: dict[str, Path],
                evaluated: dict) -> None:
    """The contact sheet and the per-frame plot of ``target`` in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    per_layer = [garment_rows(motion, facts, target, k, product_rows) for k in range(len(facts["layers"]))]
    columns = [SOURCE, *product_rows, RESIM]
    rows = {name: [layer[name] for layer in per_layer] for name in columns}
    first, last = facts["frames"]
    frames = [round(first + (last - first) * share) for share in (0.3, 0.55, 0.8, 1.0)]
    slug = target["name"].replace(" ", "_")
    contact_sheet(folder / f"contact_{slug}.png", motion, facts, target, rows, frames)
    per_frame_plot(folder / f"per_frame_{slug}.png", facts, target, evaluated)
