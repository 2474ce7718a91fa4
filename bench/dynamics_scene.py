"""The dynamics benches' scene, in numpy: a body of revolution (waist, hips, legs in one) that
sways sideways, stops and turns, and a flared skirt of quads pinned at its waist ring.

The same arrays go to Blender (bench/solver_vs_blender.py builds and bakes them) and to our
solver (bench/dynamics_cost.py, and the comparison), so both see one scene.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cloth_retarget.core.topology import Topology

FPS = 24
FRAMES = 96
#: The body's radius (m) at heights (m): waist, hips, thighs, knees, ankles.
PROFILE_Z = np.array([0.05, 0.45, 0.75, 0.88, 1.02, 1.15])
PROFILE_R = np.array([0.11, 0.14, 0.17, 0.19, 0.15, 0.15])
WAIST_Z, HEM_Z = 1.0, 0.45
WAIST_R, HEM_R = 0.163, 0.34
#: The skirt's clearance to the body (m): Blender's cloth distance 4 mm + the body's outer 1 mm.
CLEARANCE = 0.005


@dataclass(frozen=True)
class Scene:
    body_rest: np.ndarray  #: (M, 3) the body at frame 1
    body_triangles: np.ndarray  #: (T, 3) outward
    skirt_rest: np.ndarray  #: (N, 3) the skirt at frame 1
    skirt_quads: np.ndarray  #: (F, 4)
    pinned: np.ndarray  #: (N,) bool: the waist ring
    hem: np.ndarray  #: (H,) the hem ring's vertices
    matrices: np.ndarray  #: (FRAMES, 4, 4) the body's (and the skirt's pins') world matrix, frame 1 first

    @property
    def topology(self) -> Topology:
        return quad_topology(len(self.skirt_rest), self.skirt_quads)

    def body_at(self, frame: int) -> np.ndarray:
        """The body's positions (M, 3) at ``frame`` (1-based)."""
        return moved(self.body_rest, self.matrices[frame - 1])

    def pins_at(self, frame: int) -> np.ndarray:
        """The skirt's rest shape (N, 3) carried by the body to ``frame``: where its pins are."""
        return moved(self.skirt_rest, self.matrices[frame - 1])


def quad_topology(count: int, quads: np.ndarray) -> Topology:
    """The topology of ``count`` vertices in ``quads`` (F, 4)."""
    edges = np.concatenate([quads[:, [0, 1]], quads[:, [1, 2]], quads[:, [2, 3]], quads[:, [3, 0]]])
    sizes, starts = np.full(len(quads), 4), 4 * np.arange(len(quads))
    return Topology.from_polygons(count, sizes, starts, quads.ravel(), edges)


def moved(points: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    return points @ matrix[:3, :3].T + matrix[:3, 3]


def smoothstep(t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def body_matrices(frames: int = FRAMES) -> np.ndarray:
    """Still to frame 12, sways 0.3 m along x to frame 30 and stops, turns 90 degrees about z from
    frame 48 to 66, and stands; (frames, 4, 4), frame 1 first."""
    frame = np.arange(1, frames + 1, dtype=float)
    x = 0.3 * smoothstep((frame - 12.0) / 18.0)
    angle = 0.5 * np.pi * smoothstep((frame - 48.0) / 18.0)
    out = np.tile(np.eye(4), (frames, 1, 1))
    c, s = np.cos(angle), np.sin(angle)
    out[:, 0, 0], out[:, 0, 1], out[:, 1, 0], out[:, 1, 1] = c, -s, s, c
    out[:, 0, 3] = x
    return out


def revolution(z: np.ndarray, radius: np.ndarray, segments: int) -> np.ndarray:
    """Rings (R, segments, 3) of the given heights and radii, counter-clockwise from +x."""
    phi = 2.0 * np.pi * np.arange(segments) / segments
    ring = np.stack([np.cos(phi), np.sin(phi), np.zeros(segments)], axis=1)
    out = radius[:, None, None] * ring[None]
    out[..., 2] = z[:, None]
    return out


def grid_quads(rows: int, cols: int) -> np.ndarray:
    """Quads (F, 4) of an (rows, cols) grid periodic along cols, facing out for rings going up
    row by row... or down: the winding follows the rows' order."""
    r, m = np.meshgrid(np.arange(rows - 1), np.arange(cols), indexing="ij")
    r, m = r.ravel(), m.ravel()
    m1 = (m + 1) % cols
    return np.stack([r * cols + m, r * cols + m1, (r + 1) * cols + m1, (r + 1) * cols + m], axis=1)


def body(rings: int = 60, segments: int = 48) -> tuple[np.ndarray, np.ndarray]:
    """A closed body of revolution: positions (M, 3), outward triangles (T, 3)."""
    z = np.linspace(PROFILE_Z[0], PROFILE_Z[-1], rings)
    radius = np.interp(z, PROFILE_Z, PROFILE_R)
    grid = revolution(z, radius, segments).reshape(-1, 3)
    bottom, top = len(grid), len(grid) + 1
    positions = np.vstack([grid, [[0.0, 0.0, PROFILE_Z[0] - 0.03], [0.0, 0.0, PROFILE_Z[-1] + 0.03]]])
    quads = grid_quads(rings, segments)  # rows going up, counter-clockwise: facing out
    triangles = [quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]]
    s = np.arange(segments)
    s1 = (s + 1) % segments
    last = (rings - 1) * segments
    triangles.append(np.stack([np.full(segments, bottom), s1, s], axis=1))
    triangles.append(np.stack([np.full(segments, top), last + s, last + s1], axis=1))
    return positions, np.concatenate(triangles).astype(np.int64)


def skirt(rings: int = 32, segments: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """A flared open cone from the waist down to the hem: positions (N, 3) waist ring first,
    quads (F, 4) facing out."""
    t = np.linspace(0.0, 1.0, rings)
    z = WAIST_Z + t * (HEM_Z - WAIST_Z)
    radius = WAIST_R + t * (HEM_R - WAIST_R)
    positions = revolution(z, radius, segments).reshape(-1, 3)
    quads = grid_quads(rings, segments)[:, ::-1]  # rows going down: reversed to face out
    return positions, quads.astype(np.int64)


def scene(rings: int = 32, segments: int = 64, frames: int = FRAMES) -> Scene:
    body_rest, body_triangles = body()
    skirt_rest, quads = skirt(rings, segments)
    pinned = np.zeros(len(skirt_rest), dtype=bool)
    pinned[:segments] = True
    hem = np.arange((rings - 1) * segments, rings * segments)
    return Scene(body_rest, body_triangles, skirt_rest, quads, pinned, hem, body_matrices(frames))
