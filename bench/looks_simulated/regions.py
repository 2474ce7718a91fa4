"""Where on a garment a row's distance to the re-simulation sits, and when (bpy-free): a top's
torso and sleeves, trousers' pelvis and their legs in bands of height from the crotch to the hem,
each over the whole motion and over the case's phases (the arms overhead, crossed; walking,
kicking), with the share of its vertex-frames inside another part of the garment."""

from __future__ import annotations

import numpy as np

from .measures import PART_INSIDE
from .tubes import TOP_PARTS, TROUSER_PARTS

#: Trouser legs in this many bands of height, from the crotch to the hem.
LEG_BANDS = 4


def region_labels(kind: str, parts: np.ndarray, rest: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """Each vertex's region (N,) and the regions' names: a top's parts; trousers' pelvis and
    both legs together in :data:`LEG_BANDS` bands of their height at rest (``rest`` (N, 3)),
    from the crotch (the legs' highest vertex) down to the hem (their lowest)."""
    if kind == "top":
        return parts.copy(), list(TOP_PARTS)
    legs = parts > 0
    top, bottom = rest[legs, 2].max(), rest[legs, 2].min()
    share = (top - rest[:, 2]) / (top - bottom)
    band = np.minimum((share * LEG_BANDS).astype(int), LEG_BANDS - 1)
    names = [TROUSER_PARTS[0]] + [f"leg {100 * i // LEG_BANDS}-{100 * (i + 1) // LEG_BANDS} %"
                                  for i in range(LEG_BANDS)]
    return np.where(legs, 1 + band, 0), names


def region_rows(rows: dict[str, np.ndarray], reference: np.ndarray, spread: np.ndarray, labels: np.ndarray,
                names: list[str], phases: list[tuple[str, int, int]], first_frame: int,
                depths: dict[str, np.ndarray]) -> dict[str, dict[str, dict]]:
    """For each row (positions (F, N, 3)) and region: its vertices, its mean distance to
    ``reference`` over vertex-frames and over the spread's (``spread``: the spread's positions),
    the same over each phase (name, first, last frame, 1-based like ``first_frame``), and the
    share of its vertex-frames deeper than :data:`PART_INSIDE` behind another part (``depths``
    (F, N) per row) with the deepest."""
    spread_distance = np.linalg.norm(spread - reference, axis=2)  # (F, N)
    spans = [("all", slice(None))] + [(name, slice(a - first_frame, b - first_frame + 1))
                                      for name, a, b in phases]
    out: dict[str, dict[str, dict]] = {}
    for row, positions in rows.items():
        distance = np.linalg.norm(positions - reference, axis=2)
        out[row] = {}
        for index, name in enumerate(names):
            where = labels == index
            entry: dict = {"vertices": int(where.sum()), "phases": {}}
            for span, frames in spans:
                mean = float(distance[frames][:, where].mean())
                floor = float(spread_distance[frames][:, where].mean())
                entry["phases"][span] = {"distance": mean, "over_spread": mean / max(floor, 1e-12)}
            if row in depths:
                region = depths[row][:, where]
                entry["self"] = {"rate": float(np.mean(region > PART_INSIDE)), "worst": float(region.max())}
            out[row][name] = entry
    return out
