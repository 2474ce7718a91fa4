"""Measures every method the demo compares, with the same code and on the same frames.

Our default runs through the product's own path (``runs.retarget``: PC2 written, Mesh Cache
modifier left on the target cloth, body-oriented shape-key caches baked), timed as a user would
see it. Then one pass over the frames evaluates the scene once per frame and, on the same
evaluated meshes and the same BVH tree, runs the core's retargeter with each variant's options
(the paper's method and each change on its own), computes the baselines (the naive displacement
transfer, the paper's "obvious method", and the body-oriented cloth alone) and reads the garment
simulated directly on the target (the reference); every method's cloth is measured the same way
(docs/method.md's measures, plus the mean distance to the re-simulation, over the whole garment and
over named regions of it). The ablation's drape row (our default with the drape switched the
other way) has rest shapes and a binding of its own: it is computed in a second pass. Stretch is
measured against the cloths' own rest lengths throughout, drape or not.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import bpy
import numpy as np

from cloth_retarget.blender import bindings, run, runs
from cloth_retarget.blender.inputs import CellInputs, Inputs
from cloth_retarget.blender.jobs import Job, single_job
from cloth_retarget.blender.mesh_io import MeshSample
from cloth_retarget.blender.stages import Driver
from cloth_retarget.core.mesh import to_world
from cloth_retarget.core.options import DetailMode, RetargetOptions
from cloth_retarget.core.pc2 import read_pc2
from cloth_retarget.core.quality import QualityAccumulator, body_height, per_frame
from demo.bounds import transfer_bounds

PAPER = RetargetOptions(detail_mode=DetailMode.WORLD, scale_details=False, self_collision=True,
                        smoothing_passes=0, strain_passes=0, body_oriented_smoothing=0, drape=False)
DEFAULT = RetargetOptions()


@dataclass(frozen=True)
class Method:
    """One way of getting the target cloth: ``kind`` is product (our default through the add-on's
    path), variant (the core with other options), naive, body_oriented or resim."""

    name: str
    kind: str
    options: RetargetOptions | None = None


def ablation_methods() -> list[Method]:
    """Baselines, the paper's method, each change on its own, our default, re-simulation."""
    changes = {
        "paper - self-collision step": {"self_collision": False},
        "paper + scaled details": {"scale_details": True},
        "paper + smoothed body-oriented": {"body_oriented_smoothing": DEFAULT.body_oriented_smoothing},
        "paper + smoothing": {"smoothing_passes": DEFAULT.smoothing_passes},
        "paper + strain passes": {"strain_passes": DEFAULT.strain_passes},
        "paper + local details": {"detail_mode": DetailMode.LOCAL},
    }
    methods = [Method("naive displacement", "naive"), Method("body-oriented only", "body_oriented"),
               Method("paper", "variant", PAPER)]
    methods += [Method(name, "variant", replace(PAPER, **change)) for name, change in changes.items()]
    methods += [Method("ours - drape" if DEFAULT.drape else "ours + drape", "drape",
                       replace(DEFAULT, drape=not DEFAULT.drape))]
    methods += [Method("ours (default)", "product", DEFAULT), Method("re-simulation", "resim")]
    return methods


def chest(rest_cloth: np.ndarray, rest_body: np.ndarray) -> np.ndarray:
    """The garment's vertices (N,) bool over the chest, on the source at rest: in front of the
    body (MakeHuman's face -y), from 0.68 to 0.80 of its height up, within 6 % of the height of
    its middle across. The same vertices on every target (the garment is one mesh)."""
    height, ground = float(np.ptp(rest_body[:, 2])), float(rest_body[:, 2].min())
    centre = rest_body.mean(axis=0)
    up = (rest_cloth[:, 2] - ground) / height
    return (up > 0.68) & (up < 0.80) & (rest_cloth[:, 1]
                                        < centre[1]) & (np.abs(rest_cloth[:, 0] - centre[0]) < 0.06 * height)


#: The regions each garment's report measures the distance to re-simulation over, apart.
REGIONS = {"top": {"chest": chest}, "skirt": {}}


@dataclass
class MethodResult:
    quality: dict
    distance_to_resim: float  #: mean over vertices and frames, scene units
    #: seconds per frame of the method's own steps, the scene's evaluation excluded (shared)
    compute_seconds_per_frame: float
    stage_seconds: dict = field(default_factory=dict)
    per_frame: dict = field(default_factory=dict)
    #: mean distance to the re-simulation over each region (REGIONS), scene units
    region_distances: dict = field(default_factory=dict)


@dataclass
class TargetResult:
    methods: dict[str, MethodResult]
    product_seconds_per_frame: float  #: our default through runs.retarget, everything included
    evaluation_seconds_per_frame: float  #: evaluating and reading the scene, BVH tree included
    resimulation_seconds_per_frame: float
    bind: dict  #: what the binding says of itself (corresponding faces, out of reach, warnings)
    #: our default's transfer and the lower bounds of its family (see bounds.py), scene units
    bounds: dict[str, float] = field(default_factory=dict)


def job_for(scene: bpy.types.Scene, names: dict[str, str], frames: tuple[int, int], rest: int,
            options: RetargetOptions, output: Path) -> Job:
    return single_job(scene, {role: bpy.data.objects[name] for role, name in names.items()}, frames, rest,
                      str(output), options)


def evaluate_target(scene: bpy.types.Scene, names: dict[str, str], resim_name: str | None,
                    frames: tuple[int, int], rest: int, methods: list[Method], output: Path,
                    resim_seconds_per_frame: float | None, progress=print, regions: dict | None = None
                    ) -> TargetResult:
    """Run and measure ``methods`` for one target; our default's PC2 is left playing."""
    job = job_for(scene, names, frames, rest, DEFAULT, output)
    stored = Driver(bindings.bind(job)).run()
    bind = {"corresponding_faces": stored.corresponding_faces, "out_of_reach": stored.out_of_reach,
            "warnings": list(stored.warnings)}
    report = Driver(runs.retarget(job, bake_caches=True)).run()
    count = len(job.frames)
    product = (report.seconds["total"] - report.seconds.get("setup", 0.0)
               - report.seconds.get("shape_keys", 0.0) - report.seconds.get("finish", 0.0)) / count
    progress(f"demo: {names['target_body']}: ours through the add-on: {1000 * product:.1f} ms/frame")
    measured, evaluation_seconds, bounds = measure(job, methods, output, resim_name, regions or {})
    results = {}
    for method in methods:
        quality, distance, per_frame, seconds, region_distances = measured[method.name]
        stages = {}
        if method.kind == "product":
            stages = {k: v / count for k, v in report.seconds.items()
                      if k not in ("total", "setup", "finish", "shape_keys")}
            seconds = sum(stages.get(k, 0.0) for k in ("body_oriented", "body_oriented_smoothing", "detail",
                                                       "self_collision", "body_collision"))
        elif method.kind == "resim":
            seconds = resim_seconds_per_frame or float("nan")
        results[method.name] = MethodResult(quality, distance, seconds, stages, per_frame, region_distances)
    return TargetResult(results, product, evaluation_seconds, resim_seconds_per_frame or float("nan"), bind,
                        bounds)


def measure(job: Job, methods: list[Method], product_output: Path, resim_name: str | None,
            regions: dict | None = None) -> tuple[dict, float, dict[str, float]]:
    """One pass over the frames: every method's cloth, computed and measured the same way.

    Returns per method (quality summary, mean distance to the re-simulation, per-frame measures,
    compute seconds per frame, mean distance over each of ``regions`` (name -> a function of the
    source cloth and body at rest giving the vertices)), the shared evaluation's seconds per
    frame, and our default's transfer bounds (:func:`~.bounds.transfer_bounds`; empty without a
    re-simulation). The drape methods take a second pass of their own (:func:`_measure_drape`).
    """
    regions = regions or {}
    product_samples = read_pc2(product_output)[0]
    resim = bpy.data.objects[resim_name] if resim_name else None
    extra = [resim] if resim is not None else []
    undraped = job.with_options(replace(job.options(job.cells[0]), drape=False))  # the variants' rest shapes
    with Inputs(undraped, writes_output=False, extra=extra) as inputs:
        (cell,) = inputs.cells
        rest = {role: mesh.sample for role, mesh in cell.meshes.items()}
        masks = {name: pick(rest["source_cloth"].world, rest["source_body"].world)
                 for name, pick in regions.items()}
        (stored,) = Driver(bindings.make_bindings(inputs)).run()  # undraped, whatever our default does
        variants = {m.name: run.make_retargeter(cell, stored, m.options) for m in methods
                    if m.kind == "variant"}
        base = run.make_retargeter(cell, stored, PAPER)  # unsmoothed body-oriented cloth
        # its transfer, for the bounds
        ours = run.make_retargeter(cell, stored, replace(DEFAULT, drape=False))
        transfer: dict[str, list[np.ndarray]] = {"body_oriented_target": [], "details": [], "resim": []}
        measures = {m.name: _Measures(cell, masks) for m in methods
                    if m.kind not in ("drape", "resim") or (m.kind == "resim" and resim is not None)}
        compute = {name: 0.0 for name in measures}
        evaluation_seconds = 0.0
        for index, frame in enumerate(job.frames):
            clock = time.perf_counter()
            meshes = inputs.read_frame(frame)
            source_body, source_cloth, target_body = (meshes.source_body, meshes.source_cloths[0],
                                                      meshes.targets[0].body)
            surface = inputs.body_surface(meshes, 0)
            reference = (MeshSample.read(inputs.evaluated(resim), meshes.depsgraph).world
                         if resim is not None else None)
            evaluation_seconds += time.perf_counter() - clock
            clock = time.perf_counter()
            bo_source, bo_target = base.body_oriented(source_body, target_body.world)
            body_oriented_seconds = time.perf_counter() - clock
            clock = time.perf_counter()
            clothes = {"naive displacement": rest["target_cloth"].world + source_cloth
                       - rest["source_cloth"].world}
            compute["naive displacement"] += time.perf_counter() - clock
            clothes["body-oriented only"] = bo_target
            compute["body-oriented only"] += body_oriented_seconds
            for name, retargeter in variants.items():
                clock = time.perf_counter()
                clothes[name] = retargeter.frame(source_body, source_cloth, surface).cloth
                compute[name] += time.perf_counter() - clock
            clothes["ours (default)"] = to_world(product_samples[index].astype(np.float64),
                                                 meshes.targets[0].cloth_matrices[0])
            if reference is not None:
                clothes["re-simulation"] = reference
                # the paper's body-oriented cloths are the unsmoothed ones: smoothed, not computed again
                ours_source, ours_target = ours.smooth_body_oriented(bo_source, bo_target)
                transfer["body_oriented_target"].append(ours_target)
                transfer["details"].append(ours.details(source_cloth, ours_source, ours_target))
                transfer["resim"].append(reference)
            for name, cloth in clothes.items():
                measures[name].add(frame, cloth, surface, bo_target, source_cloth, bo_source, reference)
    count = len(job.frames)
    results = {name: measure.result(compute[name] / count) for name, measure in measures.items()}
    for method in methods:
        if method.kind == "drape":
            results[method.name] = _measure_drape(job, method.options, resim, masks)
    return (results, evaluation_seconds / count,
            transfer_bounds(*(np.array(transfer[k]) for k in ("body_oriented_target", "details", "resim")))
            if resim is not None else {})


class _Measures:
    """One method's measures, frame by frame: docs/method.md's (against the cloths' own rest lengths),
    the distance to the re-simulation, over the garment and each region."""

    def __init__(self, cell: CellInputs, masks: dict[str, np.ndarray]):
        rest = {role: mesh.sample for role, mesh in cell.meshes.items()}  # as read, not as draped
        self.accumulator = QualityAccumulator(
            cell.meshes["source_cloth"].topology.edges, rest["target_cloth"].world,
            rest["source_cloth"].world,
            body_height(rest["target_body"].world), body_height(rest["source_body"].world))
        self.masks = masks
        self.distance = 0.0
        self.regions = {name: 0.0 for name in masks}
        self.frames = 0
        self.referenced = False  # a re-simulation to be measured against
        self.hint: np.ndarray | None = None  # the last nearest triangles: faster queries

    def add(self, frame: int, cloth: np.ndarray, surface, bo_target: np.ndarray, source_cloth: np.ndarray,
            bo_source: np.ndarray, reference: np.ndarray | None) -> None:
        _, _, signed, self.hint = surface.sample(cloth, self.hint)
        self.accumulator.add_frame(frame, cloth, signed, bo_target, source_cloth, bo_source)
        self.frames += 1
        if reference is not None:
            self.referenced = True
            distance = np.linalg.norm(cloth - reference, axis=1)
            self.distance += float(distance.mean())
            for name, mask in self.masks.items():
                self.regions[name] += float(distance[mask].mean())

    def result(self, seconds_per_frame: float) -> tuple:
        frames, acc, nan = max(self.frames, 1), self.accumulator, float("nan")
        return (acc.summary(), self.distance / frames if self.referenced else nan,
                per_frame(acc.finish(), acc.vertices), seconds_per_frame,
                {name: value / frames if self.referenced else nan for name, value in self.regions.items()})


def _measure_drape(job: Job, options: RetargetOptions, resim, masks: dict[str, np.ndarray]) -> tuple:
    """Our default with the drape the other way: its own rest shapes, binding and pass."""
    with Inputs(job.with_options(options), writes_output=False,
                extra=[resim] if resim is not None else []) as inputs:
        (cell,) = inputs.cells
        retargeter = run.make_retargeter(cell, Driver(bindings.make_bindings(inputs)).run()[0], options)
        measures = _Measures(cell, masks)
        seconds = 0.0
        for frame in job.frames:
            meshes = inputs.read_frame(frame)
            surface = inputs.body_surface(meshes, 0)
            reference = (MeshSample.read(inputs.evaluated(resim), meshes.depsgraph).world
                         if resim is not None else None)
            clock = time.perf_counter()
            result = retargeter.frame(meshes.source_body, meshes.source_cloths[0], surface)
            seconds += time.perf_counter() - clock
            measures.add(frame, result.cloth, surface, result.body_oriented_target, meshes.source_cloths[0],
                         result.body_oriented_source, reference)
    return measures.result(seconds / len(job.frames))


def surface_deform_seconds_per_frame(scene: bpy.types.Scene, cloth_name: str, body_name: str,
                                     frames: tuple[int, int], rest: int) -> float:
    """Blender's own Surface Deform modifier on the same garment and body: its evaluation time
    per frame (the modifier's own ``execution_time``), on a temporary copy of the garment."""
    cloth = bpy.data.objects[cloth_name]
    copy = cloth.copy()
    copy.data = cloth.data.copy()
    copy.modifiers.clear()
    scene.collection.objects.link(copy)
    try:
        modifier = copy.modifiers.new("Surface Deform", "SURFACE_DEFORM")
        modifier.target = bpy.data.objects[body_name]
        frame_before = scene.frame_current
        try:
            scene.frame_set(rest)
            with bpy.context.temp_override(object=copy, active_object=copy):
                bpy.ops.object.surfacedeform_bind(modifier=modifier.name)
            total = 0.0
            for frame in range(frames[0], frames[1] + 1):
                scene.frame_set(frame)
                evaluated = copy.evaluated_get(bpy.context.evaluated_depsgraph_get())
                total += evaluated.modifiers[modifier.name].execution_time
        finally:
            scene.frame_set(frame_before)
        return total / (frames[1] - frames[0] + 1)
    finally:
        mesh = copy.data
        bpy.data.objects.remove(copy)
        bpy.data.meshes.remove(mesh)
