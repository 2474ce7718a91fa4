"""What the method needs of its input meshes, checked before anything is written.

Errors (the run cannot go on): a coordinate that is not finite. Warnings (the run goes on, its
results stay finite, but inside/outside may be wrong where they apply): body triangles of zero
area, and bodies that are not closed (edges used by one triangle only).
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


def open_edges(num_vertices: int, triangles: np.ndarray) -> int:
    """Edges used by one triangle only: 0 for a closed surface (what inside/outside needs)."""
    import trimesh  # the bundled wheel; imported here so that the rest of the core needs numpy only

    mesh = trimesh.Trimesh(np.zeros((num_vertices, 3)), triangles, process=False)
    return int(len(trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1)))


def body_warnings(label: str, positions: np.ndarray, triangles: np.ndarray) -> list[str]:
    """One line per problem of a body mesh that leaves the results finite but maybe wrong."""
    warnings = []
    flat = zero_area_triangles(positions, triangles)
    if flat:
        warnings.append(f"{label} has {flat} triangles of zero area: they have no normal and "
                        "cannot keep the cloth out")
    holes = open_edges(len(positions), triangles)
    if holes:
        warnings.append(f"{label} is not closed ({holes} open edges): near its holes the cloth may "
                        "be taken for inside or outside wrongly")
    return warnings
