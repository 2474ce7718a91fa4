"""How close to the re-simulation can any transfer of the source's detail get? Lower bounds.

Our default puts ``BO_T(p, t) + d(p, t)`` (the scaled source detail on the body-oriented target
cloth) through the collision steps, and the collision steps barely move the distance to the
re-simulation (measured: under 0.01 cm on the demo's targets). So the family

    BO_T(p, t) + c(p) + s(p) (d(p, t) - mean_t d(p, t))

with any per-vertex offset ``c`` (N, 3) and scale ``s`` (N,) that stay the same over the frames
contains our default's transfer (``c = s mean d``, ``s`` our scale) and every refinement of it
that rescales the source's detail per vertex. Fitting ``c`` and ``s`` to the re-simulation
itself (the re-simulation is what the measure compares with, so no method can know them) gives
a lower bound for that family: if even the fitted bound is not much nearer the re-simulation, no
rule for choosing ``c`` and ``s`` from the rest shapes or the source will be. The fit is least
squares, so the bound is exact for the root-mean-square distance and close for the mean distance
the report uses.
"""

from __future__ import annotations

import numpy as np


def transfer_bounds(body_oriented_target: np.ndarray, details: np.ndarray,
                    resim: np.ndarray) -> dict[str, float]:
    """Mean vertex distance to ``resim`` (F, N, 3) (scene units) of the transfer and of its bounds.

    ``body_oriented_target`` and ``details`` (F, N, 3) are our default's body-oriented target
    cloth and transferred detail vectors per frame.
    """

    def distance(cloth: np.ndarray) -> float:
        return float(np.linalg.norm(cloth - resim, axis=2).mean())

    wanted = resim - body_oriented_target  # the detail the re-simulation has: (F, N, 3)
    swing, wanted_swing = details - details.mean(axis=0), wanted - wanted.mean(axis=0)
    offset = wanted.mean(axis=0)  # the least-squares offset, whatever the scale
    scale = (np.einsum("fni,fni->n", swing, wanted_swing)
             / np.maximum(np.einsum("fni,fni->n", swing, swing), 1e-18))
    return {
        "transferred": distance(body_oriented_target + details),
        "fitted_offset": distance(body_oriented_target + offset + swing),
        "fitted_offset_and_scale": distance(body_oriented_target + offset + scale[None, :, None] * swing),
    }
