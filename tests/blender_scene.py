"""Small generated Blender scenes for the add-on tests: rigged bodies and a skirt.

A capsule "body" with a two-bone armature that bends and turns, a target body of another shape
and resolution with the same motion, and a tube "skirt" around the hips, simulated with Blender's
cloth solver or played from a PC2 cache.
"""

from __future__ import annotations

import math
import os

import bmesh
import bpy
import numpy as np

from cloth_retarget.core.pc2 import HEADER, SIGNATURE, write_pc2

FRAMES = (1, 12)


def empty_scene(frames: tuple[int, int] = FRAMES) -> bpy.types.Scene:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = frames
    scene.render.fps = 24
    return scene


def _link(obj: bpy.types.Object) -> bpy.types.Object:
    bpy.context.scene.collection.objects.link(obj)
    return obj


def capsule(name: str, radius: float, height: float, segments: int, rings: int) -> bpy.types.Object:
    """A closed ellipsoid standing on z = 0, ``height`` tall."""
    mesh = bpy.data.meshes.new(name)
    bm = bmesh.new()
    bmesh.ops.create_uvsphere(bm, u_segments=segments, v_segments=rings, radius=1.0)
    for vert in bm.verts:
        vert.co.x *= radius
        vert.co.y *= radius
        vert.co.z = (vert.co.z + 1.0) * height / 2
    bm.to_mesh(mesh)
    bm.free()
    return _link(bpy.data.objects.new(name, mesh))


def rig(body: bpy.types.Object, height: float, turn: float = 0.6, frames: tuple[int, int] = FRAMES
        ) -> bpy.types.Object:
    """Two bones (hips, chest) split at mid height: the hips twist and lean, the chest bends.

    Frames 1 and 2 hold the rest pose, so either can be the rest frame.
    """
    armature = bpy.data.armatures.new(f"{body.name} rig")
    rig_object = _link(bpy.data.objects.new(f"{body.name} rig", armature))
    bpy.context.view_layer.objects.active = rig_object
    bpy.ops.object.mode_set(mode="EDIT")
    hips = armature.edit_bones.new("hips")
    hips.head, hips.tail = (0, 0, 0), (0, 0, height / 2)
    chest = armature.edit_bones.new("chest")
    chest.head, chest.tail = (0, 0, height / 2), (0, 0, height)
    chest.parent = hips
    bpy.ops.object.mode_set(mode="OBJECT")
    skin_by_height(body, rig_object, height)
    for frame in range(frames[0], frames[1] + 1):
        phase = max(0.0, (frame - frames[0] - 1) / (frames[1] - frames[0] - 1))
        # bone-local axes: y runs along the bone (a twist), x and z bend it
        poses = {"hips": (0.0, turn * math.sin(math.pi * phase), 0.25 * turn * phase),
                 "chest": (0.5 * turn * phase, 0.0, 0.0)}
        for bone, rotation in poses.items():
            pose_bone = rig_object.pose.bones[bone]
            pose_bone.rotation_mode = "XYZ"
            pose_bone.rotation_euler = rotation
            pose_bone.keyframe_insert("rotation_euler", frame=frame)
    return rig_object


def skin_by_height(obj: bpy.types.Object, rig_object: bpy.types.Object, height: float) -> None:
    """Skin ``obj`` to :func:`rig`'s two bones as the body is: the hips below 0.4 of ``height``,
    the chest above 0.6, blended between (an Armature modifier and vertex groups "hips", "chest")."""
    z = np.array([v.co.z for v in obj.data.vertices])
    upper = np.clip((z - 0.4 * height) / (0.2 * height), 0.0, 1.0)
    for name, weights in (("hips", 1.0 - upper), ("chest", upper)):
        group = obj.vertex_groups.new(name=name)
        for index, weight in enumerate(weights):
            if weight > 0:
                group.add([index], float(weight), "REPLACE")
    modifier = obj.modifiers.new("Armature", "ARMATURE")
    modifier.object = rig_object


def tube(name: str, radius: float, z_low: float, z_high: float, segments: int, rings: int
         ) -> bpy.types.Object:
    """An open tube (the skirt) with quads, rings from top to bottom."""
    verts = [
        (radius * math.cos(2 * math.pi * s / segments), radius * math.sin(2 * math.pi * s / segments),
         z_high - (z_high - z_low) * r / (rings - 1))
        for r in range(rings) for s in range(segments)
    ]
    faces = [
        (r * segments + s, r * segments + (s + 1) % segments,
         (r + 1) * segments + (s + 1) % segments, (r + 1) * segments + s)
        for r in range(rings - 1) for s in range(segments)
    ]
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(verts, [], faces)
    mesh.update()
    obj = _link(bpy.data.objects.new(name, mesh))
    obj["ring_size"] = segments
    return obj


def simulate_cloth(cloth: bpy.types.Object, body: bpy.types.Object) -> None:
    """Blender's cloth solver on ``cloth``, pinned at its top ring, colliding with ``body``."""
    segments = cloth["ring_size"]
    pin = cloth.vertex_groups.new(name="pin")
    pin.add(list(range(segments)), 1.0, "REPLACE")
    modifier = cloth.modifiers.new("Cloth", "CLOTH")
    modifier.settings.quality = 4
    modifier.settings.vertex_group_mass = "pin"
    modifier.point_cache.frame_start, modifier.point_cache.frame_end = FRAMES
    if not any(m.type == "COLLISION" for m in body.modifiers):
        body.modifiers.new("Collision", "COLLISION")


def write_foreign_pc2(path, samples: np.ndarray, start: float) -> None:
    """``samples`` (F, N, 3) as a PC2 at ``path`` as another tool may write one, whatever the values
    (the add-on's own writer refuses a coordinate that is not a number)."""
    with open(path, "wb") as file:
        file.write(HEADER.pack(SIGNATURE, 1, samples.shape[1], start, 1.0, len(samples)))
        file.write(np.ascontiguousarray(samples, dtype="<f4").tobytes())


def play_from_pc2(obj: bpy.types.Object, samples: np.ndarray, path: str, start: int = FRAMES[0]) -> None:
    """Play ``samples`` (F, N, 3, object space) on ``obj`` with a Mesh Cache modifier."""
    os.makedirs(os.path.dirname(path), exist_ok=True)
    write_pc2(path, samples, start_frame=start)
    modifier = obj.modifiers.new("Captured", "MESH_CACHE")
    modifier.cache_format = "PC2"
    modifier.filepath = path
    modifier.frame_start = start


def build(simulated: bool = True, cache_dir: str | None = None, frames: tuple[int, int] = FRAMES
          ) -> dict[str, bpy.types.Object]:
    """The four objects (and rigs) of a small retarget over ``frames``: returns them by role.

    ``simulated``: the source skirt is simulated; otherwise it is "captured": a PC2 cache of the
    skirt swinging around the body, played by a Mesh Cache modifier (``cache_dir`` holds it).
    """
    empty_scene(frames)
    source_body = capsule("Woman", radius=0.16, height=1.6, segments=32, rings=24)
    target_body = capsule("Child", radius=0.11, height=1.0, segments=24, rings=16)
    rig(source_body, 1.6, frames=frames)
    rig(target_body, 1.0, frames=frames)
    source_cloth = tube("Skirt", radius=0.19, z_low=0.45, z_high=0.8, segments=24, rings=8)
    target_cloth = tube("Skirt.child", radius=0.135, z_low=0.28, z_high=0.5, segments=24, rings=8)
    if simulated:
        simulate_cloth(source_cloth, source_body)
    else:
        rest = np.array([v.co for v in source_cloth.data.vertices])
        times = np.arange(frames[0], frames[1] + 1)
        swing = 0.02 * np.sin(times / 2.0)[:, None, None] * (0.8 - rest[None, :, 2:3]) / 0.35
        samples = rest[None] + swing * np.array([1.0, 0.3, 0.0])
        play_from_pc2(source_cloth, samples.astype(np.float32), f"{cache_dir}/captured_skirt.pc2", frames[0])
    return {"source_body": source_body, "source_cloth": source_cloth,
            "target_body": target_body, "target_cloth": target_cloth}


#: The crowd's extra targets: name, body radius and height (the skirt scales with them).
CROWD = (("Teen", 0.13, 1.3), ("Giant", 0.2, 1.9))


def crowd(cache_dir: str,
          frames: tuple[int, int] = FRAMES) -> list[tuple[bpy.types.Object, bpy.types.Object]]:
    """The captured scene of :func:`build` with more targets (:data:`CROWD`) dancing alike:
    the (target body, target cloth) pairs, the child first."""
    objects = build(simulated=False, cache_dir=cache_dir, frames=frames)
    pairs = [(objects["target_body"], objects["target_cloth"])]
    for name, radius, height in CROWD:
        body = capsule(name, radius=radius, height=height, segments=24, rings=16)
        rig(body, height, frames=frames)
        scale = height / 1.6
        cloth = tube(f"Skirt.{name.lower()}", radius=radius + 0.025, z_low=0.45 * scale, z_high=0.8 * scale,
                     segments=24, rings=8)
        body.location.x = cloth.location.x = bpy.data.objects[f"{name} rig"].location.x = 0.6 * len(pairs)
        pairs.append((body, cloth))
    bpy.context.view_layer.update()
    return pairs


def captured(objects: dict[str, bpy.types.Object], cache_dir: str) -> dict[str, bpy.types.Object]:
    """The same motion in a new scene of plain meshes played by Mesh Cache modifiers (bodies and
    source cloth as point caches, no rigs, no simulation): how a scene from elsewhere arrives."""
    scene = bpy.context.scene
    samples: dict[str, list[np.ndarray]] = {role: [] for role in objects}
    for frame in range(FRAMES[0], FRAMES[1] + 1):
        scene.frame_set(frame)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        for role, obj in objects.items():
            mesh = obj.evaluated_get(depsgraph).data
            samples[role].append(np.array([v.co[:] for v in mesh.vertices], dtype=np.float32))
    shapes = {}
    for role, obj in objects.items():
        mesh = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
        shapes[role] = ([v.co[:] for v in mesh.vertices], [tuple(p.vertices) for p in mesh.polygons])
    empty_scene()
    copies = {}
    for role, (verts, faces) in shapes.items():  # the test scene's objects have no transforms
        mesh = bpy.data.meshes.new(role)
        mesh.from_pydata(verts, [], faces)
        copies[role] = _link(bpy.data.objects.new(role.replace("_", " ").title(), mesh))
        if role != "target_cloth":  # the target cloth is the garment dressed at rest, not animated
            play_from_pc2(copies[role], np.array(samples[role]), f"{cache_dir}/{role}.pc2")
    for role, copy in copies.items():
        copy.data.vertices.foreach_set("co", samples[role][0].ravel())
        copy.data.update()
    return copies


def from_alembic(objects: dict[str, bpy.types.Object], cache_dir: str) -> dict[str, bpy.types.Object]:
    """The source cloth exported to Alembic and played back by a Mesh Sequence Cache modifier."""
    cloth = objects["source_cloth"]
    for obj in bpy.context.scene.objects:
        obj.select_set(obj == cloth)
    bpy.context.view_layer.objects.active = cloth
    path = f"{cache_dir}/skirt.abc"
    bpy.ops.wm.alembic_export(filepath=path, start=FRAMES[0], end=FRAMES[1], selected=True, flatten=True)
    before = set(bpy.data.objects)
    bpy.ops.wm.alembic_import(filepath=path)
    (imported,) = set(bpy.data.objects) - before
    cloth.hide_viewport = True  # the original is no longer part of the scene's story
    return {**objects, "source_cloth": imported}


def configure(objects: dict[str, bpy.types.Object], output: str, **settings) -> None:
    """Point the scene's Cloth Retarget settings at ``objects``, frames FRAMES, rest frame 1."""
    config = bpy.context.scene.cloth_retarget
    for role, obj in objects.items():
        setattr(config, role, obj)
    config.frame_start, config.frame_end = FRAMES
    config.rest_frame = FRAMES[0]
    config.output_path = output
    for name, value in settings.items():
        setattr(config, name, value)
