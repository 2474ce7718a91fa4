"""The few frames of a run worth looking at first, from its report's per-frame measures.

A run's quality is a mean over frames; a pop-through or a stretched frame shows in motion and
gets fixed frame by frame. So after a retarget the panel lists, for each of three measures, the
frames where it is worst: the most vertices inside the body before collision handling (where the
transfer needed the most correction), the most stretch and the most jitter.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class WorstMeasure:
    name: str  #: the report's per-frame list
    label: str

    def value(self, per_frame: dict, index: int, vertices: int) -> float | None:
        """The measure at frame ``index`` of ``per_frame`` (None where the report has none)."""
        values = per_frame.get(self.name) or []
        value = values[index] if index < len(values) else None
        if value is None:
            return None
        return value / max(vertices, 1) if self.name == "inside_before" else float(value)

    def text(self, value: float) -> str:
        """``value`` as the panel shows it."""
        if self.name == "jitter":
            return f"{value * 1000:.2g} mm"
        return f"{100 * value:.2g} %"


WORST_MEASURES = (
    WorstMeasure("inside_before", "Inside before correction"),
    WorstMeasure("stretch", "Stretch"),
    WorstMeasure("jitter", "Jitter"),
)


@dataclass(frozen=True)
class WorstFrame:
    frame: int
    value: float
    target: str  #: the target cloth's name (the worst of several cloths names its own)


def worst_frames(report: dict, count: int = 3) -> dict[str, list[WorstFrame]]:
    """For each of :data:`WORST_MEASURES`, the ``count`` frames where it is largest (and above
    zero), worst first, ties in frame order; over all rows of ``report`` (a run report's
    ``as_dict()``, or the JSON the command writes: a row per garment and target), each frame
    once per measure."""
    found: dict[str, list[WorstFrame]] = {}
    for measure in WORST_MEASURES:
        best: dict[int, WorstFrame] = {}  # the worst cloth at each frame
        for row in report.get("rows", []):
            per_frame, name = row.get("per_frame") or {}, row.get("objects", {}).get("target_cloth", "")
            for index, frame in enumerate(per_frame.get("frames", [])):
                value = measure.value(per_frame, index, row.get("vertices", 1))
                if value is not None and value > 0 and (frame not in best or value > best[frame].value):
                    best[frame] = WorstFrame(int(frame), value, name)
        found[measure.name] = sorted(best.values(), key=lambda worst: (-worst.value, worst.frame))[:count]
    return found
