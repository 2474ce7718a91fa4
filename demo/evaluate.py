"""Measures every method the demo compares, with the same code and on the same frames.

Our default runs through the product's own path (``pipeline.retarget``: PC2 written, Mesh Cache
modifier left on the target cloth, body-oriented shape-key caches baked), timed as a user would
see it. Then one pass over the frames evaluates the scene once per frame and, on the same
evaluated meshes and the same BVH tree, runs the core's retargeter with each variant's options
(the paper's method and each change on its own), computes the baselines (the naive displacement
transfer, the paper's "obvious method", and the body-oriented cloth alone) and reads the garment
simulated directly on the target (the reference); every method's cloth is measured the same way
(METHOD.md's measures, plus the mean distance to the re-simulation).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import bpy
import numpy as np

from cloth_retarget.blender import binding_store, pipeline
from cloth_retarget.blender.mesh_io import MeshSample
from cloth_retarget.core.mesh import to_world
from cloth_retarget.core.options import BindOptions, DetailMode, RetargetOptions
from cloth_retarget.core.pc2 import read_pc2
from cloth_retarget.core.quality import QualityAccumulator, body_height, per_frame

from demo.bounds import transfer_bounds

PAPER = RetargetOptions(detail_mode=DetailMode.WORLD, scale_details=False, self_collision=True,
                        smoothing_passes=0, strain_passes=0, body_oriented_smoothing=0)
DEFAULT = RetargetOptions()


@dataclass(frozen=True)
class Method:
    """One way of getting the target cloth: ``kind`` is product (our default through the add-on's
    pipeline), variant (the core with other options), naive, body_oriented or resim."""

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
    methods += [Method("ours (default)", "product", DEFAULT), Method("re-simulation", "resim")]
    return methods


@dataclass
class MethodResult:
    quality: dict
    distance_to_resim: float  #: mean over vertices and frames, scene units
    #: seconds per frame of the method's own steps, the scene's evaluation excluded (shared)
    compute_seconds_per_frame: float
    stage_seconds: dict = field(default_factory=dict)
    per_frame: dict = field(default_factory=dict)


@dataclass
class TargetResult:
    methods: dict[str, MethodResult]
    product_seconds_per_frame: float  #: our default through pipeline.retarget, everything included
    evaluation_seconds_per_frame: float  #: evaluating and reading the scene, BVH tree included
    resimulation_seconds_per_frame: float
    bind: dict  #: what the binding says of itself (corresponding faces, out of reach, warnings)
    #: our default's transfer and the lower bounds of its family (see bounds.py), scene units
    bounds: dict[str, float] = field(default_factory=dict)


def job_for(scene: bpy.types.Scene, names: dict[str, str], frames: tuple[int, int], rest: int,
            options: RetargetOptions, output: Path) -> pipeline.Job:
    return pipeline.Job(
        scene=scene, objects={role: bpy.data.objects[name] for role, name in names.items()},
        frame_start=frames[0], frame_end=frames[1], rest_frame=rest, bind_options=BindOptions(),
        options=options, pin_group="", output_path=str(output),
    )


def evaluate_target(scene: bpy.types.Scene, names: dict[str, str], resim_name: str | None,
                    frames: tuple[int, int], rest: int, methods: list[Method], output: Path,
                    resim_seconds_per_frame: float | None, progress=print) -> TargetResult:
    """Run and measure ``methods`` for one target; our default's PC2 is left playing."""
    job = job_for(scene, names, frames, rest, DEFAULT, output)
    stored = pipeline.bind(job)
    bind = {"corresponding_faces": stored.corresponding_faces, "out_of_reach": stored.out_of_reach,
            "warnings": list(stored.warnings)}
    report = pipeline.Task(pipeline.retarget(job, bake_caches=True)).run()
    count = len(job.frames)
    product = (report.seconds["total"] - report.seconds.get("setup", 0.0)
               - report.seconds.get("shape_keys", 0.0) - report.seconds.get("finish", 0.0)) / count
    progress(f"demo: {names['target_body']}: ours through the add-on: {1000 * product:.1f} ms/frame")
    measured, evaluation_seconds, bounds = measure(job, methods, output, resim_name)
    results = {}
    for method in methods:
        quality, distance, per_frame, seconds = measured[method.name]
        stages = {}
        if method.kind == "product":
            stages = {k: v / count for k, v in report.seconds.items()
                      if k not in ("total", "setup", "finish", "shape_keys")}
            seconds = sum(stages.get(k, 0.0) for k in ("body_oriented", "body_oriented_smoothing", "detail",
                                                       "self_collision", "body_collision"))
        elif method.kind == "resim":
            seconds = resim_seconds_per_frame or float("nan")
        results[method.name] = MethodResult(quality, distance, seconds, stages, per_frame)
    return TargetResult(results, product, evaluation_seconds, resim_seconds_per_frame or float("nan"), bind,
                        bounds)


def measure(job: pipeline.Job, methods: list[Method], product_output: Path, resim_name: str | None
            ) -> tuple[dict, float, dict[str, float]]:
    """One pass over the frames: every method's cloth, computed and measured the same way.

    Returns per method (quality summary, mean distance to the re-simulation, per-frame measures,
    compute seconds per frame), the shared evaluation's seconds per frame, and our default's
    transfer bounds (:func:`~.bounds.transfer_bounds`; empty without a re-simulation).
    """
    stored = binding_store.load(job.scene)
    product_samples = read_pc2(product_output)[0]
    resim = bpy.data.objects[resim_name] if resim_name else None
    with pipeline.Inputs(job, writes_output=False, extra={"resim": resim} if resim is not None else {}) as inputs:
        topology, rest = inputs.topology, inputs.rest
        variants = {m.name: pipeline.make_retargeter(inputs, stored, m.options)
                    for m in methods if m.kind == "variant"}
        base = pipeline.make_retargeter(inputs, stored, PAPER)  # unsmoothed body-oriented cloth
        ours = pipeline.make_retargeter(inputs, stored, DEFAULT)  # its transfer, for the bounds
        transfer: dict[str, list[np.ndarray]] = {"body_oriented_target": [], "details": [], "resim": []}
        accumulators = {
            m.name: QualityAccumulator(topology["source_cloth"].edges, rest["target_cloth"].world,
                                       rest["source_cloth"].world, body_height(rest["target_body"].world),
                                       body_height(rest["source_body"].world))
            for m in methods if m.kind != "resim" or resim is not None
        }
        distance = {name: 0.0 for name in accumulators}
        compute = {name: 0.0 for name in accumulators}
        hints: dict[str, np.ndarray] = {}  # each method's last nearest triangles: faster queries
        evaluation_seconds = 0.0
        for index, frame in enumerate(job.frames):
            clock = time.perf_counter()
            meshes = inputs.read_frame(frame)
            source_body, source_cloth, target_body = meshes.source_body, meshes.source_cloth, meshes.target_body
            surface = inputs.body_surface(meshes)
            reference = (MeshSample.read(inputs.evaluation.object("resim"), meshes.depsgraph).world
                         if resim is not None else None)
            evaluation_seconds += time.perf_counter() - clock
            clock = time.perf_counter()
            bo_source, bo_target = base.body_oriented(source_body, target_body.world)
            body_oriented_seconds = time.perf_counter() - clock
            clock = time.perf_counter()
            clothes = {"naive displacement": rest["target_cloth"].world + source_cloth - rest["source_cloth"].world}
            compute["naive displacement"] += time.perf_counter() - clock
            clothes["body-oriented only"] = bo_target
            compute["body-oriented only"] += body_oriented_seconds
            for name, retargeter in variants.items():
                clock = time.perf_counter()
                clothes[name] = retargeter.frame(source_body, source_cloth, surface).cloth
                compute[name] += time.perf_counter() - clock
            clothes["ours (default)"] = to_world(product_samples[index].astype(np.float64), meshes.target_cloth_matrix)
            if reference is not None:
                clothes["re-simulation"] = reference
                # the paper's body-oriented cloths are the unsmoothed ones: smoothed, not computed again
                ours_source, ours_target = ours.smooth_body_oriented(bo_source, bo_target)
                transfer["body_oriented_target"].append(ours_target)
                transfer["details"].append(ours.details(source_cloth, ours_source, ours_target))
                transfer["resim"].append(reference)
            for name, cloth in clothes.items():
                _, _, signed, hints[name] = surface.sample(cloth, hints.get(name))
                accumulators[name].add_frame(frame, cloth, signed, bo_target, source_cloth, bo_source)
                if reference is not None:
                    distance[name] += float(np.linalg.norm(cloth - reference, axis=1).mean())
    count = len(job.frames)
    return ({name: (acc.summary(), distance[name] / count if resim is not None else float("nan"),
                    per_frame(acc.finish(), acc.vertices), compute[name] / count) for name, acc in accumulators.items()},
            evaluation_seconds / count,
            transfer_bounds(*(np.array(transfer[k]) for k in ("body_oriented_target", "details", "resim")))
            if resim is not None else {})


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
