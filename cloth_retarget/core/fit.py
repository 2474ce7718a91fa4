"""Fitting: the target cloth made from the source cloth and both bodies at the rest frame.

With no target cloth given, the garment is carried from the source body onto the target body:

1. **Correspondence**: where each source body vertex lies on the target body, its *image*
   (M_s, 3). Bodies with one mesh (one character reshaped): the target's own vertices. Bodies
   with different meshes: the source body aligned with the target by their bones or their
   surfaces, then moved onto the target's surface (core/correspondence.py).
2. **Maps**: at each cloth vertex, the affine map that best takes the source body near it onto
   its image (moving least squares, local_maps.py). Smooth; a body moved, scaled or turned
   about the up direction gives the cloth moved, scaled or turned alike; and the ease between
   cloth and body grows and shrinks with the body around it.
3. **Resting and hanging** (:func:`carry`): where the cloth rests on the body (within a few
   times the source cloth's own closest distance to it, :func:`support`) it goes across the up
   direction where its map takes it. Where it hangs away from the body, it hangs from there: its
   edges keep their source directions, stretched and turned as the body under the resting cloth
   is overall (one affine fit over all of it, kept upright: :func:`upright`), so that a skirt's
   hem hangs down as the source's does instead of being turned and sheared by the far body
   parts nearest to it. Along the up direction the whole garment is graded by the bodies'
   heights (:func:`height_ratio`): the resting edges keep the directions their maps give them
   at the lengths :func:`graded_stretch` grades, the hanging ones are stretched by it, and the
   resting cloth's heights follow from those lengths down from the pins, not from its maps, so
   that a garment keeps its length relative to its body's height (what the correspondence
   says locally along up wanders by 15-25 % where two skins slide differently or a wider body's
   bulges are matched). Positions are solved for in least squares over both
   (:func:`solve_positions`).
4. **Pins**: pinned vertices go where the source binding puts them on the image of the body
   (the same body triangles, at the source's distance from them scaled as the map scales the
   cloth there), and stay within :data:`PIN_REACH` of there.
5. **Out of the body, lengths kept**: vertices closer than the clearance (the source cloth's own
   smallest distance to its body, scaled as the garment is, at least the cloth solver's collision distance
   where the cloth has one, and :data:`MIN_CLEARANCE`) are pushed out, then edge-length passes restore the
   *graded* lengths (the source's rest lengths as steps 3-4 change them), with pushes back onto the contact
   planes between them and an exact push-out after each round. The pins take part (within their reach):
   where the body's image crowds them together, or the push-out does, they spread out again instead of
   leaving an edge squashed (a re-simulation from one blows up).

All positions in world space, scene units. Nearest-point queries come from outside (Blender's
BVH tree in the add-on, the exact brute force in tests) through :class:`~.collision.BodySurface`.
:func:`fit_cloth` is stepwise (core/steps.py): it yields between its steps, :func:`fit_steps`
times, so that the add-on shows its progress and can stop it.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .binding import Binding
from .body_oriented import body_oriented_cloth
from .collision import BodySurface, Proximity, push_onto_contact_planes, push_out_of_body
from .local_maps import affine_fit, apply_maps, local_maps, map_neighbours, neighbour_steps, polar_stretch
from .mesh import edge_lengths
from .steps import NamedSteps
from .strain import EdgeLengths

#: The fitted cloth keeps at least this distance from the target body (scene units), whatever
#: the source cloth's own smallest distance to its body is.
MIN_CLEARANCE = 1e-3
#: A cloth vertex rests on the body up to this many times the source cloth's smallest distance
#: to its body, and hangs from this many on (smoothly between).
SUPPORT_DISTANCES = (2.0, 5.0)
#: How strongly a resting vertex is held where its map takes it, against its edges' directions
#: (an edge weighs 1); a pinned vertex this many times more where the binding puts it.
ANCHOR_WEIGHT = 10.0
PIN_WEIGHT = 100.0
#: How strongly a resting vertex is held along up where its map takes it, relative to across:
#: barely (its height comes from its graded lengths down from the pins), but some, so that a cloth
#: pinned nowhere is placed at the heights its maps give it, as a whole.
VERTICAL_HOLD = 0.01
#: How far the edge-length passes may move a pinned vertex from where the binding puts it, in
#: graded edge lengths (their median): enough to spread pins that the body's image crowds
#: together (the bench's wide man squashed a waistband edge to a fifth), not to slide them off.
PIN_REACH = 1.0
#: Conjugate-gradient iterations placing the cloth (:func:`solve_positions`).
SOLVE_ITERATIONS = 2000
#: Rounds of edge-length passes, each followed by pushes out of the body.
RELAX_ROUNDS = 12
#: Accelerated edge-length passes per round.
RELAX_PASSES = 10
#: Vertices within this many clearances of the body get a contact plane in the passes.
CONTACT_MARGIN = 2.0


@dataclass(frozen=True)
class FitResult:
    """The fitted cloth and what it says of itself (world space, scene units)."""

    cloth: np.ndarray  #: (N, 3)
    graded_lengths: np.ndarray  #: (E,) the edge lengths the relaxation restores
    clearance: float  #: the distance kept from the target body
    signed_distance: np.ndarray  #: (N,) of the fitted cloth to the target body
    #: for the report: stretch (mean |len / graded - 1|), smallest distance, pinned, size and
    #: height ratios, the shortest edge (over its source length, relative to the median of that)
    facts: dict = field(default_factory=dict)


def across_basis(up: np.ndarray) -> np.ndarray:
    """An orthonormal basis (3, 2) of the plane across the unit ``up`` direction (3,)."""
    return np.linalg.svd(np.eye(3) - np.outer(up, up))[0][:, :2]


def height_ratio(source_body: np.ndarray, body_image: np.ndarray, up: np.ndarray) -> float:
    """How much taller the target body is than the source: the extent along ``up`` (3,, unit) of
    the source body's image (M, 3) over that of its vertices (M, 3). The one vertical scale a
    fit grades its garment by: what the correspondence says of the body's height is exact, while
    its local vertical scale wanders where the two skins slide differently over the hips (the
    demo's man: 0.84 there, 1.04 over the body) or where matching a wider body's surface spreads
    its bulges (the bench's wide man: 1.25 at the hips, 1.08 over the body)."""
    return float(np.ptp(body_image @ up)) / max(float(np.ptp(source_body @ up)), 1e-12)


def graded_stretch(linear: np.ndarray, up: np.ndarray, rise: float) -> np.ndarray:
    """The stretch (..., 3, 3) a garment is graded by, from the linear parts (..., 3, 3) of maps:
    as the maps stretch the body (without their turn, in the source's frame), but along the unit
    ``up`` direction (3,) by ``rise`` (:func:`height_ratio`). Rotation-free: a garment on a body
    turned or leaning is graded alike."""
    stretch = polar_stretch(linear)
    along = np.einsum("i,...ij,j->...", up, stretch, up)
    return stretch + (rise - along)[..., None, None] * np.outer(up, up)


def upright(linear: np.ndarray, up: np.ndarray, rise: float | None = None) -> np.ndarray:
    """The part (3, 3) of a linear map (3, 3) that keeps the ``up`` direction (3,) up: its turn
    about ``up`` only, and its stretch without what it couples between ``up`` and across it
    (along ``up``: ``rise`` where given, else the map's own).
    What hangs down under gravity still hangs down, and what is level stays level, whichever way
    the body leans; a body turned about ``up`` turns it."""
    up = up / np.linalg.norm(up)
    across = across_basis(up)
    u, _, vt = np.linalg.svd(across.T @ linear @ across)
    if np.linalg.det(u @ vt) < 0:
        u[:, -1] *= -1.0  # a turn, not a mirror
    turn = across @ (u @ vt) @ across.T + np.outer(up, up)
    stretch = polar_stretch(linear)
    level = across @ across.T
    return turn @ (level @ stretch @ level + float(up @ stretch @ up if rise is None else rise)
                   * np.outer(up, up))


# --- 3. resting and hanging --------------------------------------------------------------------


def support(distance: np.ndarray, near: float, far: float) -> np.ndarray:
    """How much (N,) each cloth vertex rests on the body, by its distance (N,) from it: 1 up to
    ``near``, 0 from ``far`` on, smoothly between."""
    t = np.clip((distance - near) / max(far - near, 1e-12), 0.0, 1.0)
    return 1.0 - t * t * (3.0 - 2.0 * t)


def solve_positions(edges: np.ndarray, vectors: np.ndarray, anchored: np.ndarray, weight: np.ndarray,
                    start: np.ndarray, iterations: int = SOLVE_ITERATIONS) -> np.ndarray:
    """Positions (N, 3) whose edges (E, 2) are nearest to ``vectors`` (E, 3) (``x_j - x_i`` for
    edge ``(i, j)``) while each vertex is held near ``anchored`` (N, 3) by its ``weight`` (N,),
    or (N, 3) a weight along each axis: least squares, by conjugate gradients (Jacobi
    preconditioned) from ``start`` (N, 3). Along each axis some weight must be positive, or the
    positions are free to move as a whole."""
    count = len(start)
    i, j = edges[:, 0], edges[:, 1]
    weight = weight if weight.ndim == 2 else weight[:, None]
    diagonal = np.bincount(edges.ravel(), minlength=count)[:, None] + weight

    def apply(x: np.ndarray) -> np.ndarray:  # (graph Laplacian + weights) x, all three axes at once
        return diagonal * x - np.stack([np.bincount(i, x[j, a], count) + np.bincount(j, x[i, a], count)
                                        for a in range(3)], axis=1)

    rhs = weight * anchored + np.stack(
        [np.bincount(j, vectors[:, a], count) - np.bincount(i, vectors[:, a], count) for a in range(3)],
        axis=1)
    x = start.copy()
    residual = rhs - apply(x)
    preconditioned = residual / diagonal
    direction = preconditioned
    product_before = np.vdot(residual, preconditioned)
    tolerance = 1e-24 * max(np.vdot(rhs, rhs), 1e-300)
    for _ in range(iterations):
        if np.vdot(residual, residual) <= tolerance:
            break
        applied = apply(direction)
        step = product_before / max(np.vdot(direction, applied), 1e-300)
        x += step * direction
        residual -= step * applied
        preconditioned = residual / diagonal
        product = np.vdot(residual, preconditioned)
        direction = preconditioned + (product / max(product_before, 1e-300)) * direction
        product_before = product
    return x


def carry(source_cloth: np.ndarray, cloth_edges: np.ndarray, maps: np.ndarray, supported: np.ndarray,
          hanging: np.ndarray, anchored: np.ndarray | None = None, up: np.ndarray = np.array([0.0, 0.0, 1.0]),
          rise: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The cloth (N, 3) where its vertices' ``maps`` (N, 3, 4) take it where it rests on the body
    (``supported`` (N,) 1), hanging from there where it does not (0): there each edge keeps its
    source direction, turned and stretched by ``hanging`` (3, 3). ``anchored`` (N, 3) holds the
    vertices where it is not NaN (pinned ones) there. Returns the cloth and its graded edge
    vectors (E, 3): the edges as resting and hanging want them.

    With ``rise`` (:func:`height_ratio`), the garment is graded along ``up`` by it: a resting
    edge keeps the direction its maps give it, its length graded (:func:`graded_stretch`), and a
    resting vertex is held where its map takes it across ``up`` only (:data:`VERTICAL_HOLD` of
    that along it), so that the cloth rests as far down the body as its graded lengths reach
    from the pins, not where the skins' correspondence drags it."""
    up = up / np.linalg.norm(up)
    i, j = cloth_edges[:, 0], cloth_edges[:, 1]
    mapped = apply_maps(maps, source_cloth)
    along = source_cloth[j] - source_cloth[i]
    rests = (0.5 * (supported[i] + supported[j]))[:, None]
    resting = mapped[j] - mapped[i]
    if rise is not None:
        stretch = graded_stretch(0.5 * (maps[i, :, :3] + maps[j, :, :3]), up, rise)
        length = np.linalg.norm(np.einsum("eij,ej->ei", stretch, along), axis=1)
        resting = resting * (length / np.maximum(np.linalg.norm(resting, axis=1), 1e-12))[:, None]
    vectors = rests * resting + (1.0 - rests) * (along @ hanging.T)
    # in a frame whose last axis is up: held across up and (VERTICAL_HOLD of it) along it
    frame = np.column_stack([across_basis(up), up])
    hold = ANCHOR_WEIGHT * supported[:, None] * np.array([1.0, 1.0, 1.0 if rise is None else VERTICAL_HOLD])
    weight = hold + 1e-9  # a cloth resting nowhere is still placed
    target = mapped
    if anchored is not None:
        held = ~np.isnan(anchored[:, 0])
        weight = np.where(held[:, None], ANCHOR_WEIGHT * PIN_WEIGHT, weight)
        target = np.where(held[:, None], anchored, mapped)
    placed = solve_positions(cloth_edges, vectors @ frame, target @ frame, weight, target @ frame)
    return placed @ frame.T, vectors


def within(points: np.ndarray, centres: np.ndarray, reach: float) -> np.ndarray:
    """``points`` (N, 3) moved back to within ``reach`` of their ``centres`` (N, 3), along the line
    between them, where they are further."""
    offset = points - centres
    distance = np.linalg.norm(offset, axis=1, keepdims=True)
    return centres + offset * np.minimum(1.0, reach / np.maximum(distance, 1e-300))


# --- 4-5. the whole fit ------------------------------------------------------------------------


def rest_clearance(source_signed_distance: np.ndarray, size_ratio: float = 1.0, solver_distance: float = 0.0
                   ) -> float:
    """The distance a fitted cloth keeps from the target body: the source cloth's smallest
    distance to its body (N,), scaled as the garment is (``size_ratio``, target over source),
    at least ``solver_distance`` (the distance a cloth solver keeps the cloth from the body:
    a fit closer than that would be pushed out in a re-simulation's first frame, and drift from
    the retarget from there on) and :data:`MIN_CLEARANCE`."""
    return max(float(np.min(source_signed_distance, initial=np.inf)) * size_ratio, solver_distance,
               MIN_CLEARANCE)


def fit_steps(cloth_vertices: int, body_vertices: int) -> int:
    """How many times :func:`fit_cloth` yields for a cloth and a source body of these sizes."""
    return neighbour_steps(cloth_vertices, body_vertices) + 3


def fit_cloth(source_cloth: np.ndarray, cloth_edges: np.ndarray, source_body: np.ndarray,
              body_image: np.ndarray, body_triangles: np.ndarray, source_surface: BodySurface,
              target: BodySurface, pinned: np.ndarray | None = None, pin_binding: Binding | None = None,
              clearance: float | None = None, solver_distance: float = 0.0,
              up: np.ndarray = np.array([0.0, 0.0, 1.0])) -> NamedSteps[FitResult]:
    """The target cloth for ``source_cloth`` (N, 3) with ``cloth_edges`` (E, 2).

    ``source_body`` (M, 3) and ``body_image`` (M, 3): the source body's vertices and where they
    lie on the target body (the target's own vertices when the bodies share their mesh, else see
    :func:`match_surface`); ``body_triangles`` (T, 3) the source body's; ``source_surface`` the
    source body with its nearest-point query, ``target`` the target body (its own mesh) with
    its. ``pinned`` (N,) bool and ``pin_binding`` (the pinned vertices, in order, bound to the
    source body) put the pinned vertices where the source's are on the body. ``clearance``:
    the distance kept from the target body (default :func:`rest_clearance`, at least
    ``solver_distance``, the cloth solver's collision distance); ``up`` (3,) the
    direction against gravity, along which hanging cloth hangs. Yields after each block of the
    maps' neighbour search, after the maps, after placing the cloth and after the push-out.
    """
    count = len(source_cloth)
    fixed = pinned if pinned is not None and pinned.any() else None
    near = yield from map_neighbours(source_cloth, source_body)
    maps = local_maps(source_cloth, source_body, body_image, near=near)
    yield "map the body near each cloth vertex"
    distance = source_surface.sample(source_cloth)[2]
    closest = max(float(np.min(distance, initial=np.inf)), MIN_CLEARANCE)
    supported = support(distance, *(closest * factor for factor in SUPPORT_DISTANCES))
    anchored = None
    if fixed is not None:
        supported[fixed] = 1.0
        coords = pin_binding.coords.copy()  # the distance from the body scaled as the map scales there
        coords[..., 2] *= np.cbrt(np.abs(np.linalg.det(maps[fixed, :, :3])))[:, None]
        anchored = np.full((count, 3), np.nan)
        anchored[fixed] = body_oriented_cloth(replace(pin_binding, coords=coords), body_image, body_triangles)
    # hanging cloth: turned and stretched as the body under the resting cloth is (one affine fit
    # over all of it: exact for an affine change of the body), upright
    index, weight = near
    rests = supported if supported.any() else np.ones(count)
    under = np.bincount(index.ravel(), (weight * rests[:, None]).ravel(), len(source_body))
    up = up / np.linalg.norm(up)
    rise = height_ratio(source_body, body_image, up)
    hanging = upright(affine_fit(source_body, body_image, under), up, rise)
    carried, vectors = carry(source_cloth, cloth_edges, maps, supported, hanging, anchored, up, rise)
    yield "place the cloth, resting and hanging"
    graded = np.linalg.norm(vectors, axis=1)
    size_ratio = float(np.exp(np.mean(np.log(np.maximum(graded, 1e-12) /
                                             np.maximum(edge_lengths(source_cloth, cloth_edges), 1e-12)))))
    if clearance is None:
        clearance = rest_clearance(distance, size_ratio, solver_distance)
    clearances = np.full(count, clearance)
    proximity = Proximity(target, carried)
    inside_before = int(np.count_nonzero(proximity.signed < 0))
    cloth = push_out_of_body(carried, proximity, clearances)
    edges = EdgeLengths(cloth_edges, count)
    margin = CONTACT_MARGIN * clearance
    reach = PIN_REACH * float(np.median(graded))
    for _ in range(RELAX_ROUNDS):
        cloth = edges.project_accelerated(cloth, graded, RELAX_PASSES)
        if fixed is not None:
            cloth[fixed] = within(cloth[fixed], anchored[fixed], reach)
        cloth = push_onto_contact_planes(cloth, proximity, clearances, margin)
        cloth = push_out_of_body(cloth, proximity, clearances)
    signed = proximity.update(cloth, np.inf)  # exact everywhere
    yield "push out of the body, edge lengths"
    scaled = edge_lengths(cloth, cloth_edges) / np.maximum(edge_lengths(source_cloth, cloth_edges), 1e-12)
    facts = {
        "clearance": clearance,
        "stretch": float(np.mean(np.abs(edge_lengths(cloth, cloth_edges) / np.maximum(graded, 1e-12) - 1.0))),
        "min_distance": float(np.min(signed, initial=np.inf)),
        "inside_before": inside_before,
        "pinned": int(np.count_nonzero(fixed)) if fixed is not None else 0,
        "resting": float(np.mean(supported)),
        "size_ratio": size_ratio,
        "height_ratio": rise,
        "shortest_edge": float(scaled.min() / np.median(scaled)),
    }
    return FitResult(cloth, graded, clearance, signed, facts)
