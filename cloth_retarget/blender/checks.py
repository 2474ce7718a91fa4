"""What a job must be before anything is evaluated or written: each check raises a
:class:`RetargetError` naming the first problem, and changes nothing."""

from __future__ import annotations

import os
from typing import Iterable

import bpy
import numpy as np

from .errors import RetargetError
from .jobs import LABELS, Job, who
from .mesh_io import vertex_group_weights


def check_objects(named: Iterable[tuple[str, bpy.types.Object | None]]) -> None:
    """Raise unless each (role name, object) has a mesh object, none of them in two roles."""
    seen: dict[str, str] = {}
    for role, obj in named:
        if obj is None:
            raise RetargetError(f"no {LABELS[role]} set")
        if obj.type != "MESH":
            raise RetargetError(f"{who(role, obj)} is not a mesh (it is a {obj.type.lower()})")
        if obj.name in seen:
            other = "another" if seen[obj.name] == LABELS[role] else "the"
            raise RetargetError(f"'{obj.name}' is both the {seen[obj.name]} and {other} {LABELS[role]}")
        seen[obj.name] = LABELS[role]


def job_objects(job: Job) -> list[tuple[str, bpy.types.Object | None]]:
    """Every object of ``job`` with its role, each once: the source's, then each target's."""
    named = [("source_body", job.source_body), *(("source_cloth", garment.cloth) for garment in job.garments)]
    for target in job.targets:
        named += [("target_body", target.body), *(("target_cloth", cloth) for cloth in target.cloths)]
    return named


def check_skinning(role: str, body: bpy.types.Object) -> None:
    """Raise where an Armature modifier of ``body`` (shown in the viewport) cannot move it: its
    armature has no deforming bones, or (deforming by vertex groups alone) none of them is named
    as a vertex group of the body (a rig of other bone names, a BVH file's joints): the body
    would stand still while its rig moves, and the cloth with it."""
    for modifier in body.modifiers:
        rig = modifier.object if modifier.type == "ARMATURE" and modifier.show_viewport else None
        if rig is None or rig.type != "ARMATURE":
            continue
        deforming = {bone.name for bone in rig.data.bones if bone.use_deform}
        where = f"{who(role, body)} is skinned by armature '{rig.name}' (modifier '{modifier.name}')"
        if not deforming:
            raise RetargetError(f"{where}, which has no deforming bones: it would not move the body (tick "
                                "Deform on the bones that should)")
        by_groups_alone = modifier.use_vertex_groups and not modifier.use_bone_envelopes
        if by_groups_alone and not deforming & set(body.vertex_groups.keys()):
            raise RetargetError(f"{where}, none of whose deforming bones names a vertex group of the body: "
                                "it would not move the body (name the groups as the bones, or the bones as "
                                "the groups)")


def check_job(job: Job, writes_output: bool) -> None:
    """Raise naming the first problem of ``job`` that can be seen without evaluating the scene."""
    check_objects(job_objects(job))
    for role, obj in job_objects(job):
        if role.endswith("body"):
            check_skinning(role, obj)
    scene = job.scene
    if job.frame_end < job.frame_start:
        raise RetargetError(f"frame range {job.frame_start}..{job.frame_end} is empty")
    if job.frame_start < scene.frame_start or job.frame_end > scene.frame_end:
        raise RetargetError(f"frame range {job.frame_start}..{job.frame_end} is outside the scene's "
                            f"{scene.frame_start}..{scene.frame_end}")
    if not job.frame_start <= job.rest_frame <= job.frame_end:
        raise RetargetError(f"rest frame {job.rest_frame} is outside the frame range "
                            f"{job.frame_start}..{job.frame_end}")
    for garment in job.garments:
        check_pin_group(garment.cloth, garment.pin_group, who("source_cloth", garment.cloth))
    writers: dict[str, bpy.types.Object] = {}  # by the file as a disk that ignores case names it
    for target in job.targets:
        if len(target.cloths) != len(job.garments) or len(target.outputs) != len(job.garments):
            raise RetargetError(f"{who('target_body', target.body)} wears {len(target.cloths)} cloths, not "
                                f"one for each of the {len(job.garments)} garments")
        for cloth, output in zip(target.cloths, target.outputs):
            if not writes_output:
                continue
            check_writable(output, "output")
            file = os.path.abspath(output).casefold()
            if file in writers:
                raise RetargetError(f"{who('target_cloth', writers[file])} and {who('target_cloth', cloth)} "
                                    f"would write one file, '{output}' (names that differ only in case are "
                                    "one file on macOS and Windows): rename one")
            writers[file] = cloth


def pin_group_of(cloth: bpy.types.Object, group_name: str) -> str:
    """The pin group of ``cloth``: ``group_name`` where one is named (the settings', a flag's, a
    job file's), else the group its Cloth modifier pins (Shape > Pin Group, where the cloth has
    that vertex group); "" for none. The one place that default is resolved: the fit and the
    retarget both take their pins from here (:func:`check_pin_group`, :func:`pinned_vertices`)."""
    if group_name:
        return group_name
    modifier = next((modifier for modifier in cloth.modifiers if modifier.type == "CLOTH"), None)
    group = modifier.settings.vertex_group_mass if modifier is not None else ""
    return group if group in cloth.vertex_groups else ""


def check_pin_group(cloth: bpy.types.Object, group_name: str, name: str) -> list[str]:
    """Raise unless ``cloth`` (``name`` in messages) has the vertex group ``group_name`` ("": its
    cloth modifier's, if any, see :func:`pin_group_of`); where it plays a cache that keeps no
    vertex groups (Alembic, USD: a Mesh Sequence Cache), the warning that nothing is pinned
    instead."""
    group_name = pin_group_of(cloth, group_name)
    if not group_name or group_name in cloth.vertex_groups:
        return []
    cache = next((modifier for modifier in cloth.modifiers if modifier.type == "MESH_SEQUENCE_CACHE"), None)
    if cache is None:
        raise RetargetError(f"{name} has no vertex group '{group_name}'")
    return [f"{name} has no vertex group '{group_name}': its modifier '{cache.name}' plays a cache, which "
            "keeps no vertex groups, so none of its vertices is pinned"]


def check_writable(path: str, what: str) -> None:
    """Raise unless a file can be created at ``path`` (without creating it)."""
    if not path or path.startswith("//"):
        raise RetargetError(f"{what} path '{path}' is relative to an unsaved .blend: save it or give a full "
                            "path")
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise RetargetError(f"{what} '{path}' is a folder, not a file")
    if not os.path.isdir(folder):
        raise RetargetError(f"{what} folder '{folder}' does not exist")
    if not os.access(folder, os.W_OK) or (os.path.exists(path) and not os.access(path, os.W_OK)):
        raise RetargetError(f"{what} '{path}' is not writable")


def group_weights(obj: bpy.types.Object, group_name: str, count: int,
                  what: str = "vertex group") -> np.ndarray:
    """The weights (N,) of ``obj``'s vertex group ``group_name`` (0 where a vertex is not in it),
    for its evaluated mesh of ``count`` vertices; :class:`RetargetError` when modifiers changed
    the vertices the group is on."""
    if len(obj.data.vertices) != count:
        raise RetargetError(f"{what} '{group_name}' of '{obj.name}' is on its mesh before modifiers, which "
                            f"has {len(obj.data.vertices)} vertices, not the {count} its modifiers make")
    return vertex_group_weights(obj, group_name)


def pinned_vertices(cloth: bpy.types.Object, group_name: str, count: int) -> np.ndarray | None:
    """Vertices (N,) bool with more than half weight in ``cloth``'s pin group (``group_name``, or
    its cloth modifier's: :func:`pin_group_of`), if it has it (see :func:`check_pin_group`)."""
    group_name = pin_group_of(cloth, group_name)
    if not group_name or group_name not in cloth.vertex_groups:
        return None
    return group_weights(cloth, group_name, count, "pin group") > 0.5
