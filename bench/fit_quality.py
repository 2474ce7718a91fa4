"""``python -m bench.fit_quality [skirt|top ...]``: Fit Target Cloth against the demo's own fitting,
each measured against its own re-simulation (about 5 minutes a garment; not in ``make bench``).

For each target of the demo: the add-on's Fit Target Cloth of the source garment, and a copy of
the demo's re-simulated garment (the same mesh, cloth settings, skinning and pin group) started
from the fitted shape and baked; our default retargeted onto the demo's hand-fitted garment
(measured against the demo's re-simulation) and onto the fitted one (against its own).
Prints a row per target: stretch over the source's and mean distance to the re-simulation, each
way, the change, and penetration.
"""

import json
import sys
import time
from dataclasses import replace
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import cloth_retarget  # noqa: E402
from cloth_retarget.blender import fitting, pipeline  # noqa: E402
from cloth_retarget.core.options import BindOptions, RetargetOptions  # noqa: E402
from cloth_retarget.core.pc2 import read_pc2  # noqa: E402
from bench.fit_drape import fit_inputs, open_demo  # noqa: E402
from demo.blender_objects import bake  # noqa: E402

OUT = REPO / "out" / "bench"


def world(obj: bpy.types.Object) -> np.ndarray:
    """The evaluated object's vertices (N, 3) in world space, at the current frame."""
    evaluated = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = evaluated.to_mesh()
    positions = np.empty(3 * len(mesh.vertices))
    mesh.vertices.foreach_get("co", positions)
    matrix = np.array(evaluated.matrix_world)
    evaluated.to_mesh_clear()
    return positions.reshape(-1, 3) @ matrix[:3, :3].T + matrix[:3, 3]


def retarget(scene, base: dict, cloth, resim, out: Path) -> dict:
    """Our default without the drape (the fit alone) onto ``cloth``, measured against ``resim``:
    stretch over the source's, distance."""
    job = pipeline.Job(scene=scene, objects={**base, "target_cloth": cloth}, frame_start=1, frame_end=97,
                       rest_frame=1, bind_options=BindOptions(), options=replace(RetargetOptions(), drape=False), pin_group="",
                       output_path=str(out))
    report = pipeline.Task(pipeline.retarget(job, rebind=True)).run()
    samples, matrix = read_pc2(out)[0], np.array(cloth.matrix_world)  # the PC2 is in the cloth's local space
    distances = []
    for index, frame in enumerate(job.frames):
        scene.frame_set(frame)
        retargeted = samples[index] @ matrix[:3, :3].T + matrix[:3, 3]
        distances.append(np.linalg.norm(retargeted - world(resim), axis=1).mean())
    quality = report.quality
    return {"distance_cm": 100 * float(np.mean(distances)), "penetration": quality["penetration_rate"],
            "stretch_x": quality["stretch"] / quality["source_stretch"], "jitter": quality["jitter"]}


def measure(garment: str) -> list[tuple[str, dict, dict]]:
    """(target, the demo's fitting, Fit Target Cloth) measures for each target of ``garment``."""
    facts = open_demo(garment, fitting="hand")
    scene = bpy.context.scene
    rows = []
    for target in facts["targets"]:
        info = facts["characters"][target]
        base = fit_inputs(facts, target)
        scene.frame_set(1)
        started = time.perf_counter()
        fitted, fit_report = fitting.fit_target_cloth(scene, base, 1, f"{info['skirt']} (fitted)", "pin")
        fit_s = time.perf_counter() - started
        # the reference for the fitted cloth: the demo's re-simulated garment started from the fit
        hand_resim = bpy.data.objects[info["skirt_simulated"]]
        resim = hand_resim.copy()
        resim.data = hand_resim.data.copy()
        resim.name = f"{hand_resim.name} from the fit"
        for collection in hand_resim.users_collection:
            collection.objects.link(resim)
        fitted_world, matrix = world(fitted), np.array(resim.matrix_world)
        local = (fitted_world - matrix[:3, 3]) @ np.linalg.inv(matrix[:3, :3]).T
        resim.data.vertices.foreach_set("co", local.ravel())
        resim.data.update()
        sim_s = bake(scene, resim)
        scene.frame_set(1)
        start_gap = np.linalg.norm(world(resim) - fitted_world, axis=1).max()
        hand = retarget(scene, base, bpy.data.objects[info["skirt"]], hand_resim,
                        OUT / f"fit_{garment}_{target}_hand.pc2")
        fit = retarget(scene, base, fitted, resim, OUT / f"fit_{garment}_{target}_fit.pc2")
        print(garment, target, f"fit {fit_s:.2f} s ({fit_report.correspondence}), min distance "
              f"{1000 * fit_report.facts['min_distance']:.1f} mm; its re-simulation {sim_s:.0f} s, starts "
              f"{1000 * start_gap:.2f} mm off the fit", json.dumps({"hand": hand, "fit": fit}), flush=True)
        rows.append((target, hand, fit))
    return rows


def main(argv: list[str]) -> int:
    OUT.mkdir(parents=True, exist_ok=True)
    cloth_retarget.register()
    try:
        results = {garment: measure(garment) for garment in (argv or ["skirt", "top"])}
    finally:
        cloth_retarget.unregister()
    print("| garment, target | demo's fitting: stretch / distance | Fit Target Cloth: stretch / distance | "
          "distance change (goal <= +5 %) | penetration % |")
    print("| --- | --- | --- | ---: | --- |")
    for garment, rows in results.items():
        for target, hand, fit in rows:
            print(f"| {garment}, {target.lower()} | {hand['stretch_x']:.2f}x / {hand['distance_cm']:.3f} cm | "
                  f"{fit['stretch_x']:.2f}x / {fit['distance_cm']:.3f} cm | "
                  f"{100 * (fit['distance_cm'] / hand['distance_cm'] - 1):+.1f} % | "
                  f"{100 * hand['penetration']:.4f} / {100 * fit['penetration']:.4f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
