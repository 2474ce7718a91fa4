"""Build one case (scenes.py) as a .blend: its characters (rigs, bodies, motion), the source's
garments simulated and baked, each target's garments dressed at the rest frame (by the product's
Fit Target Cloth, or the same cuts made round the target's body, as the case says),
re-simulated and re-simulated from a noisy start (the spread), all baked.

Collisions: each simulation collides with its own collection of colliders (its character's
body and the layers beneath it in the same simulation), so the re-simulation and the spread of
a target never meet. A layer with one over it has a Collision modifier after its Cloth while
the one over it is baked; those modifiers are removed once everything is baked (the product
reads a baked cloth that has one through a copy that simulates again, not as the scene plays).
"""

from __future__ import annotations

import time
from dataclasses import asdict

import bpy
import numpy as np
from mathutils import Matrix, Vector
from mathutils.bvhtree import BVHTree

from cloth_retarget.blender.fitting import fit_target_cloth
from cloth_retarget.blender.stages import Driver

from . import mocap
from .blender_parts import (
    add_cloth,
    add_collision,
    bake_in_order,
    copy_cloth,
    edges,
    mesh_positions,
    new_mesh,
    new_object,
    set_weights,
    triangles,
    world_positions,
)
from .bodies import body_object, new_armature, skin_graph, skin_to
from .garments import Cut, Garment, grid_garment, least_distance, surface_samples
from .motions import FPS, MOTIONS, key_tracks, local_tracks
from .scenes import Case, Character, Layer
from .skeletons import leg_factor, procedural_skeleton, radii, scaled
from .tubes import Limb, sleeved_top, trousers

REST_FRAME = 1
#: Characters stand this far apart along X (they never meet: each collides with its own).
SPACING = 2.0
ARM_BONES = ("Shoulder", "Elbow", "Wrist")
LEG_BONES = ("Hip", "Knee", "Ankle")
#: A sleeve ends this far (m) short of the wrist.
CUFF = 0.02
#: The bodies' voxel size (m) for the source's proportions (scaled with each character's).
VOXEL = 0.015


def _character(case: Case, character: Character, x: float, clip, progress
               ) -> tuple[bpy.types.Object, bpy.types.Object]:
    """A character's collection, rig (keyed) and body (skinned, a collider), placed at ``x``."""
    collection = bpy.data.collections.new(character.name)
    bpy.context.scene.collection.children.link(collection)
    rig_name = f"{character.name} Rig"
    if case.motion == "mocap":
        rig, skeleton, height, locations, rotations = mocap.mocap_rig(clip, rig_name, collection,
                                                                      character.proportions, case.frames)
        rig.location = (x, 0.0, height)  # the capture's root is at the hips; its path starts at 0
    else:
        base = procedural_skeleton(case.arms, case.legs)
        skeleton = scaled(base, character.proportions)
        rig = new_armature(rig_name, skeleton, collection)
        motion = MOTIONS[case.motion](case.frames)
        locations, rotations = local_tracks(rig, motion, leg_factor(character.proportions))
        # the scaled legs' soles where the source's are
        sole = float(min(base.tails[:, 2].min(), base.heads[:, 2].min())
                     - min(skeleton.tails[:, 2].min(), skeleton.heads[:, 2].min()))
        rig.location = (x, 0.0, sole)
    key_tracks(rig, locations, rotations)
    body = body_object(character.name, skin_graph(skeleton, radii(character.proportions)), collection,
                       voxel=VOXEL * character.proportions.scale)
    skin_to(body, rig)
    add_collision(body, case.cloth)
    extent = np.vstack([skeleton.heads, skeleton.tails])[:, 2]
    progress(f"{case.name}: {character.name}: body of {len(body.data.vertices)} vertices, skeleton "
             f"{extent.max() - extent.min():.2f} m tall at rest")
    return rig, body


def _arm_weights(body: bpy.types.Object, bones: tuple[str, ...] = ARM_BONES, prefix: str = "") -> np.ndarray:
    """Each body vertex's weight (N,) on the arm bones (or ``bones``), of one side if ``prefix``."""
    groups = {g.index for g in body.vertex_groups
              if g.name.startswith(prefix) and any(g.name.endswith(b) for b in bones)}
    return np.array([sum(e.weight for e in v.groups if e.group in groups) for v in body.data.vertices])


def _limbs(rig: bpy.types.Object, body: bpy.types.Object, vertices: np.ndarray, faces: np.ndarray,
           bones: tuple[str, ...]) -> tuple[Limb, Limb]:
    """The left and right limb of ``bones`` (shoulder to wrist, or hip to ankle) at the current
    frame, straight from its first joint to its last, with its skin's samples; a sleeve's
    length ends :data:`CUFF` short of the wrist."""
    limbs = []
    for side in ("Left", "Right"):
        root = np.array(rig.matrix_world @ rig.pose.bones[side + bones[0]].head)
        end = np.array(rig.matrix_world @ rig.pose.bones[side + bones[-1]].head)
        on_limb = (_arm_weights(body, bones, side) > 0.5)[faces].all(axis=1)
        length = float(np.linalg.norm(end - root))
        samples = surface_samples(vertices, faces[on_limb])
        limbs.append(Limb(root, (end - root) / length, length - CUFF, samples))
    return limbs[0], limbs[1]


def _distances(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Each point's distance (P,) to the surface of ``vertices`` (V, 3) and triangles ``faces``."""
    tree = BVHTree.FromPolygons(vertices.tolist(), faces.tolist())
    return np.array([tree.find_nearest(Vector(p))[3] for p in points.tolist()])


def _tubes(layer: Layer, rig: bpy.types.Object, body: bpy.types.Object, vertices: np.ndarray,
           faces: np.ndarray, not_arms: np.ndarray) -> tuple[Garment, np.ndarray]:
    """A top (torso and sleeves) or trousers (pelvis and legs) on ``body`` at the current frame,
    and each vertex's part (tubes.py); ``not_arms`` the samples of the body but its arms."""
    top, bottom = (float(_landmark(rig, joint)[2] + offset) for joint, offset in (layer.top, layer.bottom))
    if layer.kind == "top":
        # pinned round the neckline only: the row below it lies on the shoulders, which the arms move
        cut = Cut(top, bottom, layer.rows, layer.columns, layer.flare, layer.clearance, pinned_rows=1)
        arms = _limbs(rig, body, vertices, faces, ARM_BONES)
        return sleeved_top(cut, _landmark(rig, "Chest2")[:2], not_arms, arms, layer.limb_rows)
    axis = _landmark(rig, "Hips")[:2]
    middle = not_arms[np.abs(not_arms[:, 0] - axis[0]) < 0.01]  # the body's crotch: its lowest point there
    crotch = float(middle[middle[:, 2] < _landmark(rig, "Hips")[2], 2].min()) - layer.clearance - 0.01
    cut = Cut(top, crotch, layer.rows, layer.columns, 0.0, layer.clearance)
    legs = _limbs(rig, body, vertices, faces, LEG_BONES)
    return trousers(cut, axis, not_arms, legs, layer.limb_rows, bottom, layer.flare)


def _landmark(rig: bpy.types.Object, joint: str) -> np.ndarray:
    """Where ``joint`` is (world) at the current frame: a Left joint is both sides' mean."""
    names = [joint, joint.replace("Left", "Right")] if joint.startswith("Left") else [joint]
    return np.mean([np.array(rig.matrix_world @ rig.pose.bones[n].head) for n in names], axis=0)


def _deform(rig: bpy.types.Object, bone: str) -> Matrix:
    """What the armature does at the current frame to a vertex weighted 1 to ``bone`` (world)."""
    pose = rig.pose.bones[bone]
    return rig.matrix_world @ pose.matrix @ pose.bone.matrix_local.inverted()


def _garments(case: Case, rig: bpy.types.Object, body: bpy.types.Object
              ) -> tuple[list[Garment], list[np.ndarray | None]]:
    """The source's garments at the rest frame, inner to outer, each clear of the body (its arms
    too for a cape, which spans them) and of the layer beneath; and each one's vertex parts (a
    top's and trousers', else None)."""
    bpy.context.scene.frame_set(REST_FRAME)
    vertices = world_positions(body, bpy.context.evaluated_depsgraph_get())
    faces = triangles(body.data)
    on_arm = (_arm_weights(body) > 0.5)[faces].all(axis=1)
    points, arm_points = surface_samples(vertices, faces), surface_samples(vertices, faces[on_arm])
    torso_points = surface_samples(vertices, faces[~on_arm])
    made: list[Garment] = []
    parts: list[np.ndarray | None] = []
    for layer in case.layers:
        if layer.kind in ("top", "trousers"):  # made round the limbs: clear of the whole body
            garment, labels = _tubes(layer, rig, body, vertices, faces, torso_points)
            clear = float(np.min(_distances(garment.vertices, vertices, faces)))
            if clear < 0.005:
                raise RuntimeError(f"{case.name}: the {layer.name} starts {1000 * clear:.1f} mm from the "
                                   "body")
            made.append(garment)
            parts.append(labels)
            continue
        axis_joint = "Chest2" if layer.kind == "cape" else "Hips"
        cut = Cut(top=float(_landmark(rig, layer.top[0])[2] + layer.top[1]),
                  bottom=float(_landmark(rig, layer.bottom[0])[2] + layer.bottom[1]), rows=layer.rows,
                  columns=layer.columns, flare=layer.flare, clearance=layer.clearance, span=layer.span)
        reach = [(points if layer.kind == "cape" else torso_points, layer.clearance)]
        if layer.gap:
            reach.append((made[-1].vertices, layer.gap))
        garment = grid_garment(cut, _landmark(rig, axis_joint)[:2], reach)
        clear = least_distance(garment.vertices, arm_points)
        if clear < 0.005:
            raise RuntimeError(f"{case.name}: the {layer.name} starts {1000 * clear:.1f} mm from the arms")
        made.append(garment)
        parts.append(None)
    return made, parts


def _garment_object(name: str, garment: Garment, layer: Layer, rig: bpy.types.Object,
                    collection: bpy.types.Collection, skinned: bool = True) -> bpy.types.Object:
    """The garment's object, the rig's child, with its weights on ``layer.bone`` and its "pin"
    group. ``skinned``: deformed by the rig, its mesh in the rest space (where the bone's
    motion at the rest frame takes it to the garment); else as it is at the rest frame, as a
    target cloth (the product plays its result on it) or Fit Target Cloth's is."""
    to_local = np.array((_deform(rig, layer.bone) if skinned else rig.matrix_world).inverted())
    local = garment.vertices @ to_local[:3, :3].T + to_local[:3, 3]
    obj = new_object(name, new_mesh(name, local, garment.faces), collection)
    set_weights(obj, layer.bone, np.ones(len(local)))
    set_weights(obj, "pin", garment.pinned.astype(float))
    if skinned:
        skin_to(obj, rig)
    else:
        obj.parent = rig
    return obj


def _check_dressing(source: bpy.types.Object, dressed: bpy.types.Object) -> None:
    """Refuse a dressed target cloth with an edge squashed to under a quarter of what the
    garment's edges are scaled by (their median): its simulation would start from nearly
    coincident vertices and blow up."""
    pairs = edges(source.data)
    ratio = (np.linalg.norm(np.diff(mesh_positions(dressed)[pairs], axis=1)[:, 0], axis=1)
             / np.linalg.norm(np.diff(mesh_positions(source)[pairs], axis=1)[:, 0], axis=1))
    if ratio.min() < 0.25 * np.median(ratio):
        raise RuntimeError(f"{dressed.name}: an edge dressed at {ratio.min():.2f} of its source length, "
                           f"where the garment's edges are at {np.median(ratio):.2f} (edge "
                           f"{int(ratio.argmin())}); dress this case another way")


def _colliders(name: str, body: bpy.types.Object) -> bpy.types.Collection:
    """A collection of one simulation's colliders (its objects are in their characters' too)."""
    collection = bpy.data.collections.new(name)
    bpy.context.scene.collection.children.link(collection)
    collection.objects.link(body)
    return collection


def _simulated(dressed: bpy.types.Object, name: str, source: bpy.types.Object, bone: str,
               rig: bpy.types.Object, colliders: bpy.types.Collection, offsets: np.ndarray | None
               ) -> bpy.types.Object:
    """A simulation of the dressed garment (moved by ``offsets`` (N, 3) at rest, if given) with
    the source garment's cloth settings, colliding with ``colliders``: skinned to ``bone`` (its
    mesh taken back to the rest space, where the bone's motion at the rest frame takes it to
    the dressed shape; the dressed cloth is the rig's child, placed as its body is)."""
    obj = dressed.copy()
    obj.data = dressed.data.copy()
    obj.name = obj.data.name = name
    for key in list(obj.keys()):  # not a fitted object: a later fit must not replace it
        del obj[key]
    dressed.users_collection[0].objects.link(obj)
    rest = np.empty(3 * len(obj.data.vertices))
    obj.data.vertices.foreach_get("co", rest)
    rest = rest.reshape(-1, 3) + (0.0 if offsets is None else offsets)
    pose = rig.pose.bones[bone]
    to_rest = np.array((pose.matrix @ pose.bone.matrix_local.inverted()).inverted())
    obj.data.vertices.foreach_set("co", (rest @ to_rest[:3, :3].T + to_rest[:3, 3]).ravel())
    obj.data.update()
    obj.modifiers.new("Armature", "ARMATURE").object = rig
    cloth = source.modifiers["Cloth"]
    obj.modifiers.new("Cloth", "CLOTH")
    copy_cloth(cloth, obj.modifiers["Cloth"])
    obj.modifiers["Cloth"].collision_settings.collection = colliders
    return obj


def noise(count: int, size: float, seed: int) -> np.ndarray:
    """Seeded offsets (count, 3) of length ``size`` in random directions."""
    directions = np.random.default_rng(seed).normal(size=(count, 3))
    return size * directions / np.linalg.norm(directions, axis=1, keepdims=True)


def build_case(case: Case, clip, progress) -> dict:
    """Reset the file and build ``case`` (see the module's notes); its facts: each character's
    objects, each garment's hem, frames, vertex counts and seconds."""
    started = time.perf_counter()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, case.frames
    scene.render.fps, scene.render.fps_base = FPS, 1.0
    characters = (case.source, *case.targets)
    made = {c.name: _character(case, c, i * SPACING, clip, progress) for i, c in enumerate(characters)}
    rig, body = made[case.source.name]
    garments, parts = _garments(case, rig, body)
    frames = (1, case.frames)
    sources, order, colliders = [], [], _colliders(f"{case.source.name} colliders", body)
    for layer, garment in zip(case.layers, garments):
        name = f"{case.source.name} {layer.name}"
        obj = _garment_object(name, garment, layer, rig, body.users_collection[0])
        add_cloth(obj, colliders, frames, case.cloth)
        if layer is not case.layers[-1]:
            add_collision(obj, case.cloth)
            colliders.objects.link(obj)
        sources.append(obj)
    seconds = bake_in_order(scene, sources, progress)
    facts = {"case": asdict(case), "frames": list(frames), "rest_frame": REST_FRAME,
             "source": {"name": case.source.name, "body": body.name, "rig": rig.name,
                        "garments": [o.name for o in sources]},
             "layers": [layer.name for layer in case.layers], "hems": [g.hem.tolist() for g in garments],
             "parts": [None if p is None else p.tolist() for p in parts],
             "vertices": {layer.name: len(g.vertices) for layer, g in zip(case.layers, garments)},
             "body_vertices": {c.name: len(made[c.name][1].data.vertices) for c in characters}, "targets": []}
    stage = time.perf_counter()
    for index, target in enumerate(case.targets):
        target_rig, target_body = made[target.name]
        if case.dressing == "fit":
            fitted = [Driver(fit_target_cloth(scene, {"source_body": body, "source_cloth": source,
                                                    "target_body": target_body},
                                            REST_FRAME, f"{target.name} {layer.name}", "pin")).run()[0]
                      for layer, source in zip(case.layers, sources)]
        else:  # the same cuts made round the target's own body
            fitted = [_garment_object(f"{target.name} {layer.name}", garment, layer, target_rig,
                                      target_body.users_collection[0], skinned=False)
                      for layer, garment in zip(case.layers, _garments(case, target_rig, target_body)[0])]
        for source, dressed in zip(sources, fitted):
            _check_dressing(source, dressed)
        scene.frame_set(REST_FRAME)  # where the simulations' meshes are taken back to rest from
        # made after the fits, which dress into every collection holding the target body
        worlds = {kind: _colliders(f"{target.name} colliders {kind}", target_body)
                  for kind in ("resim", "spread")}
        entry = {"name": target.name, "body": target_body.name, "rig": target_rig.name, "garments": []}
        for k, (layer, source, cloth) in enumerate(zip(case.layers, sources, fitted)):
            names = {"cloth": cloth.name}
            jolt = noise(len(cloth.data.vertices), case.noise, case.seed + 100 * index + k)
            for kind, offsets in (("resim", None), ("spread", jolt)):
                sim = _simulated(cloth, f"{cloth.name} ({kind})", source, layer.bone, target_rig,
                                 worlds[kind], offsets)
                if layer is not case.layers[-1]:
                    add_collision(sim, case.cloth)
                    worlds[kind].objects.link(sim)
                order.append(sim)
                names[kind] = sim.name
            entry["garments"].append(names)
        facts["targets"].append(entry)
    fit_seconds = time.perf_counter() - stage
    # a target's layers inner to outer in each simulation: the order they were made in
    seconds |= bake_in_order(scene, order, progress)
    for obj in [*sources, *order]:
        for modifier in [m for m in obj.modifiers if m.type == "COLLISION"]:
            obj.modifiers.remove(modifier)
    scene.frame_set(REST_FRAME)
    facts["seconds"] = {"simulations": seconds, "fits": fit_seconds, "build": time.perf_counter() - started}
    return facts
