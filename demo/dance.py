"""The dance every character performs: step-touches and knee bends made on the source's skeleton
(pose-bone quaternions by forward kinematics, hips moved so the planted feet stay put) and keyed
on every rig, the same rotations everywhere and the hips' translation scaled with body height.

Frame 1 is the rest pose (and the cloth's rest state); the dance eases in from frame 2.
"""

from __future__ import annotations

import math
from typing import Mapping

import bpy
import numpy as np
from mathutils import Matrix, Quaternion, Vector

from demo import makehuman as mh

#: One key of the dance: frame, pose-bone quaternions, hips translation in armature axes.
DanceKey = tuple[int, dict[str, Quaternion], Vector]


def _q(axis: str, degrees: float) -> Quaternion:
    return Quaternion({"x": (1, 0, 0), "y": (0, 1, 0), "z": (0, 0, 1)}[axis], math.radians(degrees))


def _pose(side: int, dip: float, e: float, leg: float) -> tuple[dict[str, tuple[str, Quaternion]], list[str]]:
    """Targets of one key pose in armature rest axes: bone -> ("abs" | "rel", rotation), and the
    feet that stay planted.

    "abs" is the bone's armature-space rotation delta; "rel" a delta applied in its parent's
    posed frame. ``side`` +1: weight on the left leg (+X), right knee lifted, hips swayed 3 cm
    left (legs ``leg`` long, hip to ankle); -1 the mirror; 0 a knee bend (``dip``) on both feet.
    Legs move in their own sagittal planes (plus the same small lean), so they never cross."""
    sway = 0.03 * e * side
    knee = 18.0 * dip * e
    twist, roll = 8.0 * e * side, 3.0 * e * side
    hips = _q("z", twist) @ _q("y", -roll)
    tilt = _q("y", math.degrees(math.asin(sway / leg)))  # both legs lean under the swayed hips
    spec: dict[str, tuple[str, Quaternion]] = {"root": ("abs", hips)}
    planted = []
    for s, sign in (("L", 1), ("R", -1)):
        if side == 0:
            thigh, shin, foot = _q("x", -knee), _q("x", knee), Quaternion()
            planted.append(f"foot.{s}")
        elif side == sign:  # stance leg, nearly straight
            thigh, shin, foot = tilt @ _q("x", -3 * e), tilt @ _q("x", 3 * e), Quaternion()
            planted.append(f"foot.{s}")
        else:  # free leg: knee forward, foot lifted back
            thigh, shin, foot = tilt @ _q("x", -22 * e), tilt @ _q("x", 28 * e), tilt @ _q("x", 8 * e)
        spec[f"upperleg01.{s}"] = ("abs", thigh)
        spec[f"lowerleg01.{s}"] = ("abs", shin)
        spec[f"foot.{s}"] = ("abs", foot)
        # arms: the one opposite the lifted knee swings forward, mostly about X, a little out
        swing = e * (10.0 * dip if side == 0 else (30.0 if side == sign else -20.0))
        spec[f"upperarm01.{s}"] = ("rel", _q("y", -sign * 8.0 * e) @ _q("x", -swing))
        spec[f"lowerarm01.{s}"] = ("rel", _q("x", -e * (10.0 + 15.0 * max(swing, 0.0) / 30.0)))
    chest = _q("z", -0.5 * twist) @ _q("y", 0.5 * roll) @ _q("x", 4.0 * dip * e)
    share = Quaternion().slerp(hips.inverted() @ chest, 0.2)
    for bone in ("spine05", "spine04", "spine03", "spine02", "spine01"):
        spec[bone] = ("rel", share)
    spec["neck01"] = ("abs", _q("x", -3.0 * dip * e))
    return spec, planted


def _local_rotations(
    skeleton: mh.Skeleton, rest: Mapping[str, Quaternion], spec: Mapping[str, tuple[str, Quaternion]]
) -> tuple[dict[str, Quaternion], np.ndarray]:
    """Pose-bone quaternions (bone-local) realising ``spec`` down the chain, and the posed bone
    heads (B,3) with the root in place (forward kinematics)."""
    accumulated: list[Quaternion] = []
    heads = np.empty_like(skeleton.heads)
    out: dict[str, Quaternion] = {}
    for i, name in enumerate(skeleton.names):
        p = skeleton.parents[i]
        parent = accumulated[p] if p >= 0 else Quaternion()
        kind, q = spec.get(name, ("rel", Quaternion()))
        delta = parent.inverted() @ q if kind == "abs" else q
        accumulated.append(parent @ delta)
        heads[i] = skeleton.heads[i] if p < 0 else heads[p] + np.array(
            parent @ Vector(skeleton.heads[i] - skeleton.heads[p]))
        if name in spec:
            local = rest[name].inverted() @ delta @ rest[name]
            local.normalize()
            out[name] = local if local.w >= 0 else -local
    return out, heads


def dance_keys(
    skeleton: mh.Skeleton, rest: Mapping[str, Quaternion], frames: int
) -> list[DanceKey]:
    """(frame, pose-bone quaternions, hips translation in armature axes) per key.

    Frames 1 and 2 hold the rest pose; then a key every ``step`` frames (8, a third of a second,
    unless ``frames`` is too short for four keys; at least 2): step-touch left, knee bend,
    step-touch right, knee bend, ..., the first key at half amplitude. The last key is at or
    after ``frames``. The hips translation keeps the planted feet where they were at rest."""
    leg = float(
        np.linalg.norm(skeleton.head("lowerleg01.L") - skeleton.head("upperleg01.L"))
        + np.linalg.norm(skeleton.head("foot.L") - skeleton.head("lowerleg01.L"))
    )
    step = int(np.clip((frames - 2) // 4, 2, 8))
    rest_pose = _local_rotations(skeleton, rest, _pose(0, 0.0, 0.0, leg)[0])[0]
    keys = [(1, rest_pose, Vector()), (2, rest_pose, Vector())]
    k = 0
    while keys[-1][0] < frames:
        k += 1
        side = (0, 1, 0, -1)[k % 4]
        spec, planted = _pose(side, 1.0 if side == 0 else 0.0, min(1.0, k / 2), leg)
        rotations, heads = _local_rotations(skeleton, rest, spec)
        feet = [skeleton.index(f) for f in planted]
        offset = Vector((skeleton.heads[feet] - heads[feet]).mean(axis=0))
        keys.append((2 + k * step, rotations, offset))
    return keys


def animate(rig: bpy.types.Object, keys: list[DanceKey], scale: float, to_local: Matrix) -> None:
    """Key the rig: the same quaternions on every rig, the same hips location times ``scale``
    (``to_local``: the source root bone's armature -> bone axes, so pose values stay identical)."""
    root = rig.pose.bones["root"]
    for frame, rotations, offset in keys:
        for name, q in rotations.items():
            bone = rig.pose.bones[name]
            bone.rotation_mode = "QUATERNION"
            bone.rotation_quaternion = q
            bone.keyframe_insert("rotation_quaternion", frame=frame, group=name)
        root.location = (to_local @ offset) * scale
        root.keyframe_insert("location", frame=frame, group="root")
