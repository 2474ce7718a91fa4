"""The one path the N-panel and the command line share: check a job, bind, bake, retarget.

A job is one source and one target (:class:`Job`); a crowd is one source and many targets, a job
per target (:class:`Crowd`). Every command opens its :class:`Inputs` once: each input checked and
read at the rest frame before anything is written. :func:`bake` and :func:`retarget` are
generators that yield :class:`Progress` after every frame, so the UI can draw progress and cancel
between frames; :class:`Task` drives them. Frames shared among processes (``--jobs``, farms) are
farm.py's. Whatever happens, the user's scene is left as it was (evaluation.py), files appear
whole or not at all (core/files.py), and shape-key caches and a new binding are stored only once
the run is complete.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections import defaultdict
from dataclasses import dataclass, field
from typing import Callable, Generator, Iterable

import bpy
import numpy as np

from ..core.binding import Binding, bind as bind_cloth, bind_like
from ..core.checks import body_warnings, first_non_finite
from ..core.collision import BodySurface
from ..core.files import Outputs
from ..core.mesh import to_local
from ..core.options import (ROLE_NAMES, ROLES, BindOptions, OptionError, RetargetOptions, RunOptions,
                            as_plain, option_specs, options_from)
from ..core.pc2 import PC2Writer
from ..core.quality import QualityAccumulator, Records, body_height, per_frame
from ..core.quality import summary as quality_summary
from ..core.retarget import FrameResult, RestState, Retargeter, SourceFrame, SourceMotion
from ..core.topology import Topology
from . import binding_store, kernels, mesh_cache, worst_frames_store
from .binding_store import StoredBinding
from .evaluation import Evaluation
from .mesh_io import MeshSample, evaluated_mesh, read_topology, vertex_group_weights, world_matrix, world_normals
from .proximity import BVHFirstHits, BVHNearestTriangles
from .shape_key_cache import ShapeKeyCache

LABELS = {role.name: role.label.lower() for role in ROLES}
SOURCE_ROLES = ("source_body", "source_cloth")
TARGET_ROLES = ("target_body", "target_cloth")
#: Detail vectors shorter than this cannot pierce anything but their own triangles (scene units).
SELF_COLLISION_MIN_DETAIL = 1e-3


class RetargetError(Exception):
    """A problem with the user's input, said in one line that names it."""


@dataclass(frozen=True)
class Progress:
    stage: str
    done: int
    total: int
    unit: str = "frame"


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


@dataclass(frozen=True)
class Crowd:
    """One source and many targets: a job per target, all with the same source objects, frames,
    rest frame, binding options and pin group; each with its target, output and options. The
    source's side of every frame is computed once for all of them."""

    jobs: tuple[Job, ...]

    @property
    def first(self) -> Job:
        return self.jobs[0]

    @property
    def frames(self) -> range:
        return self.first.frames


def crowd_of(work: Job | Crowd) -> Crowd:
    return work if isinstance(work, Crowd) else Crowd((work,))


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


def work_from_scene(scene: bpy.types.Scene) -> Job | Crowd:
    """The job the settings describe, or, with more targets listed, the crowd: each target
    cloth's PC2 is then ``<its name>.pc2`` in the Output's folder."""
    job = job_from_scene(scene)
    more = scene.cloth_retarget.more_targets
    if not len(more):
        return job
    folder = os.path.dirname(job.output_path)
    pairs = [(job.objects["target_body"], job.objects["target_cloth"])] + [(entry.body, entry.cloth) for entry in more]
    return Crowd(tuple(dataclasses.replace(
        job, objects={**job.objects, "target_body": body, "target_cloth": cloth},
        output_path=os.path.join(folder, f"{cloth.name if cloth else 'cloth'}.pc2")) for body, cloth in pairs))


# --- checks -----------------------------------------------------------------------------------


def check_objects(objects: dict[str, bpy.types.Object | None], roles: Iterable[str]) -> None:
    """Raise :class:`RetargetError` unless each of ``roles`` has a mesh object of its own."""
    seen: dict[str, str] = {}
    for role in roles:
        obj = objects.get(role)
        if obj is None:
            raise RetargetError(f"no {LABELS[role]} set")
        if obj.type != "MESH":
            raise RetargetError(f"{LABELS[role]} '{obj.name}' is not a mesh (it is a {obj.type.lower()})")
        if obj.name in seen:
            raise RetargetError(f"'{obj.name}' is both the {seen[obj.name]} and the {LABELS[role]}")
        seen[obj.name] = LABELS[role]


def check_job(job: Job, writes_output: bool) -> None:
    """Raise :class:`RetargetError` naming the first problem of ``job`` that can be seen without
    evaluating the scene; change nothing."""
    check_objects(job.objects, ROLE_NAMES)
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


def check_crowd(crowd: Crowd, writes_output: bool) -> None:
    """:func:`check_job` for each target, and what a crowd needs of them together."""
    first = crowd.first
    shared = ("scene", "frame_start", "frame_end", "rest_frame", "bind_options", "pin_group")
    seen: dict[str, str] = {first.objects[role].name: LABELS[role] for role in SOURCE_ROLES
                            if first.objects[role] is not None}
    outputs: set[str] = set()
    for job in crowd.jobs:
        check_job(job, writes_output)
        if any(getattr(job, name) != getattr(first, name) for name in shared) or any(
                job.objects[role] != first.objects[role] for role in SOURCE_ROLES):
            raise RetargetError(f"the targets of one run share their source, frames and binding options: "
                                f"{job.name('target_cloth')} has others")
        for role in TARGET_ROLES:
            name = job.objects[role].name
            if name in seen:
                raise RetargetError(f"'{name}' is both the {seen[name]} and a {LABELS[role]}")
            seen[name] = LABELS[role]
        if writes_output and job.output_path in outputs:
            raise RetargetError(f"two targets write to '{job.output_path}'")
        outputs.add(job.output_path)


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


# --- the inputs, at rest and frame by frame ---------------------------------------------------


@dataclass
class TargetInputs:
    """One target's view of the inputs at rest: its job, and the four roles' meshes (the source's
    shared with the other targets)."""

    job: Job
    index: int
    topology: dict[str, Topology]
    rest: dict[str, MeshSample]
    warnings: list[str]
    drape: dict = field(default_factory=dict)  #: what the drape did, when the options ask for it (drape.py)
    undraped: dict[str, MeshSample] = field(default_factory=dict)  #: the cloths' rest shapes the drape replaced


@dataclass
class TargetMeshes:
    body: MeshSample  #: the target body of the frame
    cloth_matrix: np.ndarray  #: (4, 4) the target cloth's world matrix


@dataclass
class FrameMeshes:
    """The inputs of one frame, in world space."""

    depsgraph: bpy.types.Depsgraph
    source_body: np.ndarray  #: (M_s, 3)
    source_cloth: np.ndarray | None  #: (N, 3), when read
    targets: list[TargetMeshes]

    @property
    def target_body(self) -> MeshSample:  # a job's one target
        return self.targets[0].body

    @property
    def target_cloth_matrix(self) -> np.ndarray:
        return self.targets[0].cloth_matrix


def role_key(role: str, index: int) -> str:
    """The evaluation's name of a role's object: the source's once, the targets' by index."""
    return role if role in SOURCE_ROLES else f"{role} {index}"


class Inputs:
    """A checked job or crowd with its meshes read at the rest frame; a context manager that owns
    the frame-by-frame evaluation (evaluation.py) and gives every later frame, checked too.

    ``targets`` holds each target's view; for a job, ``job``, ``rest``, ``topology`` and
    ``warnings`` are its one target's. ``extra`` objects (by name) are evaluated alongside,
    unchecked (the demo's references).
    """

    def __init__(self, work: Job | Crowd, writes_output: bool, extra: dict[str, bpy.types.Object] | None = None):
        self.crowd = crowd_of(work)
        check_crowd(self.crowd, writes_output)
        self._extra = extra or {}
        self.evaluation: Evaluation | None = None
        self.targets: list[TargetInputs] = []
        self.pinned: np.ndarray | None = None

    @property
    def job(self) -> Job:
        return self.crowd.first

    @property
    def rest(self) -> dict[str, MeshSample]:
        return self.targets[0].rest

    @property
    def topology(self) -> dict[str, Topology]:
        return self.targets[0].topology

    @property
    def warnings(self) -> list[str]:
        return self.targets[0].warnings

    @property
    def drape(self) -> dict:
        return self.targets[0].drape

    @property
    def undraped(self) -> dict[str, MeshSample]:
        return self.targets[0].undraped

    def __enter__(self) -> Inputs:
        first = self.crowd.first
        objects = {role: first.objects[role] for role in SOURCE_ROLES}
        for index, job in enumerate(self.crowd.jobs):
            objects.update({role_key(role, index): job.objects[role] for role in TARGET_ROLES})
        muted = tuple(job.objects["target_cloth"] for job in self.crowd.jobs)
        self.evaluation = Evaluation(first.scene, {**objects, **self._extra}, muted=muted)
        self.evaluation.__enter__()
        _ACTIVE.append(self.evaluation)
        try:
            self._read_rest()
            for target in self.targets:  # the settled shapes replace the cloths' rest shapes (issue 14)
                if target.job.options.drape:
                    from .drape import drape_rest
                    target.drape = drape_rest(self.evaluation, target)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc_info) -> None:
        _ACTIVE.remove(self.evaluation)
        self.evaluation.__exit__(*exc_info)

    def _read(self, job: Job, role: str, index: int, depsgraph) -> tuple[Topology, MeshSample]:
        frame = job.rest_frame
        obj = self.evaluation.object(role_key(role, index))
        mesh = evaluated_mesh(obj, depsgraph)
        if not len(mesh.vertices):
            raise RetargetError(f"{job.name(role)} has no vertices at the rest frame {frame}")
        if not len(mesh.polygons):
            raise RetargetError(f"{job.name(role)} has no faces at the rest frame {frame}")
        sample = MeshSample.read(obj, depsgraph)
        self._check_finite(job, role, sample.world, frame)
        return read_topology(mesh), sample

    def _read_rest(self) -> None:
        first = self.crowd.first
        depsgraph = self.evaluation.go(first.rest_frame)
        source = {role: self._read(first, role, 0, depsgraph) for role in SOURCE_ROLES}
        cloth = source["source_cloth"][0]
        self.pinned = pinned_vertices(first.objects["source_cloth"], first.pin_group, cloth.num_vertices)
        source_warnings = body_warnings(first.name("source_body"), source["source_body"][1].world,
                                        source["source_body"][0].triangles)
        for index, job in enumerate(self.crowd.jobs):
            meshes = {**source, **{role: self._read(job, role, index, depsgraph) for role in TARGET_ROLES}}
            target = meshes["target_cloth"][0]
            if cloth.num_vertices != target.num_vertices:
                raise RetargetError(
                    f"{job.name('source_cloth')} has {cloth.num_vertices} vertices, {job.name('target_cloth')} "
                    f"has {target.num_vertices}: they must be the same mesh"
                )
            if not cloth.same_connectivity(target):
                raise RetargetError(f"{job.name('source_cloth')} and {job.name('target_cloth')} have the same "
                                    "vertex count but different connectivity")
            body = meshes["target_body"]
            warnings = source_warnings + body_warnings(job.name("target_body"), body[1].world, body[0].triangles)
            self.targets.append(TargetInputs(job, index, {role: m[0] for role, m in meshes.items()},
                                             {role: m[1] for role, m in meshes.items()}, warnings))

    def _check_finite(self, job: Job, role: str, positions: np.ndarray, frame: int) -> None:
        bad = first_non_finite(positions)
        if bad is not None:
            raise RetargetError(f"{job.name(role)} has a coordinate that is not a finite number at "
                                f"frame {frame} (vertex {bad})")

    def _sample(self, target: TargetInputs, role: str, depsgraph, frame: int) -> MeshSample:
        sample = MeshSample.read(self.evaluation.object(role_key(role, target.index)), depsgraph)
        expected = len(target.rest[role].world)
        if len(sample.world) != expected:
            raise RetargetError(f"{target.job.name(role)} has {len(sample.world)} vertices at frame {frame} but "
                                f"had {expected} at the rest frame: it must keep its vertices over the range")
        self._check_finite(target.job, role, sample.world, frame)
        return sample

    def read_frame(self, frame: int, cloth: bool = True) -> FrameMeshes:
        """Evaluate ``frame`` and read the bodies, the target cloths' matrices and (``cloth``) the
        source cloth, each checked: same vertex count as at rest, finite coordinates."""
        depsgraph = self.evaluation.go(frame)
        first = self.targets[0]
        targets = []
        for target in self.targets:
            matrix = world_matrix(self.evaluation.object(role_key("target_cloth", target.index)), depsgraph)
            if not np.isfinite(matrix).all():
                raise RetargetError(f"{target.job.name('target_cloth')} has a transform that is not finite "
                                    f"at frame {frame}")
            targets.append(TargetMeshes(self._sample(target, "target_body", depsgraph, frame), matrix))
        return FrameMeshes(
            depsgraph=depsgraph,
            source_body=self._sample(first, "source_body", depsgraph, frame).world,
            source_cloth=self._sample(first, "source_cloth", depsgraph, frame).world if cloth else None,
            targets=targets,
        )

    def body_surface(self, meshes: FrameMeshes, index: int = 0) -> BodySurface:
        """A target body of this frame with its BVH tree, and Blender's vertex normals (computed in C)."""
        target = self.targets[index]
        obj, sample = self.evaluation.object(role_key("target_body", index)), meshes.targets[index].body
        query = kernels.nearest_query(obj, meshes.depsgraph, target.topology["target_body"], sample)
        normals = world_normals(evaluated_mesh(obj, meshes.depsgraph), sample.matrix)
        return BodySurface(sample.world, target.topology["target_body"].triangles, query, normals)


#: The evaluations of the runs going on (a modal run in the GUI: see operators.py), and the live
#: preview (preview.py): whatever a save must suspend.
_ACTIVE: list[Evaluation] = []


def suspend_runs() -> None:
    """Put the user's data back as the user had it while runs go on (before a save, say)."""
    for evaluation in _ACTIVE:
        evaluation.suspend()


def resume_runs() -> None:
    for evaluation in _ACTIVE:
        evaluation.resume()


def group_weights(obj: bpy.types.Object, group_name: str, count: int, what: str = "vertex group") -> np.ndarray:
    """The weights (N,) of ``obj``'s vertex group ``group_name`` (0 where a vertex is not in it),
    for its evaluated mesh of ``count`` vertices; :class:`RetargetError` when modifiers changed
    the vertices the group is on."""
    if len(obj.data.vertices) != count:
        raise RetargetError(f"{what} '{group_name}' is on the mesh before modifiers, which has "
                            f"{len(obj.data.vertices)} vertices, not {count}")
    return vertex_group_weights(obj, group_name)


def pinned_vertices(cloth: bpy.types.Object, group_name: str, count: int) -> np.ndarray | None:
    """Vertices (N,) bool with more than half weight in ``cloth``'s pin group, if any ("": none)."""
    return group_weights(cloth, group_name, count, "pin group") > 0.5 if group_name else None


# --- step 1: bind -----------------------------------------------------------------------------


def _bind_to(inputs: Inputs, target: TargetInputs, side: str) -> tuple[Binding, int, BVHNearestTriangles]:
    """Bind ``side``'s cloth to its body at rest: the binding, the vertices out of reach, the query."""
    job, depsgraph = target.job, inputs.evaluation.go(target.job.rest_frame)
    body = f"{side}_body"
    topology, sample = target.topology[body], target.rest[body]
    query = BVHNearestTriangles(inputs.evaluation.object(role_key(body, target.index)), depsgraph, topology,
                                sample.local, sample.matrix)
    cloth = target.rest[f"{side}_cloth"].world
    candidates, in_reach = query.binding_candidates(cloth, job.bind_options.control_faces, job.bind_options.max_distance)
    return (bind_cloth(cloth, sample.world, topology.triangles, job.bind_options, candidates),
            int(np.count_nonzero(~in_reach)), query)


def make_bindings(inputs: Inputs) -> list[StoredBinding]:
    """Register the source cloth to its body, and each target cloth to its, at the rest frame
    (not stored: see :func:`bind`). The source is bound once for all targets, but for each
    draped one: a target's drape changes the source's rest shape too (core/drape.py)."""
    shared = None
    bindings = []
    for target in inputs.targets:
        if target.undraped:
            source, source_out, _ = _bind_to(inputs, target, "source")
        else:
            if shared is None:
                shared = _bind_to(inputs, target, "source")[:2]
            source, source_out = shared
        job, body_topology = target.job, target.topology["target_body"]
        # Bodies with one mesh (one character reshaped): the target follows the same body parts
        # as the source, whichever triangles are nearest on each (measured on the demo: less
        # stretch, closer to re-simulation).
        corresponding = np.array_equal(body_topology.triangles, target.topology["source_body"].triangles)
        body, cloth = target.rest["target_body"], target.rest["target_cloth"].world
        if corresponding:
            bound = bind_like(source, cloth, body.world, body_topology.triangles)
            query = BVHNearestTriangles(inputs.evaluation.object(role_key("target_body", target.index)),
                                        inputs.evaluation.go(job.rest_frame), body_topology, body.local, body.matrix)
        else:
            bound, _, query = _bind_to(inputs, target, "target")
        rest_distance = BodySurface(body.world, body_topology.triangles, query).sample(cloth)[2]
        target_out = int(np.count_nonzero(np.abs(rest_distance) > job.bind_options.max_distance))
        bindings.append(StoredBinding(
            rest_frame=job.rest_frame, objects=dict(job.objects),
            vertex_counts={role: len(sample.world) for role, sample in target.rest.items()},
            source=source, target=bound, target_rest_distance=rest_distance, options=job.bind_options,
            corresponding_faces=corresponding, out_of_reach={"source": source_out, "target": target_out},
            warnings=tuple(target.warnings), draped=bool(target.undraped),
        ))
    return bindings


def make_binding(inputs: Inputs) -> StoredBinding:
    """The binding of a job's one target (see :func:`make_bindings`)."""
    return make_bindings(inputs)[0]


def bind(job: Job) -> StoredBinding:
    """The Bind command: register both cloths to their bodies at the rest frame, store it."""
    with Inputs(job, writes_output=False) as inputs:
        stored = make_binding(inputs)
    binding_store.save(job.scene, stored)
    return stored


def bindings_for(inputs: Inputs, rebind: bool) -> tuple[list[StoredBinding], bool]:
    """The bindings to run with, and whether they are new (a job's to store once the run is
    complete; a crowd's are made for each run).

    A job's is the scene's unless ``rebind``, it was made for other objects, or either was
    draped (the drape's shapes follow its options: made anew each time); one made for these
    objects when their meshes had other vertex counts is refused.
    """
    job = inputs.job
    stored = None if rebind or len(inputs.targets) > 1 else binding_store.load(job.scene)
    if (stored is None or stored.draped or bool(inputs.undraped)
            or any(stored.objects[role] != obj for role, obj in job.objects.items())):
        return make_bindings(inputs), len(inputs.targets) == 1
    for role, sample in inputs.rest.items():
        if len(sample.world) != stored.vertex_counts[role]:
            raise RetargetError(f"{job.name(role)} has {len(sample.world)} vertices at the rest frame but "
                                f"had {stored.vertex_counts[role]} when bound: bind again")
    return [stored], False


# --- steps 2-7: bake and retarget ------------------------------------------------------------


@dataclass
class RunReport:
    """What a run did for one target: METHOD.md's measures (retarget), the binding, seconds per
    stage (a crowd's shared stages are in its own report)."""

    mode: str  #: "bake" or "retarget"
    output: str
    objects: dict[str, str]  #: the objects' names by role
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


@dataclass
class CrowdReport:
    """What a crowd's run did: a report per target, and the seconds of the whole run."""

    targets: list[RunReport]
    seconds: dict
    processes: int = 1

    @property
    def warnings(self) -> list[str]:
        """Every target's warnings, each once."""
        return list(dict.fromkeys(warning for target in self.targets for warning in target.warnings))

    def as_dict(self) -> dict:
        return {"targets": [target.as_dict() for target in self.targets], "seconds": self.seconds,
                "processes": self.processes}


def make_retargeter(target: Inputs | TargetInputs, binding: StoredBinding, options: RetargetOptions | None = None,
                    source: SourceMotion | None = None, pinned: np.ndarray | None = None) -> Retargeter:
    """The core's retargeter for a target (a job's one, given its ``Inputs``) with other
    ``options`` or the target's own, from the rest frame's meshes; ``source`` a source side
    shared with other targets."""
    if isinstance(target, Inputs):
        target, pinned = target.targets[0], target.pinned
    topology, rest = target.topology, target.rest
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
            pinned=pinned,
            body_height_ratio=body_height(rest["target_body"].world) / body_height(rest["source_body"].world),
        ),
        options or target.job.options,
        make_hits=lambda positions, _: BVHFirstHits(positions, cloth_triangles, SELF_COLLISION_MIN_DETAIL,
                                                    own_triangles),
        source=source,
    )


class Run:
    """What a run of a job or crowd keeps: its inputs and bindings, a retargeter per target
    (targets with the same source-side options share one source side), the reports, the
    clock, the shape-key caches."""

    def __init__(self, mode: str, inputs: Inputs, bindings: list[StoredBinding], started: float):
        self.mode, self.inputs, self.bindings, self.started = mode, inputs, bindings, started
        self.timings: defaultdict[str, float] = defaultdict(float)
        sources: dict[tuple, SourceMotion] = {}
        self.retargeters: list[Retargeter] = []
        for target, binding in zip(inputs.targets, bindings):
            # a draped target's source side is its own (its drape changed the source's rest shape)
            key = (SourceMotion.key(target.job.options), target.index if target.undraped else None)
            retargeter = make_retargeter(target, binding, source=sources.get(key), pinned=inputs.pinned)
            sources.setdefault(key, retargeter.source)
            self.retargeters.append(retargeter)
        self.sources = list(sources.values())
        self.reports = [RunReport(
            mode=mode, output=target.job.output_path if mode == "retarget" else "",
            objects={role: obj.name for role, obj in target.job.objects.items()},
            frames=[target.job.frame_start, target.job.frame_end], rest_frame=binding.rest_frame,
            vertices=binding.source.num_vertices,
            options={**as_plain(binding.options), **as_plain(target.job.options), **as_plain(target.job.run_options)},
            bind={"corresponding_faces": binding.corresponding_faces, "out_of_reach": binding.out_of_reach},
            warnings=list(target.warnings) + kernels.warnings(), drape=dict(target.drape),
        ) for target, binding in zip(inputs.targets, bindings)]
        self.counts = [defaultdict(int) for _ in inputs.targets]
        self.caches: list[ShapeKeyCache] = []

    @property
    def vertices(self) -> int:
        return self.bindings[0].source.num_vertices

    def lap(self, name: str, since: float) -> float:
        now = time.perf_counter()
        self.timings[name] += now - since
        return now

    def qualities(self, indices: tuple[int, ...] | None = None) -> list[QualityAccumulator]:
        """A fresh accumulator of the quality measures per target (of ``indices``, or all)."""
        targets = self.inputs.targets if indices is None else [self.inputs.targets[i] for i in indices]
        rests = [{**target.rest, **target.undraped} for target in targets]  # stretch against the cloths' own lengths
        return [QualityAccumulator(
            target.topology["source_cloth"].edges, rest["target_cloth"].world, rest["source_cloth"].world,
            body_height(rest["target_body"].world), body_height(rest["source_body"].world),
        ) for target, rest in zip(targets, rests)]

    def compute(self, frame: int, qualities: list[QualityAccumulator], indices: tuple[int, ...] | None = None
                ) -> tuple[FrameMeshes, list[FrameResult]]:
        """Retarget ``frame`` for every target (of ``indices``, or all) and account it in
        ``qualities``: the source's side once per distinct source-side options, then each target's."""
        clock = time.perf_counter()
        meshes = self.inputs.read_frame(frame)
        self.lap("evaluate", clock)
        shared: dict[int, SourceFrame] = {}
        results = []
        for quality, index in zip(qualities, range(len(self.retargeters)) if indices is None else indices):
            retargeter = self.retargeters[index]
            source = shared.get(id(retargeter.source))
            if source is None:
                source = shared[id(retargeter.source)] = retargeter.source.frame(meshes.source_body, meshes.source_cloth)
            clock = time.perf_counter()
            surface = self.inputs.body_surface(meshes, index)
            clock = self.lap("evaluate", clock)
            result = retargeter.frame_from(source, surface)
            clock = time.perf_counter()
            quality.add_frame(frame, result.cloth, result.signed_distance, result.body_oriented_target,
                              meshes.source_cloth, result.body_oriented_source, result.inside_before)
            self.lap("quality", clock)
            results.append(result)
        return meshes, results

    def collect(self) -> None:
        """Move the retargeters' own seconds and counts so far into the run's."""
        for source in self.sources:
            for name, seconds in source.timings.items():
                self.timings[name] += seconds
            source.timings.clear()
        for counts, retargeter in zip(self.counts, self.retargeters):
            for name, seconds in retargeter.timings.items():
                self.timings[name] += seconds
            counts["nearest_queries"] += retargeter.nearest_queries
            retargeter.timings.clear()
            retargeter.nearest_queries = 0

    def start_caches(self) -> None:
        """Shape-key caches of the body-oriented source cloth and of each target's (kept only if
        finished)."""
        inputs = self.inputs
        depsgraph = inputs.evaluation.go(inputs.job.rest_frame)
        roles = [("source_cloth", 0, "source")] + [("target_cloth", target.index, "target") for target in inputs.targets]
        for role, index, side in roles:
            target = inputs.targets[index]
            cloth = target.job.objects[role]
            self.caches.append(ShapeKeyCache(
                inputs.job.scene, f"{cloth.name} body-oriented", f"body_oriented_{side}", cloth,
                evaluated_mesh(inputs.evaluation.object(role_key(role, index)), depsgraph), target.rest[role].world,
            ))

    def add_to_caches(self, frame: int, source: np.ndarray, targets: list[np.ndarray]) -> None:
        clock = time.perf_counter()
        for cache, positions in zip(self.caches, (source, *targets)):
            cache.add_frame(frame, positions)
        self.lap("shape_keys", clock)

    def discard(self) -> None:
        for cache in self.caches:
            cache.discard_unless_finished()

    def finish_caches(self, stored_is_new: bool) -> None:
        """Link the caches, store a job's new binding."""
        clock = time.perf_counter()
        for cache in self.caches:
            cache.finish()
        if stored_is_new:
            binding_store.save(self.inputs.job.scene, self.bindings[0])
        self.lap("finish", clock)

    def finish(self, records: list[Records] | None, stored_is_new: bool, processes: int = 1) -> RunReport | CrowdReport:
        """The reports, with each target's quality (``records``) and the seconds; the caches linked
        and a job's new binding stored. A job's one report, or a crowd's."""
        self.finish_caches(stored_is_new)
        self.timings["total"] = time.perf_counter() - self.started
        for index, report in enumerate(self.reports):
            if records is not None:
                report.quality = quality_summary(records[index], self.vertices, self._heights(index))
                report.per_frame = per_frame(records[index], self.vertices)
            report.counts = dict(self.counts[index])
            report.processes = processes
        if len(self.reports) == 1:
            self.reports[0].seconds = dict(self.timings)
            return self.reports[0]
        return CrowdReport(self.reports, dict(self.timings), processes)

    def _heights(self, index: int) -> tuple[float, float]:
        rest = self.inputs.targets[index].rest
        return body_height(rest["target_body"].world), body_height(rest["source_body"].world)


def compile_kernels() -> Generator[Progress, None, None]:
    """The compiled kernels made ready, one at a time (compiled at a first run, then loaded from
    numba's cache; nothing to do where numba is missing or in a process that did it already)."""
    for done, total in kernels.compile_all():
        yield Progress("compile", done, total, "kernel")


def bake(job: Job, rebind: bool = False) -> Generator[Progress, None, RunReport]:
    """Bake the body-oriented source and target cloth as shape-key caches, frame by frame."""
    yield from compile_kernels()
    started = time.perf_counter()
    with Inputs(job, writes_output=False) as inputs:
        bindings, is_new = bindings_for(inputs, rebind)
        run = Run("bake", inputs, bindings, started)
        try:
            retargeter = run.retargeters[0]
            run.start_caches()
            run.timings["setup"] = time.perf_counter() - started
            for done, frame in enumerate(job.frames, start=1):
                clock = time.perf_counter()
                meshes = inputs.read_frame(frame, cloth=False)
                clock = run.lap("evaluate", clock)
                bo_source, bo_target = retargeter.body_oriented(meshes.source_body, meshes.target_body.world)
                run.lap("body_oriented", clock)
                run.add_to_caches(frame, bo_source, [bo_target])
                yield Progress("bake", done, len(job.frames))
        except BaseException:
            run.discard()
            raise
    return run.finish(None, is_new)


def retarget(work: Job | Crowd, rebind: bool = False, bake_caches: bool = False, outputs: Outputs | None = None,
             ) -> Generator[Progress, None, RunReport | CrowdReport]:
    """Retarget frame by frame into the PC2 at each target's output, played on its target cloth
    by its Mesh Cache modifier; with ``bake_caches`` also the body-oriented shape-key caches.

    The PC2 files go into ``outputs`` (committed by the caller, with its other files), or, without
    them, into their own, committed at the end. Yields after each frame; the report (a job's, or
    a crowd's) is the generator's return value (see :class:`Task`). farm.py shares the frames
    among processes.
    """
    yield from compile_kernels()
    started = time.perf_counter()
    own_outputs = outputs is None
    outputs = Outputs() if own_outputs else outputs
    crowd = crowd_of(work)
    with Inputs(crowd, writes_output=True) as inputs:
        bindings, is_new = bindings_for(inputs, rebind)
        run = Run("retarget", inputs, bindings, started)
        try:
            if bake_caches:
                run.start_caches()
            writers = [PC2Writer(outputs.open(job.output_path), run.vertices, job.frame_start) for job in crowd.jobs]
            qualities = run.qualities()
            run.timings["setup"] = time.perf_counter() - started
            for done, frame in enumerate(crowd.frames, start=1):
                meshes, results = run.compute(frame, qualities)
                clock = time.perf_counter()
                for writer, result, target in zip(writers, results, meshes.targets):
                    writer.write(to_local(result.cloth, target.cloth_matrix))
                run.lap("write", clock)
                if bake_caches:
                    run.add_to_caches(frame, results[0].body_oriented_source,
                                      [result.body_oriented_target for result in results])
                yield Progress("retarget", done, len(crowd.frames))
            for writer in writers:
                writer.finish()
            run.collect()
        except BaseException:
            run.discard()
            if own_outputs:
                outputs.discard()
            raise
    if own_outputs:
        outputs.commit()
    play_results(crowd)
    return run.finish([quality.finish() for quality in qualities], is_new)


def play_results(crowd: Crowd) -> None:
    """Each target cloth plays its PC2 through its Mesh Cache modifier."""
    for job in crowd.jobs:
        mesh_cache.apply_mesh_cache(job.objects["target_cloth"], job.output_path, job.frame_start)


class Task:
    """Drives a stage generator: one frame per :meth:`step`, or all of it with :meth:`run`."""

    def __init__(self, steps: Generator[Progress, None, RunReport | CrowdReport]):
        self._steps = steps
        self.progress: Progress | None = None
        self.result: RunReport | CrowdReport | None = None

    def step(self) -> bool:
        """Advance one frame; False once finished (then :attr:`result` holds the report)."""
        try:
            self.progress = next(self._steps)
            return True
        except StopIteration as finished:
            self.result = finished.value
            return False

    def run(self, on_progress: Callable[[Progress], None] | None = None) -> RunReport | CrowdReport:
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
    if worst_frames_store.clear(job.scene):
        removed.append("worst frames")
    return removed
