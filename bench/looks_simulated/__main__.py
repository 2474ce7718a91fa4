"""``python -m bench.looks_simulated [--rows geometric,...] [--scenes name,...]``: does the
retarget look simulated? Builds (or reuses) each evaluation scene, runs each product row (the
product's command with that row's flags) on each target, measures every row against the
re-simulation and its spread, and prints the table (also written, with pictures, to --out)."""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path

import bpy
import numpy as np

from bench.looks_simulated import cache, goals, pictures, product, table
from bench.looks_simulated.evaluate import evaluate_target
from bench.looks_simulated.scenes import CASES

REPO = Path(__file__).resolve().parents[2]
SCENES = (cache.DEMO_CASE, *(case.name for case in CASES))


def load() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m bench.looks_simulated", description=__doc__)
    parser.add_argument("--rows", default="geometric",
                        help="product rows, comma-separated: known names (" + ", ".join(product.ROWS) +
                        ") or NAME=FLAGS (the product's command with FLAGS)")
    parser.add_argument("--scenes", default=",".join(SCENES),
                        help="cases, comma-separated: " + ", ".join(SCENES))
    parser.add_argument("--out", type=Path, default=REPO / "out" / "looks_simulated")
    parser.add_argument("--no-pictures", dest="pictures", action="store_false",
                        help="skip the contact sheets and plots")
    args = parser.parse_args(argv)
    args.rows = [product.parse_row(text) for text in args.rows.split(",") if text]
    args.scenes = [name for name in args.scenes.split(",") if name]
    unknown = sorted(set(args.scenes) - set(SCENES))
    if unknown:
        parser.error(f"unknown scenes {unknown}: {', '.join(SCENES)}")
    return args


def main(argv: list[str]) -> int:
    args = parse(argv)
    started = time.perf_counter()

    def progress(message: str) -> None:
        print(f"[{time.perf_counter() - started:6.1f} s] {message}", flush=True)

    out = args.out.resolve()
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    machine = {"cores": os.cpu_count(), "load_at_start": load()}
    stages: dict[str, float] = {}
    results, failures = [], []
    for name in args.scenes:
        clock = time.perf_counter()
        try:
            folder, facts = (cache.cached_demo_case(progress) if name == cache.DEMO_CASE
                             else cache.cached_case(next(c for c in CASES if c.name == name), progress))
        except RuntimeError as failure:  # a scene that cannot be built: said, and the others measured
            progress(f"{name}: not built: {failure}")
            failures.append(f"{name}: not built: {failure}")
            continue
        stages[f"{name}: build or reuse"] = time.perf_counter() - clock
        motion = dict(np.load(folder / "motion.npz"))
        case = {"name": name, "description": facts["case"]["description"], "frames": facts["frames"],
                "vertices": facts["vertices"], "body_vertices": facts["body_vertices"],
                "build_seconds": facts["seconds"], "targets": [], "runs": {}}
        for target in facts["targets"]:
            rows = {}
            for row in args.rows:
                clock = time.perf_counter()
                folder_out = out / name / target["name"] / row.name
                try:
                    run = product.run(folder / "scene.blend", facts, target, row, folder_out, progress)
                except product.RowFailed as failure:  # the other rows are still measured
                    progress(str(failure))
                    case["runs"][f"{target['name']} {row.name}"] = {"failed": str(failure)}
                    continue
                case["runs"][f"{target['name']} {row.name}"] = run
                stages[f"{name}: {target['name']}: {row.name}"] = time.perf_counter() - clock
                rows[row.name] = folder_out
            clock = time.perf_counter()
            evaluated = evaluate_target(motion, facts, target, rows)
            stages[f"{name}: {target['name']}: measure"] = time.perf_counter() - clock
            case["targets"].append(evaluated)
            if args.pictures:
                clock = time.perf_counter()
                pictures.draw_target(out / name, motion, facts, target, rows, evaluated)
                stages[f"{name}: {target['name']}: pictures"] = time.perf_counter() - clock
        results.append(case)
        progress(f"{name}: done")
    machine["load_at_end"] = load()
    text = table.markdown(results)
    data = {"command": ["python", "-m", "bench.looks_simulated", *argv], "blender": bpy.app.version_string,
            "machine": machine, "stages": stages, "seconds": time.perf_counter() - started, "cases": results,
            "failures": failures}
    (out / "results.json").write_text(json.dumps(table.plain(data), indent=1))
    (out / "report.md").write_text(table.report(data, goals.markdown(data["cases"])))
    print(text)
    regions = table.regions_markdown(results)
    if regions:
        print("\n" + regions)
    print(f"\nmachine: {machine}; {data['seconds']:.0f} s in all; written to {out}")
    for stage, seconds in stages.items():
        print(f"  {stage}: {seconds:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
