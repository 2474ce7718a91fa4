"""One frame of the method, steps 2-6 together: what the add-on runs for every frame.

:class:`Retargeter` holds what the rest frame fixes (both bindings, topology, rest shapes) and
turns one frame of source body, source cloth and target body into the target cloth.
"""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .binding import Binding
from .body_oriented import body_oriented_cloth
from .collision import (
    BodySurface,
    FirstHits,
    Proximity,
    push_onto_contact_planes,
    push_out_of_body,
    shorten_piercing_details,
)
from .detail import detail_vectors, facing_turn, size_ratio, transfer_details
from .mesh import edge_lengths, local_frames, ring_triangles, tangent_neighbors
from .options import DetailMode, RetargetOptions
from .quality import penetration
from .strain import EdgeLengths, NeighborMean

#: A detail vector's hits on the cloth this many edge rings around its vertex are its own surface
#: (a ray from a curved sheet grazes its neighbours), not a piercing of another part.
SELF_COLLISION_RINGS = 2
#: Vertices within this many collision offsets of the body get a contact plane (see resolve).
CONTACT_MARGIN = 2.0
#: Strain passes between two pushes onto the contact planes, which restart the acceleration
#: (measured on the demo: 10 is better than 5, and than one push at the end).
STRAIN_PASSES_PER_CONTACT = 10


@dataclass(frozen=True)
class RestState:
    """Everything fixed at the rest frame (world space, scene units).

    Cloth arrays have N rows, one per cloth vertex, the same mesh for source and target.
    ``target_rest_distance`` (N,) is the signed distance of the target cloth to the target body
    at rest: no vertex is pushed further out than it was dressed, so the rest frame reproduces
    the target cloth exactly.
    """

    source_binding: Binding
    target_binding: Binding
    source_body_triangles: np.ndarray
    target_body_triangles: np.ndarray
    cloth_triangles: np.ndarray
    cloth_edges: np.ndarray
    source_cloth_rest: np.ndarray
    target_cloth_rest: np.ndarray
    target_rest_distance: np.ndarray
    pinned: np.ndarray | None = None  #: (N,) bool: vertices kept where the binding puts them
    #: target body height over source body height: caps the detail scale (see Retargeter)
    body_height_ratio: float = 1.0
    #: (N,) the distance kept from the garments beneath, in an outfit (core/layers.py); None: none
    layer_clearance: np.ndarray | None = None


@dataclass(frozen=True)
class FrameResult:
    cloth: np.ndarray  #: (N, 3) the retargeted target cloth
    signed_distance: np.ndarray  #: (N,) its signed distance to the target body
    inside_before: int  #: vertices more than the penetration tolerance inside before step 6
    body_oriented_source: np.ndarray  #: (N, 3)
    body_oriented_target: np.ndarray  #: (N, 3)
    #: (N, 3) the transferred cloth before step 6 (how far step 6 moved each vertex: the preview)
    transferred: np.ndarray | None = None
    #: (N,) each vertex's nearest body triangle at its last exact query: a hint for more queries
    nearest_triangle: np.ndarray | None = None
    #: (N,) its signed distance to the garments beneath it, in an outfit (+inf beside them)
    layer_distance: np.ndarray | None = None


class MotionSmoothing:
    """Beyond the paper: what a body-oriented cloth (N, 3) does beyond a rigid motion, smoothed
    over the cloth in ``passes`` passes (each vertex takes its neighbours' mean).

    A skirt vertex bound to one thigh then no longer follows it alone into the gap between the
    legs (measured on the demo: closer to re-simulation, less stretch). A rigid motion of the
    body still moves the cloth rigidly, pinned vertices keep their own motion, and the details,
    measured against the smoothed source, still mean the same thing. Source and target are
    smoothed alike (each column on its own: the same numbers as smoothing both together).
    """

    def __init__(self, rest: np.ndarray, neighbor_mean: NeighborMean, pinned: np.ndarray | None, passes: int):
        self._rest, self._mean, self._pinned, self.passes = rest, neighbor_mean, pinned, passes

    def __call__(self, cloth: np.ndarray) -> np.ndarray:
        if not self.passes:
            return cloth
        rigid = rigid_fit(self._rest, cloth)
        bent = cloth - rigid
        # the mesh's diagonals keep the plain mean from oscillating, so no damping is needed
        return rigid + self._mean.smooth(bent, self.passes, self._pinned)


@dataclass(frozen=True)
class SourceFrame:
    """What one frame of the source gives every target (steps 2 and 4 on the source side)."""

    cloth: np.ndarray  #: (N, 3) the source cloth
    body_oriented: np.ndarray  #: (N, 3) its body-oriented cloth, smoothed as the options say
    details: np.ndarray  #: (N, 3) the detail vectors: cloth less body-oriented cloth
    edge_lengths: np.ndarray  #: (E,) the source cloth's edge lengths
    local_frames: np.ndarray | None  #: (N, 3, 3) frames of the body-oriented cloth (local details)


class SourceMotion:
    """The source's side of every frame, computed once for all the targets of a job: its
    body-oriented cloth and detail vectors. Depends on the options only through
    :meth:`key` (targets whose options share it share one source side)."""

    def __init__(self, rest: RestState, options: RetargetOptions, neighbors: np.ndarray,
                 neighbor_mean: NeighborMean):
        self.rest, self.options = rest, options
        self._neighbors = neighbors
        pinned = rest.pinned if rest.pinned is not None and rest.pinned.any() else None
        self._smoothing = MotionSmoothing(rest.source_cloth_rest, neighbor_mean, pinned,
                                          options.body_oriented_smoothing)
        self.timings: defaultdict[str, float] = defaultdict(float)

    @staticmethod
    def key(options: RetargetOptions) -> tuple:
        return options.body_oriented_smoothing, options.detail_mode

    def body_oriented(self, source_body: np.ndarray) -> np.ndarray:
        """Step 2 on the source body (M_s, 3): the source's body-oriented cloth (N, 3), unsmoothed."""
        rest = self.rest
        return body_oriented_cloth(rest.source_binding, source_body, rest.source_body_triangles)

    def frame(self, source_body: np.ndarray, source_cloth: np.ndarray) -> SourceFrame:
        """Source body (M_s, 3) and cloth (N, 3) of one frame."""
        clock = _Clock(self.timings)
        raw = self.body_oriented(source_body)
        clock.lap("body_oriented")
        body_oriented = self._smoothing(raw)
        clock.lap("body_oriented_smoothing")
        source = self.of(source_cloth, body_oriented)
        clock.lap("detail")
        return source

    def of(self, source_cloth: np.ndarray, body_oriented: np.ndarray) -> SourceFrame:
        """The frame of a source cloth (N, 3) and its body-oriented cloth (N, 3): step 4's detail
        vectors, its edge lengths and, for local details, its frames."""
        frames = (
            local_frames(body_oriented, self.rest.cloth_triangles, self._neighbors)
            if self.options.detail_mode is DetailMode.LOCAL
            else None
        )
        return SourceFrame(
            source_cloth,
            body_oriented,
            detail_vectors(source_cloth, body_oriented),
            edge_lengths(source_cloth, self.rest.cloth_edges),
            frames,
        )


class Retargeter:
    """Retarget frames of a cloth animation from one body to another.

    ``make_hits(positions, triangles)`` builds the segment query for the self-collision step on
    the body-oriented target cloth of a frame. ``source`` is the source's side, shared with the
    other targets of a job (made here when not given). ``timings`` adds up seconds per step.
    """

    def __init__(
        self,
        rest: RestState,
        options: RetargetOptions,
        make_hits: Callable[[np.ndarray, np.ndarray], FirstHits] | None = None,
        source: SourceMotion | None = None,
    ):
        if options.self_collision and make_hits is None:
            raise ValueError("self-collision needs a segment query (make_hits)")
        self.rest = rest
        self.options = options
        self._make_hits = make_hits
        num_vertices = len(rest.target_cloth_rest)
        self._neighbors = tangent_neighbors(num_vertices, rest.cloth_edges)
        self._neighbor_mean = NeighborMean(rest.cloth_edges, num_vertices)
        if source is not None and SourceMotion.key(source.options) != SourceMotion.key(options):
            raise ValueError("a shared source side needs the same smoothing and detail mode")
        self.source = source or SourceMotion(rest, options, self._neighbors, self._neighbor_mean)
        # Only the self-collision step needs these, and they cost (188 ms at 1,944 vertices).
        self._own_triangles = (
            ring_triangles(rest.cloth_triangles, rest.cloth_edges, num_vertices, SELF_COLLISION_RINGS)
            if options.self_collision
            else None
        )
        # Details shrink with the garment around each vertex, but a wider (heavier) body does not
        # swing its clothes wider than its size does: the local ratio is capped by the bodies'
        # height ratio (measured on the demo: closer to re-simulation on every target).
        self._scale = (
            np.minimum(
                size_ratio(rest.source_cloth_rest, rest.target_cloth_rest, rest.cloth_edges),
                rest.body_height_ratio,
            )
            if options.scale_details
            else None
        )
        # world details turn with the target's facing (a character turned about the vertical
        # swings as the source turned with it would); local ones turn with the cloth itself
        self.facing = facing_turn(rest.source_cloth_rest, rest.target_cloth_rest)  #: (3, 3)
        self.clearance = np.minimum(options.collision_offset, rest.target_rest_distance)
        self._pinned = rest.pinned if rest.pinned is not None and rest.pinned.any() else None
        self._smoothing = MotionSmoothing(
            rest.target_cloth_rest, self._neighbor_mean, self._pinned, options.body_oriented_smoothing
        )
        self._edges = EdgeLengths(rest.cloth_edges, num_vertices, self._pinned)
        # target rest length per source rest length, edge by edge
        self._length_scale = edge_lengths(rest.target_cloth_rest, rest.cloth_edges) / np.maximum(
            edge_lengths(rest.source_cloth_rest, rest.cloth_edges), 1e-12
        )
        self.timings: defaultdict[str, float] = defaultdict(float)
        self.nearest_queries = 0  #: nearest-point queries made, all frames
        self._hint: np.ndarray | None = None  # last frame's nearest triangles: speed only
        self._layer_hint: np.ndarray | None = None  # and of the garments beneath

    def body_oriented_target(self, target_body: np.ndarray) -> np.ndarray:
        """Step 3 on the target body (M_t, 3): the target's body-oriented cloth (N, 3), unsmoothed."""
        rest = self.rest
        return body_oriented_cloth(rest.target_binding, target_body, rest.target_body_triangles)

    def body_oriented(
        self, source_body: np.ndarray, target_body: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Steps 2-3: the body-oriented source and target cloth (N, 3) on bodies (M_s, 3), (M_t, 3),
        smoothed as the options say (:meth:`smooth_body_oriented`)."""
        return self.smooth_body_oriented(
            self.source.body_oriented(source_body), self.body_oriented_target(target_body)
        )

    def smooth_body_oriented(self, source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Both body-oriented cloths (N, 3) smoothed as the options say (:class:`MotionSmoothing`)."""
        return self.source._smoothing(source), self._smoothing(target)

    def frame(
        self, source_body: np.ndarray, source_cloth: np.ndarray, target_body: BodySurface
    ) -> FrameResult:
        """Source body (M_s, 3), source cloth (N, 3) and the target body of one frame."""
        return self.frame_from(self.source.frame(source_body, source_cloth), target_body)

    def frame_from(
        self,
        source: SourceFrame,
        target_body: BodySurface,
        layers: BodySurface | None = None,
        turn: np.ndarray | None = None,
    ) -> FrameResult:
        """The target's side of one frame, from the source's side (:meth:`SourceMotion.frame`);
        in an outfit, ``layers`` are the garments beneath, retargeted at this frame
        (:class:`~.layers.LayerSurface`). ``turn`` (3, 3), how far the target body turned since
        the rest frame relative to the source body (:func:`~.detail.character_turn`), turns world
        details further than the rest's facing."""
        options = self.options
        clock = _Clock(self.timings)
        bo_target = self.body_oriented_target(target_body.positions)
        clock.lap("body_oriented")
        bo_target = self._smoothing(bo_target)
        clock.lap("body_oriented_smoothing")
        details = self._transfer(source, bo_target, turn)
        clock.lap("detail")
        if options.self_collision:
            hits = self._make_hits(bo_target, self.rest.cloth_triangles)
            details = shorten_piercing_details(
                bo_target, details, hits, self._own_triangles, options.collision_offset
            )
            clock.lap("self_collision")
        if self._pinned is not None:  # not in place: the source's details serve other targets too
            details = np.where(self._pinned[:, None], 0.0, details)
        lengths = source.edge_lengths * self._length_scale
        transferred = bo_target + details
        cloth, signed, inside_before, layer_distance = self.resolve(transferred, target_body, lengths, layers)
        clock.lap("body_collision")
        return FrameResult(
            cloth,
            signed,
            inside_before,
            source.body_oriented,
            bo_target,
            transferred,
            self._hint,
            layer_distance,
        )

    def details(self, source_cloth: np.ndarray, bo_source: np.ndarray, bo_target: np.ndarray) -> np.ndarray:
        """Steps 4-5: the source's detail vectors (N, 3) as the target gets them, before any
        collision handling (``bo_target + details`` is the transferred cloth)."""
        return self._transfer(self.source.of(source_cloth, bo_source), bo_target)

    def _transfer(
        self, source: SourceFrame, bo_target: np.ndarray, turn: np.ndarray | None = None
    ) -> np.ndarray:
        frames = {}
        if self.options.detail_mode is DetailMode.LOCAL:
            frames = {
                "source_frames": source.local_frames,
                "target_frames": local_frames(bo_target, self.rest.cloth_triangles, self._neighbors),
            }
        facing = self.facing if turn is None else turn @ self.facing
        return transfer_details(
            source.details, self.options.detail_mode, scale=self._scale, turn=facing, **frames
        )

    def resolve(
        self,
        transferred: np.ndarray,
        body: BodySurface,
        lengths: np.ndarray,
        layers: BodySurface | None = None,
    ) -> tuple[np.ndarray, np.ndarray, int, np.ndarray | None]:
        """Step 6 for the transferred cloth (N, 3): the cloth, its signed distances (N,), how many
        vertices were inside (by more than the penetration tolerance) before, and its signed
        distances to the ``layers`` (the garments beneath, in an outfit; None without).

        ``lengths`` (E,) are the edge lengths the strain passes restore.
        The paper's push-out, then the optional rounds that smooth its correction over the cloth
        and restore edge lengths, each followed by a push onto the contact planes found by the
        exact query; a last exact push-out makes sure none of them leaves a vertex inside. The
        garments beneath are kept out of as the body is, each time before it: the body wins.
        """
        fixed, options = self._pinned, self.options
        margin = CONTACT_MARGIN * options.collision_offset
        on_body = Proximity(body, transferred, self._hint)
        obstacles = [(on_body, self.clearance)]
        if layers is not None:
            obstacles.insert(0, (Proximity(layers, transferred, self._layer_hint), self.rest.layer_clearance))
        inside_before = penetration(on_body.signed)[0]

        def push(cloth: np.ndarray, exactly: bool) -> np.ndarray:
            for proximity, clearance in obstacles:
                cloth = (
                    push_out_of_body(cloth, proximity, clearance)
                    if exactly
                    else push_onto_contact_planes(cloth, proximity, clearance, margin)
                )
            return cloth

        cloth = push(transferred, exactly=True)
        for _ in range(options.smoothing_passes):
            correction = cloth - transferred
            correction = 0.5 * (correction + self._neighbor_mean(correction))
            if fixed is not None:
                correction[fixed] = 0.0
            cloth = push(transferred + correction, exactly=False)
        for done in range(0, options.strain_passes, STRAIN_PASSES_PER_CONTACT):
            cloth = push(
                self._edges.project_accelerated(
                    cloth, lengths, min(STRAIN_PASSES_PER_CONTACT, options.strain_passes - done)
                ),
                exactly=False,
            )
        if options.smoothing_passes or options.strain_passes:
            cloth = push(cloth, exactly=True)
        self.nearest_queries += sum(proximity.queries for proximity, _ in obstacles)
        self._hint = on_body.triangle
        return cloth, on_body.signed, inside_before, self._layer_distance(cloth, obstacles, layers)

    def settle(
        self, cloth: np.ndarray, body: BodySurface, layers: BodySurface | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """``cloth`` (N, 3) pushed out of the garments beneath (``layers``, in an outfit) and then
        the body, as step 6 ends: the cloth, its signed distances (N,) to the body and to the
        ``layers`` (None without). What the dynamics pass writes goes through it."""
        obstacles = [(Proximity(body, cloth, self._hint), self.clearance)]
        if layers is not None:
            obstacles.insert(0, (Proximity(layers, cloth, self._layer_hint), self.rest.layer_clearance))
        for proximity, clearance in obstacles:
            cloth = push_out_of_body(cloth, proximity, clearance)
        self.nearest_queries += sum(proximity.queries for proximity, _ in obstacles)
        self._hint = obstacles[-1][0].triangle
        return cloth, obstacles[-1][0].signed, self._layer_distance(cloth, obstacles, layers)

    def _layer_distance(
        self, cloth: np.ndarray, obstacles: list, layers: BodySurface | None
    ) -> np.ndarray | None:
        """The signed distances (N,) of ``cloth`` to the ``layers`` (the first of ``obstacles``;
        None without) once the body's push, the last, is done: again where it moved a vertex."""
        if layers is None:
            return None
        on_layers = obstacles[0][0]
        on_layers.update(cloth, self.rest.layer_clearance)
        self._layer_hint = on_layers.triangle
        return on_layers.signed


def rigid_fit(rest: np.ndarray, moved: np.ndarray) -> np.ndarray:
    """The rigid motion of ``rest`` (N, 3) nearest to ``moved`` (N, 3) in least squares
    (Kabsch), applied to ``rest``."""
    rest_centre, moved_centre = rest.mean(axis=0), moved.mean(axis=0)
    u, _, vt = np.linalg.svd((rest - rest_centre).T @ (moved - moved_centre))
    flip = np.diag([1.0, 1.0, np.sign(np.linalg.det(vt.T @ u.T))])  # a rotation, not a mirror
    rotation = vt.T @ flip @ u.T
    return (rest - rest_centre) @ rotation.T + moved_centre


class _Clock:
    """Adds the seconds since the previous lap to ``timings[name]``."""

    def __init__(self, timings: defaultdict[str, float]):
        self._timings = timings
        self._last = time.perf_counter()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self._timings[name] += now - self._last
        self._last = now
