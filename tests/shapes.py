"""Small closed and open meshes built with numpy, for the core tests."""

from __future__ import annotations

import numpy as np


def uv_sphere(radius: float = 1.0, rings: int = 12, segments: int = 24,
              center=(0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """A closed UV sphere: positions (M, 3), outward-facing triangles (T, 3)."""
    theta = np.linspace(0, np.pi, rings + 1)[1:-1]
    phi = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    ring = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=-1).reshape(-1, 3)
    positions = np.vstack([[0, 0, 1], ring, [0, 0, -1]]) * radius + np.asarray(center)
    north, south = 0, len(positions) - 1
    tris = []
    for s in range(segments):
        s1 = (s + 1) % segments
        tris.append((north, 1 + s, 1 + s1))
        for r in range(rings - 3):
            a, b = 1 + r * segments + s, 1 + r * segments + s1
            c, d = a + segments, b + segments
            tris += [(a, c, d), (a, d, b)]
        last = 1 + (rings - 3) * segments
        tris.append((south, last + s1, last + s))
    return positions, np.array(tris, dtype=np.int64)


def cylinder_sleeve(radius: float, height: float, rings: int, segments: int,
                    z0: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """An open tube (a skirt, a sleeve) along z: positions (N, 3), triangles facing out."""
    phi = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    z = np.linspace(z0, z0 + height, rings)
    zz, pp = np.meshgrid(z, phi, indexing="ij")
    positions = np.stack([radius * np.cos(pp), radius * np.sin(pp), zz], axis=-1).reshape(-1, 3)
    tris = []
    for r in range(rings - 1):
        for s in range(segments):
            a, b = r * segments + s, r * segments + (s + 1) % segments
            tris += [(a, b, b + segments), (a, b + segments, a + segments)]
    return positions, np.array(tris, dtype=np.int64)


def rotation(axis, angle: float) -> np.ndarray:
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k
