"""What the method needs of its input meshes, checked before anything is written.

Errors (the run cannot go on): a coordinate that is not finite. Warnings (the run goes on, its
results stay finite, but inside/outside may be wrong where they apply): body triangles of zero
area, bodies that are not closed (edges used by one triangle only), and bodies whose faces wind
both ways (trimesh's check of the normals' consistency; one winding throughout, either way, is
fine: core/collision.py turns the normals out).
"""

from __future__ import annotations

import numpy as np

#: A triangle whose area is below this fraction of its body's squared mean edge length has none.
ZERO_AREA = 1e-12


def first_non_finite(positions: np.ndarray) -> int | None:
    """Index of the first vertex (N, 3) with a NaN or infinite coordinate, or None."""
    bad = ~np.isfinite(positions).all(axis=1)
    return int(np.argmax(bad)) if bad.any() else None


def zero_area_triangles(positions: np.ndarray, triangles: np.ndarray) -> int:
    """How many triangles (T, 3) of the mesh at ``positions`` (M, 3) have no area."""
    if not len(triangles):
        return 0
    v0 = positions[triangles[:, 0]]
    e1, e2 = positions[triangles[:, 1]] - v0, positions[triangles[:, 2]] - v0
    doubled_area = np.linalg.norm(np.cross(e1, e2), axis=1)
    scale = float(np.mean(np.linalg.norm(e1, axis=1))) ** 2  # the body's size of triangle
    return int(np.count_nonzero(doubled_area <= 2 * ZERO_AREA * scale))


def open_edges(triangles: np.ndarray) -> int:
    """Edges used by one triangle (T, 3) only: 0 for a closed surface (what inside/outside needs)."""
    edges = np.sort(triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, uses = np.unique(edges, axis=0, return_counts=True)
    return int(np.count_nonzero(uses == 1))


def winding_consistent(positions: np.ndarray, triangles: np.ndarray) -> bool:
    """Whether every two triangles (T, 3) that share an edge wind the same way round it (trimesh's
    check): where they do not, a vertex normal averages normals that point opposite ways."""
    import trimesh  # the bundled wheel; imported here so that the rest of the core needs numpy only

    return bool(trimesh.Trimesh(positions, triangles, process=False).is_winding_consistent)


def body_warnings(label: str, positions: np.ndarray, triangles: np.ndarray) -> list[str]:
    """One line per problem of a body mesh that leaves the results finite but maybe wrong."""
    warnings = []
    flat = zero_area_triangles(positions, triangles)
    if flat:
        warnings.append(f"{label} has {flat} triangles of zero area: they have no normal and "
                        "cannot keep the cloth out")
    holes = open_edges(triangles)
    if holes:
        warnings.append(f"{label} is not closed ({holes} open edges): near its holes the cloth may "
                        "be taken for inside or outside wrongly")
    if not winding_consistent(positions, triangles):
        warnings.append(f"{label} has faces wound both ways (some of its normals point in): near them "
                        "the cloth may be taken for inside or outside wrongly (Recalculate Outside fixes it)")
    return warnings
