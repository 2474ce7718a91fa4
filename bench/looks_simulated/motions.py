"""Procedural motions of our own (a walk with a half turn, a run with a turn, two kicks, a walk
then a kick, the arms raised above the head then crossed in front), and keying any motion onto a
rig.

A motion is made as rotations about axes of the armature's rest space (X the character's
left, -Y its front, Z up), composed per bone as a forward-kinematic chain does; keying turns
each into the pose bone's own local rotation. The root's translation and turn sit on the root
bone (``Hips``), as motion capture has them, and the translation is scaled with the leg length
of the character it is keyed on. Frame 1 is the rest pose (where the garments are dressed);
every motion eases in from it over :data:`EASE_IN` frames.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import bpy
import numpy as np
from mathutils import Quaternion, Vector

FPS = 24
#: Frames over which a motion grows from the rest pose.
EASE_IN = 12
#: Seconds over which a gait that stops slows to a standstill.
STOP_TIME = 0.45
LEFT, FRONT, UP = np.array((1.0, 0.0, 0.0)), np.array((0.0, -1.0, 0.0)), np.array((0.0, 0.0, 1.0))

Turn = tuple[np.ndarray, np.ndarray]  #: an axis (3,) and the angle (F,) about it per frame, radians


@dataclass(frozen=True)
class Motion:
    """``frames`` frames (1..frames) of the root's offset from its rest place (F, 3, m, for the
    source's legs), the root's turns and each bone's, applied in the listed order."""

    frames: int
    root_offset: np.ndarray
    root_turns: list[Turn]
    bone_turns: dict[str, list[Turn]] = field(default_factory=dict)


def smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def _ease(frames: int) -> tuple[np.ndarray, np.ndarray]:
    """Each frame's time (s, 0 at frame 1) and how far the motion has grown (0..1)."""
    t = np.arange(frames) / FPS
    return t, smoothstep(np.arange(frames) / EASE_IN)


def _travel(speed: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """The root's path (F, 3) moving at ``speed`` (m/s) towards ``heading`` (radians from the
    rest facing, to the left), from where it stands at rest."""
    forward = np.stack([np.sin(heading), -np.cos(heading), np.zeros_like(heading)], axis=1)
    steps = np.vstack([np.zeros(3), speed[1:, None] * forward[1:] / FPS])
    return np.cumsum(steps, axis=0)


def _gait(frames: int, period: float, speed: float, hip: float, knee: float, arm: float, elbow: float,
          bounce: float, lean: float, turn: float, turn_start: float, turn_time: float,
          stop: float | None = None) -> Motion:
    """A walking or running gait (angles in degrees) that turns by ``turn`` degrees to the left
    from ``turn_start`` (s) over ``turn_time``, leaning ``lean`` forward and into the turn; if
    ``stop`` (s) is given, it comes to a standstill over :data:`STOP_TIME` from then."""
    t, grown = _ease(frames)
    if stop is not None:
        grown = grown * (1 - smoothstep((t - stop) / STOP_TIME))
    phase = 2 * np.pi * np.cumsum(grown) / FPS / period
    heading = np.radians(turn) * smoothstep((t - turn_start) / turn_time)
    offset = _travel(speed * grown, heading)
    offset[:, 2] = grown * bounce * (np.cos(2 * phase) - 1)
    turning = np.gradient(heading) * FPS  # rad/s: the lean into the turn grows with it
    rad = np.radians

    def legs(side: float) -> dict[str, list[Turn]]:
        p = phase + (0 if side > 0 else np.pi)
        swing = np.maximum(0.0, np.cos(p)) ** 2  # the knee bends most while the leg swings forward
        prefix = "Left" if side > 0 else "Right"
        return {f"{prefix}Hip": [(-LEFT, grown * rad(hip) * np.sin(p))],
                f"{prefix}Knee": [(LEFT, grown * rad(5 + knee * swing))],
                f"{prefix}Ankle": [(-LEFT, grown * rad(8) * np.sin(p))],
                f"{prefix}Shoulder": [(-LEFT, -grown * rad(arm) * np.sin(p))],
                f"{prefix}Elbow": [(-LEFT, grown * rad(elbow + 10 * np.maximum(0.0, -np.sin(p))))]}

    bones = legs(1.0) | legs(-1.0)
    bones["Chest"] = [(UP, -grown * rad(4) * np.sin(phase))]
    root = [(UP, heading), (FRONT, -np.clip(turning * speed * 0.05, -0.25, 0.25) * grown),
            (LEFT, grown * rad(lean)), (UP, grown * rad(6) * np.sin(phase))]
    return Motion(frames, offset, root, bones)


def walk_half_turn(frames: int = 96) -> Motion:
    """A walk at 1.1 m/s turning about to the left (180 degrees) from 1.5 s over 1.3 s."""
    return _gait(frames, period=1.05, speed=1.1, hip=24, knee=45, arm=18, elbow=15, bounce=0.012, lean=2,
                 turn=180, turn_start=1.5, turn_time=1.3)


def run_turn(frames: int = 84) -> Motion:
    """A run at 2.8 m/s turning 90 degrees to the left from 1.4 s over 0.9 s."""
    return _gait(frames, period=0.68, speed=2.8, hip=38, knee=80, arm=32, elbow=75, bounce=0.03, lean=10,
                 turn=90, turn_start=1.4, turn_time=0.9)


def _bump(t: np.ndarray, start: float, length: float) -> tuple[np.ndarray, np.ndarray]:
    """A kick's progress (0..1) over its ``length`` seconds from ``start``, and sin(pi u)."""
    u = np.clip((t - start) / length, 0.0, 1.0)
    return u, np.sin(np.pi * u)


def kicks(frames: int = 84) -> Motion:
    """Standing, a front kick with the right leg (chambered, extended, back) at 0.9 s, then a
    side kick with the left at 2.1 s, the arms out for balance."""
    t, grown = _ease(frames)
    rad = np.radians
    u1, front = _bump(t, 0.9, 0.9)
    _, side = _bump(t, 2.1, 0.9)
    extend = 1 - 0.85 * np.exp(-((u1 - 0.5) / 0.13) ** 2)  # the knee straightens at the kick's height
    offset = np.zeros((frames, 3))
    offset[:, 2] = -0.03 * (front + side)  # the support leg bends
    bones = {
        "RightHip": [(-LEFT, rad(85) * front)], "RightKnee": [(LEFT, rad(85) * front * extend)],
        "LeftKnee": [(LEFT, rad(14) * front + rad(10) * side)],
        "LeftHip": [(FRONT, rad(55) * side), (-LEFT, rad(10) * side)],
        "LeftShoulder": [(FRONT, rad(30) * (front + side)), (-LEFT, rad(15) * front)],
        "RightShoulder": [(FRONT, -rad(30) * (front + side)), (-LEFT, -rad(15) * front)],
        "LeftElbow": [(-LEFT, rad(25) * grown)], "RightElbow": [(-LEFT, rad(25) * grown)],
        "Chest": [(LEFT, -rad(10) * front), (FRONT, rad(14) * side)],
    }
    root = [(UP, rad(10) * np.sin(2 * np.pi * t / 3.0) * grown), (FRONT, rad(6) * side)]
    return Motion(frames, offset, root, bones)


def _front_kick(t: np.ndarray, start: float, length: float) -> dict[str, list[Turn]]:
    """A front kick with the right leg (chambered, extended, back) from ``start`` (s), the
    support knee bending, the arms out for balance and the chest leaning back."""
    rad = np.radians
    u, kick = _bump(t, start, length)
    extend = 1 - 0.85 * np.exp(-((u - 0.5) / 0.13) ** 2)  # the knee straightens at the kick's height
    return {"RightHip": [(-LEFT, rad(85) * kick)], "RightKnee": [(LEFT, rad(85) * kick * extend)],
            "LeftKnee": [(LEFT, rad(14) * kick)],
            "LeftShoulder": [(FRONT, rad(30) * kick), (-LEFT, rad(15) * kick)],
            "RightShoulder": [(FRONT, -rad(30) * kick), (-LEFT, -rad(15) * kick)],
            "Chest": [(LEFT, -rad(10) * kick)]}


def walk_kick(frames: int = 96) -> Motion:
    """A walk at 1.1 m/s straight ahead, coming to a stop at 1.9 s, then a front kick with the
    right leg at 2.5 s."""
    t, _ = _ease(frames)
    walk = _gait(frames, period=1.05, speed=1.1, hip=26, knee=45, arm=18, elbow=15, bounce=0.012, lean=2,
                 turn=0, turn_start=0.0, turn_time=1.0, stop=1.9)
    bones = dict(walk.bone_turns)
    for name, turns in _front_kick(t, 2.5, 0.9).items():
        bones[name] = bones.get(name, []) + turns
    offset = walk.root_offset.copy()
    offset[:, 2] -= 0.03 * _bump(t, 2.5, 0.9)[1]  # the support leg bends
    return Motion(frames, offset, walk.root_turns, bones)


#: When the arms of :func:`arms_raise_cross` start going up and how long they take (slow enough
#: for Blender's cloth to keep the sleeves on the arms), when they start coming down to cross and
#: how long that takes (s).
RAISE, RAISE_TIME, CROSS, CROSS_TIME = 0.35, 1.3, 2.1, 0.9


def arms_raise_cross(frames: int = 96) -> Motion:
    """From an A-pose, the arms raised sideways above the head (110 degrees more: 155 degrees
    from hanging down, 150 against the torso's side), held there, then brought down in front
    and crossed over the chest, the left forearm over the right; the chest turns a little."""
    t, grown = _ease(frames)
    rad = np.radians
    down = smoothstep((t - CROSS) / CROSS_TIME)
    up = smoothstep((t - RAISE) / RAISE_TIME) * (1 - down)
    bones: dict[str, list[Turn]] = {}
    for side, prefix, lift in ((1.0, "Left", 90.0), (-1.0, "Right", 70.0)):
        # composed last to first: raised sideways, swung forward (the left 20 degrees higher), in
        # towards the middle; the forearms fold across, 14 cm apart where they cross
        bones[f"{prefix}Shoulder"] = [(UP, -side * rad(30) * down), (-LEFT, rad(lift) * down),
                                      (FRONT, side * rad(110) * up)]
        bones[f"{prefix}Elbow"] = [(FRONT, -side * rad(80) * down)]
    bones["Chest"] = [(UP, rad(8) * np.sin(2 * np.pi * t / 4.0) * grown), (LEFT, -rad(6) * up)]
    root = [(UP, rad(5) * np.sin(2 * np.pi * t / 3.0) * grown)]
    return Motion(frames, np.zeros((frames, 3)), root, bones)


MOTIONS: dict[str, Callable[[int], Motion]] = {"walk_half_turn": walk_half_turn, "run_turn": run_turn,
                                               "kicks": kicks, "walk_kick": walk_kick,
                                               "arms_raise_cross": arms_raise_cross}


def _composed(turns: list[Turn], frame: int) -> Quaternion:
    q = Quaternion()
    for axis, angles in turns:
        q = q @ Quaternion(Vector(axis), float(angles[frame]))
    return q


def local_tracks(rig: bpy.types.Object, motion: Motion, leg_factor: float
                 ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The root bone's local locations (F, 3) and every moved bone's local rotations (F, 4) of
    ``motion`` on ``rig`` (its root offset times ``leg_factor``)."""
    root = rig.data.bones["Hips"]
    to_root = np.array(root.matrix_local.to_3x3().inverted())
    locations = leg_factor * motion.root_offset @ to_root.T
    turns = {"Hips": motion.root_turns, **motion.bone_turns}
    rotations = {}
    for name, bone_turns in turns.items():
        rest = rig.data.bones[name].matrix_local.to_3x3()
        rest_inverse = rest.inverted()
        local = [(rest_inverse @ _composed(bone_turns, f).to_matrix() @ rest).to_quaternion()
                 for f in range(motion.frames)]
        rotations[name] = np.array([np.array(q) for q in local])
    return locations, rotations


def key_tracks(rig: bpy.types.Object, locations: np.ndarray, rotations: dict[str, np.ndarray]) -> None:
    """Key the root bone's ``locations`` (F, 3) and the bones' local ``rotations`` (F, 4) at
    frames 1..F, every other bone at rest (each quaternion on the side of the previous one, so
    that the keys interpolate the short way)."""
    rig.animation_data_clear()
    for bone in rig.pose.bones:
        bone.rotation_mode = "QUATERNION"
        bone.location, bone.rotation_quaternion = (0, 0, 0), (1, 0, 0, 0)
    root = rig.pose.bones["Hips"]
    for frame, location in enumerate(locations, start=1):
        root.location = location.tolist()
        root.keyframe_insert("location", frame=frame)
    for name, track in rotations.items():
        bone = rig.pose.bones[name]
        signs = np.sign(np.einsum("fi,fi->f", track[1:], track[:-1]))
        track = track * np.concatenate([[1.0], np.cumprod(np.where(signs == 0, 1.0, signs))])[:, None]
        for frame, q in enumerate(track, start=1):
            bone.rotation_quaternion = q.tolist()
            bone.keyframe_insert("rotation_quaternion", frame=frame)

