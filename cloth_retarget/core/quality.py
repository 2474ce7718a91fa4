"""The quality measures of docs/method.md, recorded frame by frame (frames arrive as streamed).

All distances in scene units (metres).

- penetration rate: fraction of (vertex, frame) pairs more than ``PENETRATION_TOLERANCE`` inside
  the target body, and the worst depth;
- detail ratio: per frame ``RMS|C_T - BO_T| / RMS|C_S - BO_S|``, median over frames;
- stretch: mean over edges and frames of ``|len_t / len_t0 - 1|``, target and source;
- jitter: mean over vertices and frames of ``|x(t+1) - 2 x(t) + x(t-1)|`` over body height;
- layer penetration (an outfit's outer garments): fraction of (vertex, frame) pairs more than the
  tolerance inside the garments beneath (core/layers.py), and the worst depth.

Every measure is kept per frame, and the summary is made from those records in frame order, so
the records of frame chunks computed apart (see :func:`join`) give the very same summary as one
pass over all frames.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .mesh import edge_lengths

#: Signed distance below which a cloth vertex counts as inside the body (1 mm).
PENETRATION_TOLERANCE = 1e-3
#: The per-frame records (``None`` where a frame has no value: no detail at the rest frame, no
#: second difference at either end of the range).
MEASURES = ("inside", "inside_before", "worst_depth", "detail_ratio", "stretch", "source_stretch",
            "jitter", "source_jitter", "layer_inside", "layer_depth")


def body_height(positions: np.ndarray) -> float:
    """Height (z extent, scene units) of a body (M, 3): what jitter is normalised by."""
    return float(np.ptp(positions[:, 2])) if len(positions) else 1.0


def penetration(signed_distance: np.ndarray) -> tuple[int, float]:
    """Vertices more than the tolerance inside, and the worst depth (>= 0), for one frame."""
    return int(np.count_nonzero(signed_distance < -PENETRATION_TOLERANCE)), float(
        max(0.0, -float(np.min(signed_distance, initial=0.0)))
    )


def strain(positions: np.ndarray, edges: np.ndarray, rest_lengths: np.ndarray) -> np.ndarray:
    """``|len / rest_len - 1|`` per edge (E,)."""
    return np.abs(edge_lengths(positions, edges) / np.maximum(rest_lengths, 1e-12) - 1.0)


def second_difference(before: np.ndarray, current: np.ndarray, after: np.ndarray) -> float:
    """Mean over vertices of ``|x(t+1) - 2 x(t) + x(t-1)|`` for three consecutive frames (N, 3)."""
    return float(np.linalg.norm(after - 2.0 * current + before, axis=1).mean())


@dataclass
class Records:
    """Per-frame measures of consecutive ``frames`` (see :data:`MEASURES`), and the cloths (result
    and source, float64 (N, 3)) of the first two and last two frames: what :func:`join` needs to
    fill in the second differences across the seams between chunks."""

    frames: list[int] = field(default_factory=list)
    measures: dict[str, list] = field(default_factory=lambda: {name: [] for name in MEASURES})
    ends: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)


class QualityAccumulator:
    """Collects the docs/method.md measures for a retargeted cloth, one frame at a time.

    ``edges`` (E, 2) of the cloth; ``target_rest``/``source_rest`` (N, 3) the cloths at the rest
    frame; the body heights (scene units) normalise jitter.
    """

    def __init__(self, edges: np.ndarray, target_rest: np.ndarray, source_rest: np.ndarray,
                 target_body_height: float, source_body_height: float):
        self._edges = edges
        self._target_rest_lengths = edge_lengths(target_rest, edges)
        self._source_rest_lengths = edge_lengths(source_rest, edges)
        self.heights = (target_body_height, source_body_height)
        self.vertices = len(target_rest)
        self.records = Records()
        self._last: list[tuple[np.ndarray, np.ndarray]] = []  # the two frames before

    def add_frame(self, frame: int, result: np.ndarray, signed_distance: np.ndarray,
                  body_oriented_target: np.ndarray, source_cloth: np.ndarray,
                  body_oriented_source: np.ndarray, inside_before: int | None = None,
                  layer_distance: np.ndarray | None = None) -> None:
        """Account ``frame``: the retargeted cloth (N, 3) and its signed distances (N,) to the
        target body, with the body-oriented target, the source cloth and its body-oriented cloth;
        ``inside_before`` counts the vertices inside before collision handling; in an outfit,
        ``layer_distance`` (N,) are its signed distances to the garments beneath it."""
        records = self.records
        if records.frames and frame != records.frames[-1] + 1:
            raise ValueError(f"frame {frame} does not follow frame {records.frames[-1]}")
        inside, depth = penetration(signed_distance)
        source_detail = np.sqrt(np.mean(np.sum((source_cloth - body_oriented_source) ** 2, axis=1)))
        target_detail = np.sqrt(np.mean(np.sum((result - body_oriented_target) ** 2, axis=1)))
        measures = records.measures
        measures["inside"].append(inside)
        measures["inside_before"].append(inside_before)
        measures["worst_depth"].append(depth)
        # the rest frame has no detail to keep
        measures["detail_ratio"].append(float(target_detail / source_detail) if source_detail > 1e-9
                                        else None)
        measures["stretch"].append(float(strain(result, self._edges, self._target_rest_lengths).mean()))
        measures["source_stretch"].append(float(strain(source_cloth, self._edges,
                                                       self._source_rest_lengths).mean()))
        measures["jitter"].append(None)
        measures["source_jitter"].append(None)
        layer_inside, layer_depth = (penetration(layer_distance) if layer_distance is not None
                                     else (None, None))
        measures["layer_inside"].append(layer_inside)
        measures["layer_depth"].append(layer_depth)
        if len(self._last) == 2:  # the second difference of the frame before, now that this one is here
            (target_before, source_before), (target_current, source_current) = self._last
            measures["jitter"][-2] = second_difference(target_before, target_current, result)
            measures["source_jitter"][-2] = second_difference(source_before, source_current, source_cloth)
        self._last = [*self._last[-1:], (result, source_cloth)]
        records.frames.append(frame)
        if len(records.frames) <= 2:
            records.ends[frame] = (result, source_cloth)

    def finish(self) -> Records:
        """The records, with the last two frames' cloths for :func:`join`."""
        for frame, cloths in zip(self.records.frames[-2:], self._last):
            self.records.ends[frame] = cloths
        return self.records

    def summary(self) -> dict[str, float]:
        return summary(self.finish(), self.vertices, self.heights)


def join(parts: list[Records]) -> Records:
    """The records of consecutive chunks as one: the second differences across each seam are
    computed from the chunks' end frames, as one pass over all frames would have."""
    joined = Records()
    for part in parts:
        if joined.frames and part.frames and part.frames[0] != joined.frames[-1] + 1:
            raise ValueError(f"frames {part.frames[0]}.. do not follow frame {joined.frames[-1]}")
        joined.frames += part.frames
        for name in MEASURES:
            joined.measures[name] += part.measures[name]
        joined.ends.update(part.ends)
    for index in range(1, len(joined.frames) - 1):
        if joined.measures["jitter"][index] is None:
            frame = joined.frames[index]
            (target_before, source_before), (target, source), (target_after, source_after) = (
                joined.ends[frame + offset] for offset in (-1, 0, 1))
            joined.measures["jitter"][index] = second_difference(target_before, target, target_after)
            joined.measures["source_jitter"][index] = second_difference(source_before, source, source_after)
    first, last = joined.frames[:2], joined.frames[-2:]
    joined.ends = {frame: cloths for frame, cloths in joined.ends.items() if frame in first or frame in last}
    return joined


def summary(records: Records, vertices: int, heights: tuple[float, float]) -> dict[str, float]:
    """The docs/method.md measures over all frames of ``records`` (sums taken in frame order)."""
    measures = records.measures
    frames = len(records.frames)
    inside = sum(measures["inside"])
    ratios = [value for value in measures["detail_ratio"] if value is not None]

    def mean(name: str) -> float:
        values = [value for value in measures[name] if value is not None]
        return sum(values) / len(values) if values else 0.0

    measured = {
        "frames": frames,
        "vertices": vertices,
        "penetration_rate": inside / (max(frames, 1) * vertices),
        "penetrating_vertex_frames": inside,
        "worst_depth": max(measures["worst_depth"], default=0.0),
        "detail_ratio": float(np.median(ratios)) if ratios else 1.0,
        "stretch": sum(measures["stretch"]) / max(frames, 1),
        "source_stretch": sum(measures["source_stretch"]) / max(frames, 1),
        "jitter": mean("jitter") / heights[0],
        "source_jitter": mean("source_jitter") / heights[1],
    }
    layered = [value for value in measures["layer_inside"] if value is not None]
    if layered:  # an outer garment of an outfit
        measured["layer_penetration_rate"] = sum(layered) / (len(layered) * vertices)
        measured["layer_worst_depth"] = max(value for value in measures["layer_depth"] if value is not None)
    return measured


def per_frame(records: Records, vertices: int) -> dict[str, list]:
    """The records as the report keeps them, with the penetration as a rate per frame."""
    return {"frames": list(records.frames),
            "penetration_rate": [inside / vertices for inside in records.measures["inside"]],
            **{name: list(values) for name, values in records.measures.items()}}
