"""Each product row of the table against the goals a retarget that looks simulated must meet, from
the same evaluated rows as the table (bpy-free): distance to the re-simulation at most 1.2x the
spread's, mean stretch at most 1.2x the re-simulation's and its 99th percentile at most 2x, the
hem's sideways motion at most a frame late or early and its amplitude within 25 %, no more of it
inside the body than the re-simulation has (the goal is none: a body whose skin folds through
itself, sitting, leaves some inside every row), an outer layer inside the one beneath at most the
source's rate + 0.05 %, jitter at most 1.1x the re-simulation's."""

from __future__ import annotations

from .table import RESIM, SOURCE, SPREAD

#: (column, test of a row given the re-simulation's and the source's rows, the value shown)
GOALS = (
    ("dist /spread <= 1.2", lambda row, resim, source: row.get("over_spread") is not None
     and row["over_spread"] <= 1.2, lambda row: row.get("over_spread")),
    ("stretch /resim <= 1.2", lambda row, resim, source: row["stretch_ratio"] <= 1.2,
     lambda row: row["stretch_ratio"]),
    ("p99 /resim <= 2", lambda row, resim, source: row["p99_ratio"] <= 2.0, lambda row: row["p99_ratio"]),
    ("hem lag <= 1", lambda row, resim, source: abs(row["hem"]["lag"]) <= 1, lambda row: row["hem"]["lag"]),
    ("hem amp 0.75-1.25", lambda row, resim, source: 0.75 <= row["hem"]["amplitude"] <= 1.25,
     lambda row: row["hem"]["amplitude"]),
    ("inside % <= resim's", lambda row, resim, source: row["inside"]["rate"] <= resim["inside"]["rate"],
     lambda row: 100 * row["inside"]["rate"]),
    ("layer % <= source's + 0.05", lambda row, resim, source: "layer" not in row
     or row["layer"]["rate"] <= source["layer"]["rate"] + 0.0005,
     lambda row: 100 * row["layer"]["rate"] if "layer" in row else None),
    ("jitter /resim <= 1.1", lambda row, resim, source: row["jitter_ratio"] <= 1.1,
     lambda row: row["jitter_ratio"]),
)


def checked(results: list[dict]) -> list[tuple[list[str], list[tuple[object, bool]]]]:
    """Per product row (case, target, garment, row): each goal's value and whether it is met."""
    out = []
    for case in results:
        for target in case["targets"]:
            for garment in target["garments"]:
                rows = garment["rows"]
                for name, row in rows.items():
                    if name in (SOURCE, RESIM, SPREAD):
                        continue
                    met = [(shown(row), test(row, rows[RESIM], rows[SOURCE])) for _, test, shown in GOALS]
                    out.append(([case["name"], target["target"], garment["layer"], name], met))
    return out


def markdown(results: list[dict]) -> str:
    """The goals' table: each value, marked ✗ where its goal is not met, and how many are."""
    head = ("case", "target", "garment", "row", *(column for column, _, _ in GOALS), "met")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for key, goals in checked(results):
        cells = [_shown(value) + ("" if met else " ✗") for value, met in goals]
        lines.append("| " + " | ".join([*key, *cells, f"{sum(met for _, met in goals)}/{len(goals)}"]) + " |")
    return "\n".join(lines)


def _shown(value) -> str:
    if value is None:
        return ""
    return f"{value:+d}" if isinstance(value, int) else f"{value:.2f}"
