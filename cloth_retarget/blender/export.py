"""A run's result in Alembic and USD: one file of each for all the job's target cloths, written by
Blender's own exporters.

Each file holds every target cloth of the job (a crowd's, an outfit's) over the run's frames, as
it plays the run's PC2 through its Mesh Cache and as the viewport shows it (its modifiers' viewport
settings): its mesh, UV maps and materials, where it stands in the world. So they are written once
the PC2 files are in place, at the commit of the run's files (core/files.py): a stopped or failed
run leaves no export, and a failed export none of the run's files.

Blender's exporters write the selected objects of the context's view layer, stepping the scene
through the frames: for that time the target cloths alone are selected, the USD exporter (which
has no frame range of its own) gets the run's as the scene's, and the add-on's own participants
are set aside (the preview's stand-in out, session.py); all of it is put back after. Both make an
object's name a valid name of their format (Alembic's without spaces, dots and colons, USD's of
letters, digits and underscores): two target cloths that would get the same name are refused
before anything is computed, as is an exporter without an option relied on here.
"""

from __future__ import annotations

import os
import re
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

import bpy

from ..core.files import Outputs
from ..core.pc2 import read_header
from . import mesh_cache, session
from .checks import check_writable
from .errors import RetargetError
from .jobs import Job, who


@dataclass(frozen=True)
class Format:
    label: str
    suffixes: tuple[str, ...]  #: the file names it writes (the exporter picks the encoding by it)
    built: Callable[[], bool]  #: whether this Blender was built with it
    options: dict  #: the exporter's arguments, but the path and frames
    optional: frozenset[str]  #: those of them some versions do not have (4.2 and 5.x differ)


FORMATS = {
    "alembic": Format(
        "Alembic", (".abc",), lambda: bpy.app.build_options.alembic,
        # flattened: each cloth at the top of the file, its world placement its own transform
        {"selected": True, "flatten": True, "uvs": True, "normals": True, "face_sets": True,
         "export_hair": False,
         "export_particles": False, "apply_subdiv": False, "evaluation_mode": "VIEWPORT",
         "init_scene_frame_range": False, "as_background_job": False, "visible_objects_only": False},
        frozenset({"visible_objects_only"}),
    ),
    "usd": Format(
        "USD", (".usd", ".usda", ".usdc"), lambda: bpy.app.build_options.usd,
        # the cloth as played, not as skinned at rest or by shape keys; the UV maps' own names;
        # textures left where they are (nothing written beside the file but the file); where it
        # can (5.0, not 4.2), one Mesh prim named after the object, not an Xform of its name
        # holding a Mesh of its mesh's name (which Blender's importer names the object after)
        {"selected_objects_only": True, "export_animation": True, "export_uvmaps": True,
         "rename_uvmaps": False, "export_normals": True, "export_materials": True, "export_armatures": False,
         "export_shapekeys": False,
         "export_hair": False, "evaluation_mode": "VIEWPORT", "visible_objects_only": False,
         "export_textures": False, "export_textures_mode": "KEEP", "allow_unicode": False,
         "merge_parent_xform": True},
        frozenset({"visible_objects_only", "export_textures", "export_textures_mode", "allow_unicode",
                   "merge_parent_xform"}),
    ),
}


def exported_name(kind: str, name: str) -> str:
    """``name`` as the exporter of ``kind`` writes it (``Skirt.child``: ``Skirt_child``)."""
    if kind == "alembic":
        return re.sub(r"[ .:]", "_", name)
    # byte by byte, as USD's TfMakeValidIdentifier (the exporter's, with allow_unicode off)
    valid = re.sub(rb"[^A-Za-z0-9_]", b"_", name.encode()).decode()
    return "_" + valid[1:] if valid[:1].isdigit() else valid


def target_cloths(job: Job) -> list[bpy.types.Object]:
    return [job.objects(cell)["target_cloth"] for cell in job.cells]


def check(job: Job) -> None:
    """Raise naming the first problem of the job's exports seen before anything is computed: a
    file that cannot be written, a Blender without the exporter, a file name of another format,
    two target cloths of one name in the file, a target cloth that cannot be selected (hidden in
    the viewport, unselectable)."""
    layer = _view_layer(job.scene)
    for kind, path in job.exports.items():
        spec = FORMATS[kind]
        check_writable(path, f"{spec.label} file")
        if not spec.built():
            raise RetargetError(f"this Blender was built without {spec.label}: it cannot write '{path}'")
        if not path.lower().endswith(spec.suffixes):
            raise RetargetError(f"'{path}' is not a {spec.label} file name ({', '.join(spec.suffixes)})")
        _arguments(kind, path)
        named: dict[str, str] = {}
        for cloth in target_cloths(job):
            other = named.setdefault(exported_name(kind, cloth.name), cloth.name)
            if other != cloth.name:
                raise RetargetError(f"target cloths '{other}' and '{cloth.name}' would both be "
                                    f"'{exported_name(kind, cloth.name)}' in the {spec.label} file: rename "
                                    "one")
    if not job.exports.items():
        return
    with session.set_aside():  # as the exporters will see it (the preview hides the target cloth)
        hidden = [cloth for cloth in target_cloths(job) if not _selectable(cloth, layer)]
    if hidden:
        raise RetargetError(f"{who('target_cloth', hidden[0])} cannot be selected in the view layer "
                            f"'{layer.name}' (hidden in the viewport, or unselectable): Blender's exporters "
                            "write selected objects")


def schedule(files: Outputs, job: Job) -> None:
    """The job's Alembic and USD files written at ``files``' commit, after the files given before
    (the PC2 files the target cloths play), and put in place with them."""
    for kind, path in job.exports.items():
        files.at_commit(path, lambda temporary, kind=kind, path=path: write(job, kind, temporary, path),
                        suffix=os.path.splitext(path)[1])


def export_played(job: Job) -> None:
    """The job's Alembic and USD files from the results its target cloths play now (the panel's
    Export: no run): each cloth must play its PC2 of the job's frames through its Mesh Cache."""
    for cell in job.cells:
        cloth, output = job.objects(cell)["target_cloth"], job.output(cell)
        cache = mesh_cache.find_modifier(cloth)
        if cache is None or os.path.normpath(bpy.path.abspath(cache.filepath)) != os.path.normpath(output):
            raise RetargetError(f"{who('target_cloth', cloth)} does not play '{output}': retarget first")
        try:
            _, start, _, samples = read_header(output)
        except (OSError, ValueError) as error:
            raise RetargetError(f"{who('target_cloth', cloth)} plays '{output}', which cannot be read: "
                                f"{error}") \
                from None
        if (start, samples) != (job.frame_start, len(job.frames)):
            raise RetargetError(f"'{output}' holds frames {start:g}..{start + samples - 1:g}, not the frames "
                                f"{job.frame_start}..{job.frame_end}: retarget them first")
    check(job)
    with Outputs() as files:
        schedule(files, job)


def write(job: Job, kind: str, temporary: Path, destination: str) -> None:
    """The job's target cloths over its frames in a ``kind`` file at ``temporary`` (becoming
    ``destination``, which messages name)."""
    spec, scene = FORMATS[kind], job.scene
    layer = _view_layer(scene)
    options = _arguments(kind, destination)
    if kind == "alembic":
        options.update(start=job.frame_start, end=job.frame_end)
    with session.set_aside(), _only_selected(target_cloths(job),
                                             layer), _frame_range(scene, job, kind == "usd"):
        try:
            with bpy.context.temp_override(scene=scene, view_layer=layer):
                result = _exporter(kind)(filepath=str(temporary), **options)
        except RuntimeError as error:  # the exporter's own report
            raise RetargetError(f"{spec.label} export to '{destination}' failed: "
                                f"{' '.join(str(error).split())}") from None
    if "FINISHED" not in result or not temporary.exists():
        raise RetargetError(f"{spec.label} export to '{destination}' wrote nothing")


def _exporter(kind: str):
    return bpy.ops.wm.alembic_export if kind == "alembic" else bpy.ops.wm.usd_export


def _arguments(kind: str, path: str) -> dict:
    """The arguments of ``kind``'s exporter (FORMATS) this Blender's has; :class:`RetargetError`
    naming one it lacks that is not optional (for the file at ``path``)."""
    spec = FORMATS[kind]
    known = set(_exporter(kind).get_rna_type().properties.keys())
    missing = sorted(set(spec.options) - spec.optional - known)
    if missing:
        raise RetargetError(f"this Blender's {spec.label} exporter has no option '{missing[0]}': it cannot "
                            f"write '{path}'")
    return {name: value for name, value in spec.options.items() if name in known}


def _view_layer(scene: bpy.types.Scene) -> bpy.types.ViewLayer:
    """The view layer the exporters read: the context's, where it is the scene's."""
    layer = bpy.context.view_layer
    return layer if layer is not None and layer.id_data == scene else scene.view_layers[0]


def _selectable(obj: bpy.types.Object, layer: bpy.types.ViewLayer) -> bool:
    """Whether ``obj`` can be selected in ``layer`` (tried, and its selection put back)."""
    if obj.name not in layer.objects:
        return False
    was = obj.select_get(view_layer=layer)
    obj.select_set(True, view_layer=layer)
    selectable = obj.select_get(view_layer=layer)
    obj.select_set(was, view_layer=layer)
    return selectable


@contextmanager
def _only_selected(objects: list[bpy.types.Object], layer: bpy.types.ViewLayer) -> Iterator[None]:
    """``objects`` the only ones selected in ``layer`` (each selectable: :func:`check`); the
    selection and the active object put back after, exactly."""
    selected = [obj for obj in layer.objects if obj.select_get(view_layer=layer)]
    active = layer.objects.active
    try:
        for obj in selected:
            obj.select_set(False, view_layer=layer)
        for obj in objects:
            obj.select_set(True, view_layer=layer)
        yield
    finally:
        for obj in objects:
            obj.select_set(False, view_layer=layer)
        for obj in selected:
            obj.select_set(True, view_layer=layer)
        layer.objects.active = active


@contextmanager
def _frame_range(scene: bpy.types.Scene, job: Job, needed: bool) -> Iterator[None]:
    """The run's frames as the scene's range meanwhile (``needed``: the USD exporter writes the
    scene's range), put back after."""
    if not needed:
        yield
        return
    before = scene.frame_start, scene.frame_end
    # the end never clamped after the start
    scene.frame_start, scene.frame_end = job.frame_start, job.frame_end
    try:
        yield
    finally:
        scene.frame_start, scene.frame_end = before
