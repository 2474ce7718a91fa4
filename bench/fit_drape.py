"""The one-time costs of Fit Target Cloth and the drape, per target, on the demo's top (4116
vertices) and skirt: ``python -m bench.fit_drape`` (also part of ``make bench``).

Per target: the fit (blender/fitting.py, the rest frame's evaluation included) and the target
cloth's drape (Blender's cloth solver, the demo's cloth settings, the drape options' frames); the
source cloth's drape once for all targets. Seconds of wall time, on the cached demo scenes.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import replace
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

#: The bar for Fit Target Cloth and the drape: one target under this many seconds, for the 4k-vertex
#: top.
GOAL_SECONDS = 30.0


def open_demo(garment: str) -> dict:
    """Open the demo's cached scene of ``garment`` (its own parameters, as ``make demo`` builds
    it: the targets' garments made by Fit Target Cloth); its facts."""
    import bpy

    from demo.__main__ import cached_scene
    from demo.makehuman import default_cache_dir

    blend, facts = cached_scene(default_cache_dir().parent, print, frames=97, subdivisions=1,
                                targets=("Man", "Child"), quality=10 if garment == "skirt" else 6,
                                garment=garment)
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    return facts


def fit_inputs(facts: dict, target: str) -> dict:
    """What Fit Target Cloth reads for ``target`` of the demo: the source's body and garment, the
    target's body."""
    import bpy

    source, info = facts["characters"][facts["source"]], facts["characters"][target]
    return {"source_body": bpy.data.objects[source["body"]],
            "source_cloth": bpy.data.objects[source["skirt"]], "target_body": bpy.data.objects[info["body"]]}


def measure(garment: str = "top") -> list[dict]:
    """Fit and drape seconds for each target of the demo's ``garment`` scene (cached)."""
    from cloth_retarget.blender import drape

    facts = open_demo(garment)
    kept = os.environ.get(drape.CACHE_VARIABLE)
    os.environ[drape.CACHE_VARIABLE] = ""  # every drape simulated, none read from the disk
    try:
        drape._SETTLED.clear()  # the source's drape computed here once, for all targets
        return [measure_target(garment, facts, target, first=index == 0)
                for index, target in enumerate(facts["targets"])]
    finally:  # the rest of the bench as it was
        if kept is None:
            del os.environ[drape.CACHE_VARIABLE]
        else:
            os.environ[drape.CACHE_VARIABLE] = kept


def measure_target(garment: str, facts: dict, target: str, first: bool) -> dict:
    """Fit and drape seconds for ``target`` of the open demo scene; the source's drape too, made
    by the ``first`` target's run."""
    import bpy

    from cloth_retarget.blender import fitting
    from cloth_retarget.blender.inputs import Inputs
    from cloth_retarget.blender.jobs import single_job
    from cloth_retarget.blender.stages import Driver
    from cloth_retarget.core.options import RetargetOptions

    scene = bpy.context.scene
    info = facts["characters"][target]
    objects = fit_inputs(facts, target)
    started = time.perf_counter()
    fitted, report = Driver(fitting.fit_target_cloth(scene, objects, 1, f"{info['skirt']} (bench fit)",
                                                   "pin")).run()
    fit_seconds = time.perf_counter() - started
    job = single_job(scene, {**objects, "target_cloth": fitted}, (1, 97), 1,
                     str(REPO / "out" / "bench" / "unused.pc2"), replace(RetargetOptions(), drape=True))
    with Inputs(job, writes_output=False) as inputs:
        draped = inputs.cells[0].drape
    bpy.data.objects.remove(fitted)
    return {"garment": garment, "target": target, "vertices": report.vertices, "fit_s": fit_seconds,
            "drape_s": draped["target_seconds"], "frames": draped["frames"],
            "source_drape_s": draped["source_seconds"] if first else None}


def print_rows(rows: list[dict]) -> None:
    print()
    print("| garment | target | vertices | fit s | target's drape s | fit + drape s (goal < 30 for the top) "
          "| source's drape s (once) |")
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: |")
    for row in rows:
        total = row["fit_s"] + row["drape_s"]
        goal = "" if row["garment"] != "top" else (" (met)" if total < GOAL_SECONDS else " (NOT met)")
        source = "" if row["source_drape_s"] is None else f"{row['source_drape_s']:.1f}"
        print(f"| {row['garment']} | {row['target']} | {row['vertices']} | {row['fit_s']:.1f} | "
              f"{row['drape_s']:.1f} | {total:.1f}{goal} | {source} |")
    print(f"(drapes of {rows[0]['frames']} frames)")


def main(argv: list[str]) -> int:
    import cloth_retarget

    cloth_retarget.register()
    try:
        rows = [row for garment in (argv or ["top", "skirt"]) for row in measure(garment)]
    finally:
        cloth_retarget.unregister()
    print_rows(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
