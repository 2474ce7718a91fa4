"""The quality measures of METHOD.md, accumulated frame by frame (frames arrive as streamed).

All distances in scene units (metres).

- penetration rate: fraction of (vertex, frame) pairs more than ``PENETRATION_TOLERANCE`` inside
  the target body, and the worst depth;
- detail ratio: per frame ``RMS|C_T - BO_T| / RMS|C_S - BO_S|``, median over frames;
- stretch: mean over edges and frames of ``|len_t / len_t0 - 1|``, target and source;
- jitter: mean over vertices and frames of ``|x(t+1) - 2 x(t) + x(t-1)|`` over body height.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .mesh import edge_lengths

#: Signed distance below which a cloth vertex counts as inside the body (1 mm).
PENETRATION_TOLERANCE = 1e-3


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


@dataclass
class _Jitter:
    """Running mean of the second difference of a streamed trajectory (N, 3) per frame."""

    total: float = 0.0
    samples: int = 0
    _previous: list[np.ndarray] = field(default_factory=list)

    def add(self, positions: np.ndarray) -> None:
        if len(self._previous) == 2:
            before, current = self._previous
            self.total += float(np.linalg.norm(positions - 2.0 * current + before, axis=1).mean())
            self.samples += 1
        self._previous = [*self._previous[-1:], positions]

    @property
    def mean(self) -> float:
        return self.total / self.samples if self.samples else 0.0


class QualityAccumulator:
    """Collects the METHOD.md measures for a retargeted cloth, one frame at a time.

    ``edges`` (E, 2) of the cloth; ``target_rest``/``source_rest`` (N, 3) the cloths at the rest
    frame; the body heights (scene units) normalise jitter.
    """

    def __init__(
        self,
        edges: np.ndarray,
        target_rest: np.ndarray,
        source_rest: np.ndarray,
        target_body_height: float,
        source_body_height: float,
    ):
        self._edges = edges
        self._target_rest_lengths = edge_lengths(target_rest, edges)
        self._source_rest_lengths = edge_lengths(source_rest, edges)
        self._heights = (target_body_height, source_body_height)
        self._frames = 0
        self._vertices = len(target_rest)
        self._inside = 0
        self._worst_depth = 0.0
        self._detail_ratios: list[float] = []
        self._stretch = [0.0, 0.0]
        self._jitter = (_Jitter(), _Jitter())
        self.per_frame: dict[str, list[float]] = {"penetration_rate": [], "stretch": [],
                                                  "source_stretch": [], "worst_depth": []}

    def add_frame(
        self,
        result: np.ndarray,
        signed_distance: np.ndarray,
        body_oriented_target: np.ndarray,
        source_cloth: np.ndarray,
        body_oriented_source: np.ndarray,
    ) -> None:
        """Account one frame: the retargeted cloth (N, 3) and its signed distances (N,) to the
        target body, with the body-oriented target, the source cloth and its body-oriented cloth."""
        inside, depth = penetration(signed_distance)
        self._inside += inside
        self._worst_depth = max(self._worst_depth, depth)
        source_detail = np.sqrt(np.mean(np.sum((source_cloth - body_oriented_source) ** 2, axis=1)))
        target_detail = np.sqrt(np.mean(np.sum((result - body_oriented_target) ** 2, axis=1)))
        if source_detail > 1e-9:  # the rest frame has no detail to keep
            self._detail_ratios.append(float(target_detail / source_detail))
        stretch = float(strain(result, self._edges, self._target_rest_lengths).mean())
        source_stretch = float(strain(source_cloth, self._edges, self._source_rest_lengths).mean())
        self._stretch[0] += stretch
        self._stretch[1] += source_stretch
        self._jitter[0].add(result)
        self._jitter[1].add(source_cloth)
        self._frames += 1
        self.per_frame["penetration_rate"].append(inside / self._vertices)
        self.per_frame["worst_depth"].append(depth)
        self.per_frame["stretch"].append(stretch)
        self.per_frame["source_stretch"].append(source_stretch)

    def summary(self) -> dict[str, float]:
        frames = max(self._frames, 1)
        return {
            "frames": self._frames,
            "vertices": self._vertices,
            "penetration_rate": self._inside / (frames * self._vertices),
            "penetrating_vertex_frames": self._inside,
            "worst_depth": self._worst_depth,
            "detail_ratio": float(np.median(self._detail_ratios)) if self._detail_ratios else 1.0,
            "stretch": self._stretch[0] / frames,
            "source_stretch": self._stretch[1] / frames,
            "jitter": self._jitter[0].mean / self._heights[0],
            "source_jitter": self._jitter[1].mean / self._heights[1],
        }
