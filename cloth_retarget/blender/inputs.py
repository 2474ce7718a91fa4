"""A job's inputs, checked and read: at the rest frame once, then frame by frame.

:class:`Inputs` owns the evaluation (evaluation.py) for the time of a run. Opening it checks the
job, reads every object at the rest frame (each once, whichever cells share it) and, where a
target's options ask for the drape, settles the cloths of each of its cells first (drape.py):
each cell's rest shapes are then values, :class:`RestShapes`, the cloth as read and as draped,
and whoever uses one says which. A run opens it as a stage (:meth:`Inputs.opening`: the drape's
frames are its progress, and it can stop between them); ``with Inputs(...)`` opens it all at once.
Every later frame's meshes come checked too: finite, with the vertices they had at rest.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable

import bpy
import numpy as np

from ..core.checks import body_warnings, first_non_finite
from ..core.collision import BodySurface
from ..core.detail import BodyFacing, character_turn
from ..core.options import RetargetOptions
from . import drape, export, session
from .checks import check_job, check_pin_group, pinned_vertices
from .errors import RetargetError
from .evaluation import Evaluation
from .jobs import Cell, Job, who
from .mesh_cache import check_inputs_keep_their_files
from .mesh_io import MeshSample, RestMesh, evaluated_mesh, read_topology, world_matrix, world_normals
from .modifier_stack import left_out_note
from .proximity import body_surface
from .stages import Driver, Progress, Steps


@dataclass(frozen=True)
class RestShapes:
    """A cloth's rest shape as read, and as the drape settled it (None where it was not)."""

    read: MeshSample
    draped: MeshSample | None = None

    @property
    def bound(self) -> MeshSample:
        """What the binding and the retarget start from: the draped shape where there is one."""
        return self.draped if self.draped is not None else self.read


@dataclass(frozen=True)
class CellInputs:
    """One garment on one target at the rest frame: the four meshes as read, the cloths' rest
    shapes, the source's pinned vertices (N,) bool, the warnings, what the drape did and both
    bodies at rest, to tell how far each turned at a frame (shared by the cells of a body)."""

    cell: Cell
    meshes: dict[str, RestMesh]  #: by role name
    source_shapes: RestShapes
    target_shapes: RestShapes
    pinned: np.ndarray | None
    warnings: tuple[str, ...]
    source_facing: BodyFacing
    target_facing: BodyFacing
    drape: dict = field(default_factory=dict)

    @property
    def draped(self) -> bool:
        return self.target_shapes.draped is not None

    def turn_at(self, source_turned: float, target_turned: float) -> np.ndarray:
        """The turn (3, 3) world details take at a frame where the source and target bodies turned
        so far (radians, :meth:`~..core.detail.BodyFacing.turned` of :attr:`source_facing` and
        :attr:`target_facing`) since the rest frame: the target's turn less the source's
        (:func:`~..core.detail.character_turn`), whatever carries it: the object, a parent, a bone."""
        return character_turn(source_turned, target_turned)


@dataclass(frozen=True)
class TargetFrame:
    body: MeshSample  #: the target body of the frame
    cloth_matrices: tuple[np.ndarray, ...]  #: (4, 4) each of its cloths' world matrix
    turned: float  #: how far (radians) the body turned about the vertical since the rest frame


@dataclass(frozen=True)
class FrameMeshes:
    """The inputs of one frame, in world space."""

    frame: int
    depsgraph: bpy.types.Depsgraph
    source_body: np.ndarray  #: (M_s, 3)
    source_cloths: tuple[np.ndarray, ...]  #: (N_g, 3) per garment (none when not read)
    targets: tuple[TargetFrame, ...]
    source_turned: float  #: how far (radians) the source body turned about the vertical since rest


def read_checked(obj: bpy.types.Object, depsgraph: bpy.types.Depsgraph, name: str, frame: int,
                 count: int | None = None) -> MeshSample:
    """``obj``'s evaluated mesh (``name`` in messages) at ``frame``, refused unless its
    coordinates are finite and (``count``) it has the vertices it had at rest."""
    sample = MeshSample.read(obj, depsgraph)
    if count is not None and len(sample.world) != count:
        raise RetargetError(f"{name} has {len(sample.world)} vertices at frame {frame} but had {count} at "
                            "the rest frame: it must keep its vertices over the range")
    bad = first_non_finite(sample.world)
    if bad is not None:
        raise RetargetError(f"{name} has a coordinate that is not a finite number at frame {frame} "
                            f"(vertex {bad})")
    return sample


def read_rest(obj: bpy.types.Object, depsgraph: bpy.types.Depsgraph, name: str, frame: int) -> RestMesh:
    """``obj`` at the rest ``frame``: a mesh with vertices and faces, finite."""
    mesh = evaluated_mesh(obj, depsgraph)
    if not len(mesh.vertices):
        raise RetargetError(f"{name} has no vertices at the rest frame {frame}")
    if not len(mesh.polygons):
        raise RetargetError(f"{name} has no faces at the rest frame {frame}")
    return RestMesh(read_topology(mesh), read_checked(obj, depsgraph, name, frame))


def read_rest_meshes(evaluation: Evaluation, objects: dict[str, tuple[str, bpy.types.Object]], frame: int
                     ) -> Steps[dict[str, RestMesh]]:
    """Each of ``objects`` (by key: its role, the object) read at the rest ``frame`` as
    :func:`read_rest` reads it, by key; yields after each."""
    read = {}
    for done, (key, (role, obj)) in enumerate(objects.items(), start=1):
        depsgraph = evaluation.go(frame)  # (anew where a save in between suspended the evaluation)
        read[key] = read_rest(evaluation.object(obj), depsgraph, who(role, obj), frame)
        yield Progress("read", done, len(objects), "object", detail=obj.name)
    return read


class Inputs:
    """The checked job with its meshes read at the rest frame (:attr:`cells`), a context
    manager that owns the frame-by-frame evaluation (opened at once, or by :meth:`opening`).
    ``extra`` objects are evaluated alongside, unchecked (the demo's references:
    :meth:`evaluated`)."""

    def __init__(self, job: Job, writes_output: bool, extra: Iterable[bpy.types.Object] = ()):
        check_job(job, writes_output)
        if writes_output:
            check_inputs_keep_their_files(job)
            export.check(job)
        self.job = job
        self._extra = tuple(extra)
        self.evaluation: Evaluation | None = None
        self.cells: tuple[CellInputs, ...] = ()

    def __enter__(self) -> Inputs:
        """Open the inputs all at once, unless :meth:`opening` did."""
        return self if self.evaluation is not None else Driver(self.opening()).run()

    def opening(self) -> Steps[Inputs]:
        """Open the inputs as a stage: yields after each frame of each drape; left open on
        returning (leave them with ``with``), closed on an error or when stopped."""
        job = self.job
        inputs = [job.source_body, *(garment.cloth for garment in job.garments)]
        cloths = [garment.cloth for garment in job.garments]
        for target in job.targets:
            inputs += [target.body, *target.cloths]
            cloths += target.cloths
        self.evaluation = Evaluation(job.scene, [*inputs, *self._extra], cloths=cloths)
        self.evaluation.__enter__()
        session.track(self.evaluation)
        try:
            self.cells = yield from self._read_rest()
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc_info) -> None:
        session.untrack(self.evaluation)
        self.evaluation.__exit__(*exc_info)

    def evaluated(self, obj: bpy.types.Object) -> bpy.types.Object:
        """The object to read for ``obj`` at the current frame (see Evaluation.object)."""
        return self.evaluation.object(obj)

    def _read_rest(self) -> Steps[tuple[CellInputs, ...]]:
        job = self.job
        # each object once, by its first role
        roles = {job.source_body.name: ("source_body", job.source_body)}
        for cell in job.cells:
            for role, obj in job.objects(cell).items():
                roles.setdefault(obj.name, (role, obj))
        read = yield from read_rest_meshes(self.evaluation, roles, job.rest_frame)
        # each body's rest for its turns, once, shared by its cells
        facings = {name: BodyFacing.of(read[name].sample.world, read[name].topology.triangles)
                   for name in {job.source_body.name, *(target.body.name for target in job.targets)}}
        source_body = read[job.source_body.name]
        warnings = body_warnings(who("source_body", job.source_body), source_body.sample.world,
                                 source_body.topology.triangles)
        cells = []
        for cell in job.cells:
            objects = job.objects(cell)
            meshes = {role: read[obj.name] for role, obj in objects.items()}
            source, target = meshes["source_cloth"].topology, meshes["target_cloth"].topology
            if source.num_vertices != target.num_vertices:
                raise RetargetError(f"{job.name(cell, 'source_cloth')} has {source.num_vertices} vertices, "
                                    f"{job.name(cell, 'target_cloth')} has {target.num_vertices}: they must "
                                    "be the same mesh")
            if not source.same_connectivity(target):
                raise RetargetError(f"{job.name(cell, 'source_cloth')} and {job.name(cell, 'target_cloth')} "
                                    "have the same vertex count but different connectivity")
            garment = job.garments[cell.garment]
            body = meshes["target_body"]
            notes = [*warnings, *unit_scale_note(job, cell), *self._left_out(cell, "source_cloth"),
                     *check_pin_group(garment.cloth, garment.pin_group, job.name(cell, "source_cloth")),
                     *body_warnings(job.name(cell, "target_body"), body.sample.world,
                                    body.topology.triangles),
                     *self._left_out(cell, "target_cloth")]
            pinned = pinned_vertices(garment.cloth, garment.pin_group, source.num_vertices)
            settled = drape.NOT_DRAPED
            if job.options(cell).drape:
                settled = yield from drape.settle_cell(job, cell, meshes)
            cells.append(CellInputs(
                cell, meshes, RestShapes(meshes["source_cloth"].sample, settled.source),
                RestShapes(meshes["target_cloth"].sample, settled.target), pinned,
                tuple(dict.fromkeys([*notes, *settled.warnings])), facings[job.source_body.name],
                facings[objects["target_body"].name], settled.facts))
        return tuple(cells)

    def _left_out(self, cell: Cell, role: str) -> list[str]:
        """The line saying which modifiers of a cloth are left out of what is read, if any."""
        obj = self.job.objects(cell)[role]
        names = self.evaluation.left_out.get(obj.name)
        return [left_out_note(who(role, obj), [obj.modifiers[name] for name in names])] if names else []

    def read_frame(self, frame: int, cloths: bool = True) -> FrameMeshes:
        """Evaluate ``frame`` and read the bodies, the target cloths' matrices and (``cloths``)
        the source cloths, each checked: the vertices it had at rest, finite coordinates; and how
        far each body turned since the rest frame, once for all its cells."""
        job = self.job
        depsgraph = self.evaluation.go(frame)
        first = self.cells[0]

        def sample(role: str, obj: bpy.types.Object, rest: RestMesh) -> MeshSample:
            return read_checked(self.evaluated(obj), depsgraph, who(role, obj), frame, len(rest.sample.world))

        targets = []
        for index, target in enumerate(job.targets):
            cell = next(cell for cell in self.cells if cell.cell.target == index)
            matrices = []
            for cloth in target.cloths:
                matrix = world_matrix(self.evaluated(cloth), depsgraph)
                if not np.isfinite(matrix).all():
                    raise RetargetError(f"{who('target_cloth', cloth)} has a transform that is not finite at "
                                        f"frame {frame}")
                matrices.append(matrix)
            body = sample("target_body", target.body, cell.meshes["target_body"])
            targets.append(TargetFrame(body, tuple(matrices), cell.target_facing.turned(body.world)))
        garments = []
        if cloths:
            for index, garment in enumerate(job.garments):
                rest = next(cell for cell in self.cells if cell.cell.garment == index).meshes["source_cloth"]
                garments.append(sample("source_cloth", garment.cloth, rest).world)
        source_body = sample("source_body", job.source_body, first.meshes["source_body"]).world
        return FrameMeshes(frame, depsgraph, source_body, tuple(garments), tuple(targets),
                           first.source_facing.turned(source_body))

    def body_surface(self, meshes: FrameMeshes, target: int) -> BodySurface:
        """A target body of this frame with its nearest-point query, and Blender's vertex normals
        (computed in C)."""
        body = self.job.targets[target].body
        sample = meshes.targets[target].body
        normals = world_normals(evaluated_mesh(self.evaluated(body), meshes.depsgraph), sample.matrix)
        cell = next(cell for cell in self.cells if cell.cell.target == target)
        topology = cell.meshes["target_body"].topology
        return body_surface(topology, sample, normals)


def unit_scale_note(job: Job, cell: Cell) -> list[str]:
    """The line saying what the options' lengths are in a scene whose Unit Scale is not 1: Blender
    units, as Blender's own lengths are (a scene modelled in centimetres wants them 100x)."""
    scale = job.scene.unit_settings.scale_length
    if scale == 1.0:
        return []
    offset, reach = job.options(cell).collision_offset, job.bind_options.max_distance
    default = RetargetOptions().collision_offset  # in metres, as meant at a Unit Scale of 1

    def metric(length: float) -> str:
        return f"{1000 * length * scale:.3g} mm"

    return [f"scene '{job.scene.name}' has a Unit Scale of {scale:g}: Cloth Retarget's lengths are Blender "
            f"units, as Blender's own are, so the offset {offset:g} keeps {metric(offset)} from the body and "
            f"the max distance {reach:g} reaches {metric(reach)}; the panel's Options show them in the "
            f"scene's units, and on the command line --offset {default / scale:g} keeps "
            f"{metric(default / scale)}"]
