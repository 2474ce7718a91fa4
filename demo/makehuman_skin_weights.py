"""The MakeHuman skin weights: how much each bone of the rig (:mod:`demo.makehuman_skeleton`)
moves each vertex of a body or helper mesh.

They are ``weights.default.json`` as shipped by anny 0.6.2 (CC0; the file says "symmetrized
and island-free, baked from weights.legacy.json" by NAVER), not MPFB's original
``weights.makehuman.json``.  Both cover every base-mesh vertex, helpers included, and sum to 1
per vertex.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from demo.makehuman_assets import cached_json, resolve_asset_dir


def load_skin_weights(asset_dir: Path | None = None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``weights.default.json`` as bone -> (base vertex ids (k,) int64, weights (k,) float64)."""
    raw = cached_json(str(resolve_asset_dir(asset_dir) / "rigs" / "standard"
                          / "weights.default.json"))["weights"]
    out = {}
    for bone, pairs in raw.items():
        a = np.asarray(pairs, dtype=np.float64).reshape(-1, 2)
        out[bone] = (a[:, 0].astype(np.int64), a[:, 1])
    return out


def weights_for(
    weights: Mapping[str, tuple[np.ndarray, np.ndarray]], base_indices: np.ndarray, n_base: int
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``weights`` (bone -> base vertex ids, weights) on the mesh cut out at ``base_indices`` (of
    ``n_base`` base vertices): bone -> (local vertex ids, weights), the zero weights left out."""
    remap = np.full(n_base, -1, dtype=np.int64)
    remap[base_indices] = np.arange(len(base_indices))
    out = {}
    for bone, (idx, w) in weights.items():
        local = remap[idx]
        keep = (local >= 0) & (w > 0)
        out[bone] = (local[keep], w[keep])
    return out
