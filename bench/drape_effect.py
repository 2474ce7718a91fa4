"""``python -m bench.drape_effect [SCENE ...]``: the drape's effect on scenes it was not chosen on
(users' scenes, not the demo's), and the default that follows from it, by kind of target cloth.

Each scene of bench/drape_scenes.py (built once and cached; SCENE: their numbers in the table,
from 1) has each of its garments retargeted through the product's own path
(``runs.retarget``: the PC2 and report a user's run makes) twice: with the default options
(the drape on) and with ``drape=False``, everything else default. A pass over the frames then
reads the re-simulation and both PC2 files and measures the mean distance to the re-simulation
over all vertex-frames, and how far each result's rest frame is from the target cloth as dressed
(mean and max). Stretch (over the source cloth's) and penetration are the runs' own reports. For
two layers, the outer's vertex-frames more than 1 mm inside the inner (docs/method.md's layer
penetration) for the source, the re-simulations and both retargets, each garment retargeted on
its own. Every drape is made anew (settled shapes kept in a folder of this run's), so the drape
seconds printed are its one-time cost. The tables also go to out/bench/drape_effect.md and the
figures to drape_effect.json.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
OUT = REPO / "out" / "bench" / "drape_effect"
#: docs/method.md: a vertex more than this inside the body (or the layer beneath) penetrates it (m).
INSIDE = 1e-3
#: The rest frame's guarantee (docs/method.md): the target cloth as given, within this (m).
REST_GOAL = 1e-3


def run(scene, names: dict[str, str], frames: tuple[int, int], rest: int, drape: bool, output: Path):
    """The product's retarget of one garment, the drape on or off: the job and its report."""
    import bpy

    from cloth_retarget.blender import runs
    from cloth_retarget.blender.jobs import single_job
    from cloth_retarget.blender.stages import Driver
    from cloth_retarget.core.options import ROLE_NAMES, RetargetOptions

    job = single_job(scene, {role: bpy.data.objects[names[role]] for role in ROLE_NAMES}, frames, rest,
                     str(output), replace(RetargetOptions(), drape=drape))
    return job, Driver(runs.retarget(job, rebind=True)).run()


def read_frames(job, resim: str, outputs: dict[str, Path]) -> dict[str, np.ndarray]:
    """Per frame (F, N, 3), world space: the source cloth, the re-simulation and each of
    ``outputs``' PC2 files; and "dressed" (N, 3), the target cloth as dressed at the rest frame."""
    import bpy

    from cloth_retarget.blender.inputs import Inputs
    from cloth_retarget.blender.mesh_io import MeshSample
    from cloth_retarget.core.mesh import to_world
    from cloth_retarget.core.pc2 import read_pc2

    undraped = job.with_options(replace(job.options(job.cells[0]), drape=False))  # the rest shapes as given
    samples = {name: read_pc2(path)[0] for name, path in outputs.items()}
    frames: dict[str, list[np.ndarray]] = {name: [] for name in ("source", "resim", *outputs)}
    reference = bpy.data.objects[resim]
    with Inputs(undraped, writes_output=False, extra=[reference]) as inputs:
        dressed = inputs.cells[0].target_shapes.read.world
        for index, frame in enumerate(job.frames):
            meshes = inputs.read_frame(frame)
            frames["source"].append(meshes.source_cloths[0])
            frames["resim"].append(MeshSample.read(inputs.evaluated(reference), meshes.depsgraph).world)
            for name, pc2 in samples.items():
                frames[name].append(to_world(pc2[index].astype(np.float64),
                                             meshes.targets[0].cloth_matrices[0]))
    return {"dressed": dressed, **{name: np.array(values) for name, values in frames.items()}}


def layer_inside(outer: np.ndarray, inner: np.ndarray, triangles: np.ndarray) -> int:
    """How many of ``outer``'s vertices (N, 3) are more than :data:`INSIDE` inside the ``inner``
    garment (M, 3; ``triangles`` (T, 3)): behind it, the side taken from its vertex normals
    interpolated at the nearest point (found with Blender's BVH tree)."""
    from mathutils.bvhtree import BVHTree

    from cloth_retarget.core.mesh import vertex_normals

    tree = BVHTree.FromPolygons(inner.tolist(), triangles.tolist(), all_triangles=True)
    nearest = np.empty((len(outer), 3))
    hit = np.empty(len(outer), dtype=np.int64)
    for i, point in enumerate(outer.tolist()):  # one query per vertex: there is no bulk call
        location, _, hit[i], _ = tree.find_nearest(point)
        nearest[i] = location
    corners = inner[triangles[hit]]  # (N, 3 corners, 3)
    e1, e2, off = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0], nearest - corners[:, 0]
    d11, d12, d22 = (np.einsum("ij,ij->i", a, b) for a, b in ((e1, e1), (e1, e2), (e2, e2)))
    d1, d2 = np.einsum("ij,ij->i", off, e1), np.einsum("ij,ij->i", off, e2)
    det = np.maximum(d11 * d22 - d12 * d12, 1e-30)
    b1, b2 = (d22 * d1 - d12 * d2) / det, (d11 * d2 - d12 * d1) / det
    weights = np.stack([1.0 - b1 - b2, b1, b2], axis=1)
    normal = np.einsum("nc,nci->ni", weights, vertex_normals(inner, triangles)[triangles[hit]])
    side = np.einsum("ij,ij->i", outer - nearest, normal)
    distance = np.linalg.norm(outer - nearest, axis=1)
    return int(np.count_nonzero((side < 0.0) & (distance > INSIDE)))


def layer_rate(outer: np.ndarray, inner: np.ndarray, triangles: np.ndarray) -> float:
    """The layer penetration rate of an outer garment over an inner one, both (F, N, 3)."""
    inside = sum(layer_inside(o, i, triangles) for o, i in zip(outer, inner))
    return inside / (outer.shape[0] * outer.shape[1])


def measure_scene(number: int, spec, progress) -> list[dict]:
    """Build or reuse scene ``spec``, retarget each of its garments with the drape off and on,
    and measure both; a row per garment."""
    import bpy

    from bench.drape_scenes import cached_scene, quad_triangles

    clock = time.perf_counter()
    blend, facts = cached_scene(spec, progress)
    built = time.perf_counter() - clock
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    scene = bpy.context.scene
    folder = OUT / f"scene{number}"
    folder.mkdir(parents=True, exist_ok=True)
    frames, rest = tuple(facts["frames"]), facts["rest_frame"]
    rows, read = [], {}
    for label, names in facts["garments"].items():
        started = time.perf_counter()
        reports, job = {}, None
        for state in ("off", "on"):
            job, reports[state] = run(scene, names, frames, rest, state == "on",
                                      folder / f"{label}-{state}.pc2")
        read[label] = data = read_frames(job, names["resim"], {state: folder / f"{label}-{state}.pc2"
                                                               for state in reports})
        row = {"scene": number, "case": spec.name, "kind": spec.kind, "garment": label,
               "source": spec.source, "target": spec.target, "vertices": data["dressed"].shape[0],
               "frames": list(frames), "rest_frame": rest, "scene_seconds": built}
        for state, report in reports.items():
            quality = report.rows[0].quality
            distance = np.linalg.norm(data[state] - data["resim"], axis=2)
            offset = np.linalg.norm(data[state][rest - frames[0]] - data["dressed"], axis=1)
            row[state] = {"distance": float(distance.mean()), "rest_mean": float(offset.mean()),
                          "rest_max": float(offset.max()),
                          "stretch": quality["stretch"] / quality["source_stretch"],
                          "penetration": quality["penetration_rate"], "drape": report.rows[0].drape,
                          "seconds": report.seconds["total"]}
        row["change"] = row["on"]["distance"] / row["off"]["distance"] - 1.0
        row["measure_seconds"] = time.perf_counter() - started
        rows.append(row)
        progress(f"{spec.name}, {label}: {100 * row['off']['distance']:.3f} cm without the drape, "
                 f"{100 * row['on']['distance']:.3f} with it ({100 * row['change']:+.1f} %)")
    if "outer" in read:
        triangles = quad_triangles(np.array([p.vertices[:] for p in bpy.data.objects[
            facts["garments"]["inner"]["target_cloth"]].data.polygons]))
        inner, outer = read["inner"], read["outer"]
        rows[-1]["layers"] = {name: layer_rate(outer[name], inner[name], triangles)
                              for name in ("source", "resim", "off", "on")}
    return rows


def _mm(value: float) -> str:
    return f"{1000 * value:.1f}"


def table(rows: list[dict]) -> str:
    """The drape's table, a row per garment, and its one-time cost."""
    lines = ["| # | case | kind | garment, source -> target | drape off: dist to resim cm | drape on: dist "
             "to resim cm | change % | rest-frame offset off / on: mean (max) mm | stretch off / on (x "
             "source) | penetration off / on % | layers: source / resim / off / on % | drape s (source + "
             "target) |",
             "| ---: | --- | --- | --- | ---: | ---: | ---: | --- | --- | --- | --- | ---: |"]
    for row in rows:
        off, on = row["off"], row["on"]
        layers = row.get("layers")
        layer_text = " / ".join(f"{100 * layers[k]:.2f}"
                                for k in ("source", "resim", "off", "on")) if layers else ""
        drape = on["drape"]
        lines.append(
            f"| {row['scene']} | {row['case']} | {row['kind']} | {row['garment']} ({row['vertices']} v), "
            f"{row['source']} -> {row['target']} | {100 * off['distance']:.3f} | {100 * on['distance']:.3f} "
            f"| {100 * row['change']:+.1f} | {_mm(off['rest_mean'])} ({_mm(off['rest_max'])}) / "
            f"{_mm(on['rest_mean'])} ({_mm(on['rest_max'])}) | {off['stretch']:.2f}x / {on['stretch']:.2f}x "
            f"| {100 * off['penetration']:.3f} / {100 * on['penetration']:.3f} | {layer_text} | "
            f"{drape.get('seconds', float('nan')):.1f} ({drape.get('source_seconds', float('nan')):.1f} + "
            f"{drape.get('target_seconds', float('nan')):.1f}) |")
    return "\n".join(lines)


def conclusions(rows: list[dict]) -> list[str]:
    """A line per kind of target cloth: is the drape closer to re-simulation on every garment of
    that kind, does it keep the rest frame (a cloth the user dressed: within :data:`REST_GOAL` of
    it) and the layers apart; the default that follows."""
    lines = []
    for kind in dict.fromkeys(row["kind"] for row in rows):
        mine = [row for row in rows if row["kind"] == kind]
        changes = [row["change"] for row in mine]
        closer = sum(change < 0 for change in changes)
        rest_on = max(row["on"]["rest_mean"] for row in mine)
        rest_off = max(row["off"]["rest_mean"] for row in mine)
        layers = [row["layers"] for row in mine if "layers" in row]
        against = []
        if closer < len(mine):
            against.append(f"further from re-simulation on {len(mine) - closer} of {len(mine)}")
        if kind == "user-dressed" and rest_on > REST_GOAL:
            against.append(f"the rest frame up to {_mm(rest_on)} mm (mean) from the cloth as dressed, over "
                           f"the {_mm(REST_GOAL)} mm goal")
        if any(layer["on"] > layer["off"] for layer in layers):
            against.append("more of the outer layer inside the inner")
        text = (f"{kind}: the drape is closer to re-simulation on {closer} of {len(mine)} garments (change "
                f"{100 * min(changes):+.1f} to {100 * max(changes):+.1f} %, mean "
                f"{100 * np.mean(changes):+.1f} %); the rest frame from the cloth as dressed: up to "
                f"{_mm(rest_off)} mm mean without it, {_mm(rest_on)} mm with it")
        if layers:
            text += "; outer inside the inner " + ", ".join(
                f"{100 * layer['on']:.2f} % with it against {100 * layer['off']:.2f} without "
                f"(source {100 * layer['source']:.2f}, re-simulation {100 * layer['resim']:.2f})"
                for layer in layers)
        lines.append(text
                     + (" -> on by default" if not against else " -> off by default: " + "; ".join(against)))
    return lines


def main(argv: list[str]) -> int:
    import cloth_retarget
    from bench.drape_scenes import SCENES
    from cloth_retarget.blender import drape

    started = time.perf_counter()

    def progress(message: str) -> None:
        print(f"[{time.perf_counter() - started:6.1f} s] {message}", flush=True)

    chosen = [int(arg) for arg in argv] or list(range(1, len(SCENES) + 1))
    OUT.mkdir(parents=True, exist_ok=True)
    cloth_retarget.register()
    rows = []
    try:
        with tempfile.TemporaryDirectory() as drapes:
            os.environ[drape.CACHE_VARIABLE] = drapes  # every drape made, and timed, in this run
            for number in chosen:
                rows += measure_scene(number, SCENES[number - 1], progress)
    finally:
        cloth_retarget.unregister()  # bpy 4.2 crashes at exit with the add-on still registered
    seconds = time.perf_counter() - started
    text = "\n".join([table(rows), "", *conclusions(rows), "", f"(measured in {seconds:.0f} s)"])
    (OUT.parent / "drape_effect.md").write_text(text + "\n")
    (OUT.parent / "drape_effect.json").write_text(json.dumps({"rows": rows, "seconds": seconds}, indent=2,
                                                             default=float))
    print()
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
