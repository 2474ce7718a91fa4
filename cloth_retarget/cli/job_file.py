"""The command's job: what the flags and the job file name (a :class:`~..core.job_file.JobSpec`
of plain names and values), then the :class:`~..blender.jobs.Job` it is in the scene.

``target_collection`` makes every character in that collection a target as well: each resolved
as the panel's Retarget to Selected resolves a selection (blender/selection.py), dressed in the
cloth it has or one fitted now (dressing.py).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace

import bpy

from ..blender import dressing, fitting, selection, settings
from ..blender.checks import check_objects
from ..blender.errors import RetargetError
from ..blender.jobs import Exports, Garment, Job, Target, crowd_output
from ..blender.stages import Steps
from ..core.job_file import JobSpec
from ..core.options import (
    BindOptions,
    OptionError,
    RetargetOptions,
    RunOptions,
    option_specs,
    options_from,
)


@dataclass(frozen=True)
class BuiltJob:
    """The job a spec names, and what making it did: each fit (fitting.FitReport.as_dict), and,
    for a target collection, its characters (dressing.Dressing.as_dict) and the objects skipped
    (selection.Skipped)."""

    job: Job
    fits: tuple[dict, ...] = ()
    characters: tuple[dict, ...] = ()
    skipped: tuple[selection.Skipped, ...] = ()


def _object(flag: str, name: str | None, role: str) -> bpy.types.Object:
    if not name:
        raise RetargetError(f"{flag}: no object named")
    obj = bpy.data.objects.get(name)
    if obj is None:
        raise RetargetError(f"{flag}: no object named '{name}' in the scene")
    check_objects([(role, obj)])
    return obj


def _options(spec: JobSpec) -> tuple[BindOptions, RetargetOptions, RunOptions, list[RetargetOptions]]:
    """The job's options (bind, retarget, run) and each target's retarget options."""
    flags = {option.name: option.flag for option in option_specs()}
    try:
        bind_options, options, run_options = options_from(spec.options, who=flags)
        per_target = [options_from({**spec.options, **target.options},
                                   who={name: f"target {i + 1} option {name}" for name in flags})[1]
                      for i, target in enumerate(spec.targets)]
    except OptionError as error:
        raise RetargetError(str(error)) from None
    if any(len(target.cloths) != len(spec.garments) for target in spec.targets):
        raise RetargetError(f"each target wears a cloth for each of the {len(spec.garments)} garments")
    return bind_options, options, run_options, per_target


def _fit_cloths(scene: bpy.types.Scene, spec: JobSpec, source_body: bpy.types.Object,
                garments: tuple[Garment, ...], bind_options: BindOptions) -> Steps[list[dict]]:
    """Each target cloth made first where ``spec.fit`` says, as a stage (each fit's steps are its
    progress; every process of a shared run fits alike: the same result); what each fit did
    (for the report)."""
    if not spec.fit:
        return []
    fits = []
    for target in spec.targets:
        body = _object("--target-body", target.body, "target_body")
        for garment, cloth in zip(garments, target.cloths):
            _, report = yield from fitting.fit_target_cloth(
                scene, {"source_body": source_body, "source_cloth": garment.cloth, "target_body": body},
                spec.rest_frame, cloth, garment.pin_group, bind_options)
            fits.append(report.as_dict())
    return fits


def job_of(scene: bpy.types.Scene, spec: JobSpec) -> Steps[BuiltJob]:
    """The job ``spec`` names in ``scene``, as a stage: its target cloths made first where
    ``spec.fit`` says, and the characters of its target collection after its
    targets, each dressed in the cloth it has or one fitted now (every process of a shared run
    resolves and fits alike: the same result); the scene's settings made the job's (saved with
    --save; its first cell's)."""
    bind_options, options, run_options, per_target = _options(spec)
    source_body = _object("--source-body", spec.source_body, "source_body")
    garments = tuple(Garment(_object("--source-cloth", cloth, "source_cloth"), pin_group)
                     for cloth, pin_group in spec.garments)
    # fitted before the target cloths are looked up: --fit makes them
    fits = yield from _fit_cloths(scene, spec, source_body, garments, bind_options)
    several = len(spec.targets) * len(spec.garments) > 1 or bool(spec.target_collection)
    if several and not os.path.isdir(spec.output):
        raise RetargetError(f"--output: a crowd's output is a folder (an outfit's too), "
                            f"and '{spec.output}' is none")
    targets = []
    for target, target_options in zip(spec.targets, per_target):
        cloths = tuple(_object("--target-cloth", cloth, "target_cloth") for cloth in target.cloths)
        outputs = target.outputs or tuple(crowd_output(spec.output, cloth) if several else spec.output
                                          for cloth in cloths)
        targets.append(Target(_object("--target-body", target.body, "target_body"), cloths, outputs,
                              target_options))
    job = Job(scene, source_body, garments, tuple(targets), spec.frames[0], spec.frames[1], spec.rest_frame,
              bind_options, run_options, Exports(spec.alembic, spec.usd))
    built = BuiltJob(job, tuple(fits))
    if spec.target_collection:
        built = yield from _with_collection(built, spec.target_collection, spec.output, options)
    settings.write_job(scene, built.job)
    return built


def _with_collection(built: BuiltJob, name: str, folder: str, options: RetargetOptions
                     ) -> Steps[BuiltJob]:
    """``built`` with a target for each character of the collection ``name`` that is not one of
    its targets already, dressed (dressing.py: the cloth it has, or one fitted now)."""
    job = built.job
    try:
        objects = selection.in_collection(job.scene, name)
    except RetargetError as error:
        raise RetargetError(f"--target-collection: {error}") from None
    listed = settings.read(job.scene).listed()
    listed.update({(target.body, garment.cloth): cloth for target in job.targets
                   for garment, cloth in zip(job.garments, target.cloths)})
    resolution = selection.resolve(objects, job.scene, dressing.source_of(job, listed))
    bodies = {target.body for target in job.targets}
    resolution = replace(resolution, characters=tuple(c for c in resolution.characters
                                                      if c.body not in bodies))
    dressings, skipped = dressing.plan(job.scene, job.garments, resolution, listed)
    if not dressings and not job.targets:
        nothing = dressing.nothing_to_retarget(skipped, f"in collection {name!r}")
        raise RetargetError(f"--target-collection: {nothing}")
    job, dressed, fits = yield from dressing.dress(job, dressings, folder, options)
    return BuiltJob(job, built.fits + tuple(fits), tuple(d.as_dict() for d in dressed), skipped)
