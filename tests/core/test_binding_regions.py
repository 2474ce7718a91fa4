"""Step 1 near an armpit: a sleeve's vertices bound to the arm only, a top's torso vertices to the
torso only, on a body of two capsules (torso and arm) whose triangles are labelled by construction.

Where the arm hangs close to the torso, a sleeve vertex between them can be nearer to some torso
triangles than to its arm's sixth nearest (the arm's triangles a few centimetres across, as on a
low-poly character): bound to both, the sleeve is dragged by the torso when the arm is raised
150 degrees away from it. Every vertex of these sleeves is nearer its arm than the torso."""

import numpy as np
import pytest

from cloth_retarget.core.binding import bind
from cloth_retarget.core.options import BindOptions

#: The torso's axis (bottom and top of its capsule's cylinder, m) and radius; the shoulder joint.
TORSO = (np.array([0.0, 0.0, 0.95]), np.array([0.0, 0.0, 1.38]), 0.13)
SHOULDER = np.array([0.19, 0.0, 1.36])
ARM_LENGTH, ARM_RADIUS = 0.55, 0.045
#: How far the cloth stands off the skin (m), as the bench's garments do.
CLEARANCE = 0.012


def frame_of(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors perpendicular to ``axis`` and to each other."""
    helper = np.array([0.0, 1.0, 0.0]) if abs(axis[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    return u, np.cross(axis, u)


def capsule(start: np.ndarray, end: np.ndarray, radius: float, rings: int = 24, segments: int = 32,
            cap_rings: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """A closed capsule round the segment ``start``-``end``: positions (M, 3), outward triangles."""
    axis = (end - start) / np.linalg.norm(end - start)
    u, v = frame_of(axis)
    # rings along the axis: the start cap's, the cylinder's, the end cap's (poles apart)
    cap = np.linspace(0.0, np.pi / 2, cap_rings + 1)[1:]
    length = np.linalg.norm(end - start)
    along = np.concatenate([-radius * np.cos(cap), np.linspace(0, 1, rings)[1:-1] * length,
                            length + radius * np.sin(cap[::-1][1:])])
    across = np.concatenate([radius * np.sin(cap), np.full(rings - 2, radius),
                             radius * np.cos(cap[::-1][1:])])
    phi = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    ring = np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v  # (S, 3)
    body = start + along[:, None, None] * axis + across[:, None, None] * ring[None]
    positions = np.vstack([start - radius * axis, body.reshape(-1, 3), end + radius * axis])
    count = len(along)
    s = np.arange(segments)
    s1 = (s + 1) % segments
    tris = [np.stack([np.zeros(segments, int), 1 + s1, 1 + s], axis=1)]
    for r in range(count - 1):
        a, b = 1 + r * segments + s, 1 + r * segments + s1
        tris += [np.stack([a, b, b + segments], axis=1), np.stack([a, b + segments, a + segments], axis=1)]
    last, south = 1 + (count - 1) * segments, len(positions) - 1
    tris.append(np.stack([np.full(segments, south), last + s, last + s1], axis=1))
    return positions, np.concatenate(tris)


def arm_direction(degrees: float) -> np.ndarray:
    """The left arm's direction, ``degrees`` out from hanging straight down (in the XZ plane)."""
    angle = np.radians(degrees)
    return np.array([np.sin(angle), 0.0, -np.cos(angle)])


def tube(start: np.ndarray, axis: np.ndarray, lengths: np.ndarray, radius: float, segments: int = 24
         ) -> np.ndarray:
    """Rings of vertices round the line from ``start`` along unit ``axis``, at ``lengths``."""
    u, v = frame_of(axis)
    phi = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    ring = np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v
    return (start + lengths[:, None, None] * axis + radius * ring[None]).reshape(-1, 3)


def body_with_arm(degrees: float, rings: int = 28, segments: int = 24
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The torso and the left arm (its capsule of ``rings`` by ``segments``) as one body:
    positions, triangles and whether each triangle is the arm's."""
    bottom, top, radius = TORSO
    torso, torso_triangles = capsule(bottom, top, radius)
    arm, arm_triangles = capsule(SHOULDER, SHOULDER + ARM_LENGTH * arm_direction(degrees), ARM_RADIUS,
                                 rings=rings, segments=segments)
    positions = np.vstack([torso, arm])
    triangles = np.vstack([torso_triangles, arm_triangles + len(torso)])
    on_arm = np.arange(len(triangles)) >= len(torso_triangles)
    return positions, triangles, on_arm


def sleeve_and_torso_cloth(degrees: float) -> tuple[np.ndarray, np.ndarray]:
    """A sleeve round the arm from beyond the armpit seam (8 cm down the arm) to the wrist, and
    a top's torso from the waist to below the armpit (a hand's width under the shoulder)."""
    sleeve = tube(SHOULDER, arm_direction(degrees), np.linspace(0.08, 0.50, 22), ARM_RADIUS + CLEARANCE)
    bottom, _, radius = TORSO
    torso = tube(bottom, np.array([0.0, 0.0, 1.0]), np.linspace(0.05, 0.27, 12), radius + CLEARANCE, 48)
    return sleeve, torso


#: The arm hanging by the side (its sleeve 1.5 cm from the torso under the armpit), in an A-pose,
#: and raised above the head.
POSES = {"lowered": 8.0, "A-pose": 45.0, "raised": 150.0}
#: The arm's capsule: rings along it by segments round it (triangles 1.2 and 2.4 cm across).
ARMS = {"fine": (28, 24), "coarse": (14, 12)}


def nearer_the_arm(sleeve: np.ndarray, degrees: float) -> np.ndarray:
    """Whether each sleeve vertex is nearer the arm's surface than the torso's (the cylinders')."""
    axis = arm_direction(degrees)
    offset = sleeve - SHOULDER
    along = offset @ axis
    to_arm = np.linalg.norm(offset - along[:, None] * axis, axis=1) - ARM_RADIUS
    return to_arm < np.linalg.norm(sleeve[:, :2], axis=1) - TORSO[2]


@pytest.mark.parametrize("arm", ARMS)
@pytest.mark.parametrize("pose", POSES)
def test_a_sleeve_is_bound_to_the_arm_and_the_torso_cloth_to_the_torso(pose, arm):
    # taking the k nearest triangles whatever they belong to, the coarse arm lowered gave 5 of the
    # sleeve's 528 vertices a torso triangle
    degrees = POSES[pose]
    positions, triangles, on_arm = body_with_arm(degrees, *ARMS[arm])
    sleeve, torso = sleeve_and_torso_cloth(degrees)
    assert nearer_the_arm(sleeve, degrees).all()
    options = BindOptions()  # the product's defaults: 6 control faces within 0.1 m
    across = {}
    for part, cloth, wrong in (("sleeve", sleeve, ~on_arm), ("torso", torso, on_arm)):
        binding = bind(cloth, positions, triangles, options)
        used = binding.weights > 0  # padding slots repeat the nearest face with weight 0
        across[part] = int((wrong[binding.faces] & used).any(axis=1).sum())
    assert across == {"sleeve": 0, "torso": 0}, f"vertices bound across the armpit, arm {degrees} degrees out"
