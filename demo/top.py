"""The top's geometry (numpy): MakeHuman's ``helper-tights`` cut to a long-sleeved top, loosened,
subdivided.

The helper is a body suit open at neck and wrists (2674 vertices). :func:`top_topology` cuts it
on the source, by topology, below its 4th neck ring (a crew neck), above the torso edge loop
nearest ``HEM`` x the height (the hip crest) and at the arm ring nearest the elbow (``SLEEVE``):
1049 vertices, reused by index on every character. Pinned: the two neckline rings and the
shoulder tops; sleeves and hem are free. Each character's cut is moved out along its body's
normals by ``TOP_OFFSET`` (:func:`loosened`: 1.5 cm at the shoulders to 2.5 cm at the hem, the
move smoothed over the mesh; the same centimetres on every body), then subdivided with general
Catmull-Clark (:func:`catmull_clark`, the skirt's scheme on a grid). Counts: subdivisions 0 / 1
give 1049 / 4116 vertices. Fitting it onto a body is :func:`demo.fitting.fit_top` (rest distance
to the body ~1.5-2.8 cm).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cloth_retarget.core.mesh import unique_edges
from cloth_retarget.core.strain import NeighborMean
from demo import makehuman as mh

#: The top's sleeves end this fraction of the forearm's length above the wrist joint.
SLEEVE = 1.0
#: The top's neckline: this many rings of the tights helper's neck cut off (its ring spacing is ~1 cm).
COLLAR = 4
#: The top's hem: the torso edge loop of the tights helper nearest this fraction of the height
#: (about the hip crest).
HEM = 0.57
#: The top's offset out of the tights helper along the body normals (m): shoulders, hem.
TOP_OFFSET = (0.015, 0.025)


@dataclass(frozen=True)
class TopTopology:
    """The top's part of the tights helper, decided once on the source.

    vertices: (N,) indices into ``Character.tights.vertices``; faces: (F,4) quads into
    ``vertices`` (the helper's orientation, normals out); pin: (N,) 1 at the neckline and the
    shoulder tops; looseness: (N,) 0 at the shoulders to 1 at the hem (how far out it is fitted).
    """

    vertices: np.ndarray
    faces: np.ndarray
    pin: np.ndarray
    looseness: np.ndarray


def _neighbours(faces: np.ndarray, n: int) -> list[set[int]]:
    nbr: list[set[int]] = [set() for _ in range(n)]
    for a, b in unique_edges(faces).tolist():
        nbr[a].add(b)
        nbr[b].add(a)
    return nbr


def _edge_loop(faces: np.ndarray, nbr: list[set[int]], a: int, b: int) -> np.ndarray | None:
    """The edge loop through edge (a, b) of a quad mesh, straight on through valence-4 vertices;
    None unless it closes without meeting another kind of vertex."""
    corners = [set(f) for f in faces.tolist()]
    by_vertex: dict[int, list[int]] = {}
    for fi, f in enumerate(faces.tolist()):
        for v in f:
            by_vertex.setdefault(v, []).append(fi)
    loop = [a, b]
    while len(loop) <= len(nbr):
        prev, cur = loop[-2], loop[-1]
        if len(nbr[cur]) != 4:
            return None
        beside = set().union(*(corners[fi] for fi in by_vertex[cur] if prev in corners[fi]))
        ahead = [v for v in nbr[cur] if v not in beside]
        if len(ahead) != 1:
            return None
        if ahead[0] == loop[0]:
            return np.array(loop)
        loop.append(ahead[0])
    return None


def _rings_from(loop: np.ndarray, nbr: list[set[int]], n: int, count: int) -> list[np.ndarray]:
    """``loop`` and the ``count`` rings of vertices one more edge step away each."""
    depth = np.full(n, -1)
    depth[loop] = 0
    rings = [np.asarray(loop)]
    for d in range(1, count + 1):
        nxt = np.array(sorted({v for u in rings[-1].tolist() for v in nbr[u] if depth[v] < 0}),
                       dtype=np.int64)
        depth[nxt] = d
        rings.append(nxt)
    return rings


def _quad_vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit vertex normals (N,3) of a quad mesh, each quad weighted by twice its area (the cross
    product of its diagonals). Not the core's ``vertex_normals``: that one is for triangles, and
    normalises with an einsum that rounds a tenth of these normals differently in the last bit
    from ``np.linalg.norm`` here, with which the top's pinned shoulders were chosen."""
    v = vertices[faces]
    fn = np.cross(v[:, 2] - v[:, 0], v[:, 3] - v[:, 1])
    vn = np.zeros_like(vertices)
    np.add.at(vn, faces.ravel(), np.repeat(fn, faces.shape[1], axis=0))
    return vn / np.linalg.norm(vn, axis=1, keepdims=True)


def top_topology(
    character: mh.Character, *, sleeve: float = SLEEVE, collar: int = COLLAR, hem: float = HEM
) -> TopTopology:
    """The source's top: the tights helper below its ``collar``-th ring from the neck opening
    (a crew neck), above the torso edge loop whose mean height is nearest ``hem`` x the body's,
    with sleeves cut at the arm ring nearest ``sleeve`` x the forearm's length above the wrist
    joint (1: at the elbow). Pinned: the two neckline rings and the shoulder tops (facing up,
    above the clavicles, inside the shoulder joints)."""
    tights, sk = character.tights, character.skeleton
    verts, faces, n = tights.vertices, tights.faces, tights.n_verts
    nbr = _neighbours(faces, n)
    loops = mh.boundary_loops(faces)
    opening = max(loops, key=lambda loop: verts[loop, 2].mean())
    wrists = [loop for loop in loops if loop is not opening]
    if len(wrists) != 2:
        raise ValueError(f"the tights helper has {len(loops)} openings, not neck and two wrists")

    # hem: horizontal edge loops through the front midline; the one whose mean height is nearest
    hem_z = hem * character.height_m
    front = np.flatnonzero((np.abs(verts[:, 0]) < 0.025) & (verts[:, 1] < 0)
                           & (np.abs(verts[:, 2] - hem_z) < 0.1))
    candidates = []
    for a in front.tolist():
        b = max(nbr[a], key=lambda v: abs(verts[v, 0] - verts[a, 0]) - abs(verts[v, 2] - verts[a, 2]))
        loop = _edge_loop(faces, nbr, a, b)
        if loop is not None and np.ptp(verts[loop, 2]) < 0.1:
            candidates.append(loop)
    if not candidates:
        raise ValueError("no horizontal torso edge loop in the tights helper")
    hem_loop = min(candidates, key=lambda loop: abs(verts[loop, 2].mean() - hem_z))

    # neckline: a ring down the neck from its opening
    neck_rings = _rings_from(opening, nbr, n, collar + 1)
    if any(len(r) != len(opening) for r in neck_rings):
        raise ValueError("the tights helper's neck is not a regular tube")
    neck = neck_rings[collar]
    cuts = [neck, hem_loop]
    # cuffs: rings up each arm from the wrist opening
    for wrist in wrists:
        side = "L" if verts[wrist, 0].mean() > 0 else "R"
        joint, elbow = sk.head(f"wrist.{side}"), sk.head(f"lowerarm01.{side}")
        reach = sleeve * float(np.linalg.norm(joint - elbow))
        rings = _rings_from(wrist, nbr, n, 12)
        k = int(np.argmin([abs(np.linalg.norm(verts[r].mean(axis=0) - joint) - reach) for r in rings]))
        if any(len(r) != len(wrist) for r in rings[: k + 1]) or k == len(rings) - 1:
            raise ValueError("the tights helper's sleeve is not a regular tube")
        cuts.append(rings[k])

    # keep what the ring below the neckline reaches without crossing a cut
    blocked = np.zeros(n, dtype=bool)
    blocked[np.concatenate(cuts)] = True
    kept = np.zeros(n, dtype=bool)
    kept[neck_rings[collar + 1]] = True
    stack = list(neck_rings[collar + 1].tolist())
    while stack:
        u = stack.pop()
        if blocked[u]:
            continue
        for v in nbr[u]:
            if not kept[v]:
                kept[v] = True
                stack.append(v)
    if kept[np.concatenate([opening, *wrists])].any() or kept.sum() > n * 0.8:
        raise ValueError("the hem and cuffs do not cut the tights helper apart")
    keep = np.flatnonzero(kept)
    remap = np.full(n, -1)
    remap[keep] = np.arange(len(keep))
    top_faces = remap[faces[kept[faces].all(axis=1)]]
    if len(mh.boundary_loops(top_faces)) != 4:
        raise ValueError("the top is not a tube open at neck, hem and cuffs")

    # pin: neckline rings and shoulder tops; looseness: down from the clavicles to the hem
    normal = _quad_vertex_normals(verts, faces)
    collar_z = float(np.mean([sk.head(f"clavicle.{s}")[2] for s in "LR"]))
    joint_x = float(np.mean([abs(sk.head(f"upperarm01.{s}")[0]) for s in "LR"]))
    pin = np.zeros(n)
    pin[np.concatenate(_rings_from(neck, nbr, n, 1))] = 1.0
    pin[(normal[:, 2] > 0.5) & (verts[:, 2] > collar_z - 0.03) & (np.abs(verts[:, 0]) < joint_x + 0.01)] = 1.0
    z = verts[keep, 2]
    looseness = np.clip((collar_z - z) / (collar_z - verts[hem_loop, 2].mean()), 0.0, 1.0)
    return TopTopology(vertices=keep, faces=top_faces, pin=pin[keep], looseness=looseness)


def catmull_clark(values: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One Catmull-Clark step of a quad mesh with boundary loops, applied to per-vertex
    ``values`` (N,C) of any channels (positions, weights, ...): the new values (N+E+F, C),
    vertices first, then one per edge, then one per face, and the new quads (4F,4), same
    orientation. Boundary: edges split at the middle, vertices (1,6,1)/8 along the boundary.
    On a regular periodic grid this is exactly :func:`demo.skirt.subdivide`."""
    n, nf = len(values), len(faces)
    half = np.stack([faces, np.roll(faces, -1, axis=1)], axis=-1).reshape(-1, 2)
    edges, inv = np.unique(np.sort(half, axis=1), axis=0, return_inverse=True)
    inv = inv.reshape(nf, 4)
    ne = len(edges)
    face_pt = values[faces].mean(axis=1)
    shared = np.bincount(inv.ravel(), minlength=ne)
    if shared.max() > 2:
        raise ValueError("non-manifold edge")
    boundary = shared == 1
    mid = 0.5 * (values[edges[:, 0]] + values[edges[:, 1]])
    around = np.zeros((ne, values.shape[1]))
    np.add.at(around, inv.ravel(), np.repeat(face_pt, 4, axis=0))
    edge_pt = np.where(boundary[:, None], mid, 0.5 * mid + 0.25 * around)

    valence = np.bincount(edges.ravel(), minlength=n).astype(float)
    n_faces = np.bincount(faces.ravel(), minlength=n).astype(float)
    q = np.zeros_like(values, dtype=float)
    np.add.at(q, faces.ravel(), np.repeat(face_pt, 4, axis=0))
    q /= n_faces[:, None]
    r = np.zeros_like(values, dtype=float)
    np.add.at(r, edges[:, 0], mid)
    np.add.at(r, edges[:, 1], mid)
    r /= valence[:, None]
    vert_pt = (q + 2.0 * r + (valence - 3.0)[:, None] * values) / valence[:, None]
    on_boundary = np.zeros(n, dtype=bool)
    on_boundary[edges[boundary].ravel()] = True
    ends = np.zeros_like(values, dtype=float)
    np.add.at(ends, edges[boundary, 0], values[edges[boundary, 1]])
    np.add.at(ends, edges[boundary, 1], values[edges[boundary, 0]])
    if (np.bincount(edges[boundary].ravel(), minlength=n)[on_boundary] != 2).any():
        raise ValueError("boundary vertex without exactly two boundary edges")
    vert_pt[on_boundary] = 0.75 * values[on_boundary] + 0.125 * ends[on_boundary]

    e = n + inv
    f = (n + ne + np.arange(nf))[:, None].repeat(4, axis=1)
    quads = np.stack([faces, e, f, np.roll(e, 1, axis=1)], axis=-1).reshape(-1, 4)
    return np.concatenate([vert_pt, edge_pt, face_pt]), quads


def smooth_mesh(field: np.ndarray, edges: np.ndarray, passes: int) -> np.ndarray:
    """Umbrella smoothing (half the value, half the neighbours' mean) along mesh edges."""
    neighbour_mean = NeighborMean(edges, len(field))
    for _ in range(passes):
        field = 0.5 * (field + neighbour_mean(field))
    return field


def loosened(vertices: np.ndarray, body_normals: np.ndarray, topology: TopTopology, *, scale: float = 1.0,
             offset: tuple[float, float] = TOP_OFFSET) -> np.ndarray:
    """The top's tights vertices (N,3) moved out along the body's normals at them (N,3) by
    ``offset`` (shoulders, hem) x ``scale``, interpolated by looseness, the move smoothed over
    the mesh."""
    amount = scale * (offset[0] + (offset[1] - offset[0]) * topology.looseness)
    return vertices + smooth_mesh(amount[:, None] * body_normals, unique_edges(topology.faces), 8)
