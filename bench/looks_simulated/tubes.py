"""Garments of several tubes, as numpy meshes (bpy-free): a long-sleeved top (a torso tube with an
armhole each side, a sleeve sewn round each) and trousers (a pelvis tube splitting at the crotch
into two legs). Each is one connected mesh, every vertex labelled with its part, so that the
measures can tell a sleeve from the torso and one leg from the other.

A tube's quads wind so that their normals point away from the limb or the body inside them, and
agree with the faces they are sewn to: rings follow one another along the tube, each ring's
vertices go counter-clockwise about the direction it came from. The sleeves and legs leave their seam loop
(an armhole's rim, the bottom of the pelvis tube with the crotch seam) in its own vertex order,
turning to an even circle round the limb over the first :data:`BLEND_RINGS` rings.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .garments import Cut, Garment, _smooth_around, envelope, grid_garment

#: Rings over which a limb's tube turns from its seam loop to an even circle round the limb.
BLEND_RINGS = 3
#: The parts of each kind, by their label.
TOP_PARTS = ("torso", "left sleeve", "right sleeve")
TROUSER_PARTS = ("pelvis", "left leg", "right leg")


@dataclass(frozen=True)
class Limb:
    """A straight limb at rest: its root joint (3,), unit direction (3,), the length a tube
    round it runs to (m), and its skin's points (P, 3) (samples of the faces weighted to it)."""

    root: np.ndarray
    direction: np.ndarray
    length: float
    points: np.ndarray


def limb_frame(direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(u, v) perpendicular to ``direction`` with u x v = -direction: angles from u towards v go
    counter-clockwise about the direction a tube along ``direction`` comes from."""
    helper = np.array([0.0, 0.0, 1.0]) if abs(direction[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(helper, direction)
    u /= np.linalg.norm(u)
    return u, np.cross(u, direction)


def reach_along(limb: Limb, lengths: np.ndarray, band: float = 0.015) -> np.ndarray:
    """How far (S,) the limb's skin reaches from its axis at each of ``lengths`` along it (the
    widest point within ``band``; the nearest band's where there are none)."""
    offset = limb.points - limb.root
    along = offset @ limb.direction
    radial = np.linalg.norm(offset - along[:, None] * limb.direction, axis=1)
    out = np.full(len(lengths), np.nan)
    for i, s in enumerate(lengths):
        near = np.abs(along - s) < band
        if near.any():
            out[i] = radial[near].max()
    known = np.flatnonzero(~np.isnan(out))
    return np.interp(np.arange(len(lengths)), known, out[known])


def _unwrapped_angles(points: np.ndarray, centre: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    offset = points - centre
    return np.unwrap(np.arctan2(offset @ v, offset @ u))


def _even(angles: np.ndarray) -> np.ndarray:
    """Evenly spaced angles (L,) once round, as near as can be to the loop's ``angles`` (L,)."""
    steps = 2 * np.pi * np.arange(len(angles)) / len(angles)
    return steps + np.mean(angles - steps)


def limb_tube(loop: np.ndarray, positions: np.ndarray, centres: np.ndarray, direction: np.ndarray,
              radii: np.ndarray, first: int) -> tuple[np.ndarray, np.ndarray]:
    """Rings (K, L, 3) leaving the seam ``loop`` (L vertex indices into ``positions``, counter-
    clockwise about -``direction``) along ``direction``: ring k's vertex j round ``centres[k, j]``
    (K, L, 3) at ``radii[k, j]`` (K, L), its angle and its radius blended from the seam's over the
    first rings. Its quads (the loop's first, then ring to ring), the new vertices numbered from
    ``first``."""
    u, v = limb_frame(direction)
    seam = positions[loop]
    angles = _unwrapped_angles(seam, centres[0], u, v)
    if angles[-1] < angles[0]:
        raise ValueError("a seam loop must go counter-clockwise about the tube's direction")
    seam_radii = np.linalg.norm((seam - centres[0]) - ((seam - centres[0]) @ direction)[:, None] * direction,
                                axis=1)
    rings, count = radii.shape
    share = np.clip(np.arange(1, rings + 1) / BLEND_RINGS, 0.0, 1.0)[:, None]
    share = share * share * (3 - 2 * share)
    theta = angles + share * (_even(angles) - angles)
    radius = seam_radii + share * (radii - seam_radii)
    made = centres + radius[..., None] * (np.cos(theta)[..., None] * u + np.sin(theta)[..., None] * v)
    index = np.vstack([loop, first + np.arange(rings * count).reshape(rings, count)])
    j = np.arange(count)
    k = (j + 1) % count
    quads = np.concatenate([np.stack([index[r, j], index[r + 1, j], index[r + 1, k], index[r, k]], axis=1)
                            for r in range(rings)])
    return made, quads


def _hole(torso: Garment, cut: Cut, limb: Limb, clearance: float) -> tuple[np.ndarray, np.ndarray]:
    """The torso's faces to take out where ``limb`` (with ``clearance``) passes through it, as a
    rectangle of the grid (F,) bool, and its rim loop (vertex indices, going round the rectangle)."""
    rows, columns = cut.rows, cut.columns
    offset = torso.vertices - limb.root
    along = offset @ limb.direction
    radial = np.linalg.norm(offset - along[:, None] * limb.direction, axis=1)
    grid = np.linspace(0, limb.length, 64)
    reach = np.interp(along, grid, reach_along(limb, grid))
    # beyond the joint only: the torso's top rows lie over the shoulder, above the arm's root
    hit = np.flatnonzero((along > 0) & (radial < reach + 1.5 * clearance))
    if not len(hit):
        raise RuntimeError("a sleeve's arm does not pass through the torso")
    row, column = hit // columns, hit % columns
    centre = int(np.round(np.angle(np.exp(2j * np.pi * column / columns).mean()) / (2 * np.pi) * columns))
    relative = (column - centre + columns // 2) % columns - columns // 2
    top, bottom = int(row.min()) - 1, int(row.max()) + 1  # the rim: a row and a column beyond the hits
    left, right = int(relative.min()) - 1, int(relative.max()) + 1
    if top < 1 or bottom > rows - 2:
        raise RuntimeError(f"an armhole reaches the neckline or the hem (rows {top}-{bottom} of {rows})")
    face_row = np.arange(len(torso.faces)) // columns
    face_column = (np.arange(len(torso.faces)) % columns - centre + columns // 2) % columns - columns // 2
    out = (face_row >= top) & (face_row < bottom) & (face_column >= left) & (face_column < right)

    def vertex(r: int, c: int) -> int:
        return r * columns + (centre + c) % columns

    # round the rectangle: down its front... as the grid's columns go, then back up
    path = ([(r, left) for r in range(top, bottom)] + [(bottom, c) for c in range(left, right)]
            + [(r, right) for r in range(bottom, top, -1)] + [(top, c) for c in range(right, left, -1)])
    return out, np.array([vertex(r, c) for r, c in path])


def _oriented(loop: np.ndarray, positions: np.ndarray, centre: np.ndarray, direction: np.ndarray
              ) -> np.ndarray:
    """``loop`` going counter-clockwise about -``direction`` round ``centre``."""
    u, v = limb_frame(direction)
    angles = _unwrapped_angles(positions[loop], centre, u, v)
    return loop if angles[-1] > angles[0] else loop[::-1]


def _compact(vertices: np.ndarray, faces: np.ndarray, *per_vertex: np.ndarray) -> tuple[np.ndarray, ...]:
    """Drop the vertices no face uses, renumbering the faces (and the per-vertex arrays)."""
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.ravel()] = True
    new = np.cumsum(used) - 1
    return (vertices[used], new[faces], *(array[used] for array in per_vertex))


def sleeved_top(cut: Cut, axis: np.ndarray, torso_points: np.ndarray, arms: tuple[Limb, Limb],
                sleeve_rings: int, ease: float = 0.008) -> tuple[Garment, np.ndarray]:
    """A long-sleeved top: the torso ``cut`` round ``axis`` (x, y), clear of ``torso_points`` by
    its clearance, an armhole where each arm (left, right) passes, and a sleeve of
    ``sleeve_rings`` rings from it along the arm to its length, ``ease`` looser than the
    clearance. The garment (its hem the torso's bottom row) and each vertex's part
    (:data:`TOP_PARTS`)."""
    torso = grid_garment(cut, axis, [(torso_points, cut.clearance)])
    keep = np.ones(len(torso.faces), dtype=bool)
    vertices, faces, parts = [torso.vertices], [], [np.zeros(len(torso.vertices), dtype=np.int64)]
    count = len(torso.vertices)
    for side, arm in enumerate(arms, start=1):
        out, loop = _hole(torso, cut, arm, cut.clearance)
        if (out & ~keep).any():
            raise RuntimeError("the armholes overlap")
        keep &= ~out
        loop = _oriented(loop, torso.vertices, arm.root, arm.direction)
        start = np.clip((torso.vertices[loop] - arm.root) @ arm.direction, 0.0, None)
        share = (np.arange(1, sleeve_rings + 1) / sleeve_rings)[:, None]
        along = start + share * (arm.length - start)  # (K, L): the rings spread from the seam to the cuff
        centres = arm.root + along[..., None] * arm.direction
        grid = np.linspace(0.0, arm.length, 64)
        radii = np.interp(along, grid, reach_along(arm, grid)) + cut.clearance + ease
        made, quads = limb_tube(loop, torso.vertices, centres, arm.direction, radii, count)
        vertices.append(made.reshape(-1, 3))
        faces.append(quads)
        parts.append(np.full(made.shape[0] * made.shape[1], side))
        count += made.shape[0] * made.shape[1]
    faces.insert(0, torso.faces[keep])
    pinned = np.concatenate([torso.pinned, np.zeros(count - len(torso.vertices), dtype=bool)])
    hem = np.zeros(count, dtype=bool)
    hem[torso.hem] = True
    all_vertices, all_faces, all_parts, pinned, hem = _compact(np.vstack(vertices), np.vstack(faces),
                                                               np.concatenate(parts), pinned, hem)
    return Garment(all_vertices, all_faces, pinned, np.flatnonzero(hem)), all_parts


def _leg_rings(loop: np.ndarray, positions: np.ndarray, leg: Limb, hem: float, rings: int, clearance: float,
               flare: float, inner: float, side: float) -> tuple[np.ndarray, np.ndarray]:
    """A trouser leg's ring centres (K, L, 3) and radii (K, L) from its seam ``loop`` down to the
    height ``hem``: horizontal rings round the leg's axis, clear of its skin, flaring ``flare``
    degrees out below the crotch, never past the plane x = ``inner`` between the legs (``side``
    +1 for the left leg, at larger x, -1 for the right)."""
    seam_heights = positions[loop, 2]
    share = (np.arange(1, rings + 1) / rings)[:, None]
    heights = seam_heights + share * (hem - seam_heights)  # (K, L)
    level = heights.mean(axis=1)
    along = (leg.root[2] - level) / -leg.direction[2]
    axis_points = leg.root + along[:, None] * leg.direction  # (K, 3)
    u, v = limb_frame(np.array([0.0, 0.0, -1.0]))
    angles = _even(_unwrapped_angles(positions[loop], axis_points[0], u, v))
    directions = np.cos(angles) * u[0] + np.sin(angles) * v[0]  # x of each column's direction
    skin = np.vstack([envelope(leg.points, axis_points[k, :2], level[k:k + 1], angles) for k in range(rings)])
    out = np.maximum.accumulate(skin, axis=0) + clearance  # a leg falls from its seam: never narrower
    cone = out[0][None, :] + (level[0] - level)[:, None] * np.tan(np.radians(flare))
    radius = np.maximum(out, cone)
    room = np.where(side * directions < 0, (side * (axis_points[:, :1] - inner)) / np.maximum(
        -side * directions[None, :], 1e-9), np.inf)
    radius = np.maximum(np.minimum(radius, room), skin + clearance)
    for _ in range(2):
        radius = np.maximum(np.minimum(_smooth_around(radius, True), room), skin + clearance)
    centres = np.repeat(axis_points[:, None, :], len(loop), axis=1)
    centres[..., 2] = heights
    return centres, radius


def trousers(cut: Cut, axis: np.ndarray, body_points: np.ndarray, legs: tuple[Limb, Limb], leg_rings: int,
             hem: float, flare: float, seam_vertices: int = 5, dip: float = 0.01, gap: float = 0.008
             ) -> tuple[Garment, np.ndarray]:
    """Trousers: the pelvis ``cut`` (waist to crotch) round ``axis`` (x, y), clear of
    ``body_points`` (not the arms), its bottom ring halves joined by a crotch seam of
    ``seam_vertices`` vertices (``dip`` m lower in its middle), and a leg of ``leg_rings`` rings
    round each leg (left, right) down to the height ``hem``, flaring ``flare`` degrees, each leg
    kept ``gap`` from the plane between them. The garment (its hem both legs' bottom rings) and
    each vertex's part (:data:`TROUSER_PARTS`)."""
    columns = cut.columns
    if columns % 4:
        raise ValueError("trousers need a multiple of 4 columns (a front and a back centre)")
    pelvis = grid_garment(cut, axis, [(body_points, cut.clearance)])
    bottom = (cut.rows - 1) * columns
    back, front = bottom + columns // 4, bottom + 3 * columns // 4
    t = np.arange(1, seam_vertices + 1) / (seam_vertices + 1)
    seam = pelvis.vertices[back] + t[:, None] * (pelvis.vertices[front] - pelvis.vertices[back])
    seam[:, 0] = axis[0]
    seam[:, 2] -= dip * np.sin(np.pi * t)
    positions = np.vstack([pelvis.vertices, seam])
    seam_index = len(pelvis.vertices) + np.arange(seam_vertices)
    # each leg's loop counter-clockwise from above: its half of the bottom ring, then the seam
    left_half = np.arange(3 * columns // 4, 3 * columns // 4 + columns // 2 + 1) % columns
    loops = (np.concatenate([bottom + left_half, seam_index]),
             np.concatenate([bottom + np.arange(columns // 4, 3 * columns // 4 + 1), seam_index[::-1]]))
    vertices, faces = [positions], [pelvis.faces]
    parts = [np.zeros(len(positions), dtype=np.int64)]
    count, hems = len(positions), []
    for side, (leg, loop, sign) in enumerate(zip(legs, loops, (1.0, -1.0)), start=1):
        centres, radii = _leg_rings(loop, positions, leg, hem, leg_rings, cut.clearance, flare,
                                    axis[0] + sign * gap, sign)
        made, quads = limb_tube(loop, positions, centres, np.array([0.0, 0.0, -1.0]), radii, count)
        vertices.append(made.reshape(-1, 3))
        faces.append(quads)
        parts.append(np.full(made.shape[0] * made.shape[1], side))
        hems.append(count + (leg_rings - 1) * len(loop) + np.arange(len(loop)))
        count += made.shape[0] * made.shape[1]
    pinned = np.concatenate([pelvis.pinned, np.zeros(count - len(pelvis.vertices), dtype=bool)])
    garment = Garment(np.vstack(vertices), np.vstack(faces), pinned, np.concatenate(hems))
    return garment, np.concatenate(parts)
