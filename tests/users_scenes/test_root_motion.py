"""Root motion: a character keyed to walk and turn over the frames on its armature object, on a
parent Empty, or on a bone: the hips bone that parents the rest (as Mixamo's rigs have it), a
root bone beneath it (as Rigify's), a BVH file's root joint (Blender's BVH importer). The cloth
is carried along: the result is the standing character's result moved by each frame's transform,
and the PC2 is in the cloth's object space of each frame, so that its Mesh Cache plays it right
while the object moves.

Before, world detail vectors were turned by the facing at the rest frame only: a target turning
90 degrees over the frames got its swing unturned (2.3 mm mean, 12 mm at worst here), and a
source turning gave a standing target its swing turned. Then by the bodies' object transforms,
which a turn on a bone leaves alone: the same 2.35 mm mean, 12.4 mm at worst for the target on a
bone. Now by the turn of the bodies' own vertices (core/detail.py, BodyFacing).

The expectation is the standing target's result (the same scene, nothing keyed at object level)
moved by the known transform of each frame, within 1 mm mean and 5 mm max.
"""

import math
from pathlib import Path

import bpy
import mathutils
import numpy as np
import pytest

import user_scenes
from blender_scene import capsule
from user_scenes import ADA, BO, FRAMES, Placement, character, flags, run_here, transformed

MEAN, WORST = 0.001, 0.005
#: each target's walk: (metres along x, degrees about the vertical) from the first frame to the last
WALKS = {"Bo": (0.0, 0.0), "Bo walking": (2.0, 90.0), "Bo turning back": (-1.0, -180.0)}


def walk(frame: int, metres: float, degrees: float, start: tuple[float, float]) -> np.ndarray:
    """The transform (4, 4) a walk has reached at ``frame``, starting at ``start`` (x, y)."""
    share = (frame - FRAMES[0]) / (FRAMES[1] - FRAMES[0])
    angle = math.radians(degrees * share)
    matrix = np.eye(4)
    matrix[:2, :2] = [[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]]
    matrix[:2, 3] = start[0] + metres * share, start[1]
    return matrix


def key_walk(obj: bpy.types.Object, metres: float, degrees: float) -> None:
    """``obj`` (a rig or a parent Empty) keyed on every frame to walk from where it stands."""
    start = tuple(obj.location.xy)
    for frame in range(FRAMES[0], FRAMES[1] + 1):
        matrix = walk(frame, metres, degrees, start)
        obj.location = (*matrix[:2, 3], 0.0)
        obj.rotation_euler = (0.0, 0.0, math.atan2(matrix[1, 0], matrix[0, 0]))
        obj.keyframe_insert("location", frame=frame)
        obj.keyframe_insert("rotation_euler", frame=frame)


def key_bone_walk(rig: bpy.types.Object, bone: str, metres: float, degrees: float) -> None:
    """``rig``'s pose bone ``bone`` keyed on every frame to walk from where the rig stands, on top
    of the keys it has: root motion on a bone (its rig object stays put)."""
    frames = range(FRAMES[0], FRAMES[1] + 1)
    pose_bone = rig.pose.bones[bone]
    pose_bone.rotation_mode = "XYZ"
    rest, placed = np.array(pose_bone.bone.matrix_local), np.array(rig.matrix_world)
    bases = []
    for frame in frames:  # its own pose first, before any key is replaced
        bpy.context.scene.frame_set(frame)
        bases.append(np.array(pose_bone.matrix_basis))
    start = tuple(rig.location.xy)
    for frame, basis in zip(frames, bases):
        # the walk in the armature's space, about the bone's rest
        moved = np.linalg.inv(placed @ rest) @ walk(frame, metres, degrees, start) @ rest @ basis
        matrix = mathutils.Matrix(moved.tolist())
        pose_bone.location = matrix.to_translation()
        pose_bone.rotation_euler = matrix.to_euler("XYZ", pose_bone.rotation_euler)
        pose_bone.keyframe_insert("location", frame=frame)
        pose_bone.keyframe_insert("rotation_euler", frame=frame)


def add_root_bone(rig: bpy.types.Object) -> None:
    """A bone "root" lying on the ground at the rig's origin, deforming nothing, the parent of the
    rig's other bones (as Rigify's root is)."""
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    bones = rig.data.edit_bones
    orphans = [bone for bone in bones if bone.parent is None]
    root = bones.new("root")
    root.head, root.tail, root.use_deform = (0.0, 0.0, 0.0), (0.0, -0.5, 0.0), False
    for bone in orphans:
        bone.parent = root
    bpy.ops.object.mode_set(mode="OBJECT")


#: What carries a walk: the armature object, a parent Empty, or a bone (the rig object stays put).
CARRIERS = ("rig", "empty", "hips bone", "root bone")


def carry(rig: bpy.types.Object, how: str, metres: float, degrees: float) -> None:
    """Key the walk on what ``how`` (one of :data:`CARRIERS`) names of ``rig``'s character."""
    if how == "rig":
        key_walk(rig, metres, degrees)
    elif how == "empty":
        key_walk(rig.parent, metres, degrees)
    elif how == "hips bone":  # as Mixamo's: the hips carry the root motion and the dance
        key_bone_walk(rig, "hips", metres, degrees)
    else:  # as Rigify's: a root bone of its own beneath the hips
        add_root_bone(rig)
        key_bone_walk(rig, "root", metres, degrees)


def start_of(index: int) -> tuple[float, float]:
    return 0.0, 1.5 * index


@pytest.fixture(scope="module")
def motion(addon, tmp_path_factory) -> np.ndarray:
    """Ada's simulated skirt at home (F, N, 3, world), played from a cache by the scenes here."""
    user_scenes.empty_scene()
    ada = character("Ada", ADA)
    user_scenes.simulate(ada)
    return user_scenes.motion(ada.cloth)


def scene(folder: Path, motion: np.ndarray, source_walk: tuple[float, float] | None,
          how: str = "rig") -> Path:
    """Ada playing ``motion`` from a point cache (walking ``source_walk``, if given, carried by
    ``how``), and the Bos of :data:`WALKS` side by side, each walking so (carried by ``how``)."""
    user_scenes.empty_scene()
    ada = character("Ada", ADA)
    if source_walk is not None and how.endswith("bone"):  # the cache's object stays put: it walks itself
        motion = np.array([transformed(frame, walk(number, *source_walk, (0.0, 0.0)))
                           for number, frame in zip(range(FRAMES[0], FRAMES[1] + 1), motion)])
    user_scenes.play_cached(ada.cloth, motion, folder / "skirt.pc2")
    if source_walk is not None:
        carry(ada.rig, how, *source_walk)
    for index, (name, (metres, degrees)) in enumerate(WALKS.items()):
        bo = character(name, BO, Placement(move=start_of(index), how="empty" if how == "empty" else "rig"))
        carry(bo.rig, how, metres, degrees)
    path = folder / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def played(cloth: str) -> np.ndarray:
    """What the target cloth's Mesh Cache plays at each frame (F, N, 3, world)."""
    return user_scenes.motion(bpy.data.objects[cloth])


def assert_moved_alike(result: np.ndarray, standing: np.ndarray, matrices: list[np.ndarray], label: str
                       ) -> None:
    """``result`` is ``standing`` moved by each frame's ``matrices`` (4, 4); the figures printed
    (``pytest -s``) under ``label``."""
    expected = np.array([transformed(frame, matrix) for frame, matrix in zip(standing, matrices)])
    distance = np.linalg.norm(result - expected, axis=2)
    mean, worst, frame = float(distance.mean()), float(distance.max()), int(distance.max(axis=1).argmax())
    print(f"{label}: {1000 * mean:.3f} mm mean, {1000 * worst:.3f} mm at worst")
    assert mean < MEAN and worst < WORST, \
        f"{1000 * mean:.2f} mm mean, {1000 * worst:.2f} mm at worst (frame {FRAMES[0] + frame})"


def at_frames(metres: float, degrees: float, index: int) -> list[np.ndarray]:
    """Each frame's transform from the character standing at the origin to where it walked."""
    return [walk(frame, metres, degrees, start_of(index)) for frame in range(FRAMES[0], FRAMES[1] + 1)]


def assert_walks_carried(path: Path, folder: Path, how: str) -> None:
    """In the scene ``path`` of the Bos of :data:`WALKS` (carried by ``how``), each alone and all
    in one crowd gets the standing Bo's cloth moved with it."""
    run = run_here(path, flags("Ada Skirt", [("Bo", "Bo Skirt")], folder / "standing.pc2"))
    assert run.code == 0, run.lines
    standing = played("Bo Skirt")  # Bo's walk is (0, 0): he stands at the origin
    for index, name in enumerate(WALKS):  # each alone
        if name != "Bo":
            run = run_here(path, flags("Ada Skirt", [(name, f"{name} Skirt")], folder / f"{name}.pc2"))
            assert run.code == 0, run.lines
            assert_moved_alike(played(f"{name} Skirt"), standing, at_frames(*WALKS[name], index),
                               f"{how}, {name}")
    (folder / "crowd").mkdir()  # and all of them in one crowd
    run = run_here(path, flags("Ada Skirt", [(name, f"{name} Skirt") for name in WALKS], folder / "crowd"))
    assert run.code == 0, run.lines
    for index, name in enumerate(WALKS):
        assert_moved_alike(played(f"{name} Skirt"), standing, at_frames(*WALKS[name], index),
                           f"{how}, {name} in the crowd")


@pytest.mark.parametrize("how", CARRIERS)
def test_targets_walking_and_turning_get_the_standing_targets_cloth_moved_with_them(motion, tmp_path, how):
    assert_walks_carried(scene(tmp_path, motion, None, how), tmp_path, how)


@pytest.mark.parametrize("how", ["rig", "hips bone", "root bone"])
def test_a_source_walking_and_turning_gives_a_standing_target_the_cloth_it_gives_standing(motion, tmp_path,
                                                                                           how):
    results = {}
    for key, source_walk in (("standing", None), ("walking", (2.0, 90.0))):
        (tmp_path / key).mkdir()
        run = run_here(scene(tmp_path / key, motion, source_walk, how),
                       flags("Ada Skirt", [("Bo", "Bo Skirt")], tmp_path / f"{key}.pc2"))
        assert run.code == 0, run.lines
        results[key] = played("Bo Skirt")
    assert_moved_alike(results["walking"], results["standing"], [np.eye(4)] * (FRAMES[1] - FRAMES[0] + 1),
                       f"{how}, the source walking")


# --- root motion from a BVH file, as Blender's BVH importer makes it ---------------------------


def rotation(axis: str, radians: float) -> np.ndarray:
    return np.array(mathutils.Matrix.Rotation(radians, 3, axis))


def bvh_text(metres: float, degrees: float, height: float) -> str:
    """A small BVH file over :data:`FRAMES` (Y up, metres, 24 fps): Hips, the root joint (six
    channels), with a Spine and a Neck above and two legs. The hips twist and lean and the spine
    bends as user_scenes' rigs dance, and the root channels walk ``metres`` along x turning
    ``degrees`` about the vertical. Its first frames are the rest pose, as user_scenes' rigs."""
    hips, spine, neck = 0.45 * height, 0.05 * height, 0.4 * height

    def joint(kind: str, name: str, offset: tuple[float, float, float], end: float, inner: str = "") -> str:
        channels = "6 Xposition Yposition Zposition" if kind == "ROOT" else "3"
        inner = inner or f"End Site\n{{\nOFFSET 0 {end} 0\n}}"
        return (f"{kind} {name}\n{{\nOFFSET {offset[0]} {offset[1]} {offset[2]}\n"
                f"CHANNELS {channels} Zrotation Xrotation Yrotation\n{inner}\n}}")

    legs = "\n".join(joint("JOINT", f"{side}UpLeg", (x, -0.05, 0.0), -0.4 * height)
                     for side, x in (("Left", 0.1), ("Right", -0.1)))
    hierarchy = joint("ROOT", "Hips", (0.0, hips, 0.0), 0.0,
                      joint("JOINT", "Spine", (0.0, spine, 0.0), 0.0,
                            joint("JOINT", "Neck", (0.0, neck, 0.0), 0.1 * height)) + "\n" + legs)
    rows = []
    previous = mathutils.Euler()
    for frame in range(FRAMES[0], FRAMES[1] + 1):
        phase = max(0.0, (frame - FRAMES[0] - 1) / (FRAMES[1] - FRAMES[0] - 1))
        share = (frame - FRAMES[0]) / (FRAMES[1] - FRAMES[0])
        # BVH's axes: x as Blender's, y up, z towards Blender's -y (a bone's z in user_scenes' rigs)
        root = rotation("Y", math.radians(degrees * share)) @ rotation("Z", 0.15 * phase) @ rotation(
            "Y", 0.6 * math.sin(math.pi * phase))
        previous = mathutils.Matrix(root.tolist()).to_euler("YXZ", previous)  # channels Z, X, Y
        rows.append([metres * share, hips, 0.0, *np.degrees([previous.z, previous.x, previous.y]),
                     0.0, math.degrees(0.3 * phase), 0.0] + [0.0] * 9)
    motion = "\n".join(" ".join(f"{value:.6f}" for value in row) for row in rows)
    return f"HIERARCHY\n{hierarchy}\nMOTION\nFrames: {len(rows)}\nFrame Time: {1 / 24:.6f}\n{motion}\n"


def bvh_character(name: str, path: Path, move: tuple[float, float]) -> None:
    """A Bo ``name`` skinned to the armature Blender's BVH importer makes of ``path`` (its
    joints' names its vertex groups), in a skirt skinned to the hips, the armature moved to
    ``move`` (x, y)."""
    before = set(bpy.data.objects)
    bpy.ops.import_anim.bvh(filepath=str(path), frame_start=FRAMES[0], use_fps_scale=False,
                            update_scene_fps=False, update_scene_duration=False, rotate_mode="NATIVE")
    (rig,) = set(bpy.data.objects) - before
    body = capsule(name, BO.radius, BO.height, BO.segments, BO.rings)
    z = np.array([vertex.co.z for vertex in body.data.vertices])
    upper = np.clip((z - 0.4 * BO.height) / (0.2 * BO.height), 0.0, 1.0)
    for group, weights in (("Hips", 1.0 - upper), ("Spine", upper)):
        skinned = body.vertex_groups.new(name=group)
        for index, weight in enumerate(weights):
            if weight > 0:
                skinned.add([index], float(weight), "REPLACE")
    cloth = user_scenes.skirt(f"{name} Skirt", BO)
    cloth.vertex_groups.new(name="Hips").add(list(range(len(cloth.data.vertices))), 1.0, "REPLACE")
    for child in (body, cloth):
        child.modifiers.new("Armature", "ARMATURE").object = rig
        child.parent = rig
    rig.location.xy = move
    bpy.context.view_layer.update()


def test_targets_walking_by_a_bvh_files_root_joint_get_the_standing_targets_cloth_moved_with_them(motion,
                                                                                                   tmp_path):
    user_scenes.empty_scene()
    ada = character("Ada", ADA)
    user_scenes.play_cached(ada.cloth, motion, tmp_path / "skirt.pc2")
    for index, (name, walked) in enumerate(WALKS.items()):
        path = tmp_path / f"{name} rig.bvh"
        path.write_text(bvh_text(*walked, BO.height))
        bvh_character(name, path, start_of(index))
    path = tmp_path / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    assert_walks_carried(path, tmp_path, "BVH root joint")
