"""What the guided dynamics pass (dynamics.py) knows of a target cloth before its first frame: its
material, as Blender's Cloth modifier gives it, and what the rest shape fixes.

Blender's cloth solver (source/blender/simulation/intern/SIM_mass_spring.cc, implicit_blender.cc,
source/blender/blenkernel/intern/cloth.cc) counts time in frames, whatever the frame rate (its
time step is 1 / quality frame, pointcache.cc's timescale is one frame); the model keeps its
forces in those units, so that a material means here what it means there:

- every vertex weighs ``mass`` kg (Blender's Vertex Mass, per vertex, not per area);
- a structural spring on every mesh edge pulls with ``tension_stiffness / a`` per metre of
  stretch and pushes with ``compression_stiffness / a`` per metre of compression, ``a`` the
  mean rest length of the mesh edges (``avg_spring_len``; Blender's angular bending model, its
  default, makes the compression a linear push at these scales: Choi and Ko's curve is
  weaker only beyond a metre);
- a shear spring across every pair of non-adjacent corners of a polygon (both diagonals of a
  quad; none on triangles) pulls with ``shear_stiffness / a`` and never pushes;
- the springs are damped along themselves by ``tension_damping``, ``compression_damping`` and
  ``shear_damping`` (force per relative speed, kg/frame);
- the air takes ``air_damping / 100`` (kg/frame) times each vertex's velocity;
- gravity accelerates it by the scene's gravity / 1000, in metres per frame per frame (so
  5.65 m/s2 at 24 fps: Blender's cloth, not Newton's: a drop baked in Blender 5.0 at 24 and
  48 fps falls the same per frame, see bench/solver_vs_blender.py);
- bending: Blender's angular springs turn the faces about an edge with ``k = 0.1 bending_stiffness
  L`` (L the edge's rest length) per radian from their rest angle. Here the cloth bends about
  the edges of its triangles (:class:`ClothModel` ``hinges``) with the energy ``K (1 - cos(angle
  - rest angle))``, Blender's linear torque at small turns, its force on the far corners
  Blender's: ``K = k h c``, ``h`` the far corner's height over the edge, ``c`` 1/3 in a triangle,
  1/2 in a quad (Blender spreads the force over the face's corners); a quad's own diagonal
  counts twice (Blender bends a quad about both its diagonals, our triangles about one).
  ``bending_damping`` damps the turning the same way (``D = bending_damping c^2 h^2``). Both
  are forces, as Blender's angular springs are (no Jacobian), recomputed often enough to stay
  stable (``bend_updates``).

Pinned vertices follow their guide, as Blender's pinned vertices follow the mesh. Each other
vertex a path of springs joins to a pinned one is tethered to its nearest (Kim et al. 2012, "Long
range attachments"): it never gets further from it than the path's rest length, plus
:data:`TETHER_SLACK`. Blender's solver converges each step far enough that its pinned cloth
hardly stretches; a few XPBD passes per step would not hold a long pinned garment's weight (a
skirt of 128 rings fell through its springs and diverged).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from functools import cached_property

import numpy as np

from .topology import Topology

#: Blender's quality (steps per frame) is 1 to 80.
MAX_QUALITY = 80
#: How much further than its rest path a vertex may get from the pinned vertex it is tethered to.
TETHER_SLACK = 0.01
#: Explicit bending is recomputed often enough that no vertex turns more than this (radians of
#: its bending oscillation) between updates: a quarter of explicit Euler's limit of 2.
BEND_TURN = 0.5


@dataclass(frozen=True)
class Material:
    """A cloth material in the terms of Blender's Cloth settings (``bpy.types.ClothSettings``,
    the same names, Blender's defaults, the units its solver uses: see the module's notes).

    ``gravity`` (3,) is the scene's gravity in m/s2 (``scene.gravity`` times the settings'
    ``effector_weights.gravity``); Blender's cloth applies a thousandth of it per frame squared.
    """

    mass: float = 0.3  #: kg per vertex
    tension_stiffness: float = 15.0
    compression_stiffness: float = 15.0
    shear_stiffness: float = 5.0
    bending_stiffness: float = 0.5
    tension_damping: float = 5.0
    compression_damping: float = 5.0
    shear_damping: float = 5.0
    bending_damping: float = 0.5
    air_damping: float = 1.0
    quality: int = 5  #: steps per frame
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)

    def check(self) -> None:
        """Raise ValueError naming the first unusable setting: a value that is not finite, a mass
        that is not positive, a negative stiffness or damping, a quality outside 1-80."""
        for field in fields(self):
            value = getattr(self, field.name)
            for number in np.ravel(np.asarray(value, dtype=float)):
                if not math.isfinite(float(number)):
                    raise ValueError(f"cloth setting {field.name} is {value}: it must be a finite number")
        if np.shape(self.gravity) != (3,):
            raise ValueError(f"cloth setting gravity is {self.gravity}: it must be three numbers (m/s2)")
        if self.mass <= 0.0:
            raise ValueError(f"cloth setting mass is {self.mass} kg: a vertex must weigh more than nothing")
        for field in fields(self):
            if field.name not in ("mass", "quality", "gravity") and getattr(self, field.name) < 0.0:
                raise ValueError(f"cloth setting {field.name} is {getattr(self, field.name)}: it cannot be "
                                 "negative")
        if int(self.quality) != self.quality or not 1 <= self.quality <= MAX_QUALITY:
            raise ValueError(f"cloth setting quality is {self.quality}: steps per frame must be a whole "
                             f"number from 1 to {MAX_QUALITY}")


@dataclass(frozen=True)
class ClothModel:
    """What a cloth's rest shape fixes. ``N`` vertices; per-frame units as in the module's notes.

    - ``rest`` (N, 3) m, ``triangles`` (T, 3), ``masses`` (N,) kg, ``pinned`` (N,) bool;
    - springs ``springs`` (S, 2) (the structural and the shear ones), their ``rest_lengths``
      (S,) m, per metre ``stretch_stiffness`` and ``compress_stiffness`` (S,) kg/frame2 (0: it
      does not push), ``stretch_damping`` and ``compress_damping`` (S,) kg/frame;
    - hinges ``hinges`` (H, 4): an edge's two ends, then the far corner of each of its two
      triangles; their ``rest_angles`` (H,) rad, ``bend_stiffness`` (H,) kg m2/frame2 and
      ``bend_damping`` (H,) kg m2/frame;
    - the Gauss-Seidel colouring of the springs: they are kept colour by colour, colour c being
      springs ``spring_color_offsets[c]`` to ``spring_color_offsets[c + 1]`` (no two springs of
      a colour share a vertex, so a colour is projected at once);
    - ``tether_anchors`` (N,), the pinned vertex each vertex is tethered to (-1: none), and
      ``tether_lengths`` (N,) m, the most it may get from it (module's notes);
    - ``bend_updates``: how often per frame the bending forces must be recomputed to stay stable
      (explicit, as Blender's angular springs are): the fastest bending mode's frequency in
      radians per frame over :data:`BEND_TURN`, or the most damped mode's damping rate per
      frame, at least 1 (the hinges' shapes and their rates of turning both: the rates' damping
      along gradients held from an earlier shape made a fine skirt diverge).
    """

    rest: np.ndarray
    triangles: np.ndarray
    masses: np.ndarray
    pinned: np.ndarray
    material: Material
    springs: np.ndarray
    rest_lengths: np.ndarray
    stretch_stiffness: np.ndarray
    compress_stiffness: np.ndarray
    stretch_damping: np.ndarray
    compress_damping: np.ndarray
    hinges: np.ndarray
    rest_angles: np.ndarray
    bend_stiffness: np.ndarray
    bend_damping: np.ndarray
    spring_color_offsets: np.ndarray
    tether_anchors: np.ndarray
    tether_lengths: np.ndarray
    bend_updates: int

    @property
    def num_vertices(self) -> int:
        return len(self.rest)

    @cached_property
    def rest_turns(self) -> tuple[np.ndarray, np.ndarray]:
        """The sine and cosine (H,) of each hinge's rest angle."""
        return np.sin(self.rest_angles), np.cos(self.rest_angles)

    @cached_property
    def flexibility(self) -> tuple[np.ndarray, np.ndarray]:
        """How far each spring gives way per unit of force, stretched and compressed (S,) m per
        kg m/frame2: 1 / its stiffness, inf where it does not resist."""
        with np.errstate(divide="ignore"):
            return 1.0 / self.stretch_stiffness, 1.0 / self.compress_stiffness

    @classmethod
    def build(cls, rest: np.ndarray, topology: Topology, material: Material = Material(),
              pinned: np.ndarray | None = None) -> ClothModel:
        """The model of a cloth at ``rest`` (N, 3) m with ``topology`` (its polygons, their fan
        triangles, its edges), ``pinned`` (N,) bool vertices (none by default). Raises ValueError
        naming an unusable setting (:meth:`Material.check`) or rest position."""
        material.check()
        rest = np.ascontiguousarray(rest, dtype=np.float64)
        bad = np.flatnonzero(~np.isfinite(rest).all(axis=1))
        if len(bad):
            raise ValueError(f"rest position of cloth vertex {int(bad[0])} is not finite")
        n = len(rest)
        pinned = np.zeros(n, dtype=bool) if pinned is None else np.asarray(pinned, dtype=bool).copy()
        if pinned.shape != (n,):
            raise ValueError(f"the pinned vertices must be ({n},) bools, one per cloth vertex, not "
                             f"{pinned.shape}")
        edges = np.asarray(topology.edges, dtype=np.int64).reshape(-1, 2)
        springs = np.concatenate([edges, shear_pairs(topology)]).astype(np.int64)
        structural = np.arange(len(springs)) < len(edges)
        lengths = np.linalg.norm(rest[springs[:, 1]] - rest[springs[:, 0]], axis=1)
        average = float(lengths[structural].mean()) if len(edges) else 1.0  # Blender's avg_spring_len
        m = material
        stretch = np.where(structural, m.tension_stiffness, m.shear_stiffness) / average
        compress = np.where(structural, m.compression_stiffness, 0.0) / average
        stretch_damping = np.where(structural, m.tension_damping, m.shear_damping).astype(float)
        compress_damping = np.where(structural, m.compression_damping, 0.0).astype(float)
        triangles = np.ascontiguousarray(topology.triangles, dtype=np.int64).reshape(-1, 3)
        hinges, share, count = triangle_hinges(topology)
        angles, gradients = hinge_angles(rest, hinges)
        heights = 1.0 / np.maximum(np.linalg.norm(gradients[:, 2:], axis=2), 1e-12)  # |d angle/dx| is 1/h
        edge_length = np.linalg.norm(rest[hinges[:, 1]] - rest[hinges[:, 0]], axis=1)
        blender_k = 0.1 * m.bending_stiffness * edge_length
        # the mean of the two sides: Blender's force on a far corner, and its damping of the corners'
        # mean speed, in the energy's terms (module's notes)
        bend = count * blender_k * np.einsum("hs,hs->h", share, heights) / 2.0
        damping = count * m.bending_damping * np.einsum("hs,hs->h", share**2, heights**2) / 2.0
        spring_offsets, spring_slots, _ = spring_incidence(n, springs)
        order, offsets = coloring(len(springs), shared_vertex_pairs(spring_offsets, spring_slots))
        # the springs kept colour by colour: each colour's are read in sequence
        springs, lengths = springs[order], lengths[order]
        stretch, compress = stretch[order], compress[order]
        stretch_damping, compress_damping = stretch_damping[order], compress_damping[order]
        masses = np.full(n, float(m.mass))
        # explicit bending (as Blender's) stays stable if, between two updates, its fastest mode turns
        # less than BEND_TURN radians and its most damped mode loses less than all its speed
        turning = np.sqrt(fastest_mode(hinges, gradients, bend, masses)) / BEND_TURN
        updates = max(1, int(np.ceil(max(turning, fastest_mode(hinges, gradients, damping, masses)))))
        anchors, paths = tethers(n, springs, lengths, pinned)
        return cls(rest, triangles, masses, pinned, material, springs, lengths, stretch, compress,
                   stretch_damping, compress_damping, hinges, angles, bend, damping, offsets, anchors,
                   (1.0 + TETHER_SLACK) * paths, updates)


def tethers(n: int, springs: np.ndarray, lengths: np.ndarray, pinned: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    """Each vertex's nearest pinned vertex (N,) along paths of springs (S, 2) of rest ``lengths``
    (S,), and the path's length (N,) m; -1 and inf where none joins it, and for the pinned ones.
    Bellman-Ford's rounds, vectorised: every spring offers each end the other's path plus its own
    length, each vertex keeps the shortest offered (the first of equals)."""
    distance = np.where(pinned, 0.0, np.inf)
    anchor = np.where(pinned, np.arange(n), -1)
    source = np.concatenate([springs[:, 0], springs[:, 1]])
    target = np.concatenate([springs[:, 1], springs[:, 0]])
    step = np.concatenate([lengths, lengths])
    order = np.argsort(target, kind="stable")
    source, target, step = source[order], target[order], step[order]
    starts = np.flatnonzero(np.concatenate([[True], target[1:] != target[:-1]])) if len(target) else target
    while len(target):
        offered = distance[source] + step
        best = np.minimum.reduceat(offered, starts)
        vertex = target[starts]
        better = best < distance[vertex]
        if not better.any():
            break
        winner = _first_minimum(offered, starts, best)
        distance[vertex[better]] = best[better]
        anchor[vertex[better]] = anchor[source[winner[better]]]
    distance[pinned] = np.inf
    anchor[pinned] = -1
    return anchor.astype(np.int64), distance


def _first_minimum(values: np.ndarray, starts: np.ndarray, minima: np.ndarray) -> np.ndarray:
    """The index of each segment's first value equal to its minimum (segments begin at ``starts``)."""
    segment = np.repeat(np.arange(len(starts)), np.diff(np.append(starts, len(values))))
    hits = np.flatnonzero(values == minima[segment])
    return hits[np.searchsorted(segment[hits], np.arange(len(starts)))]


def shear_pairs(topology: Topology) -> np.ndarray:
    """Blender's shear springs (P, 2): every pair of non-adjacent corners of each polygon."""
    sizes = np.asarray(topology.polygon_sizes, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    corners = np.asarray(topology.corner_vertices, dtype=np.int64)
    pairs = []
    for size in np.unique(sizes[sizes > 3]):  # one vectorised pass per polygon size
        first = starts[sizes == size]
        for a in range(size):
            for b in range(a + 2, size - (a == 0)):
                pairs.append(np.stack([corners[first + a], corners[first + b]], axis=1))
    if not pairs:
        return np.zeros((0, 2), dtype=np.int64)
    return np.sort(np.concatenate(pairs), axis=1)


def triangle_hinges(topology: Topology) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The hinges (H, 4) of the fan triangles: each edge shared by exactly two triangles, its two
    ends and the far corner of each triangle (edges of three or more are left out, as Blender
    does); the share (H, 2) of Blender's force on each side's far corner (1/3 in a triangle, 1/2
    in a quad), and how many of Blender's hinges each stands for (H,) (see the module's notes)."""
    tris = np.asarray(topology.triangles, dtype=np.int64).reshape(-1, 3)
    if not len(tris):
        return np.zeros((0, 4), dtype=np.int64), np.zeros((0, 2)), np.zeros(0)
    sizes = np.asarray(topology.polygon_sizes, dtype=np.int64)
    polygon_of = np.repeat(np.arange(len(sizes)), np.maximum(sizes - 2, 0))
    side_weight = np.where(sizes[polygon_of] == 4, 0.5, 1.0 / 3.0)
    ends = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    far = np.concatenate([tris[:, 2], tris[:, 0], tris[:, 1]])
    owner = np.tile(np.arange(len(tris)), 3)
    key = np.sort(ends, axis=1)
    order = np.lexsort((key[:, 1], key[:, 0]))
    key, ends, far, owner = key[order], ends[order], far[order], owner[order]
    same = np.all(key[1:] == key[:-1], axis=1)
    start = np.flatnonzero(np.concatenate([[True], ~same]))
    count = np.diff(np.concatenate([start, [len(key)]]))
    pair = start[count == 2]
    a, b = pair, pair + 1
    hinges = np.stack([ends[a, 0], ends[a, 1], far[a], far[b]], axis=1)
    mesh_edges = np.asarray(topology.edges, dtype=np.int64).reshape(-1, 2)
    is_edge = _rows_in(key[a], np.sort(mesh_edges, axis=1))
    weight = np.stack([side_weight[owner[a]], side_weight[owner[b]]], axis=1)
    count = np.where(is_edge, 1.0, 2.0)  # a polygon's own diagonal stands for both of Blender's
    return hinges.astype(np.int64), weight, count


def _rows_in(rows: np.ndarray, table: np.ndarray) -> np.ndarray:
    """Whether each row (R, 2) of non-negative ints is a row of ``table`` (K, 2)."""
    if not len(table):
        return np.zeros(len(rows), dtype=bool)
    scale = int(max(rows.max(initial=0), table.max(initial=0))) + 1
    return np.isin(rows[:, 0] * scale + rows[:, 1], table[:, 0] * scale + table[:, 1])


def hinge_angles(positions: np.ndarray, hinges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The signed angle (H,) rad between the two triangles of each hinge (0 flat) and its
    gradient (H, 4, 3) rad/m with respect to the hinge's four vertices (Bridson et al. 2003)."""
    x0, x1, x2, x3 = (positions[hinges[:, i]] for i in range(4))
    e = x1 - x0
    length = np.sqrt(np.einsum("ij,ij->i", e, e))
    na, nb = np.cross(e, x2 - x0), np.cross(x3 - x0, e)
    sine = np.einsum("ij,ij->i", np.cross(na, nb), e) / np.maximum(length, 1e-12)
    angle = np.arctan2(sine, np.einsum("ij,ij->i", na, nb))
    ga = -length[:, None] * na / np.maximum(np.einsum("ij,ij->i", na, na), 1e-24)[:, None]
    gb = -length[:, None] * nb / np.maximum(np.einsum("ij,ij->i", nb, nb), 1e-24)[:, None]
    inverse = 1.0 / np.maximum(length * length, 1e-24)
    ta = np.einsum("ij,ij->i", x2 - x0, e) * inverse
    tb = np.einsum("ij,ij->i", x3 - x0, e) * inverse
    g0 = -(1.0 - ta)[:, None] * ga - (1.0 - tb)[:, None] * gb
    g1 = -ta[:, None] * ga - tb[:, None] * gb
    return angle, np.stack([g0, g1, ga, gb], axis=1)


def fastest_mode(hinges: np.ndarray, gradients: np.ndarray, weight: np.ndarray, masses: np.ndarray,
                 rounds: int = 40) -> float:
    """The largest eigenvalue (per frame2 for stiffnesses, per frame for dampings) of the masses'
    inverse times the hinges' matrix ``sum weight g g^T`` (``gradients`` g (H, 4, 3), ``weight``
    (H,)), by power iteration from a fixed start (a slight underestimate at worst)."""
    n = len(masses)
    if not len(hinges) or not np.any(weight > 0):
        return 0.0
    scale = 1.0 / np.sqrt(masses)
    index = np.arange(n)
    vector = np.stack([np.cos(index * 1.7), np.sin(index * 2.3), np.cos(index * 0.9)], axis=1)
    value = 0.0
    corners = hinges.ravel()
    for _ in range(rounds):
        vector = vector / np.linalg.norm(vector)
        scaled = vector * scale[:, None]
        along = np.einsum("hri,hri->h", gradients, scaled[hinges]) * weight
        pushed = (along[:, None, None] * gradients).reshape(-1, 3)
        image = np.stack([np.bincount(corners, pushed[:, axis], n) for axis in range(3)], axis=1)
        image *= scale[:, None]
        value = float(np.linalg.norm(image))
        vector = image
    return value


def spring_incidence(n: int, springs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per vertex, its springs (S, 2): ``offsets`` (n + 1,), then the springs (2S,) and their other
    ends (2S,), vertex by vertex (vertex v's from ``offsets[v]`` to ``offsets[v + 1]``), each
    vertex's in the springs' order."""
    owner = springs.ravel()
    slot = np.repeat(np.arange(len(springs)), 2)
    other = springs[:, ::-1].ravel()
    order = np.argsort(owner, kind="stable")
    offsets = np.concatenate([[0], np.cumsum(np.bincount(owner, minlength=n))]).astype(np.int64)
    return offsets, slot[order].astype(np.int64), other[order].astype(np.int64)


def coloring(count: int, conflicts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A colouring of ``count`` items such that no two ``conflicts`` (P, 2) share a colour: the
    items colour by colour (count,) and the colours' offsets (C + 1,). Jones and Plassmann's
    rounds: the uncoloured items ahead of all their uncoloured rivals (by a fixed hash of their
    index) take the least colour none of their rivals has."""
    links = np.unique(np.sort(np.asarray(conflicts, dtype=np.int64).reshape(-1, 2), axis=1), axis=0)
    links = links[links[:, 0] != links[:, 1]]
    both = np.concatenate([links, links[:, ::-1]])
    both = both[np.argsort(both[:, 0], kind="stable")]
    owner, rival = both[:, 0], both[:, 1]
    priority = (np.arange(count, dtype=np.uint64) * np.uint64(2654435761)) % np.uint64(4294967291)
    color = np.full(count, -1, dtype=np.int64)
    used = np.zeros(count, dtype=np.uint64)  # bit c: a rival has colour c
    while (color < 0).any():
        ahead = (color[rival] < 0) & (priority[rival] > priority[owner])
        blocked = np.bincount(owner[ahead], minlength=count) > 0
        chosen = np.zeros(count, dtype=bool)
        chosen[(color < 0) & ~blocked] = True
        free = ~used[chosen]
        lowest = free & (~free + np.uint64(1))  # the least bit not used
        color[chosen] = np.log2(lowest.astype(np.float64)).astype(np.int64)
        if color.max(initial=0) >= 63:
            raise ValueError("the cloth needs more than 63 colours: a vertex with too many neighbours")
        told = chosen[owner]  # tell the chosen items' rivals their colour
        np.bitwise_or.at(used, rival[told], np.uint64(1) << color[owner[told]].astype(np.uint64))
    order = np.argsort(color, kind="stable").astype(np.int64)
    offsets = np.concatenate([[0], np.cumsum(np.bincount(color, minlength=1))]).astype(np.int64)
    return order, offsets


def shared_vertex_pairs(offsets: np.ndarray, slots: np.ndarray) -> np.ndarray:
    """The pairs (P, 2) of springs that share a vertex, from the vertices' lists of springs
    (:func:`spring_incidence`'s ``offsets`` and ``slots``)."""
    owner = np.repeat(np.arange(len(offsets) - 1), np.diff(offsets))
    pairs = [np.zeros((0, 2), dtype=np.int64)]
    for gap in range(1, int(np.diff(offsets).max(initial=1))):
        same = owner[gap:] == owner[:-gap]
        pairs.append(np.stack([slots[:-gap][same], slots[gap:][same]], axis=1))
    return np.concatenate(pairs)
