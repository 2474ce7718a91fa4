"""Fit Target Cloth: a target cloth made from the source cloth and both bodies at the rest frame
(the geometry is core/fit.py's), as a new object dressed on the target body.

A fit is a stage (stages.py): it yields its progress after each of its steps (the kernels'
compile first, then reading the rest frame, the bodies' surfaces, their correspondence, the
pins, the fit's own steps), so that the panel shows it and Esc stops it; the object is made in
its last step, so a fit stopped before leaves nothing, and the rest frame's evaluation is a
session participant (a save in the middle writes the user's scene as it was).

The new object is a copy of the source cloth's mesh (its UVs, materials and vertex groups, so a
pin group or skin weights carry over), without modifiers, shape keys or animation, placed as the
target body is (same parent, same transform) and linked into the target body's collection. It is
marked as fitted (:data:`FITTED_KEY`): fitting again under its name replaces its mesh, while an
object the user made is never replaced. Nothing else in the scene changes (the rest frame is
evaluated as every run does it, evaluation.py).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TypeVar

import bpy
import numpy as np

from ..core import correspondence, fit
from ..core.binding import bind
from ..core.collision import BodySurface
from ..core.mesh import to_local
from ..core.options import BindOptions
from ..core.steps import NamedSteps
from ..core.topology import Topology
from . import session, settings
from .checks import check_objects, check_pin_group, pin_group_of, pinned_vertices
from .drape_scene import cloth_modifier, collision_of
from .errors import RetargetError
from .evaluation import Evaluation
from .inputs import read_rest_meshes
from .kernels import compile_kernels
from .mesh_io import RestMesh, vertex_group_weights
from .proximity import BVHNearestTriangles, body_surface
from .stages import Progress, Steps

Result = TypeVar("Result")

#: Custom property on a fitted object: what it was fitted from (and that a fit may replace it).
FITTED_KEY = "cloth_retarget_fitted"
#: The roles a fit reads.
FIT_ROLES = ("source_body", "source_cloth", "target_body")
#: A fitted edge shorter than this share of its source length times the garment's scale is
#: warned of: a re-simulation from nearly coincident vertices blows up (bench/looks_simulated
#: saw it at 0.12-0.24; the fit leaves 0.35 or more on the demo's and the bench's garments).
SQUASHED = 0.25


@dataclass
class FitReport:
    """What a fit did, for the report and the panel's message."""

    name: str  #: the fitted object
    vertices: int
    rest_frame: int
    correspondence: str  #: "same mesh", "bones" or "registration" (see core/fit.py)
    seconds: float
    #: core.fit.FitResult.facts (``pinned``: the pinned vertices carried), and matched bones
    facts: dict = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    pin_group: str = ""  #: the source cloth's group they were carried from ("": none)

    def as_dict(self) -> dict:
        return {"object": self.name, "vertices": self.vertices, "rest_frame": self.rest_frame,
                "correspondence": self.correspondence, "seconds": self.seconds, "warnings": self.warnings,
                "pin_group": self.pin_group, **self.facts}


class _Counted:
    """The fit's progress: one count for all its steps, ``total`` of them, as the fit of ``name``."""

    def __init__(self, name: str, total: int):
        self.name, self.total, self.done = name, total, 0

    def step(self, detail: str) -> Progress:
        self.done += 1
        return Progress("fit", self.done, self.total, "step", self.name, detail)

    def each(self, steps: NamedSteps[Result]) -> Steps[Result]:
        """A progress for each step of the core's ``steps``; their result."""
        while True:
            try:
                detail = next(steps)
            except StopIteration as finished:
                return finished.value
            yield self.step(detail)


def default_name(source_cloth: bpy.types.Object, target_body: bpy.types.Object) -> str:
    return f"{source_cloth.name} on {target_body.name}"


def is_fitted(obj: bpy.types.Object | None) -> bool:
    return obj is not None and FITTED_KEY in obj.keys()


def check_name(name: str) -> None:
    """Raise unless a fit may create or replace an object called ``name``."""
    if not name:
        raise RetargetError("the fitted target cloth needs a name")
    existing = bpy.data.objects.get(name)
    if existing is not None and not is_fitted(existing):
        raise RetargetError(f"an object named '{name}' exists and was not made by a fit: give the fitted "
                            "target cloth another name")


def fit_target_cloth(scene: bpy.types.Scene, objects: dict[str, bpy.types.Object], rest_frame: int, name: str,
                     pin_group: str = "", bind_options: BindOptions = BindOptions(),
                     match_surfaces: bool = False
                     ) -> Steps[tuple[bpy.types.Object, FitReport]]:
    """Make (or remake) the fitted target cloth ``name`` from ``objects`` (by role: source body,
    source cloth, target body) at ``rest_frame``, as a stage (see the module's notes);
    :class:`RetargetError` names a bad input. ``pin_group``: "" for the source cloth's cloth
    modifier's (:func:`~.checks.pin_group_of`); a pin group that would pin nothing is refused.
    ``match_surfaces``: match the bodies by their surfaces even when they share their mesh (to
    see what a body of another mesh would get)."""
    started = time.perf_counter()
    check_objects((role, objects[role]) for role in FIT_ROLES)
    check_name(name)
    source_cloth = objects["source_cloth"]
    warnings = check_pin_group(source_cloth, pin_group, f"source cloth '{source_cloth.name}'")
    group = pin_group_of(source_cloth, pin_group)
    check_pins_something(source_cloth, group)
    # read before the evaluation, which switches the collisions off while it runs
    distance = solver_distance(source_cloth, objects["target_body"], objects["source_body"])
    yield from compile_kernels()
    evaluation = Evaluation(scene, [objects[role] for role in FIT_ROLES], cloths=(source_cloth,))
    with evaluation, session.tracked(evaluation):
        rest = yield from read_rest_meshes(evaluation, {role: (role, objects[role]) for role in FIT_ROLES},
                                           rest_frame)
        source, target, cloth = rest["source_body"], rest["target_body"], rest["source_cloth"]
        same_mesh = not match_surfaces and np.array_equal(source.topology.triangles,
                                                          target.topology.triangles)
        bones = None if same_mesh else _bone_alignment(objects["source_body"], objects["target_body"],
                                                       evaluation.go(rest_frame), len(source.sample.world))
        # as the retarget takes them
        pinned = pinned_vertices(source_cloth, pin_group, len(cloth.sample.world))
        progress = _Counted(name, _steps(same_mesh, bones, pinned, len(cloth.sample.world),
                                         len(source.sample.world)))
        source_surface, target_surface = (body_surface(mesh.topology, mesh.sample)
                                          for mesh in (source, target))
        yield progress.step("the bodies' surfaces")
        how, facts, image = "same mesh", {}, target.sample.world
        if not same_mesh:
            image, how, facts = yield from _match(bones, source, target, target_surface, progress)
        pin_binding = None
        if pinned is not None and pinned.any():
            query = BVHNearestTriangles(source.topology, source.sample.world)  # the binding's own query
            candidates, _ = query.binding_candidates(cloth.sample.world[pinned], bind_options.control_faces,
                                                     bind_options.max_distance)
            pin_binding = bind(cloth.sample.world[pinned], source.sample.world, source.topology.triangles,
                               bind_options, candidates)
            yield progress.step("bind the pins")
        result = yield from progress.each(fit.fit_cloth(
            cloth.sample.world, cloth.topology.edges, source.sample.world, image, source.topology.triangles,
            source_surface, target_surface, pinned, pin_binding, solver_distance=distance))
        # placed as the target body is: its vertices in the body's space at the rest frame
        local = to_local(result.cloth, target.sample.matrix)
        check_name(name)  # (the panel went on meanwhile: an object of the user's may have taken the name)
        depsgraph = evaluation.go(rest_frame)  # (evaluated anew if a save came in between)
        obj = _make_object(scene, name, source_cloth,
                           evaluation.object(source_cloth).evaluated_get(depsgraph),
                           depsgraph, objects["target_body"], local, cloth.topology, rest_frame)
    if result.facts["shortest_edge"] < SQUASHED:
        warnings.append(f"'{obj.name}' has an edge at {result.facts['shortest_edge']:.2f} of its source "
                        "length times the garment's scale: a re-simulation from it may blow up")
    report = FitReport(obj.name, len(result.cloth), rest_frame, how, time.perf_counter() - started,
                       {**result.facts, **facts}, warnings, group if pinned is not None else "")
    return obj, report


def check_pins_something(source_cloth: bpy.types.Object, group: str) -> None:
    """Raise where ``source_cloth`` has the pin group ``group`` but no vertex weighs over half in
    it (what the retarget and the fit pin): the fitted cloth would hang from nothing the source
    holds. Read from its mesh, before anything is evaluated."""
    if not group or group not in source_cloth.vertex_groups:
        return
    if not (vertex_group_weights(source_cloth, group) > 0.5).any():
        raise RetargetError(f"source cloth '{source_cloth.name}' has pin group '{group}', but no vertex "
                            "weighs over 0.5 in it: the fit would carry no pinned vertex (weight the pinned "
                            "ones, or name another group)")


def _steps(same_mesh: bool, bones: tuple | None, pinned: np.ndarray | None, cloth_vertices: int,
           body_vertices: int) -> int:
    """The fit's steps (as :func:`fit_target_cloth` and :func:`_match` count them)."""
    steps = 1 + fit.fit_steps(cloth_vertices, body_vertices)  # the surfaces, the fit itself
    if not same_mesh:
        registered = bones is None or bool((bones[0].sum(axis=1) <= 0).any())
        steps += correspondence.match_steps() + (correspondence.registration_steps() if registered else 0)
    return steps + (1 if pinned is not None and pinned.any() else 0)


def fit_from_scene(scene: bpy.types.Scene) -> Steps[tuple[bpy.types.Object, FitReport]]:
    """The panel's Fit Target Cloth, as a stage: fit from the scene's Cloth Retarget settings
    (objects, rest frame, pin group, binding options) and make the result the target cloth. A target cloth
    that a fit made is remade under its name; otherwise a new object is named after the source
    cloth and the target body."""
    given = settings.read(scene)
    objects = {role: given.objects[role] for role in FIT_ROLES}
    check_objects((role, objects[role]) for role in FIT_ROLES)
    current = given.objects["target_cloth"]
    name = current.name if is_fitted(current) else default_name(objects["source_cloth"],
                                                                objects["target_body"])
    obj, report = yield from fit_target_cloth(scene, objects, given.rest_frame, name, given.pin_group,
                                              given.bind_options)
    settings.set_target_cloth(scene, obj)
    return obj, report


def solver_distance(cloth: bpy.types.Object, *bodies: bpy.types.Object) -> float:
    """The distance Blender's cloth solver keeps ``cloth`` from a body: its cloth modifier's
    collision distance plus the outer thickness of the first of ``bodies`` with a Collision
    modifier; 0 for a cloth without a cloth modifier (no solver known)."""
    modifier = cloth_modifier(cloth)
    if modifier is None or not modifier.collision_settings.use_collision:
        return 0.0
    thickness = next((collision.thickness_outer for collision in map(collision_of, bodies)
                      if collision is not None), 0.0)
    return float(modifier.collision_settings.distance_min + thickness)


def _match(bones: tuple[np.ndarray, np.ndarray, list[str]] | None, source: RestMesh, target: RestMesh,
           target_surface: BodySurface, progress: _Counted) -> Steps[tuple[np.ndarray, str, dict]]:
    """Bodies with different meshes: the source body's image on the target's surface, aligned by
    the ``bones`` both armatures have (:func:`_bone_alignment`), or else by registering the
    bodies' surfaces."""
    if bones is not None:
        weights, transforms, names = bones
        aligned = correspondence.align_by_bones(source.sample.world, weights, transforms)
        unweighted = weights.sum(axis=1) <= 0
        if unweighted.any():  # vertices no shared bone moves: as the whole body registers
            registered = yield from progress.each(
                correspondence.align_by_registration(source.sample.world, target_surface))
            aligned[unweighted] = registered[unweighted]
        how, facts = "bones", {"bones": len(names)}
    else:
        aligned = yield from progress.each(
            correspondence.align_by_registration(source.sample.world, target_surface))
        how, facts = "registration", {}
    image, trusted = yield from progress.each(correspondence.match_surface(
        aligned, source.topology.triangles, source.topology.edges, target_surface))
    facts["matched"] = float(np.mean(trusted))
    return image, how, facts


def _takes_objects(collection: bpy.types.Collection) -> bool:
    """Whether a new object may be linked into ``collection``: Blender refuses a collection
    linked from a library or a library override of one (a character linked into a shot)."""
    return collection.library is None and collection.override_library is None


def collections_of(obj: bpy.types.Object, scene: bpy.types.Scene) -> list[bpy.types.Collection]:
    """The collections of ``scene`` that hold ``obj`` (not those of a run's temporary scenes),
    else the collection active in the scene's view layer; of those, the ones a new object may
    be linked into, else the scene's own collection (``obj`` linked, or overridden, from a
    library)."""
    own = {scene.collection, *scene.collection.children_recursive}
    held = [collection for collection in obj.users_collection if collection in own]
    if not held:
        layer = bpy.context.view_layer if bpy.context.scene == scene else scene.view_layers[0]
        held = [layer.active_layer_collection.collection]
    return [collection for collection in held if _takes_objects(collection)] or [scene.collection]


def armature_of(body: bpy.types.Object) -> bpy.types.Object | None:
    """The armature deforming ``body`` (its first enabled Armature modifier's), if any."""
    for modifier in body.modifiers:
        if modifier.type == "ARMATURE" and modifier.show_viewport and modifier.object is not None:
            return modifier.object
    return None


def _bone_frames(armature: bpy.types.Object, depsgraph: bpy.types.Depsgraph, names: list[str]
                 ) -> tuple[np.ndarray, np.ndarray]:
    """World frames (B, 4, 4) (rotation, head) and lengths (B,) of the posed bones ``names``."""
    evaluated = armature.evaluated_get(depsgraph)
    world = np.array(evaluated.matrix_world)
    frames, lengths = np.zeros((len(names), 4, 4)), np.zeros(len(names))
    for index, bone_name in enumerate(names):  # once per bone
        pose_bone = evaluated.pose.bones[bone_name]
        matrix = world @ np.array(pose_bone.matrix)
        axes = np.linalg.norm(matrix[:3, :3], axis=0)
        frames[index, :3, :3] = matrix[:3, :3] / np.maximum(axes, 1e-12)
        frames[index, :3, 3] = matrix[:3, 3]
        frames[index, 3, 3] = 1.0
        lengths[index] = pose_bone.length * axes[1]  # a bone runs along its y axis
    return frames, lengths


def _bone_alignment(source_body: bpy.types.Object, target_body: bpy.types.Object,
                    depsgraph: bpy.types.Depsgraph,
                    count: int) -> tuple[np.ndarray, np.ndarray, list[str]] | None:
    """Skin weights (M, B) of the source body and bone transforms (B, 4, 4) source -> target for
    the bones both armatures have and the source body is skinned to; None if there are none
    (or the evaluated source body no longer has its mesh's vertices)."""
    source_rig, target_rig = armature_of(source_body), armature_of(target_body)
    if source_rig is None or target_rig is None or len(source_body.data.vertices) != count:
        return None
    shared = [bone.name for bone in source_rig.data.bones if bone.name in target_rig.data.bones]
    groups = {group.index: group.name for group in source_body.vertex_groups if group.name in shared}
    names = sorted(set(groups.values()))
    if not names:
        return None
    column = {index: names.index(name) for index, name in groups.items()}
    weights = np.zeros((count, len(names)))
    for vertex in source_body.data.vertices:  # once per fit; there is no bulk read of weights
        for element in vertex.groups:
            if element.group in column:
                weights[vertex.index, column[element.group]] = element.weight
    source_frames, source_lengths = _bone_frames(source_rig, depsgraph, names)
    target_frames, target_lengths = _bone_frames(target_rig, depsgraph, names)
    return weights, correspondence.bone_transforms(source_frames, target_frames, source_lengths,
                                                   target_lengths), names


def _make_object(scene: bpy.types.Scene, name: str, source_cloth: bpy.types.Object,
                 evaluated: bpy.types.Object,
                 depsgraph: bpy.types.Depsgraph, target_body: bpy.types.Object, local: np.ndarray,
                 topology: Topology, rest_frame: int) -> bpy.types.Object:
    """The fitted object ``name``, placed as ``target_body`` is (same parent, same transform) in
    ``scene``'s collections that hold it, with vertices ``local`` (N, 3) in its space: a new one,
    or the fitted one of that name with its mesh replaced."""
    base = source_cloth.data
    if len(base.vertices) == topology.num_vertices and len(base.polygons) == len(topology.polygon_sizes):
        mesh = base.copy()  # the source's own mesh: UVs, materials, vertex groups as the user made them
    else:  # modifiers before the cloth change its mesh: the evaluated one, with all its layers
        mesh = bpy.data.meshes.new_from_object(evaluated, preserve_all_data_layers=True, depsgraph=depsgraph)
    mesh.name = name
    existing = bpy.data.objects.get(name)
    if existing is not None:  # a fitted object (see check_name): its mesh is replaced, the rest kept
        old = existing.data
        existing.data = mesh
        if old.users == 0:
            bpy.data.meshes.remove(old)
        obj = existing
    else:
        obj = bpy.data.objects.new(name, mesh)  # the mesh brings the vertex groups, names and weights
        for collection in collections_of(target_body, scene):
            collection.objects.link(obj)
    if mesh.shape_keys is not None:
        obj.shape_key_clear()
    mesh.vertices.foreach_set("co", local.astype(np.float32).ravel())
    mesh.update()
    obj.parent, obj.parent_type, obj.parent_bone = (target_body.parent, target_body.parent_type,
                                                    target_body.parent_bone)
    obj.matrix_parent_inverse = target_body.matrix_parent_inverse.copy()
    obj.matrix_basis = target_body.matrix_basis.copy()
    # as the body's now, not when the scene is next evaluated (a file saved first would keep identity)
    obj.matrix_world = target_body.matrix_world.copy()
    obj[FITTED_KEY] = {"source_cloth": source_cloth.name, "target_body": target_body.name,
                       "rest_frame": rest_frame}
    return obj
