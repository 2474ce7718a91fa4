"""A job as names and values, and its TOML file (``--job JOB.toml``): what the command's flags,
a job file and the panel's Retarget in Background name, and what a shared run gives its other
processes, so that every process reads the same job the same way. Resolving the names against
a scene is the Blender layer's (cli/job_file.py, blender/jobs.py).

A job file::

    source_body = "Woman"
    source_cloth = "Woman Skirt"      # one garment (with pin_group = "..."), or garments:
    # [[garment]]                     #   inner to outer
    # cloth = "Woman Skirt"
    # pin_group = "pin"
    frames = [1, 97]
    rest_frame = 1
    output = "crowd"                  # a folder where the run writes several PC2 files
    report = "crowd.json"             # paths relative to the file
    alembic = "crowd.abc"             # optional: every target cloth in one Alembic file
    usd = "crowd.usd"                 # and in one USD file
    [options]                         # any option by name, for every target
    strain_passes = 20
    [[target]]
    body = "Man"
    cloth = "Man Skirt"               # or cloths = [...], one per garment
    [target.options]                  # optional, this target's own
    collision_offset = 0.005

``target_collection = "Crowd"`` makes every character in that collection a target as well (the
[[target]] tables are then optional).
"""

from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass, field
from typing import Any

import tomli_w

from .options import OptionError, under_current_names

#: The keys a job file may have, at the top and in a [[target]] or a [[garment]].
TOP_KEYS = {
    "source_body",
    "source_cloth",
    "pin_group",
    "garment",
    "frames",
    "rest_frame",
    "output",
    "report",
    "save",
    "alembic",
    "usd",
    "fit",
    "options",
    "target",
    "target_collection",
}
TARGET_KEYS = {"body", "cloth", "cloths", "output", "outputs", "options"}
GARMENT_KEYS = {"cloth", "pin_group"}


class JobFileError(ValueError):
    """A job file that cannot be read, or is not one; the message names the file."""


@dataclass(frozen=True)
class TargetSpec:
    body: str | None
    cloths: tuple[str | None, ...]  #: one per garment
    outputs: tuple[str, ...] = ()  #: given per cloth, else made from the job's output
    options: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class JobSpec:
    """A job as names and values (paths absolute)."""

    source_body: str | None
    garments: tuple[tuple[str | None, str], ...]  #: (source cloth, pin group), inner to outer
    targets: tuple[TargetSpec, ...]
    frames: tuple[int, int]
    rest_frame: int
    output: str
    report: str = ""  #: the JSON report ("": none)
    options: dict[str, Any] = field(default_factory=dict)
    save: str = ""
    fit: bool = False
    target_collection: str = ""  #: every character in it a target too ("": none)
    alembic: str = ""  #: the Alembic file of every target cloth ("": none)
    usd: str = ""  #: the USD file of every target cloth ("": none)


def read_job_file(path: str) -> dict[str, Any]:
    """What the job file at ``path`` gives (see the module's notes): the values of a
    :class:`JobSpec` by name, its paths made absolute; :class:`JobFileError` naming the file
    where it is wrong."""
    try:
        with open(path, "rb") as file:
            data = tomllib.load(file)
    except (OSError, tomllib.TOMLDecodeError) as error:
        raise JobFileError(f"--job: cannot read '{path}': {error}") from None
    folder = os.path.dirname(os.path.abspath(path))
    targets = data.get("target", [])
    if (
        not isinstance(targets, list)
        or not all(isinstance(t, dict) for t in targets)
        or (not targets and "target_collection" not in data)
    ):
        raise JobFileError(f"--job: '{path}' has no [[target]] tables (nor a target_collection)")
    for keys, allowed, where in (
        [(data, TOP_KEYS, "")]
        + [(t, TARGET_KEYS, "[[target]] ") for t in targets]
        + [(g, GARMENT_KEYS, "[[garment]] ") for g in data.get("garment", [])]
    ):
        unknown = sorted(set(keys) - allowed)
        if unknown:
            raise JobFileError(f"--job: '{path}' has unknown {where}keys: {', '.join(unknown)}")
    values: dict[str, Any] = {
        key: data[key] for key in ("source_body", "rest_frame", "fit", "target_collection") if key in data
    }
    values.update(
        {
            key: os.path.join(folder, data[key])
            for key in ("output", "report", "save", "alembic", "usd")
            if key in data
        }
    )
    if "frames" in data:
        values["frames"] = tuple(data["frames"])
    if "garment" in data:
        values["garments"] = tuple(
            (garment.get("cloth"), garment.get("pin_group", "")) for garment in data["garment"]
        )
    elif "source_cloth" in data:
        values["garments"] = ((data["source_cloth"], data.get("pin_group", "")),)
    values["options"] = _options(path, data.get("options", {}), "[options]")
    values["targets"] = tuple(
        TargetSpec(
            target.get("body"),
            tuple(target["cloths"]) if "cloths" in target else (target.get("cloth"),),
            tuple(
                os.path.join(folder, out)
                for out in target.get("outputs", [target["output"]] if "output" in target else [])
            ),
            _options(path, target.get("options", {}), f"[[target]] {number}'s options"),
        )
        for number, target in enumerate(targets, 1)
    )
    return values


def _options(path: str, table: dict[str, Any], where: str) -> dict[str, Any]:
    """An options table under the options' names: an old name (a file written before the option
    was renamed) read as the new one, both refused."""
    try:
        return under_current_names(table)
    except OptionError as error:
        raise JobFileError(f"--job: '{path}' {where}: {error}") from None


def job_file_text(spec: JobSpec) -> str:
    """``spec`` as the text of a job file (read back by :func:`read_job_file` as it is)."""
    top: dict[str, Any] = {
        "source_body": spec.source_body,
        "frames": list(spec.frames),
        "rest_frame": spec.rest_frame,
        "output": spec.output,
        "fit": spec.fit,
    }
    top.update(
        {
            key: value
            for key, value in (
                ("report", spec.report),
                ("save", spec.save),
                ("alembic", spec.alembic),
                ("usd", spec.usd),
                ("target_collection", spec.target_collection),
            )
            if value
        }
    )
    top["options"] = dict(spec.options)
    top["garment"] = [{"cloth": cloth, "pin_group": pin_group} for cloth, pin_group in spec.garments]
    top["target"] = [
        {
            "body": target.body,
            "cloths": list(target.cloths),
            **({"outputs": list(target.outputs)} if target.outputs else {}),
            "options": dict(target.options),
        }
        for target in spec.targets
    ]
    return tomli_w.dumps(top)


def write_job_file(spec: JobSpec, path: str) -> None:
    """``spec`` as a job file at ``path`` (:func:`job_file_text`)."""
    with open(path, "w", encoding="utf-8") as file:
        file.write(job_file_text(spec))
