"""The one path the N-panel and the command line share: check a job, bind, bake, retarget.

Every command opens the job's :class:`Inputs` once: each input checked and read at the rest
frame before anything is written. :func:`bake` and :func:`retarget` are generators that yield
:class:`Progress` after every frame, so the UI can draw progress and cancel between frames;
:class:`Task` drives them. Whatever happens, the user's scene is left as it was (evaluation.py),
files appear whole or not at all (core/files.py), and shape-key caches and a new binding are
stored only once the run is complete.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
import tempfile
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Generator

import bpy
import numpy as np

from ..core.binding import bind as bind_cloth, bind_like
from ..core.checks import body_warnings, first_non_finite
from ..core.chunks import Chunk, ChunkFolder, plan_chunks, processes_for
from ..core.collision import BodySurface
from ..core.files import Outputs
from ..core.mesh import to_local
from ..core.options import (ROLE_NAMES, ROLES, BindOptions, OptionError, RetargetOptions, RunOptions,
                            as_plain, option_specs, options_from)
from ..core.pc2 import PC2Writer, read_pc2
from ..core.quality import QualityAccumulator, Records, body_height, join, per_frame
from ..core.quality import summary as quality_summary
from ..core.retarget import FrameResult, RestState, Retargeter
from ..core.topology import Topology
from . import binding_store, mesh_cache
from .binding_store import StoredBinding
from .evaluation import Evaluation
from .mesh_io import MeshSample, evaluated_mesh, read_topology, world_matrix, world_normals
from .proximity import BVHFirstHits, BVHNearestTriangles
from .shape_key_cache import ShapeKeyCache

LABELS = {role.name: role.label.lower() for role in ROLES}
#: Detail vectors shorter than this cannot pierce anything but their own triangles (scene units).
SELF_COLLISION_MIN_DETAIL = 1e-3


class RetargetError(Exception):
    """A problem with the user's input, said in one line that names it."""


@dataclass(frozen=True)
class Progress:
    stage: str
    done: int
    total: int


@dataclass(frozen=True)
class Job:
    """Everything one run needs, as the scene's settings say (see properties.py)."""

    scene: bpy.types.Scene
    objects: dict[str, bpy.types.Object | None]  #: by role name (core.options.ROLE_NAMES)
    frame_start: int
    frame_end: int
    rest_frame: int
    bind_options: BindOptions
    options: RetargetOptions
    pin_group: str
    output_path: str
    run_options: RunOptions = RunOptions()

    @property
    def frames(self) -> range:
        return range(self.frame_start, self.frame_end + 1)

    def name(self, role: str) -> str:
        """``source body 'Woman'``: how messages name a role's object."""
        return f"{LABELS[role]} '{self.objects[role].name}'"


def job_from_scene(scene: bpy.types.Scene) -> Job:
    """The job the scene's Cloth Retarget settings describe."""
    settings = scene.cloth_retarget
    try:
        bind_options, options, run_options = options_from(
            {spec.name: getattr(settings, spec.name) for spec in option_specs()})
    except OptionError as error:
        raise RetargetError(str(error)) from None
    return Job(
        scene=scene, objects={role: getattr(settings, role) for role in ROLE_NAMES},
        frame_start=settings.frame_start, frame_end=settings.frame_end, rest_frame=settings.rest_frame,
        bind_options=bind_options, options=options, pin_group=settings.pin_group,
        output_path=bpy.path.abspath(settings.output_path), run_options=run_options,
    )


# --- checks -----------------------------------------------------------------------------------


def check_job(job: Job, writes_output: bool) -> None:
    """Raise :class:`RetargetError` naming the first problem of ``job`` that can be seen without
    evaluating the scene; change nothing."""
    seen: dict[str, str] = {}
    for role in ROLE_NAMES:
        obj = job.objects[role]
        if obj is None:
            raise RetargetError(f"no {LABELS[role]} set")
        if obj.type != "MESH":
            raise RetargetError(f"{job.name(role)} is not a mesh (it is a {obj.type.lower()})")
        if obj.name in seen:
            raise RetargetError(f"'{obj.name}' is both the {seen[obj.name]} and the {LABELS[role]}")
        seen[obj.name] = LABELS[role]
    scene = job.scene
    if job.frame_end < job.frame_start:
        raise RetargetError(f"frame range {job.frame_start}..{job.frame_end} is empty")
    if job.frame_start < scene.frame_start or job.frame_end > scene.frame_end:
        raise RetargetError(
            f"frame range {job.frame_start}..{job.frame_end} is outside the scene's "
            f"{scene.frame_start}..{scene.frame_end}"
        )
    if not job.frame_start <= job.rest_frame <= job.frame_end:
        raise RetargetError(
            f"rest frame {job.rest_frame} is outside the frame range {job.frame_start}..{job.frame_end}"
        )
    if job.pin_group and job.pin_group not in job.objects["source_cloth"].vertex_groups:
        raise RetargetError(f"{job.name('source_cloth')} has no vertex group '{job.pin_group}'")
    if writes_output:
        check_writable(job.output_path, "output")


def check_writable(path: str, what: str) -> None:
    """Raise unless a file can be created at ``path`` (without creating it)."""
    if not path or path.startswith("//"):
        raise RetargetError(f"{what} path '{path}' is relative to an unsaved .blend: save it or give a full path")
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise RetargetError(f"{what} '{path}' is a folder, not a file")
    if not os.path.isdir(folder):
        raise RetargetError(f"{what} folder '{folder}' does not exist")
    if not os.access(folder, os.W_OK) or (os.path.exists(path) and not os.access(path, os.W_OK)):
        raise RetargetError(f"{what} '{path}' is not writable")


@dataclass
class FrameMeshes:
    """The inputs of one frame, in world space."""

    depsgraph: bpy.types.Depsgraph
    source_body: np.ndarray  #: (M_s, 3)
    target_body: MeshSample
    source_cloth: np.ndarray | None  #: (N, 3), when read
    target_cloth_matrix: np.ndarray  #: (4, 4)


class Inputs:
    """A checked job with its four meshes read at the rest frame; a context manager that owns
    the frame-by-frame evaluation (evaluation.py) and gives every later frame, checked too.

    ``extra`` objects (by name) are evaluated alongside, unchecked (the demo's references).
    """

    def __init__(self, job: Job, writes_output: bool, extra: dict[str, bpy.types.Object] | None = None):
        check_job(job, writes_output)
        self.job = job
        self._extra = extra or {}
        self.evaluation: Evaluation | None = None
        self.topology: dict[str, Topology] = {}
        self.rest: dict[str, MeshSample] = {}
        self.pinned: np.ndarray | None = None
        self.warnings: list[str] = []
        self.drape: dict = {}  #: what the drape did, when the options ask for it (drape.py)
        self.undraped: dict[str, MeshSample] = {}  #: the cloths' rest shapes the drape replaced

    def __enter__(self) -> Inputs:
        job = self.job
        self.evaluation = Evaluation(job.scene, {**job.objects, **self._extra}, muted=(job.objects["target_cloth"],))
        self.evaluation.__enter__()
        _ACTIVE.append(self.evaluation)
        try:
            self._read_rest()
            if job.options.drape:  # the settled shapes replace the cloths' rest shapes (issue 14)
                from .drape import drape_rest
                self.drape = drape_rest(self)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc_info) -> None:
        _ACTIVE.remove(self.evaluation)
        self.evaluation.__exit__(*exc_info)

    def _read_rest(self) -> None:
        job, frame = self.job, self.job.rest_frame
        depsgraph = self.evaluation.go(frame)
        for role in ROLE_NAMES:
            obj = self.evaluation.object(role)
            mesh = evaluated_mesh(obj, depsgraph)
            if not len(mesh.vertices):
                raise RetargetError(f"{job.name(role)} has no vertices at the rest frame {frame}")
            if not len(mesh.polygons):
                raise RetargetError(f"{job.name(role)} has no faces at the rest frame {frame}")
            self.topology[role] = read_topology(mesh)
            self.rest[role] = MeshSample.read(obj, depsgraph)
            self._check_finite(role, self.rest[role].world, frame)
        source, target = self.topology["source_cloth"], self.topology["target_cloth"]
        if source.num_vertices != target.num_vertices:
            raise RetargetError(
                f"{job.name('source_cloth')} has {source.num_vertices} vertices, {job.name('target_cloth')} "
                f"has {target.num_vertices}: they must be the same mesh"
            )
        if not source.same_connectivity(target):
            raise RetargetError(f"{job.name('source_cloth')} and {job.name('target_cloth')} have the same "
                                "vertex count but different connectivity")
        self.pinned = pinned_vertices(job, source.num_vertices)
        for role in ("source_body", "target_body"):
            self.warnings += body_warnings(job.name(role), self.rest[role].world, self.topology[role].triangles)

    def _check_finite(self, role: str, positions: np.ndarray, frame: int) -> None:
        bad = first_non_finite(positions)
        if bad is not None:
            raise RetargetError(f"{self.job.name(role)} has a coordinate that is not a finite number at "
                                f"frame {frame} (vertex {bad})")

    def _checked(self, role: str, sample: MeshSample, frame: int, expected: int) -> MeshSample:
        if len(sample.world) != expected:
            raise RetargetError(f"{self.job.name(role)} has {len(sample.world)} vertices at frame {frame} but "
                                f"had {expected} at the rest frame: it must keep its vertices over the range")
        self._check_finite(role, sample.world, frame)
        return sample

    def read_frame(self, frame: int, cloth: bool = True) -> FrameMeshes:
        """Evaluate ``frame`` and read the bodies, the target cloth's matrix and (``cloth``) the
        source cloth, each checked: same vertex count as at rest, finite coordinates."""
        depsgraph = self.evaluation.go(frame)
        read = self.evaluation.object

        def sample(role: str) -> MeshSample:
            return self._checked(role, MeshSample.read(read(role), depsgraph), frame, len(self.rest[role].world))

        matrix = world_matrix(read("target_cloth"), depsgraph)
        if not np.isfinite(matrix).all():
            raise RetargetError(f"{self.job.name('target_cloth')} has a transform that is not finite at frame {frame}")
        return FrameMeshes(
            depsgraph=depsgraph,
            source_body=sample("source_body").world,
            target_body=sample("target_body"),
            source_cloth=sample("source_cloth").world if cloth else None,
            target_cloth_matrix=matrix,
        )

    def body_surface(self, meshes: FrameMeshes) -> BodySurface:
        """The target body of this frame with its BVH tree, and Blender's vertex normals (computed in C)."""
        obj, sample = self.evaluation.object("target_body"), meshes.target_body
        query = BVHNearestTriangles(obj, meshes.depsgraph, self.topology["target_body"], sample.local, sample.matrix)
        normals = world_normals(evaluated_mesh(obj, meshes.depsgraph), sample.matrix)
        return BodySurface(sample.world, self.topology["target_body"].triangles, query, normals)


#: The evaluations of the runs going on (a modal run in the GUI: see operators.py).
_ACTIVE: list[Evaluation] = []


def suspend_runs() -> None:
    """Put the user's data back as the user had it while runs go on (before a save, say)."""
    for evaluation in _ACTIVE:
        evaluation.suspend()


def resume_runs() -> None:
    for evaluation in _ACTIVE:
        evaluation.resume()


def pinned_vertices(job: Job, count: int) -> np.ndarray | None:
    """Vertices (N,) bool with more than half weight in the source cloth's pin group, if any."""
    cloth, group_name = job.objects["source_cloth"], job.pin_group
    if not group_name:
        return None
    if len(cloth.data.vertices) != count:
        raise RetargetError(f"pin group '{group_name}' is on the mesh before modifiers, which has "
                            f"{len(cloth.data.vertices)} vertices, not {count}")
    group = cloth.vertex_groups[group_name].index
    weights = np.zeros(count)
    for vertex in cloth.data.vertices:  # once per run; there is no bulk read of weights
        for element in vertex.groups:
            if element.group == group:
                weights[vertex.index] = element.weight
    return weights > 0.5


# --- step 1: bind -----------------------------------------------------------------------------


def make_binding(inputs: Inputs) -> StoredBinding:
    """Register both cloths to their bodies at the rest frame (not stored: see :func:`bind`)."""
    job, evaluation = inputs.job, inputs.evaluation
    depsgraph = evaluation.go(job.rest_frame)
    bindings, out_of_reach = {}, {}
    corresponding = False
    for side in ("source", "target"):
        body, topology = f"{side}_body", inputs.topology[f"{side}_body"]
        body_sample, cloth = inputs.rest[body], inputs.rest[f"{side}_cloth"].world
        query = BVHNearestTriangles(evaluation.object(body), depsgraph, topology, body_sample.local,
                                    body_sample.matrix)
        candidates, in_reach = query.binding_candidates(cloth, job.bind_options.control_faces,
                                                        job.bind_options.max_distance)
        out_of_reach[side] = int(np.count_nonzero(~in_reach))
        # Bodies with one mesh (one character reshaped): the target follows the same body parts
        # as the source, whichever triangles are nearest on each (measured on the demo: less
        # stretch, closer to re-simulation).
        corresponding = side == "target" and np.array_equal(topology.triangles,
                                                            inputs.topology["source_body"].triangles)
        if corresponding:
            bindings[side] = bind_like(bindings["source"], cloth, body_sample.world, topology.triangles)
        else:
            bindings[side] = bind_cloth(cloth, body_sample.world, topology.triangles, job.bind_options, candidates)
        if side == "target":
            rest_distance = BodySurface(body_sample.world, topology.triangles, query).sample(cloth)[2]
    return StoredBinding(
        rest_frame=job.rest_frame, objects=dict(job.objects),
        vertex_counts={role: len(sample.world) for role, sample in inputs.rest.items()},
        source=bindings["source"], target=bindings["target"], target_rest_distance=rest_distance,
        options=job.bind_options, corresponding_faces=corresponding, out_of_reach=out_of_reach,
        warnings=tuple(inputs.warnings),
    )


def bind(job: Job) -> StoredBinding:
    """The Bind command: register both cloths to their bodies at the rest frame, store it."""
    with Inputs(job, writes_output=False) as inputs:
        stored = make_binding(inputs)
    binding_store.save(job.scene, stored)
    return stored


def binding_for(inputs: Inputs, rebind: bool) -> tuple[StoredBinding, bool]:
    """The binding to run with, and whether it is new (to store once the run is complete).

    The scene's own unless ``rebind`` or it was made for other objects; one made for these
    objects when their meshes had other vertex counts is refused.
    """
    job = inputs.job
    stored = None if rebind else binding_store.load(job.scene)
    if stored is None or any(stored.objects[role] != obj for role, obj in job.objects.items()):
        return make_binding(inputs), True
    for role, sample in inputs.rest.items():
        if len(sample.world) != stored.vertex_counts[role]:
            raise RetargetError(f"{job.name(role)} has {len(sample.world)} vertices at the rest frame but "
                                f"had {stored.vertex_counts[role]} when bound: bind again")
    return stored, False


# --- steps 2-7: bake and retarget ------------------------------------------------------------


@dataclass
class RunReport:
    """What a run did: METHOD.md's measures (retarget), the binding, seconds per stage."""

    mode: str  #: "bake" or "retarget"
    output: str
    frames: list[int]
    rest_frame: int
    vertices: int
    options: dict
    bind: dict
    warnings: list[str]
    quality: dict = field(default_factory=dict)
    per_frame: dict = field(default_factory=dict)
    seconds: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)  #: work done, all frames (nearest-point queries)
    processes: int = 1  #: processes the frames were computed in
    drape: dict = field(default_factory=dict)  #: what the drape did to the rest shapes (drape.py)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def make_retargeter(inputs: Inputs, binding: StoredBinding, options: RetargetOptions | None = None) -> Retargeter:
    """The core's retargeter for ``inputs`` (or other ``options``), from the rest frame's meshes."""
    topology, rest = inputs.topology, inputs.rest
    cloth_triangles = topology["source_cloth"].triangles.tolist()  # once, for the self-collision trees
    own_triangles: dict[int, set[int]] = {}  # filled as rays need them, for all frames
    return Retargeter(
        RestState(
            source_binding=binding.source, target_binding=binding.target,
            source_body_triangles=topology["source_body"].triangles,
            target_body_triangles=topology["target_body"].triangles,
            cloth_triangles=topology["source_cloth"].triangles,
            cloth_edges=topology["source_cloth"].edges,
            source_cloth_rest=rest["source_cloth"].world,
            target_cloth_rest=rest["target_cloth"].world,
            target_rest_distance=binding.target_rest_distance,
            pinned=inputs.pinned,
            body_height_ratio=body_height(rest["target_body"].world) / body_height(rest["source_body"].world),
        ),
        options or inputs.job.options,
        make_hits=lambda positions, _: BVHFirstHits(positions, cloth_triangles, SELF_COLLISION_MIN_DETAIL,
                                                    own_triangles),
    )


class _Run:
    """What :func:`bake` and :func:`retarget` share: the report, the clock, the caches."""

    def __init__(self, mode: str, inputs: Inputs, binding: StoredBinding, output: str, started: float):
        job = inputs.job
        self.inputs, self.binding = inputs, binding
        self.timings: defaultdict[str, float] = defaultdict(float)
        self.started = started
        self.report = RunReport(
            mode=mode, output=output, frames=[job.frame_start, job.frame_end], rest_frame=binding.rest_frame,
            vertices=binding.source.num_vertices,
            options={**as_plain(binding.options), **as_plain(job.options), **as_plain(job.run_options)},
            bind={"corresponding_faces": binding.corresponding_faces, "out_of_reach": binding.out_of_reach},
            warnings=list(inputs.warnings),
        )
        self.report.drape = dict(inputs.drape)
        self.caches: list[ShapeKeyCache] = []
        self.counts: defaultdict[str, int] = defaultdict(int)
        rest = inputs.rest
        self.heights = (body_height(rest["target_body"].world), body_height(rest["source_body"].world))

    def lap(self, name: str, since: float) -> float:
        now = time.perf_counter()
        self.timings[name] += now - since
        return now

    def start_caches(self) -> None:
        """Shape-key caches of the body-oriented source and target cloth (kept only if finished)."""
        inputs = self.inputs
        depsgraph = inputs.evaluation.go(inputs.job.rest_frame)
        for side in ("source", "target"):
            role = f"{side}_cloth"
            cloth = inputs.job.objects[role]
            self.caches.append(ShapeKeyCache(
                inputs.job.scene, f"{cloth.name} body-oriented", f"body_oriented_{side}", cloth,
                evaluated_mesh(inputs.evaluation.object(role), depsgraph),
                inputs.rest[role].world,
            ))

    def add_to_caches(self, frame: int, source: np.ndarray, target: np.ndarray) -> None:
        clock = time.perf_counter()
        for cache, positions in zip(self.caches, (source, target)):
            cache.add_frame(frame, positions)
        self.lap("shape_keys", clock)

    def discard(self) -> None:
        for cache in self.caches:
            cache.discard_unless_finished()

    def finish(self, stored_is_new: bool) -> RunReport:
        """Link the caches, store a new binding; the report with its seconds."""
        clock = time.perf_counter()
        for cache in self.caches:
            cache.finish()
        if stored_is_new:
            binding_store.save(self.inputs.job.scene, self.binding)
        self.lap("finish", clock)
        self.timings["total"] = time.perf_counter() - self.started
        self.report.seconds = dict(self.timings)
        return self.report


def bake(job: Job, rebind: bool = False) -> Generator[Progress, None, RunReport]:
    """Bake the body-oriented source and target cloth as shape-key caches, frame by frame."""
    started = time.perf_counter()
    with Inputs(job, writes_output=False) as inputs:
        binding, is_new = binding_for(inputs, rebind)
        run = _Run("bake", inputs, binding, "", started)
        try:
            retargeter = make_retargeter(inputs, binding)
            run.start_caches()
            run.timings["setup"] = time.perf_counter() - started
            for done, frame in enumerate(job.frames, start=1):
                clock = time.perf_counter()
                meshes = inputs.read_frame(frame, cloth=False)
                clock = run.lap("evaluate", clock)
                bo_source, bo_target = retargeter.body_oriented(meshes.source_body, meshes.target_body.world)
                run.lap("body_oriented", clock)
                run.add_to_caches(frame, bo_source, bo_target)
                yield Progress("bake", done, len(job.frames))
        except BaseException:
            run.discard()
            raise
    return run.finish(is_new)


class _Frames:
    """A retarget's per-frame work in one process: every frame the same, whatever came before
    (the retargeter keeps only hints that make queries faster)."""

    def __init__(self, inputs: Inputs, binding: StoredBinding, run: _Run):
        self.inputs, self.run = inputs, run
        self.retargeter = make_retargeter(inputs, binding)

    def quality(self) -> QualityAccumulator:
        rest = {**self.inputs.rest, **self.inputs.undraped}  # stretch against the cloths' own rest lengths
        return QualityAccumulator(
            self.inputs.topology["source_cloth"].edges, rest["target_cloth"].world, rest["source_cloth"].world,
            body_height(rest["target_body"].world), body_height(rest["source_body"].world),
        )

    def compute(self, frame: int, quality: QualityAccumulator) -> tuple[FrameMeshes, FrameResult]:
        """Retarget ``frame`` and account it in ``quality``."""
        run = self.run
        clock = time.perf_counter()
        meshes = self.inputs.read_frame(frame)
        surface = self.inputs.body_surface(meshes)
        run.lap("evaluate", clock)
        result = self.retargeter.frame(meshes.source_body, meshes.source_cloth, surface)
        clock = time.perf_counter()
        quality.add_frame(frame, result.cloth, result.signed_distance, result.body_oriented_target,
                          meshes.source_cloth, result.body_oriented_source, result.inside_before)
        run.lap("quality", clock)
        return meshes, result

    def collect(self) -> None:
        """Move the retargeter's own seconds and counts so far into the run's."""
        for name, seconds in self.retargeter.timings.items():
            self.run.timings[name] += seconds
        self.run.counts["nearest_queries"] += self.retargeter.nearest_queries
        self.retargeter.timings.clear()
        self.retargeter.nearest_queries = 0


@dataclass(frozen=True)
class Workers:
    """Other processes to share a retarget's frames with. ``start(folder)`` starts one process
    running :func:`retarget_chunks` on the chunk folder (its ``plan.json`` lists the chunks)."""

    processes: int  #: processes in all, this one included
    start: Callable[[Path], subprocess.Popen]


def retarget(job: Job, rebind: bool = False, bake_caches: bool = False, outputs: Outputs | None = None,
             workers: Workers | None = None) -> Generator[Progress, None, RunReport]:
    """Retarget frame by frame into the PC2 at the job's output, played on the target cloth by
    its Mesh Cache modifier; with ``bake_caches`` also the body-oriented shape-key caches.

    The PC2 goes into ``outputs`` (committed by the caller, with its other files), or, without
    them, into its own, committed at the end. With ``workers`` the frames are cut into chunks
    shared with other processes and joined (core/chunks.py): the same PC2, bit for bit, when
    every simulation among the inputs is baked (an unbaked one must be stepped in order, in one
    process). Yields after each frame of this process (with the frames done by all); the report
    is the generator's return value (see :class:`Task`).
    """
    started = time.perf_counter()
    own_outputs = outputs is None
    outputs = Outputs() if own_outputs else outputs
    with Inputs(job, writes_output=True) as inputs:
        binding, is_new = binding_for(inputs, rebind)
        run = _Run("retarget", inputs, binding, job.output_path, started)
        try:
            frames = _Frames(inputs, binding, run)
            chunks = plan_chunks(job.frame_start, job.frame_end, workers.processes if workers else 1)
            processes = processes_for(chunks, workers.processes) if workers and inputs.evaluation.lean else 1
            if bake_caches:
                run.start_caches()
            run.timings["setup"] = time.perf_counter() - started
            if processes == 1:
                records = yield from _retarget_in_order(frames, outputs, bake_caches)
            else:
                records = yield from _retarget_in_chunks(frames, chunks, workers, processes, outputs, bake_caches)
            run.report.processes = processes
        except BaseException:
            run.discard()
            if own_outputs:
                outputs.discard()
            raise
    return _finish_retarget(run, records, outputs if own_outputs else None, is_new)


def _retarget_in_order(frames: _Frames, outputs: Outputs, bake_caches: bool
                       ) -> Generator[Progress, None, Records]:
    run, job = frames.run, frames.inputs.job
    writer = PC2Writer(outputs.open(job.output_path), run.binding.source.num_vertices, job.frame_start)
    quality = frames.quality()
    for done, frame in enumerate(job.frames, start=1):
        meshes, result = frames.compute(frame, quality)
        clock = time.perf_counter()
        writer.write(to_local(result.cloth, meshes.target_cloth_matrix))
        run.lap("write", clock)
        if bake_caches:
            run.add_to_caches(frame, result.body_oriented_source, result.body_oriented_target)
        yield Progress("retarget", done, len(job.frames))
    writer.finish()
    frames.collect()
    return quality.finish()


def _retarget_in_chunks(frames: _Frames, chunks: list[Chunk], workers: Workers, processes: int,
                        outputs: Outputs, bake_caches: bool) -> Generator[Progress, None, Records]:
    """Share ``chunks`` with ``processes - 1`` worker processes, compute what is left here (also
    what a worker that stopped left), join them into ``outputs``."""
    run, job = frames.run, frames.inputs.job
    output = Path(job.output_path)
    folder = ChunkFolder(tempfile.mkdtemp(prefix=f".{output.name}.", suffix=".chunks", dir=output.parent), output.stem)
    started: list[subprocess.Popen] = []
    try:
        (folder.path / "plan.json").write_text(json.dumps(
            {"chunks": [[chunk.first, chunk.last] for chunk in chunks], "bake_caches": bake_caches}))
        started = [workers.start(folder.path) for _ in range(processes - 1)]
        for _ in _compute_chunks(frames, folder, chunks, bake_caches):
            yield Progress("retarget", _frames_done(folder, chunks), len(job.frames))
        for process in started:
            process.wait()
        for _ in _compute_chunks(frames, folder, folder.unfinished(chunks), bake_caches, reclaim=True):
            yield Progress("retarget", _frames_done(folder, chunks), len(job.frames))  # what a stopped worker left
        failure = folder.failure()
        if failure is not None:
            raise RetargetError(failure)
        return _join_chunks(run, folder, chunks, outputs, bake_caches)
    finally:
        for process in started:
            if process.poll() is None:
                process.terminate()
                process.wait()
        shutil.rmtree(folder.path, ignore_errors=True)


def _frames_done(folder: ChunkFolder, chunks: list[Chunk]) -> int:
    """Frames of the chunks done so far, by any process."""
    return sum(len(chunk.frames) for chunk in chunks if folder.done(chunk))


def _compute_chunks(frames: _Frames, folder: ChunkFolder, chunks: list[Chunk], bake_caches: bool,
                    reclaim: bool = False) -> Generator[int, None, None]:
    """Compute each of ``chunks`` that no other process claimed (``reclaim``: whoever claimed it)
    into ``folder``, until another process failed; yields after each frame."""
    run, inputs = frames.run, frames.inputs
    vertices = run.binding.source.num_vertices
    for chunk in chunks:
        if folder.failure() is not None:
            return
        if folder.done(chunk) or not (folder.claim(chunk) or reclaim):
            continue
        seconds, counts = dict(run.timings), dict(run.counts)
        with Outputs() as chunk_outputs:
            writers = {kind: PC2Writer(chunk_outputs.open(folder.pc2(chunk, kind)), vertices, chunk.first)
                       for kind in ("", *(("bo_source", "bo_target") if bake_caches else ()))}
            quality = frames.quality()
            for frame in chunk.frames:
                meshes, result = frames.compute(frame, quality)
                writers[""].write(to_local(result.cloth, meshes.target_cloth_matrix))
                if bake_caches:
                    writers["bo_source"].write(result.body_oriented_source)
                    writers["bo_target"].write(result.body_oriented_target)
                yield frame
            for writer in writers.values():
                writer.finish()
            frames.collect()
            folder.write(chunk, quality.finish(), {
                "seconds": {name: value - seconds.get(name, 0.0) for name, value in run.timings.items()},
                "counts": {name: value - counts.get(name, 0) for name, value in run.counts.items()},
            }, chunk_outputs)


def retarget_chunks(job: Job, folder: ChunkFolder) -> Generator[Progress, None, int]:
    """A worker process of a chunked retarget: the chunks of ``folder``'s plan that no other
    process has claimed, until none is left or another process failed. Binds anew (every worker
    binds alike). Yields after each frame; returns how many frames it computed. A problem with the
    input is recorded in the folder too, so the other workers stop and the joining process says it."""
    plan = json.loads((folder.path / "plan.json").read_text())
    chunks = [Chunk(first, last) for first, last in plan["chunks"]]
    computed = 0
    try:
        with Inputs(job, writes_output=False) as inputs:
            binding, _ = binding_for(inputs, rebind=True)
            frames = _Frames(inputs, binding, _Run("retarget", inputs, binding, job.output_path, time.perf_counter()))
            for _ in _compute_chunks(frames, folder, chunks, plan["bake_caches"]):
                computed += 1
                yield Progress("retarget", computed, sum(len(chunk.frames) for chunk in chunks))
    except RetargetError as error:
        folder.fail(str(error))
        raise
    return computed


def _join_chunks(run: _Run, folder: ChunkFolder, chunks: list[Chunk], outputs: Outputs,
                 bake_caches: bool) -> Records:
    """The chunks' cloths as one PC2 at the job's output (into ``outputs``), their body-oriented
    cloths into the caches, their records as one, their seconds and counts added to the run's.
    A chunk missing or of the wrong size is refused by name."""
    job = run.inputs.job
    writer = PC2Writer(outputs.open(job.output_path), run.binding.source.num_vertices, job.frame_start)
    parts = []
    try:
        for chunk in chunks:
            records, info = folder.read(chunk)
            writer.append(folder.pc2(chunk), chunk.first, len(chunk.frames))
            if bake_caches:
                source, target = (read_pc2(folder.pc2(chunk, kind))[0] for kind in ("bo_source", "bo_target"))
                for index, frame in enumerate(chunk.frames):
                    run.add_to_caches(frame, source[index], target[index])
            parts.append(records)
            for name, seconds in info["seconds"].items():
                run.timings[name] += seconds
            for name, count in info["counts"].items():
                run.counts[name] += count
        writer.finish()
        return join(parts)
    except ValueError as error:
        raise RetargetError(str(error)) from None


def _finish_retarget(run: _Run, records: Records, own_outputs: Outputs | None, is_new: bool) -> RunReport:
    job = run.inputs.job
    if own_outputs is not None:
        own_outputs.commit()
    mesh_cache.apply_mesh_cache(job.objects["target_cloth"], job.output_path, job.frame_start)
    run.report.quality = quality_summary(records, run.binding.source.num_vertices, run.heights)
    run.report.per_frame = per_frame(records, run.binding.source.num_vertices)
    run.report.counts = dict(run.counts)
    return run.finish(is_new)


class Task:
    """Drives a stage generator: one frame per :meth:`step`, or all of it with :meth:`run`."""

    def __init__(self, steps: Generator[Progress, None, RunReport]):
        self._steps = steps
        self.progress: Progress | None = None
        self.result: RunReport | None = None

    def step(self) -> bool:
        """Advance one frame; False once finished (then :attr:`result` holds the report)."""
        try:
            self.progress = next(self._steps)
            return True
        except StopIteration as finished:
            self.result = finished.value
            return False

    def run(self, on_progress: Callable[[Progress], None] | None = None) -> RunReport:
        try:
            while self.step():
                if on_progress is not None:
                    on_progress(self.progress)
        except BaseException:
            self.cancel()  # an interruption between two frames still cleans up now
            raise
        return self.result

    def cancel(self) -> None:
        """Stop between frames: nothing written is kept (the generator's cleanup runs)."""
        self._steps.close()


def clear(job: Job) -> list[str]:
    """Remove what Cloth Retarget added to the scene: modifier, caches, binding. Files stay."""
    from .shape_key_cache import cache_objects, remove_object

    removed = []
    target = job.objects["target_cloth"]
    if target is not None and mesh_cache.remove_mesh_cache(target):
        removed.append(f"Mesh Cache modifier on '{target.name}'")
    for cloth in (job.objects["source_cloth"], target):
        if cloth is None:
            continue
        for obj in cache_objects(cloth):
            removed.append(f"shape-key cache '{obj.name}'")
            remove_object(obj)
    if binding_store.clear(job.scene):
        removed.append("binding")
    return removed
