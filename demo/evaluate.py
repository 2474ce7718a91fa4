"""Measures every method the demo compares, with the same code and on the same frames.

The retargeting variants run through the product's own path (``pipeline.run``, PC2 written);
the baselines are computed here: the naive displacement transfer (the paper's "obvious method"),
the body-oriented cloth alone, and the garment simulated directly on the target (the reference).
One measuring pass then reads every method's cloth per frame and applies METHOD.md's measures,
plus the mean distance to the re-simulation.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import bpy
import numpy as np

from cloth_retarget.blender import binding_store, pipeline
from cloth_retarget.blender.evaluation import Evaluation
from cloth_retarget.blender.mesh_io import body_height, evaluated_mesh, read_topology, to_world
from cloth_retarget.core.body_oriented import body_oriented_cloth
from cloth_retarget.core.detail import DetailMode
from cloth_retarget.core.pc2 import read_pc2
from cloth_retarget.core.quality import QualityAccumulator
from cloth_retarget.core.retarget import RetargetOptions

PAPER = RetargetOptions(detail_mode=DetailMode.WORLD, scale_details=False, self_collision=True,
                        smoothing_passes=0, strain_passes=0)
DEFAULT = RetargetOptions()


@dataclass(frozen=True)
class Method:
    """One way of getting the target cloth: ``kind`` is pipeline, naive, body_oriented or resim."""

    name: str
    kind: str
    options: RetargetOptions | None = None


def ablation_methods() -> list[Method]:
    """Baselines, the paper's method, each change on its own, our default, re-simulation."""
    changes = {
        "paper - self-collision step": {"self_collision": False},
        "paper + scaled details": {"scale_details": True},
        "paper + smoothing": {"smoothing_passes": DEFAULT.smoothing_passes},
        "paper + strain passes": {"strain_passes": DEFAULT.strain_passes},
        "paper + local details": {"detail_mode": DetailMode.LOCAL},
    }
    methods = [Method("naive displacement", "naive"), Method("body-oriented only", "body_oriented"),
               Method("paper", "pipeline", PAPER)]
    methods += [Method(name, "pipeline", replace(PAPER, **change)) for name, change in changes.items()]
    methods += [Method("ours (default)", "pipeline", DEFAULT), Method("re-simulation", "resim")]
    return methods


@dataclass
class MethodResult:
    quality: dict
    distance_to_resim: float  #: mean over vertices and frames, scene units
    seconds_per_frame: float  #: marginal cost, see notes in the report
    stage_seconds: dict = field(default_factory=dict)
    per_frame: dict = field(default_factory=dict)


def job_for(scene: bpy.types.Scene, names: dict[str, str], frames: tuple[int, int], rest: int,
            method: Method, output: Path) -> pipeline.Job:
    return pipeline.Job(
        scene=scene, **{role: bpy.data.objects[name] for role, name in names.items()},
        frame_start=frames[0], frame_end=frames[1], rest_frame=rest, k=6, max_distance=0.1,
        options=method.options or DEFAULT, pin_group="", output_path=str(output),
    )


def evaluate_target(scene: bpy.types.Scene, names: dict[str, str], resim_name: str | None,
                    frames: tuple[int, int], rest: int, methods: list[Method], out_dir: Path,
                    resim_seconds_per_frame: float | None, progress=print) -> dict[str, MethodResult]:
    """Run and measure ``methods`` for one target; the default method's PC2 is left playing."""
    out_dir.mkdir(parents=True, exist_ok=True)
    first = next(m for m in methods if m.kind == "pipeline")
    job = job_for(scene, names, frames, rest, first, out_dir / "unused.pc2")
    bind_summary = pipeline.bind(job)
    reports, outputs = {}, {}
    # the default runs last, so its Mesh Cache modifier is the one left on the target cloth
    ordered = sorted((m for m in methods if m.kind == "pipeline"), key=lambda m: m.options == DEFAULT)
    for method in ordered:
        outputs[method.name] = out_dir / f"{method.name.replace(' ', '_').replace('+', 'plus')}.pc2"
        method_job = job_for(scene, names, frames, rest, method, outputs[method.name])
        reports[method.name] = pipeline.Task(pipeline.run(method_job)).run()
        progress(f"demo: {names['target_body']}: {method.name}: "
                 f"{1000 * reports[method.name].seconds['total'] / len(method_job.frames):.1f} ms/frame")
    baseline_seconds: dict[str, float] = {}
    measured = measure(job, methods, outputs, resim_name, baseline_seconds)
    results = {}
    count = frames[1] - frames[0] + 1
    for method in methods:
        quality, distance, per_frame = measured[method.name]
        if method.kind == "pipeline":
            seconds = reports[method.name].seconds
            per_frame_cost = (seconds["total"] - seconds.get("setup", 0.0)) / count
            stages = {k: v / count for k, v in seconds.items() if k not in ("total", "setup", "finish")}
        elif method.kind == "resim":
            per_frame_cost, stages = resim_seconds_per_frame or float("nan"), {}
        else:
            per_frame_cost, stages = baseline_seconds[method.name] / count, {}
        results[method.name] = MethodResult(quality, distance, per_frame_cost, stages, per_frame)
    results["_bind"] = bind_summary
    return results


def measure(job: pipeline.Job, methods: list[Method], outputs: dict[str, Path],
            resim_name: str | None, baseline_seconds: dict[str, float]) -> dict:
    """One pass over the frames: every method's cloth, measured the same way."""
    scene = job.scene
    stored = binding_store.load(scene)
    samples = {name: read_pc2(path)[0] for name, path in outputs.items()}
    resim = bpy.data.objects[resim_name] if resim_name else None
    objects = {**job.objects, **({"resim": resim} if resim is not None else {})}
    with pipeline.own_cache_muted(job.target_cloth), Evaluation(scene, objects) as evaluation:
        read = evaluation.object
        depsgraph = evaluation.go(job.rest_frame)
        topology = {role: read_topology(evaluated_mesh(read(role), depsgraph)) for role in job.objects}
        rest = {role: pipeline.MeshSample.read(read(role), depsgraph) for role in job.objects}
        edges = topology["source_cloth"].edges
        accumulators = {
            m.name: QualityAccumulator(edges, rest["target_cloth"].world, rest["source_cloth"].world,
                                       body_height(rest["target_body"].world),
                                       body_height(rest["source_body"].world))
            for m in methods if m.kind != "resim" or resim is not None
        }
        distance = {name: 0.0 for name in accumulators}
        hints: dict[str, np.ndarray] = {}  # each method's last nearest triangles: faster queries
        for index, frame in enumerate(job.frames):
            depsgraph = evaluation.go(frame)
            source_body = pipeline.MeshSample.read(read("source_body"), depsgraph).world
            source_cloth = pipeline.MeshSample.read(read("source_cloth"), depsgraph).world
            target_body = pipeline.MeshSample.read(read("target_body"), depsgraph)
            target_matrix = pipeline.MeshSample.read(read("target_cloth"), depsgraph).matrix
            surface = pipeline.body_surface(read("target_body"), depsgraph, topology["target_body"], target_body)
            bo_source = body_oriented_cloth(stored.source, source_body, topology["source_body"].triangles)
            bo_target = body_oriented_cloth(stored.target, target_body.world, topology["target_body"].triangles)
            clock = time.perf_counter()
            clothes = {"naive displacement": rest["target_cloth"].world + source_cloth - rest["source_cloth"].world}
            baseline_seconds["naive displacement"] = baseline_seconds.get("naive displacement", 0.0) + time.perf_counter() - clock
            clothes["body-oriented only"] = bo_target
            for name, frames_of in samples.items():
                clothes[name] = to_world(frames_of[index].astype(np.float64), target_matrix)
            reference = pipeline.MeshSample.read(read("resim"), depsgraph).world if resim is not None else None
            if reference is not None:
                clothes["re-simulation"] = reference
            for name, cloth in clothes.items():
                _, _, signed, hints[name] = surface.sample(cloth, hints.get(name))
                accumulators[name].add_frame(cloth, signed, bo_target, source_cloth, bo_source)
                if reference is not None:
                    distance[name] += float(np.linalg.norm(cloth - reference, axis=1).mean())
    baseline_seconds.setdefault("body-oriented only", 0.0)
    count = len(job.frames)
    return {name: (acc.summary(), distance[name] / count if resim is not None else float("nan"),
                   acc.per_frame) for name, acc in accumulators.items()}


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
