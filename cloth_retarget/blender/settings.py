"""The scene's Cloth Retarget settings (ui/properties.py), read in one place: the only module of
the Blender layer that reads or writes ``scene.cloth_retarget``.

:func:`read` turns them into a frozen :class:`SceneSettings` (the options checked, as
core/options.py makes them), and everything else is made from that: the job they describe
(:func:`job_of`), the target cloths they list by body and garment (:meth:`SceneSettings.listed`),
what the preview shows. :func:`write_job` and :func:`set_target_cloth` are the writes.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import bpy

from ..core.options import (
    ROLE_NAMES,
    BindOptions,
    OptionError,
    OptionSpec,
    RetargetOptions,
    RunOptions,
    as_plain,
    option_specs,
    options_from,
)
from ..core.vertex_quality import measure
from .errors import RetargetError
from .jobs import Exports, Garment, Job, Target, crowd_output

#: The target cloths the settings give, by (body, source cloth).
Listed = dict[tuple[bpy.types.Object, bpy.types.Object], bpy.types.Object]


@dataclass(frozen=True)
class SceneSettings:
    """What the settings hold, as values: the four objects by role, the outfit's further garments
    (source cloth, main target's cloth, pin group), More Targets (body, its cloth of each garment),
    the frames, the files (absolute), the options and what the preview shows."""

    objects: dict[str, bpy.types.Object | None]
    pin_group: str
    more_garments: tuple[tuple[bpy.types.Object | None, bpy.types.Object | None, str], ...]
    more_targets: tuple[tuple[bpy.types.Object | None, tuple[bpy.types.Object | None, ...]], ...]
    frame_start: int
    frame_end: int
    rest_frame: int
    output: str
    alembic: str
    usd: str
    bind_options: BindOptions
    options: RetargetOptions
    run_options: RunOptions
    preview_measure: str
    preview_scale: float  #: the preview measure's full scale, in its own values

    @property
    def garments(self) -> tuple[Garment, ...]:
        return (Garment(self.objects["source_cloth"], self.pin_group),
                *(Garment(source, pin_group) for source, _, pin_group in self.more_garments))

    @property
    def bodies(self) -> list[tuple[bpy.types.Object | None, tuple[bpy.types.Object | None, ...]]]:
        """Each target's body and its cloth of each garment: the main target's, then More Targets'."""
        main = (self.objects["target_cloth"], *(cloth for _, cloth, _ in self.more_garments))
        return [(self.objects["target_body"], main), *self.more_targets]

    def listed(self) -> Listed:
        """The target cloths given, by (body, source cloth): the target's and each More Targets
        entry's, of the source cloth and of each garment of the outfit."""
        sources = [garment.cloth for garment in self.garments]
        return {(body, source): cloth for body, cloths in self.bodies
                for source, cloth in zip(sources, cloths)
                if body is not None and source is not None and cloth is not None}


def read(scene: bpy.types.Scene) -> SceneSettings:
    """``scene``'s settings as values, the options checked (:class:`RetargetError` names a value
    out of its range)."""
    settings = scene.cloth_retarget
    try:
        bind_options, options, run_options = options_from({spec.name: _stored(settings, spec)
                                                           for spec in option_specs()})
    except OptionError as error:
        raise RetargetError(str(error)) from None
    shown = measure(settings.preview_measure)
    return SceneSettings(
        objects={role: getattr(settings, role) for role in ROLE_NAMES}, pin_group=settings.pin_group,
        more_garments=tuple((garment.source_cloth, garment.target_cloth, garment.pin_group)
                            for garment in settings.more_garments),
        more_targets=tuple((entry.body, (entry.cloth, *(worn.cloth for worn in entry.outfit)))
                           for entry in settings.more_targets),
        frame_start=settings.frame_start, frame_end=settings.frame_end, rest_frame=settings.rest_frame,
        output=bpy.path.abspath(settings.output_path),
        alembic=bpy.path.abspath(settings.alembic_path) if settings.alembic_path else "",
        usd=bpy.path.abspath(settings.usd_path) if settings.usd_path else "",
        bind_options=bind_options, options=options, run_options=run_options, preview_measure=shown.name,
        preview_scale=shown.scale_in_values(getattr(settings, shown.setting)))


def _stored(settings: bpy.types.PropertyGroup, spec: OptionSpec) -> Any:
    """The option's value in the settings; in a .blend saved before the option was renamed, where
    the new one was never set, the value kept under its old name (an enum's as its index)."""
    if settings.get(spec.name) is None:
        for old_name in spec.old_names:
            value = settings.get(old_name)
            if value is not None:
                if spec.choices and value in range(len(spec.choices)):
                    return spec.choices[value][0]
                return value
    return getattr(settings, spec.name)


def job_of(scene: bpy.types.Scene, settings: SceneSettings) -> Job:
    """The job ``settings`` (of ``scene``) describe: the four objects, the garments of the outfit
    over the source cloth (each with its target cloth), and the targets under More Targets (each
    with its cloth of every garment). With more than one cell, each target cloth's PC2 is
    ``<its name>.pc2`` in the Output's folder. The Alembic and USD settings name the files that
    also get every target cloth ("": none)."""
    garments, bodies = settings.garments, settings.bodies
    several = len(bodies) * len(garments) > 1

    def outputs(cloths: tuple) -> tuple[str, ...]:
        folder = os.path.dirname(settings.output)
        return tuple(crowd_output(folder, cloth) for cloth in cloths) if several else (settings.output,)

    return Job(
        scene=scene, source_body=settings.objects["source_body"], garments=garments,
        targets=tuple(Target(body, cloths, outputs(cloths), settings.options) for body, cloths in bodies),
        frame_start=settings.frame_start, frame_end=settings.frame_end, rest_frame=settings.rest_frame,
        bind_options=settings.bind_options, run_options=settings.run_options,
        exports=Exports(settings.alembic, settings.usd))


def job_from_scene(scene: bpy.types.Scene) -> Job:
    """The job ``scene``'s settings describe (:func:`job_of` of :func:`read`)."""
    return job_of(scene, read(scene))


def write_job(scene: bpy.types.Scene, job: Job) -> None:
    """``scene``'s settings made ``job``'s (what the command's --save keeps): its first cell's
    four objects and options, its further garments and targets."""
    settings = scene.cloth_retarget
    first = job.cells[0]
    for role, obj in job.objects(first).items():
        setattr(settings, role, obj)
    settings.frame_start, settings.frame_end = job.frame_start, job.frame_end
    settings.rest_frame = job.rest_frame
    for option_set in (job.bind_options, job.options(first), job.run_options):
        for name, plain in as_plain(option_set).items():
            setattr(settings, name, plain)
    settings.pin_group = job.garments[0].pin_group
    settings.output_path = job.output(first)
    settings.alembic_path, settings.usd_path = job.exports.alembic, job.exports.usd
    settings.more_garments.clear()
    for garment, cloth in zip(job.garments[1:], job.targets[0].cloths[1:]):
        entry = settings.more_garments.add()
        entry.source_cloth, entry.target_cloth, entry.pin_group = garment.cloth, cloth, garment.pin_group
    settings.more_targets.clear()
    for target in job.targets[1:]:
        entry = settings.more_targets.add()
        entry.body, entry.cloth = target.body, target.cloths[0]
        for cloth in target.cloths[1:]:
            entry.outfit.add().cloth = cloth


def set_target_cloth(scene: bpy.types.Scene, cloth: bpy.types.Object) -> None:
    """The settings' target cloth made ``cloth`` (what Fit Target Cloth made)."""
    scene.cloth_retarget.target_cloth = cloth
