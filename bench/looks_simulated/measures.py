"""The measures of how simulated a cloth animation looks, in numpy (bpy-free; our own code,
independent of the product's core/quality.py). Positions are (F, N, 3) arrays in metres over
the same frames; "the reference" is the re-simulation of the garment on the target.
"""

from __future__ import annotations

import numpy as np

#: The hem's lag against the reference is searched within this many frames either way.
MAX_LAG = 6


def distance(positions: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Each frame's mean vertex distance (F,) to ``reference``."""
    return np.linalg.norm(positions - reference, axis=2).mean(axis=1)


def edge_strain(positions: np.ndarray, edges: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """Each edge's strain per frame (F, E): its length over its length in ``rest`` (N, 3), less 1."""
    rest_length = np.linalg.norm(rest[edges[:, 1]] - rest[edges[:, 0]], axis=1)
    length = np.linalg.norm(positions[:, edges[:, 1]] - positions[:, edges[:, 0]], axis=2)
    return length / rest_length - 1.0


def stretch(strain: np.ndarray) -> dict[str, float | np.ndarray]:
    """The mean of |strain| over edges and frames, its 99th percentile, and per frame (F,)."""
    magnitude = np.abs(strain)
    return {"mean": float(magnitude.mean()), "p99": float(np.percentile(magnitude, 99)),
            "per_frame": magnitude.mean(axis=1)}


def jitter(positions: np.ndarray) -> float:
    """The mean over vertices and inner frames of |x(t+1) - 2 x(t) + x(t-1)| (m)."""
    return float(np.linalg.norm(positions[2:] - 2 * positions[1:-1] + positions[:-2], axis=2).mean())


def facing_frames(roots: np.ndarray, rest_frame: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """From a root bone's world matrices (F, 4, 4): its head (F, 3) and the character's left
    (F, 3, horizontal, unit) per frame: the rest frame's left (+X, the character facing -Y at
    rest) turned as the root turned since, laid flat."""
    turn = roots[:, :3, :3] @ np.linalg.inv(roots[rest_frame, :3, :3])
    left = turn @ np.array([1.0, 0.0, 0.0])
    left[:, 2] = 0.0
    return roots[:, :3, 3], left / np.linalg.norm(left, axis=1, keepdims=True)


def sideways(points: np.ndarray, heads: np.ndarray, lefts: np.ndarray) -> np.ndarray:
    """How far (F,) each frame's point (F, 3) is to the character's left of its root."""
    return np.einsum("fi,fi->f", points - heads, lefts)


def best_lag(signal: np.ndarray, reference: np.ndarray, max_lag: int = MAX_LAG) -> int:
    """The shift (frames) by which ``signal`` best matches ``reference`` (their normalised
    cross-correlation over the overlap, means removed): positive when it lags behind."""
    signal, reference = signal - signal.mean(), reference - reference.mean()
    scores = []
    for lag in range(-max_lag, max_lag + 1):
        a = signal[lag:] if lag >= 0 else signal[:lag]
        b = reference[: len(reference) - lag] if lag >= 0 else reference[-lag:]
        scores.append(float(a @ b / max(np.linalg.norm(a) * np.linalg.norm(b), 1e-30)))
    return int(np.argmax(scores)) - max_lag


def amplitude_ratio(signal: np.ndarray, reference: np.ndarray) -> float:
    return float(signal.std() / max(reference.std(), 1e-30))


def boundary_loops(faces: np.ndarray) -> list[np.ndarray]:
    """The vertex loops (each in order) of the edges that only one polygon of ``faces`` (F, k)
    has: a garment's openings."""
    corners = faces.shape[1]
    pairs = np.concatenate([faces[:, [i, (i + 1) % corners]] for i in range(corners)])
    keys, counts = np.unique(np.sort(pairs, axis=1), axis=0, return_counts=True)
    following: dict[int, list[int]] = {}
    for a, b in keys[counts == 1].tolist():
        following.setdefault(a, []).append(b)
        following.setdefault(b, []).append(a)
    loops, seen = [], set()
    for start in following:
        if start in seen:
            continue
        loop, previous, current = [start], None, start
        seen.add(start)
        while True:
            step = next((v for v in following[current] if v != previous and v not in seen), None)
            if step is None:
                break
            loop.append(step)
            seen.add(step)
            previous, current = current, step
        loops.append(np.array(loop))
    return loops


def lowest_loop(faces: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """The boundary loop lowest at rest (its mean height): a garment's hem."""
    return min(boundary_loops(faces), key=lambda loop: rest[loop, 2].mean())


def hem_sideways(positions: np.ndarray, hem: np.ndarray, roots: np.ndarray, rest_frame: int = 0
                 ) -> np.ndarray:
    """The hem centroid's sideways motion (F,) relative to the body wearing it, in the body's
    facing frame (its root bone's matrices (F, 4, 4))."""
    heads, lefts = facing_frames(roots, rest_frame)
    return sideways(positions[:, hem].mean(axis=1), heads, lefts)


def hem_timing(ours: np.ndarray, reference: np.ndarray) -> dict[str, float]:
    """The lag (frames) of a hem's sideways motion (F,) behind the reference's, and its
    amplitude (std) over the reference's."""
    return {"lag": best_lag(ours, reference), "amplitude": amplitude_ratio(ours, reference)}


def rest_offset(positions: np.ndarray, dressed: np.ndarray, rest_frame: int = 0) -> float:
    """The largest distance (m) at the rest frame from the cloth as dressed (N, 3)."""
    return float(np.linalg.norm(positions[rest_frame] - dressed, axis=1).max())
