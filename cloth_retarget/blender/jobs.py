"""The run model: what a run retargets, from the scene's settings (or the command's flags).

A job is a source character and the targets that get what it wears: the source body, its
garments (its cloths, inner to outer, each with its pin group) and, for each target, a body, a
cloth per garment dressed on it, the PC2 file each cloth's result is written to, and the
target's options; and the Alembic and USD files that also get every target cloth
(:class:`Exports`). Each garment on each target is a :class:`Cell`. The panel's four objects are
the job of one cell; a crowd has more targets, an outfit more garments: the code that reads,
binds, runs and reports goes over the cells and never asks which kind of job it has.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace

import bpy

from ..core.job_file import JobSpec, TargetSpec
from ..core.options import ROLES, BindOptions, RetargetOptions, RunOptions, as_plain

LABELS = {role.name: role.label.lower() for role in ROLES}


def who(role: str, obj: bpy.types.Object) -> str:
    """``source body 'Woman'``: how messages name an object in its role."""
    return f"{LABELS[role]} '{obj.name}'"


@dataclass(frozen=True)
class Garment:
    """One garment the source wears: its cloth, and the vertex group of it held where the binding
    puts it ("": none)."""

    cloth: bpy.types.Object
    pin_group: str = ""


@dataclass(frozen=True)
class Target:
    """A character that gets the garments: its body, its cloth for each garment (in the garments'
    order), the PC2 file each cloth's result goes to, and its options."""

    body: bpy.types.Object
    cloths: tuple[bpy.types.Object, ...]
    outputs: tuple[str, ...]
    options: RetargetOptions = RetargetOptions()


@dataclass(frozen=True)
class Exports:
    """The files a run also writes, each holding every target cloth of the job as it plays the
    run's result (export.py): an Alembic and a USD file ("": none)."""

    alembic: str = ""
    usd: str = ""

    def items(self) -> list[tuple[str, str]]:
        """(format, path) of each file to write: "alembic" before "usd"."""
        return [(kind, path) for kind, path in (("alembic", self.alembic), ("usd", self.usd)) if path]


@dataclass(frozen=True, order=True)
class Cell:
    """One garment (by index) on one target (by index)."""

    target: int
    garment: int


@dataclass(frozen=True)
class Job:
    """Everything one run needs (see the module's notes)."""

    scene: bpy.types.Scene
    source_body: bpy.types.Object
    garments: tuple[Garment, ...]
    targets: tuple[Target, ...]
    frame_start: int
    frame_end: int
    rest_frame: int
    bind_options: BindOptions = BindOptions()
    run_options: RunOptions = RunOptions()
    exports: Exports = Exports()

    @property
    def frames(self) -> range:
        return range(self.frame_start, self.frame_end + 1)

    @property
    def cells(self) -> tuple[Cell, ...]:
        """Every garment on every target: a target's garments together, inner to outer."""
        return tuple(Cell(t, g) for t in range(len(self.targets)) for g in range(len(self.garments)))

    def objects(self, cell: Cell) -> dict[str, bpy.types.Object]:
        """The method's four inputs of ``cell``, by role name (core.options.ROLE_NAMES)."""
        target = self.targets[cell.target]
        return {"source_body": self.source_body, "source_cloth": self.garments[cell.garment].cloth,
                "target_body": target.body, "target_cloth": target.cloths[cell.garment]}

    def name(self, cell: Cell, role: str) -> str:
        """How messages name ``role``'s object of ``cell``: ``target cloth 'Man Skirt'``."""
        return who(role, self.objects(cell)[role])

    def of_cell(self, cell: Cell) -> Job:
        """The job of ``cell`` alone (exporting nothing: the job's files hold all of its cells)."""
        target = self.targets[cell.target]
        only = replace(target, cloths=(target.cloths[cell.garment],), outputs=(target.outputs[cell.garment],))
        return replace(self, garments=(self.garments[cell.garment],), targets=(only,), exports=Exports())

    def of_target(self, index: int) -> Job:
        """The job of the target ``index`` alone, in all its garments (exporting nothing)."""
        return replace(self, targets=(self.targets[index],), exports=Exports())

    def with_options(self, options: RetargetOptions) -> Job:
        """The job with ``options`` for every target."""
        return replace(self, targets=tuple(replace(target, options=options) for target in self.targets))

    def output(self, cell: Cell) -> str:
        return self.targets[cell.target].outputs[cell.garment]

    def options(self, cell: Cell) -> RetargetOptions:
        return self.targets[cell.target].options


def single_job(scene: bpy.types.Scene, objects: dict[str, bpy.types.Object], frames: tuple[int, int],
               rest_frame: int, output: str, options: RetargetOptions = RetargetOptions(),
               pin_group: str = "", bind_options: BindOptions = BindOptions()) -> Job:
    """The job of one cell: the method's four ``objects`` (by role name), the PC2 at ``output``."""
    target = Target(objects["target_body"], (objects["target_cloth"],), (output,), options)
    return Job(scene, objects["source_body"], (Garment(objects["source_cloth"], pin_group),), (target,),
               frames[0], frames[1], rest_frame, bind_options)


def crowd_output(folder: str, cloth: bpy.types.Object | None) -> str:
    """Where a target cloth's PC2 goes when a run writes several: ``<its name>.pc2`` in ``folder``
    (a path separator in the name made "_": an object "Bo/Skirt" or "../Skirt" writes in it too)."""
    name = (cloth.name if cloth else "cloth").replace("/", "_").replace("\\", "_")
    return os.path.join(folder, f"{name}.pc2")


def spec_of_job(job: Job, report: str) -> JobSpec:
    """What ``job`` is as names and values (the panel's Retarget in Background writes it as a job
    file): every value explicit, the outputs the job's own, the report at ``report``."""
    return JobSpec(
        source_body=job.source_body.name, garments=tuple((g.cloth.name, g.pin_group) for g in job.garments),
        targets=tuple(TargetSpec(t.body.name, tuple(c.name for c in t.cloths), t.outputs, as_plain(t.options))
                      for t in job.targets),
        frames=(job.frame_start, job.frame_end), rest_frame=job.rest_frame, output=job.targets[0].outputs[0],
        report=report, options={**as_plain(job.bind_options), **as_plain(job.run_options)},
        alembic=job.exports.alembic, usd=job.exports.usd)
