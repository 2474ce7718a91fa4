"""Characters dressed for one crowd run (Retarget to Selected, ``--target-collection``): each
character's cloth of each garment is the one it has, else one Fit Target Cloth makes now; then
one run retargets them all, each target cloth getting its PC2 (``<its name>.pc2`` in the output
folder) and its Mesh Cache.

A character has a cloth of a garment when the Cloth Retarget settings give one for its body (the
target's, or a More Targets entry's cloth of that garment), or when Fit Target Cloth made one from
that garment's source cloth for that body before (the fitted object's marker says so; of several,
the one of the default name, else the first by name). That cloth is reused, never fitted again.
A new fit gets the default name, ``<source cloth> on <body>``; where another object has that name
the character is skipped, saying so. The fits of a run that does not finish are removed again.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from typing import Iterable

import bpy

from ..core.options import RetargetOptions
from . import fitting, runs, settings
from .checks import check_job, check_writable
from .errors import RetargetError
from .jobs import Garment, Job, Target, crowd_output
from .reports import RunReport
from .selection import Character, Resolution, Skipped, Source, resolve
from .settings import Listed
from .shape_key_cache import remove_object
from .stages import Steps

#: How a character came by its cloth of a garment.
LISTED, FITTED_BEFORE, FITTED = "listed", "fitted before", "fitted"


@dataclass(frozen=True)
class Worn:
    """A character's cloth of one garment: its name, how it came by it, the object (None until
    it is fitted)."""

    name: str
    how: str
    cloth: bpy.types.Object | None = None


@dataclass(frozen=True)
class Dressing:
    """A character and its cloth of each garment, inner to outer."""

    character: Character
    worn: tuple[Worn, ...]

    def as_dict(self) -> dict:
        return {"body": self.character.body.name, "picked": self.character.picked.name,
                "cloths": [{"cloth": worn.name, "how": worn.how} for worn in self.worn]}


def fitted_cloths(scene: bpy.types.Scene, source_cloth: bpy.types.Object, body: bpy.types.Object
                  ) -> list[bpy.types.Object]:
    """The objects of ``scene`` Fit Target Cloth made from ``source_cloth`` for ``body``, the one
    of the default name first, then by name."""
    made = [obj for obj in scene.objects if fitting.is_fitted(obj)
            and obj[fitting.FITTED_KEY].get("source_cloth") == source_cloth.name
            and obj[fitting.FITTED_KEY].get("target_body") == body.name]
    default = fitting.default_name(source_cloth, body)
    return sorted(made, key=lambda obj: (obj.name != default, obj.name))


def source_of(job: Job, listed: Listed) -> Source:
    """What no character may be: ``job``'s source objects and the cloths its targets and the
    settings (``listed``) give."""
    given = {cloth for target in job.targets for cloth in target.cloths}
    return Source(job.source_body, tuple(garment.cloth for garment in job.garments),
                  frozenset(given | set(listed.values())))


def plan(scene: bpy.types.Scene, garments: tuple[Garment, ...], resolution: Resolution, listed: Listed
         ) -> tuple[tuple[Dressing, ...], tuple[Skipped, ...]]:
    """Each character's cloth of each garment as the module's notes say (the fits still to
    make), and the objects skipped: those ``resolution`` skips but for the cloths the characters
    wear in the run (a fitted cloth in a collection, say), and the characters whose fit's name
    another object has, in name order."""
    dressings, skipped = [], []
    for character in resolution.characters:
        worn = []
        for garment in garments:
            cloth, how = listed.get((character.body, garment.cloth)), LISTED
            if cloth is None:
                cloth, how = next(iter(fitted_cloths(scene, garment.cloth, character.body)),
                                  None), FITTED_BEFORE
            if cloth is not None:
                worn.append(Worn(cloth.name, how, cloth))
                continue
            name = fitting.default_name(garment.cloth, character.body)
            if name in bpy.data.objects:
                skipped.append(Skipped(character.body.name,
                                       f"its fitted cloth would be '{name}', the name of "
                                                            "another object: rename that object"))
                break
            worn.append(Worn(name, FITTED))
        else:
            dressings.append(Dressing(character, tuple(worn)))
    worn = {item.name for dressing in dressings for item in dressing.worn}
    skipped += [skip for skip in resolution.skipped if skip.name not in worn]
    return tuple(dressings), tuple(sorted(skipped, key=lambda skip: skip.name))


def remove_fitted(dressings: Iterable[Dressing]) -> None:
    """The objects fitted for ``dressings`` removed again (a run that did not finish)."""
    for dressing in dressings:
        for worn in dressing.worn:
            if worn.how == FITTED and worn.cloth is not None and worn.cloth.name in bpy.data.objects:
                remove_object(worn.cloth)


def dress(job: Job, dressings: tuple[Dressing, ...], folder: str, options: RetargetOptions
          ) -> Steps[tuple[Job, tuple[Dressing, ...], list[dict]]]:
    """Fit each cloth ``dressings`` still lack (each fit's steps its progress, naming the cloth it
    makes), and return ``job`` with a target per dressing after its own (their PC2 files in
    ``folder``, with ``options``), the dressings with their cloths, and what each fit did
    (fitting.FitReport.as_dict)."""
    dressed: list[Dressing] = []
    fits: list[dict] = []
    made: list[bpy.types.Object] = []
    try:
        for dressing in dressings:
            worn = []
            for garment, item in zip(job.garments, dressing.worn):
                if item.cloth is None:
                    objects = {"source_body": job.source_body, "source_cloth": garment.cloth,
                               "target_body": dressing.character.body}
                    cloth, report = yield from fitting.fit_target_cloth(job.scene, objects,
                                                                        job.rest_frame, item.name,
                                                                        garment.pin_group, job.bind_options)
                    made.append(cloth)
                    fits.append(report.as_dict())
                    item = replace(item, cloth=cloth)
                worn.append(item)
            dressed.append(Dressing(dressing.character, tuple(worn)))
    except BaseException:  # a fit that failed, Esc, an undo: none of this call's fits is kept
        for obj in made:
            remove_object(obj)
        raise
    targets = []
    for dressing in dressed:
        cloths = tuple(worn.cloth for worn in dressing.worn)
        targets.append(Target(dressing.character.body, cloths, tuple(crowd_output(folder, c) for c in cloths),
                              options))
    return replace(job, targets=job.targets + tuple(targets)), tuple(dressed), fits


def resolve_selected(scene: bpy.types.Scene, objects: Iterable[bpy.types.Object]) -> Resolution:
    """The characters ``objects`` name for the scene's settings' source (the panel's button)."""
    scene_settings = settings.read(scene)
    return resolve(objects, scene, source_of(settings.job_of(scene, scene_settings), scene_settings.listed()))


def retarget_selected(scene: bpy.types.Scene, objects: Iterable[bpy.types.Object]) -> Steps[RunReport]:
    """Retarget to Selected: the characters ``objects`` name (selection.py), dressed (the fits a
    step each), retargeted in one run with the scene's settings' source, garments, frames and
    options; each target cloth's PC2 ``<its name>.pc2`` beside the Output. The report says how
    each character came by its cloths and which objects were skipped, and why."""
    scene_settings = settings.read(scene)
    base = replace(settings.job_of(scene, scene_settings), targets=())
    check_job(base, writes_output=False)
    folder = os.path.dirname(scene_settings.output)
    check_writable(crowd_output(folder, base.garments[0].cloth), "output")
    listed = scene_settings.listed()
    resolution = resolve(objects, scene, source_of(base, listed))
    dressings, skipped = plan(scene, base.garments, resolution, listed)
    if not dressings:
        raise RetargetError(nothing_to_retarget(skipped))
    job, dressed, _ = yield from dress(base, dressings, folder, scene_settings.options)
    try:
        report = yield from runs.retarget(job)
    except BaseException:
        remove_fitted(dressed)
        raise
    return replace(report, characters=[dressing.as_dict() for dressing in dressed],
                   skipped=[skip.as_dict() for skip in skipped])


def nothing_to_retarget(skipped: tuple[Skipped, ...], where: str = "in the selection") -> str:
    """The one line saying no character was named (``where``), and why not."""
    if not skipped:
        return f"no character {where}: select their bodies or armatures"
    return f"no character {where}; " + "; ".join(skip.line for skip in skipped)
