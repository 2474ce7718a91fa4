"""``python -m bench.blender_step``: where the guided dynamics pass's free swing departs from
Blender's: Blender's cloth step re-implemented in numpy (no collisions), to tell what its
model does from what its solver does.

Blender's step (SIM_mass_spring.cc, implicit_blender.cc) is one linearised implicit-Euler step
(Baraff and Witkin 1998) per quality step: the springs' forces and Jacobians at the step's start,
``(M - h dF/dV - h^2 dF/dX) dV = h (F + h dF/dX V)`` solved by conjugate gradients to 1 % of the
right-hand side (at most 100 iterations), pins filtered out; the angular bending springs as
forces only. Re-implemented here on the benches' skirt (bench/dynamics_scene.py) with the same
springs and settings, and run twice: as Blender does, and with Newton's iterations to
convergence (the same implicit Euler steps, solved). Both, and the product's XPBD, against
Blender's own bake of the same skirt without the body (its Collision modifier off), over the
first 60 frames (the sway and the swing after it).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench import dynamics_scene as ds  # noqa: E402
from bench import solver_vs_blender as versus  # noqa: E402
from cloth_retarget.core import dynamics  # noqa: E402
from cloth_retarget.core.dynamics_model import ClothModel  # noqa: E402

FRAMES = 60
CACHE = versus.CACHE / "blender_without_body.npy"


class BlenderStep:
    """Blender's cloth step on ``model``'s springs and ``quads``' angular bending springs."""

    def __init__(self, model: ClothModel, quads: np.ndarray, newton: int, tolerance: float):
        self.model, self.newton, self.tolerance = model, newton, tolerance
        self.springs = model.springs
        self.free = (~model.pinned)[:, None].astype(float)
        self.bends = bend_springs(quads)
        rest = model.rest
        self.bend_rest = bend_angles(rest, self.bends)[0]
        ends = self.bends[0], self.bends[1]
        lengths = np.linalg.norm(rest[ends[1]] - rest[ends[0]], axis=1)
        self.bend_k = 0.1 * model.material.bending_stiffness * lengths

    def forces(self, x: np.ndarray, v: np.ndarray):
        """Spring forces (N, 3) and each spring's Jacobians (S, 3, 3) by position and velocity."""
        m, (i, j) = self.model, self.springs.T
        d = x[j] - x[i]
        length = np.linalg.norm(d, axis=1)
        u = d / length[:, None]
        stretched = length >= m.rest_lengths
        k = np.where(stretched, m.stretch_stiffness, m.compress_stiffness)
        c = np.where(stretched, m.stretch_damping, m.compress_damping)
        f = (k * (length - m.rest_lengths) + c * np.einsum("ij,ij->i", u, v[j] - v[i]))[:, None] * u
        uu = u[:, :, None] * u[:, None, :]
        along = (m.rest_lengths / length)[:, None, None] * (np.eye(3) - uu) - np.eye(3)
        dfdx = np.where(stretched[:, None, None], k[:, None, None] * along, -k[:, None, None] * uu)
        n = len(x)
        force = np.stack([np.bincount(i, f[:, a], n) - np.bincount(j, f[:, a], n) for a in range(3)], axis=1)
        return force, dfdx, -c[:, None, None] * uu

    def product(self, p: np.ndarray, blocks: np.ndarray) -> np.ndarray:
        """The springs' part of a matrix (blocks ii, jj: +B, ij: -B) times ``p`` (N, 3)."""
        i, j = self.springs.T
        t = np.einsum("sab,sb->sa", blocks, p[j] - p[i])
        n = len(p)
        return np.stack([np.bincount(j, t[:, a], n) - np.bincount(i, t[:, a], n) for a in range(3)], axis=1)

    def solve(self, b: np.ndarray, system: np.ndarray, diagonal: np.ndarray) -> np.ndarray:
        """Blender's cg_filtered: ``(diagonal - springs' system) x = b``, pins filtered."""
        x, r = np.zeros_like(b), b * self.free
        c, delta = r.copy(), float(np.sum(r * r))
        target = self.tolerance**2 * delta
        for _ in range(100 if self.newton == 1 else 2000):
            if delta <= target:
                break
            q = (diagonal * c - self.product(c, system)) * self.free
            alpha = delta / float(np.sum(c * q))
            x, r = x + alpha * c, r - alpha * q
            delta, old = float(np.sum(r * r)), delta
            c = (r + (delta / old) * c) * self.free
        return x

    def frame(self, x: np.ndarray, v: np.ndarray, pins_before: np.ndarray, pins: np.ndarray):
        m = self.model
        quality = int(m.material.quality)
        h, air = 1.0 / quality, 0.01 * m.material.air_damping
        gravity = 0.001 * np.asarray(m.material.gravity)
        mass = m.masses[:, None]
        v = np.where(m.pinned[:, None], pins - pins_before, v)
        for step in range(1, quality + 1):
            bending = bend_forces(x, v, self.bends, self.bend_rest, self.bend_k, m.material.bending_damping)
            guess = v.copy()
            for newton in range(self.newton):
                at = x if newton == 0 else x + h * guess
                force, dfdx, dfdv = self.forces(at, guess)
                force += mass * gravity - air * guess + bending
                system = h * dfdv + h * h * dfdx
                if newton == 0:  # Blender's: b = h (F + h dF/dX V)
                    b = h * (force + h * self.product(v, dfdx))
                else:
                    b = h * force - mass * (guess - v)
                guess = guess + self.solve(b, system, mass + h * air)
            v = guess
            x = x + h * v
            x = np.where(m.pinned[:, None], pins_before + step / quality * (pins - pins_before), x)
        return x, v


def bend_springs(quads: np.ndarray):
    """Blender's angular bending springs of a quad mesh (cloth.cc): every edge two quads share,
    the two quads; every quad's two diagonals, its two halves. (i, j, pa (B, 4), la, pb, lb)."""
    owner: dict[tuple[int, int], list[int]] = {}
    for f, quad in enumerate(quads.tolist()):
        for c in range(4):
            owner.setdefault(tuple(sorted((quad[c], quad[(c + 1) % 4]))), []).append(f)
    springs = [(key, list(quads[fs[0]]), list(quads[fs[1]])) for key, fs in owner.items() if len(fs) == 2]
    for quad in quads.tolist():
        for j, k in ((0, 2), (1, 3)):
            springs.append((tuple(sorted((quad[j], quad[k]))), quad[j:k + 1], quad[:j + 1] + quad[k:]))

    def padded(corners: list[int]) -> list[int]:
        return corners + [corners[0]] * (4 - len(corners))

    i = np.array([s[0][0] for s in springs])
    j = np.array([s[0][1] for s in springs])
    return (i, j, np.array([padded(s[1]) for s in springs]), np.array([len(s[1]) for s in springs]),
            np.array([padded(s[2]) for s in springs]), np.array([len(s[2]) for s in springs]))


def _mean(x: np.ndarray, corners: np.ndarray, count: np.ndarray) -> np.ndarray:
    mask = (np.arange(4)[None, :] < count[:, None]).astype(float)
    return np.einsum("sk,ski->si", mask, x[corners]) / count[:, None]


def _normal(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    n = np.cross(a - b, b - c)  # normal_tri_v3
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def bend_angles(x: np.ndarray, bends):
    i, j, pa, la, pb, lb = bends
    da, db = _normal(x[j], x[i], _mean(x, pa, la)), _normal(x[i], x[j], _mean(x, pb, lb))
    e = x[i] - x[j]
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    return np.arctan2(np.einsum("ij,ij->i", np.cross(da, db), e), np.einsum("ij,ij->i", da, db)), da, db


def bend_forces(x: np.ndarray, v: np.ndarray, bends, rest: np.ndarray, k: np.ndarray, damping: float):
    """SIM_mass_spring_force_spring_angular for every bending spring (N, 3)."""
    i, j, pa, la, pb, lb = bends
    angle, da, db = bend_angles(x, bends)
    edge = 0.5 * (v[i] + v[j])
    va, vb = _mean(v, pa, la) - edge, _mean(v, pb, lb) - edge
    force = k * (angle - rest) - damping * (np.einsum("ij,ij->i", va, da) + np.einsum("ij,ij->i", vb, db))
    out = np.zeros_like(x)
    for c in range(4):
        np.add.at(out, pa[:, c], da * (force / la * (c < la))[:, None])
        np.add.at(out, pb[:, c], db * (force / lb * (c < lb))[:, None])
    np.add.at(out, i, -0.5 * force[:, None] * (da + db))
    np.add.at(out, j, -0.5 * force[:, None] * (da + db))
    return out


def blender_without_body(scene_: ds.Scene) -> np.ndarray:
    """Blender's bake of the skirt, no body to collide with (F, N, 3), kept in out/dynamics/."""
    if CACHE.exists():
        return np.load(CACHE)
    frames = versus.bake_blender(scene_, collide=False)["skirt"]
    CACHE.parent.mkdir(parents=True, exist_ok=True)
    np.save(CACHE, frames)
    return frames


def main() -> None:
    scene_ = ds.scene(frames=FRAMES)
    blender = blender_without_body(ds.scene())[:FRAMES]
    material = versus.blender_results(ds.scene(), rebake=False)["material"]
    model = ClothModel.build(scene_.skirt_rest, scene_.topology, material, scene_.pinned)
    pins = np.array([scene_.pins_at(f) for f in range(1, FRAMES + 1)])
    print(f"{'run (no body)':44} {'dist mm':>8} {'trails':>6} {'amp':>5} {'stretch':>8} {'jitter':>8}")
    for label, newton, tolerance in (("Blender's step re-implemented", 1, 0.01),
                                     ("the same implicit steps, solved", 3, 1e-4)):
        step = BlenderStep(model, scene_.skirt_quads, newton, tolerance)
        x, v, frames = scene_.skirt_rest.copy(), np.zeros_like(scene_.skirt_rest), [scene_.skirt_rest]
        for f in range(2, FRAMES + 1):
            x, v = step.frame(x, v, pins[f - 2], pins[f - 1])
            frames.append(x)
        print(f"{label:44} {versus.row(versus.measures(scene_, np.array(frames), blender))}")
    for substeps in (20, 80):
        state, frames = dynamics.start(model, pins[0]), [pins[0]]
        for f in range(2, FRAMES + 1):
            state = dynamics.step(model, state, pins[f - 1], [], 1 / ds.FPS, substeps=substeps)
            frames.append(state.positions)
        measured = versus.measures(scene_, np.array(frames), blender)
        print(f"{'XPBD ' + str(substeps) + ' steps':44} {versus.row(measured)}")


if __name__ == "__main__":
    main()
