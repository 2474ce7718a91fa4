"""The table: a line per case, target, garment and row, as markdown (also what is printed) and
as JSON-ready data (bpy-free)."""

from __future__ import annotations

import numpy as np

#: The rows beside the product's: the source cloth, the re-simulation and its spread.
SOURCE, RESIM, SPREAD = "source", "re-simulation", "spread"

COLUMNS = ("case", "target", "garment", "row", "dist cm", "/spread", "stretch %", "/resim", "p99 %", "/resim",
           "hem lag", "hem amp", "inside %", "worst mm", "rest mm", "layer %", "self %", "self mm",
           "jitter /resim")
REGION_COLUMNS = ("case", "target", "garment", "row", "region", "vertices", "dist cm", "/spread",
                  "phase 1 cm", "/spread", "phase 2 cm", "/spread", "self %", "self mm")
LEGEND = """\
- *dist cm*: mean vertex distance to the re-simulation over vertex-frames; */spread*: that over the
  spread's (the noisy re-simulation's own distance, the floor of what can be asked).
- *stretch %*: mean over edges and frames of |length / rest length - 1| (rest: that cloth's rest frame);
  *p99 %*: its 99th percentile; each */resim*: over the re-simulation's.
- *hem lag*: frames by which the hem centroid's sideways motion (in the body's facing frame) lags behind
  the re-simulation's (best cross-correlation within +-6); *hem amp*: its std over the re-simulation's.
- *inside %*: vertex-frames more than 1 mm inside the body (the source's own body for the source);
  *worst mm*: the deepest.
- *rest mm*: the largest distance at the rest frame from the target cloth as dressed.
- *layer %*: an outer garment's vertex-frames more than 1 mm inside the garment beneath (same row).
- *self %*: a garment of parts' (a top: torso and sleeves; trousers: pelvis and legs) vertex-frames
  more than 1 mm behind another part of it (a sleeve inside the torso, a leg inside the other leg);
  *self mm*: the deepest.
- *jitter /resim*: mean |x(t+1) - 2x(t) + x(t-1)| over the re-simulation's."""
REGION_LEGEND = """\
- *region*: a top's torso and sleeves; trousers' pelvis and their legs in bands of height at rest
  from the crotch (0 %) to the hem (100 %), both legs together.
- *dist cm*: the region's mean vertex distance to the re-simulation over all frames; */spread*: over
  the spread's in the same region; *phase 1 cm*, *phase 2 cm*: the same over the case's phases (top:
  the arms overhead, then crossed; trousers: walking, then kicking; the cape: running, then turning).
- *self %*, *self mm*: as in the first table, the region's vertices."""


def _number(value, digits: int) -> str:
    return "" if value is None else f"{value:.{digits}f}"


def lines(results: list[dict]) -> list[list[str]]:
    """The table's cells, from each case's evaluated targets (evaluate.evaluate_target)."""
    out = []
    for case in results:
        for target in case["targets"]:
            for garment in target["garments"]:
                for name, row in garment["rows"].items():
                    hem = row["hem"]
                    out.append([
                        case["name"], target["target"], garment["layer"], name,
                        _number(None if row["distance"] is None else 100 * row["distance"], 2),
                        _number(row.get("over_spread"), 1), _number(100 * row["stretch"], 2),
                        _number(row["stretch_ratio"], 2), _number(100 * row["p99"], 1),
                        _number(row["p99_ratio"], 2), f"{hem['lag']:+d}", _number(hem["amplitude"], 2),
                        _number(100 * row["inside"]["rate"], 2),
                        _number(1000 * row["inside"]["worst"], 1), _number(row["rest_mm"], 1),
                        _number(100 * row["layer"]["rate"], 2) if "layer" in row else "",
                        _number(100 * row["self"]["rate"], 2) if "self" in row else "",
                        _number(1000 * row["self"]["worst"], 1) if "self" in row else "",
                        _number(row["jitter_ratio"], 2)])
    return out


def region_lines(results: list[dict]) -> list[list[str]]:
    """The regions' table's cells: each garment of parts, row (the product's and the spread) and
    region (evaluate.py's ``regions``)."""
    out = []
    for case in results:
        for target in case["targets"]:
            for garment in target["garments"]:
                for name, by_region in garment.get("regions", {}).get("rows", {}).items():
                    for region, entry in by_region.items():
                        spans = list(entry["phases"].values())
                        cells = [case["name"], target["target"], garment["layer"], name, region,
                                 str(entry["vertices"])]
                        for k in range(3):
                            span = spans[k] if k < len(spans) else None
                            cells += [_number(None if span is None else 100 * span["distance"], 2),
                                      _number(None if span is None else span["over_spread"], 1)]
                        self_ = entry.get("self")
                        cells += [_number(None if self_ is None else 100 * self_["rate"], 2),
                                  _number(None if self_ is None else 1000 * self_["worst"], 1)]
                        out.append(cells)
    return out


def _markdown(columns: tuple[str, ...], cells: list[list[str]]) -> str:
    widths = [max(len(c[i]) for c in [list(columns), *cells]) for i in range(len(columns))]
    def line(row):
        return "| " + " | ".join(cell.ljust(width) for cell, width in zip(row, widths)) + " |"
    rule = "|" + "|".join("-" * (width + 2) for width in widths) + "|"
    return "\n".join([line(columns), rule, *map(line, cells)])


def markdown(results: list[dict]) -> str:
    return _markdown(COLUMNS, lines(results))


def regions_markdown(results: list[dict]) -> str:
    """The regions' table, empty where no garment has parts."""
    cells = region_lines(results)
    return _markdown(REGION_COLUMNS, cells) if cells else ""


def plain(value):
    """``value`` with numpy arrays and numbers made JSON's."""
    if isinstance(value, dict):
        return {key: plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(item) for item in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def report(data: dict, goals: str = "") -> str:
    """The whole run as markdown: the command, the machine, the scenes, the table, its legend, the
    ``goals`` table (goals.py) and the seconds of each stage."""
    machine = data["machine"]
    command = " ".join(data["command"])
    loads = f"{machine['load_at_start']} at the start, {machine['load_at_end']} at the end"
    out = [f"Command: `{command}` (Blender {data['blender']}, {data['seconds']:.0f} s in all)", "",
           f"Machine: {machine['cores']} cores, shared with other work; load average (1, 5, 15 min) {loads}.",
           "",
           "Scenes:", ""]
    for case in data["cases"]:
        simulations = case["build_seconds"].get("simulations", {})
        vertices = ", ".join(f"{layer} {count}" for layer, count in case["vertices"].items())
        bodies = ", ".join(f"{name} {count}" for name, count in case["body_vertices"].items())
        first, last = case["frames"]
        out.append(f"- **{case['name']}**: {case['description']}; frames {first}-{last} at 24 fps; garment "
                   f"vertices {vertices}; body vertices {bodies}; {len(simulations)} simulations in "
                   f"{sum(simulations.values()):.0f} s")
    failed = [f"- {failure}" for failure in data["failures"]]
    failed += [f"- {case['name']}, {key}: {run['failed']}" for case in data["cases"]
               for key, run in case["runs"].items() if "failed" in run]
    out += ["", markdown(data["cases"]), "", LEGEND, ""]
    out += ["Against the goals (goals.py; ✗: not met):", "", goals, ""] if goals else []
    regions = regions_markdown(data["cases"])
    out += ["Where on the garment, and when:", "", regions, "", REGION_LEGEND, ""] if regions else []
    out += ["Scenes and rows that failed (left out of the table):", "", *failed, ""] if failed else []
    out += ["Seconds per stage (a build reused from the cache takes well under one):", ""]
    out += [f"- {stage}: {seconds:.1f}" for stage, seconds in data["stages"].items()]
    return "\n".join(out) + "\n"
