"""Skeletons as numpy (bpy-free): the joints of our characters, their proportions, and the
radii of the body's skin around each joint.

Every skeleton uses the joint names of the motion-capture clip (mocap.py; MocapBank's
18-joint hierarchy), so that one body builder, one radius table and one proportion scaling
serve the procedural rigs and the mocap rig alike. A bone goes from its joint (head) to its
first child's joint or its end site (tail); Blender's BVH importer makes the same bones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Skeleton:
    """Bones in parent-before-child order: ``heads`` and ``tails`` (B, 3) in metres, Blender's
    axes (Z up, the character facing -Y, its left at +X); ``parents`` -1 for the root."""

    names: tuple[str, ...]
    parents: tuple[int, ...]
    heads: np.ndarray
    tails: np.ndarray

    def index(self, name: str) -> int:
        return self.names.index(name)

    def head(self, name: str) -> np.ndarray:
        return self.heads[self.index(name)]


@dataclass(frozen=True)
class Proportions:
    """A character relative to the source woman: ``scale`` multiplies everything, the other
    factors one group of segments (:data:`SEGMENT_GROUP`) or of radii (:data:`RADIUS_GROUP`)."""

    scale: float = 1.0
    leg: float = 1.0
    torso: float = 1.0
    arm: float = 1.0
    neck: float = 1.0
    head: float = 1.0
    hip_width: float = 1.0
    shoulder_width: float = 1.0
    girth: float = 1.0  #: the torso's radii
    hips: float = 1.0  #: the pelvis' and thighs' radii
    limbs: float = 1.0  #: the arms' and lower legs' radii


#: The group whose factor scales the segment from a bone's parent joint to its joint; a bone's
#: own length (head to tail) takes its first child's group, a leaf's the group given here.
SEGMENT_GROUP = {
    "Chest": "torso", "Chest2": "torso", "LeftCollar": "torso", "RightCollar": "torso", "Neck": "torso",
    "LeftShoulder": "shoulder_width", "RightShoulder": "shoulder_width",
    "LeftElbow": "arm", "RightElbow": "arm", "LeftWrist": "arm", "RightWrist": "arm",
    "Head": "neck", "LeftHip": "hip_width", "RightHip": "hip_width",
    "LeftKnee": "leg", "RightKnee": "leg", "LeftAnkle": "leg", "RightAnkle": "leg",
}
LEAF_GROUP = {"Head": "head", "LeftWrist": "arm", "RightWrist": "arm", "LeftAnkle": "leg",
              "RightAnkle": "leg"}

#: The skin's radii (lateral, front-to-back; m) of the source woman around each joint and bone
#: end ("<bone>.end"), and which factor of :class:`Proportions` widens them.
RADII = {
    "Hips": (0.120, 0.100), "Chest": (0.125, 0.092), "Chest2": (0.140, 0.098),
    "LeftCollar": (0.070, 0.062), "RightCollar": (0.070, 0.062), "Neck": (0.055, 0.055),
    "Head": (0.060, 0.060), "Head.end": (0.078, 0.088),
    "LeftShoulder": (0.052, 0.052), "RightShoulder": (0.052, 0.052),
    "LeftElbow": (0.038, 0.038), "RightElbow": (0.038, 0.038),
    "LeftWrist": (0.026, 0.022), "RightWrist": (0.026, 0.022),
    "LeftWrist.end": (0.028, 0.014), "RightWrist.end": (0.028, 0.014),
    "LeftHip": (0.092, 0.092), "RightHip": (0.092, 0.092),
    "LeftKnee": (0.055, 0.055), "RightKnee": (0.055, 0.055),
    "LeftAnkle": (0.036, 0.036), "RightAnkle": (0.036, 0.036),
    "LeftAnkle.end": (0.032, 0.022), "RightAnkle.end": (0.032, 0.022),
}
RADIUS_GROUP = {
    "Hips": "hips", "Chest": "girth", "Chest2": "girth", "LeftCollar": "girth", "RightCollar": "girth",
    "Neck": "neck", "Head": "head", "Head.end": "head", "LeftHip": "hips", "RightHip": "hips",
}


def _bones(joints: dict[str, tuple[str | None, tuple[float, float, float]]],
           ends: dict[str, tuple[float, float, float]]) -> Skeleton:
    """A skeleton from joints (name -> parent, offset from the parent's joint) and leaf bones'
    end sites (name -> offset from its joint), in the order given."""
    names = tuple(joints)
    parents = tuple(-1 if parent is None else names.index(parent) for parent, _ in joints.values())
    heads = np.zeros((len(names), 3))
    for i, (_, offset) in enumerate(joints.values()):
        heads[i] = (heads[parents[i]] if parents[i] >= 0 else 0.0) + np.array(offset)
    tails = np.array([heads[i] + np.array(ends[name]) if name in ends
                      else heads[parents.index(i)] for i, name in enumerate(names)])
    return Skeleton(names, parents, heads, tails)


def _out(vector: tuple[float, float, float], degrees: float) -> tuple[float, float, float]:
    """A left limb's offset turned ``degrees`` out from the body (about the front-to-back axis)."""
    angle = np.radians(degrees)
    x, y, z = vector
    return (x * np.cos(angle) - z * np.sin(angle), y, x * np.sin(angle) + z * np.cos(angle))


def procedural_skeleton(arms: float = 22.0, legs: float = 0.0) -> Skeleton:
    """The source woman of the procedural rigs (1.66 m): MocapBank's joints, the arms ``arms``
    degrees out from the body (22: a skirt's flare clears the hands at rest; 45, an A-pose,
    leaves room for sleeves under the arms) and each leg ``legs`` degrees out (room for a
    trouser leg's inside)."""
    down = np.array((np.sin(np.radians(arms)), 0.0, -np.cos(np.radians(arms))))

    def leg(vector: tuple[float, float, float], side: float) -> tuple[float, float, float]:
        x, y, z = _out(vector, legs)
        return (side * x, y, z)

    joints = {
        "Hips": (None, (0.0, 0.0, 0.94)),
        "Chest": ("Hips", (0.0, 0.0, 0.11)), "Chest2": ("Chest", (0.0, 0.0, 0.16)),
        "LeftCollar": ("Chest2", (0.0, 0.0, 0.17)), "LeftShoulder": ("LeftCollar", (0.165, 0.0, -0.025)),
        "LeftElbow": ("LeftShoulder", tuple(0.28 * down)), "LeftWrist": ("LeftElbow", tuple(0.24 * down)),
        "RightCollar": ("Chest2", (0.0, 0.0, 0.17)), "RightShoulder": ("RightCollar", (-0.165, 0.0, -0.025)),
        "RightElbow": ("RightShoulder", tuple(0.28 * down * (-1, 1, 1))),
        "RightWrist": ("RightElbow", tuple(0.24 * down * (-1, 1, 1))),
        "Neck": ("Chest2", (0.0, 0.0, 0.17)), "Head": ("Neck", (0.0, -0.01, 0.10)),
        "LeftHip": ("Hips", (0.088, 0.0, -0.02)), "LeftKnee": ("LeftHip", leg((0.0, 0.0, -0.44), 1)),
        "LeftAnkle": ("LeftKnee", leg((0.0, 0.01, -0.40), 1)),
        "RightHip": ("Hips", (-0.088, 0.0, -0.02)), "RightKnee": ("RightHip", leg((0.0, 0.0, -0.44), -1)),
        "RightAnkle": ("RightKnee", leg((0.0, 0.01, -0.40), -1)),
    }
    ends = {"Head": (0.0, -0.01, 0.17), "LeftWrist": tuple(0.15 * down),
            "RightWrist": tuple(0.15 * down * (-1, 1, 1)), "LeftAnkle": leg((0.0, -0.15, -0.06), 1),
            "RightAnkle": leg((0.0, -0.15, -0.06), -1)}
    return _bones(joints, ends)


def scaled(skeleton: Skeleton, proportions: Proportions) -> Skeleton:
    """``skeleton`` with each segment scaled by its group's factor (:data:`SEGMENT_GROUP`) and
    ``proportions.scale``, its directions kept (so a pose's rotations mean the same on it); the
    root stays where it is."""
    factor = {group: proportions.scale * getattr(proportions, group) for group in set(SEGMENT_GROUP.values())}
    factor |= {group: proportions.scale * getattr(proportions, group) for group in set(LEAF_GROUP.values())}
    heads, tails = skeleton.heads.copy(), skeleton.tails.copy()
    for i, name in enumerate(skeleton.names):
        parent = skeleton.parents[i]
        if parent >= 0:
            offset = skeleton.heads[i] - skeleton.heads[parent]
            heads[i] = heads[parent] + factor[SEGMENT_GROUP[name]] * offset
    for i, name in enumerate(skeleton.names):
        children = [j for j, p in enumerate(skeleton.parents) if p == i]
        group = SEGMENT_GROUP[skeleton.names[children[0]]] if children else LEAF_GROUP[name]
        tails[i] = heads[i] + factor[group] * (skeleton.tails[i] - skeleton.heads[i])
    return Skeleton(skeleton.names, skeleton.parents, heads, tails)


def radii(proportions: Proportions) -> dict[str, np.ndarray]:
    """The skin's radii (2,) of a character of ``proportions`` at each joint and bone end."""
    return {key: proportions.scale * getattr(proportions, RADIUS_GROUP.get(key, "limbs")) * np.array(value)
            for key, value in RADII.items()}


def leg_factor(proportions: Proportions) -> float:
    """How much longer a character's legs are than the source's: its root translation's scale."""
    return proportions.scale * proportions.leg
