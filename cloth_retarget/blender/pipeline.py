"""The one path the N-panel and the command line share: validate, bind, bake, retarget.

Long stages are generators that yield :class:`Progress` after every frame, so the UI can draw
progress and cancel between frames; :class:`Task` drives them. Whatever happens, the scene's
current frame is restored and nothing half-made is left behind (PC2 files are written to a
temporary file and renamed, shape-key caches are linked only when complete).
"""

from __future__ import annotations

import contextlib
import os
import time
from collections import defaultdict
from dataclasses import asdict, dataclass, field
from typing import Generator, Iterator

import bpy
import numpy as np

from ..core.binding import bind as bind_cloth, bind_like
from ..core.collision import BodySurface
from ..core.detail import DetailMode
from ..core.pc2 import PC2Writer
from ..core.quality import QualityAccumulator
from ..core.retarget import RestState, Retargeter, RetargetOptions
from . import binding_store, mesh_cache
from .evaluation import Evaluation
from .mesh_io import (Topology, body_height, evaluated_mesh, local_positions, read_topology,
                      to_local, to_world, world_matrix, world_normals)
from .proximity import BVHFirstHits, BVHNearestTriangles
from .shape_key_cache import ShapeKeyCache

ROLE_LABELS = {
    "source_body": "source body",
    "source_cloth": "source cloth",
    "target_body": "target body",
    "target_cloth": "target cloth",
}
#: BVH range query: polygons kept per cloth vertex as binding candidates.
CANDIDATE_POLYGONS = 32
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
    """Everything one retarget needs, read from the scene's settings (see properties.py)."""

    scene: bpy.types.Scene
    source_body: bpy.types.Object | None
    source_cloth: bpy.types.Object | None
    target_body: bpy.types.Object | None
    target_cloth: bpy.types.Object | None
    frame_start: int
    frame_end: int
    rest_frame: int
    k: int
    max_distance: float
    options: RetargetOptions
    pin_group: str
    output_path: str

    @property
    def objects(self) -> dict[str, bpy.types.Object]:
        return {role: getattr(self, role) for role in ROLE_LABELS}

    @property
    def frames(self) -> range:
        return range(self.frame_start, self.frame_end + 1)


def job_from_scene(scene: bpy.types.Scene) -> Job:
    """The job the scene's Cloth Retarget settings describe."""
    settings = scene.cloth_retarget
    return Job(
        scene=scene,
        source_body=settings.source_body,
        source_cloth=settings.source_cloth,
        target_body=settings.target_body,
        target_cloth=settings.target_cloth,
        frame_start=settings.frame_start,
        frame_end=settings.frame_end,
        rest_frame=settings.rest_frame,
        k=settings.control_faces,
        max_distance=settings.max_distance,
        options=RetargetOptions(
            detail_mode=DetailMode(settings.detail_mode),
            scale_details=settings.scale_details,
            collision_offset=settings.collision_offset,
            self_collision=settings.self_collision,
            smoothing_passes=settings.smoothing_passes,
            body_oriented_smoothing=settings.body_oriented_smoothing,
            strain_passes=settings.strain_passes,
        ),
        pin_group=settings.pin_group,
        output_path=bpy.path.abspath(settings.output_path),
    )


# --- validation -------------------------------------------------------------------------------


def validate(job: Job, need_output: bool = True) -> None:
    """Raise :class:`RetargetError` naming the first problem with ``job``; change nothing."""
    seen: dict[str, str] = {}
    for role, label in ROLE_LABELS.items():
        obj = getattr(job, role)
        if obj is None:
            raise RetargetError(f"no {label} set")
        if obj.type != "MESH":
            raise RetargetError(f"{label} '{obj.name}' is not a mesh (it is a {obj.type.lower()})")
        if obj.name in seen:
            raise RetargetError(f"'{obj.name}' is both the {seen[obj.name]} and the {label}")
        seen[obj.name] = label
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
    if job.k < 1:
        raise RetargetError(f"control faces must be at least 1, not {job.k}")
    if not job.max_distance > 0:
        raise RetargetError(f"max distance must be positive, not {job.max_distance}")
    depsgraph = bpy.context.evaluated_depsgraph_get()
    source = read_topology(evaluated_mesh(job.source_cloth, depsgraph))
    with own_cache_muted(job.target_cloth):
        target = read_topology(evaluated_mesh(job.target_cloth, bpy.context.evaluated_depsgraph_get()))
    if source.num_vertices != target.num_vertices:
        raise RetargetError(
            f"source cloth '{job.source_cloth.name}' has {source.num_vertices} vertices, target "
            f"cloth '{job.target_cloth.name}' has {target.num_vertices}: they must be the same mesh"
        )
    if not source.same_connectivity(target):
        raise RetargetError(
            f"source cloth '{job.source_cloth.name}' and target cloth '{job.target_cloth.name}' "
            "have the same vertex count but different connectivity"
        )
    if source.num_vertices == 0:
        raise RetargetError(f"source cloth '{job.source_cloth.name}' has no vertices")
    if job.pin_group and job.pin_group not in job.source_cloth.vertex_groups:
        raise RetargetError(f"source cloth '{job.source_cloth.name}' has no vertex group '{job.pin_group}'")
    if need_output:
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


# --- scene helpers ----------------------------------------------------------------------------


@contextlib.contextmanager
def own_cache_muted(obj: bpy.types.Object) -> Iterator[None]:
    """Evaluate ``obj`` without our own Mesh Cache modifier: the cloth as the user made it."""
    modifier = mesh_cache.find_modifier(obj)
    if modifier is None or not modifier.show_viewport:
        yield
        return
    modifier.show_viewport = False
    try:
        yield
    finally:
        modifier.show_viewport = True


@dataclass
class MeshSample:
    """One object's evaluated mesh at one frame."""

    local: np.ndarray  #: (V, 3) object space
    matrix: np.ndarray  #: (4, 4) world matrix
    world: np.ndarray  #: (V, 3) world space

    @classmethod
    def read(cls, obj: bpy.types.Object, depsgraph: bpy.types.Depsgraph) -> MeshSample:
        local = local_positions(evaluated_mesh(obj, depsgraph))
        matrix = world_matrix(obj, depsgraph)
        return cls(local, matrix, to_world(local, matrix))


def body_surface(obj: bpy.types.Object, depsgraph: bpy.types.Depsgraph, topology: Topology,
                 sample: MeshSample) -> BodySurface:
    """The body at this frame with its BVH tree, and Blender's vertex normals (computed in C)."""
    query = BVHNearestTriangles(obj, depsgraph, topology, sample.local, sample.matrix)
    normals = world_normals(evaluated_mesh(obj, depsgraph), sample.matrix)
    return BodySurface(sample.world, topology.triangles, query, normals)


def pinned_vertices(cloth: bpy.types.Object, group_name: str, count: int) -> np.ndarray | None:
    """Vertices (N,) bool with more than half weight in the cloth's vertex group ``group_name``."""
    if not group_name:
        return None
    if len(cloth.data.vertices) != count:
        raise RetargetError(f"pin group '{group_name}' is on the mesh before modifiers, which has "
                            f"{len(cloth.data.vertices)} vertices, not {count}")
    group = cloth.vertex_groups[group_name].index
    weights = np.zeros(count)
    for vertex in cloth.data.vertices:  # once per retarget; there is no bulk read of weights
        for element in vertex.groups:
            if element.group == group:
                weights[vertex.index] = element.weight
    return weights > 0.5


def _check_count(job: Job, role: str, count: int, expected: int, frame: int) -> None:
    if count != expected:
        obj = getattr(job, role)
        raise RetargetError(
            f"{ROLE_LABELS[role]} '{obj.name}' has {count} vertices at frame {frame} but had "
            f"{expected} when bound: bind again"
        )


# --- step 1: bind -----------------------------------------------------------------------------


@dataclass(frozen=True)
class BindSummary:
    rest_frame: int
    vertices: int
    out_of_reach: dict[str, int]  #: cloth vertices with no body triangle within max distance
    open_body_edges: dict[str, int]  #: edges of each body used by one face only (0: closed)
    seconds: float
    #: the bodies share their mesh, so the target cloth is bound to the source's triangles
    corresponding_faces: bool = False


def bind(job: Job) -> BindSummary:
    """Register both cloths to their bodies at the rest frame and store it in the scene."""
    started = time.perf_counter()
    validate(job, need_output=False)
    scene = job.scene
    with own_cache_muted(job.target_cloth), Evaluation(scene, job.objects) as evaluation:
        depsgraph = evaluation.go(job.rest_frame)
        samples = {role: MeshSample.read(evaluation.object(role), depsgraph) for role in job.objects}
        bindings, out_of_reach, open_edges = {}, {}, {}
        source_triangles = None
        for side in ("source", "target"):
            body = evaluation.object(f"{side}_body")
            topology = read_topology(evaluated_mesh(body, depsgraph))
            body_sample = samples[f"{side}_body"]
            cloth = samples[f"{side}_cloth"].world
            query = BVHNearestTriangles(body, depsgraph, topology, body_sample.local, body_sample.matrix)
            candidates, in_reach = query.range_candidates(cloth, job.max_distance, CANDIDATE_POLYGONS)
            # Bodies with one mesh (one character reshaped): the target follows the same body
            # parts as the source, whichever triangles are nearest on each (measured on the demo:
            # less stretch, closer to re-simulation).
            corresponding = side == "target" and np.array_equal(topology.triangles, source_triangles)
            if corresponding:
                bindings[side] = bind_like(bindings["source"], cloth, body_sample.world, topology.triangles)
            else:
                bindings[side] = bind_cloth(cloth, body_sample.world, topology.triangles, job.k,
                                            job.max_distance, candidates)
            source_triangles = topology.triangles
            out_of_reach[side] = int(np.count_nonzero(~in_reach))
            open_edges[side] = open_edge_count(topology)
            if side == "target":
                surface = BodySurface(body_sample.world, topology.triangles, query)
                rest_distance = surface.sample(cloth)[2]
        binding_store.save(
            scene, job.rest_frame, job.objects,
            {role: len(sample.world) for role, sample in samples.items()},
            bindings["source"], bindings["target"], rest_distance, job.k, job.max_distance,
        )
    return BindSummary(job.rest_frame, len(samples["source_cloth"].world), out_of_reach,
                       open_edges, time.perf_counter() - started, corresponding)


def open_edge_count(topology: Topology) -> int:
    """Edges used by one face only: 0 for a closed body (what inside/outside needs)."""
    import trimesh  # bundled wheel; imported late so the core and tests need it only here

    mesh = trimesh.Trimesh(np.zeros((topology.num_vertices, 3)), topology.triangles, process=False)
    return int(len(trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1)))


def stored_binding(job: Job) -> binding_store.StoredBinding:
    """The scene's binding, refused with a message if it was made for other objects or meshes."""
    stored = binding_store.load(job.scene)
    if stored is None:
        raise RetargetError("nothing is bound yet: press Bind first")
    for role, obj in job.objects.items():
        if stored.objects[role] != obj:
            bound = stored.objects[role]
            raise RetargetError(
                f"the binding was made for {ROLE_LABELS[role]} "
                f"'{bound.name if bound else '(deleted)'}', not '{obj.name}': bind again"
            )
    return stored


def prepare(job: Job, write_cloth: bool) -> None:
    """Check the whole job, then bind if nothing is bound yet for these objects.

    A binding for changed meshes is not silently replaced: :func:`run` refuses it.
    """
    validate(job, need_output=write_cloth)
    stored = binding_store.load(job.scene)
    if stored is None or any(stored.objects[role] != obj for role, obj in job.objects.items()):
        bind(job)


# --- steps 2-7: bake and retarget ------------------------------------------------------------


@dataclass
class RetargetReport:
    """What a retarget measured (METHOD.md's measures) and how long each stage took."""

    output: str
    frames: list[int]
    rest_frame: int
    vertices: int
    options: dict
    quality: dict = field(default_factory=dict)
    per_frame: dict = field(default_factory=dict)
    seconds: dict = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        return asdict(self)


def run(job: Job, write_cloth: bool = True, bake_caches: bool = False
        ) -> Generator[Progress, None, RetargetReport]:
    """Frame by frame: the retargeted cloth to the PC2 (``write_cloth``) and/or the
    body-oriented source and target cloth to shape-key caches (``bake_caches``).

    Yields after each frame; the report is the generator's return value (see :class:`Task`).
    """
    started = time.perf_counter()
    validate(job, need_output=write_cloth)
    stored = stored_binding(job)
    scene = job.scene
    timings: defaultdict[str, float] = defaultdict(float)
    report = RetargetReport(
        output=job.output_path if write_cloth else "", frames=[job.frame_start, job.frame_end],
        rest_frame=stored.rest_frame, vertices=stored.source.num_vertices,
        options={**asdict(job.options), "detail_mode": job.options.detail_mode.value,
                 "k": stored.k, "max_distance": stored.max_distance},
    )
    with contextlib.ExitStack() as stack:
        stack.enter_context(own_cache_muted(job.target_cloth))
        evaluation = stack.enter_context(Evaluation(scene, job.objects))
        read = evaluation.object
        depsgraph = evaluation.go(stored.rest_frame)
        topology = {role: read_topology(evaluated_mesh(read(role), depsgraph)) for role in job.objects}
        rest = {role: MeshSample.read(read(role), depsgraph) for role in job.objects}
        for role, sample in rest.items():
            _check_count(job, role, len(sample.world), stored.vertex_counts[role], stored.rest_frame)
        retargeter = make_retargeter(job, stored, topology, rest)
        quality = QualityAccumulator(
            topology["source_cloth"].edges, rest["target_cloth"].world, rest["source_cloth"].world,
            body_height(rest["target_body"].world), body_height(rest["source_body"].world),
        )
        caches = []
        if bake_caches:
            for side in ("source", "target"):
                cloth = getattr(job, f"{side}_cloth")
                cache = ShapeKeyCache(
                    scene, f"{cloth.name} body-oriented", f"body_oriented_{side}", cloth,
                    evaluated_mesh(read(f"{side}_cloth"), depsgraph),
                    rest[f"{side}_cloth"].world,
                )
                stack.callback(cache.discard_unless_finished)
                caches.append(cache)
        writer = None
        if write_cloth:
            writer = stack.enter_context(
                PC2Writer(job.output_path, stored.source.num_vertices, job.frame_start))
        timings["setup"] = time.perf_counter() - started
        for done, frame in enumerate(job.frames, start=1):
            clock = time.perf_counter()
            depsgraph = evaluation.go(frame)
            source_body = MeshSample.read(read("source_body"), depsgraph).world
            target_body = MeshSample.read(read("target_body"), depsgraph)
            _check_count(job, "source_body", len(source_body), stored.vertex_counts["source_body"], frame)
            _check_count(job, "target_body", len(target_body.world), stored.vertex_counts["target_body"], frame)
            timings["evaluate"] += time.perf_counter() - clock
            if write_cloth:
                clock = time.perf_counter()
                source_cloth = MeshSample.read(read("source_cloth"), depsgraph).world
                _check_count(job, "source_cloth", len(source_cloth), stored.vertex_counts["source_cloth"], frame)
                surface = body_surface(read("target_body"), depsgraph, topology["target_body"], target_body)
                timings["evaluate"] += time.perf_counter() - clock
                result = retargeter.frame(source_body, source_cloth, surface)
                clock = time.perf_counter()
                quality.add_frame(result.cloth, result.signed_distance, result.body_oriented_target,
                                  source_cloth, result.body_oriented_source)
                timings["quality"] += time.perf_counter() - clock
                clock = time.perf_counter()
                writer.write(to_local(result.cloth, world_matrix(read("target_cloth"), depsgraph)))
                timings["write"] += time.perf_counter() - clock
                bo_source, bo_target = result.body_oriented_source, result.body_oriented_target
            else:
                clock = time.perf_counter()
                bo_source, bo_target = retargeter.body_oriented(source_body, target_body.world)
                timings["body_oriented"] += time.perf_counter() - clock
            if caches:
                clock = time.perf_counter()
                caches[0].add_frame(frame, bo_source)
                caches[1].add_frame(frame, bo_target)
                timings["shape_keys"] += time.perf_counter() - clock
            yield Progress("retarget" if write_cloth else "bake", done, len(job.frames))
        clock = time.perf_counter()
        for cache in caches:
            cache.finish()
        timings["finish"] = time.perf_counter() - clock
    # Leaving the stack committed the PC2 (renamed into place) and ended the evaluation.
    if write_cloth:
        mesh_cache.apply_mesh_cache(job.target_cloth, job.output_path, job.frame_start)
        report.quality = quality.summary()
        report.per_frame = quality.per_frame
    for name, seconds in retargeter.timings.items():
        timings[name] += seconds
    timings["total"] = time.perf_counter() - started
    report.seconds = dict(timings)
    return report


def make_retargeter(job: Job, stored: binding_store.StoredBinding, topology: dict[str, Topology],
                    rest: dict[str, MeshSample], options: RetargetOptions | None = None) -> Retargeter:
    """The core's retargeter for ``job`` (or other ``options``), from the rest frame's meshes."""
    cloth_triangles = topology["source_cloth"].triangles.tolist()  # once, for the self-collision trees
    own_triangles: dict[int, set[int]] = {}  # filled as rays need them, for all frames
    return Retargeter(
        RestState(
            source_binding=stored.source, target_binding=stored.target,
            source_body_triangles=topology["source_body"].triangles,
            target_body_triangles=topology["target_body"].triangles,
            cloth_triangles=topology["source_cloth"].triangles,
            cloth_edges=topology["source_cloth"].edges,
            source_cloth_rest=rest["source_cloth"].world,
            target_cloth_rest=rest["target_cloth"].world,
            target_rest_distance=stored.target_rest_distance,
            pinned=pinned_vertices(job.source_cloth, job.pin_group, stored.source.num_vertices),
            body_height_ratio=body_height(rest["target_body"].world) / body_height(rest["source_body"].world),
        ),
        options or job.options,
        make_hits=lambda positions, _: BVHFirstHits(positions, cloth_triangles, SELF_COLLISION_MIN_DETAIL,
                                                    own_triangles),
    )


class Task:
    """Drives a stage generator: one frame per :meth:`step`, or all of it with :meth:`run`."""

    def __init__(self, steps: Generator[Progress, None, RetargetReport]):
        self._steps = steps
        self.progress: Progress | None = None
        self.result: RetargetReport | None = None

    def step(self) -> bool:
        """Advance one frame; False once finished (then :attr:`result` holds the report)."""
        try:
            self.progress = next(self._steps)
            return True
        except StopIteration as finished:
            self.result = finished.value
            return False

    def run(self, on_progress=None) -> RetargetReport:
        while self.step():
            if on_progress is not None:
                on_progress(self.progress)
        return self.result

    def cancel(self) -> None:
        """Stop between frames: nothing written is kept (the generator's cleanup runs)."""
        self._steps.close()


def clear(scene: bpy.types.Scene, job: Job) -> list[str]:
    """Remove what Cloth Retarget added to the scene: modifier, caches, binding. Files stay."""
    from .shape_key_cache import cache_objects, remove_object

    removed = []
    if job.target_cloth is not None and mesh_cache.remove_mesh_cache(job.target_cloth):
        removed.append(f"Mesh Cache modifier on '{job.target_cloth.name}'")
    for cloth in (job.source_cloth, job.target_cloth):
        if cloth is None:
            continue
        for obj in cache_objects(cloth):
            removed.append(f"shape-key cache '{obj.name}'")
            remove_object(obj)
    if binding_store.clear(scene):
        removed.append("binding")
    return removed
