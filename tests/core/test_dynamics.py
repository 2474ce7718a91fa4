"""The guided dynamics pass (core/dynamics.py, dynamics_model.py): checked against computations of
its own (a free fall's recurrence, brute-force distances, energies), and its numpy twin against
the compiled kernels."""

from __future__ import annotations

import numpy as np
import pytest

from cloth_retarget.core import compiled, dynamics, dynamics_solver
from cloth_retarget.core.collision import BodySurface, BruteForceSurface
from cloth_retarget.core.dynamics_model import ClothModel, Material, hinge_angles
from cloth_retarget.core.topology import Topology

from brute_force import signed_distances  # the tests' own helpers (tests/ is on pytest's pythonpath)
from shapes import uv_sphere

DT = 1.0 / 24.0
KERNELS = compiled.load()
needs_kernels = pytest.mark.skipif(KERNELS is None, reason="numba is not available here")


def sheet(rows: int, cols: int, spacing: float, origin=(0.0, 0.0, 0.0), vertical: bool = False
          ) -> tuple[np.ndarray, Topology]:
    """A flat grid of quads: positions (rows * cols, 3) row by row (along x, rows along y, or down
    -z where ``vertical``), its topology."""
    u, w = np.meshgrid(np.arange(cols) * spacing, np.arange(rows) * spacing)
    flat = np.zeros(rows * cols)
    positions = (np.stack([u.ravel(), flat, -w.ravel()], axis=1) if vertical
                 else np.stack([u.ravel(), w.ravel(), flat], axis=1)) + np.asarray(origin)
    index = np.arange(rows * cols).reshape(rows, cols)
    quads = np.stack([index[:-1, :-1], index[:-1, 1:], index[1:, 1:], index[1:, :-1]], axis=-1).reshape(-1, 4)
    edges = np.concatenate([quads[:, [0, 1]], quads[:, [1, 2]], quads[:, [2, 3]], quads[:, [3, 0]]])
    sizes, starts = np.full(len(quads), 4), 4 * np.arange(len(quads))
    return positions, Topology.from_polygons(len(positions), sizes, starts, quads.ravel(), edges)


def sphere_obstacle(radius: float, center, n: int, clearance: float = 0.005):
    positions, triangles = uv_sphere(radius, 12, 24, center)
    used, triangles = np.unique(triangles, return_inverse=True)  # without the vertices no triangle uses
    positions, triangles = positions[used], triangles.reshape(-1, 3)
    surface = BodySurface(positions, triangles, BruteForceSurface(positions, triangles))
    return [(surface, np.full(n, clearance))], positions, triangles


def run(model: ClothModel, frames: int, guide: np.ndarray | None = None, obstacles=(), solve=None, **options):
    """The states of ``frames`` steps from rest on ``guide`` (the rest shape by default)."""
    guide = model.rest if guide is None else guide
    state = dynamics.start(model, guide)
    states = [state]
    for _ in range(frames):
        if solve is None:
            state = dynamics.step(model, state, guide, obstacles, DT, **options)
        else:
            state = dynamics._step(model, state, guide, obstacles, DT, options.get("guide_time", np.inf),
                                   options["substeps"], solve)
        states.append(state)
    return states


def test_a_free_fall_is_the_steps_recurrence_and_newtons_fall_in_frames():
    """Nothing holds the cloth: every vertex falls as v <- (v + h g) / (1 + h c / m), x <- x + h v
    per step of h frames (air damping c kg/frame, Blender's gravity g / 1000 m/frame2)."""
    positions, topology = sheet(4, 4, 0.05, origin=(0.0, 0.0, 3.0))
    material = Material(air_damping=2.0)
    model = ClothModel.build(positions, topology, material)
    frames, substeps = 12, 20
    state = run(model, frames, substeps=substeps)[-1]
    h, g, c = 1.0 / substeps, -9.81e-3, 0.02
    z, v = 0.0, 0.0
    for _ in range(frames * substeps):
        v = (v + h * g) / (1.0 + h * c / material.mass)
        z += h * v
    assert np.abs(state.positions[:, 2] - (3.0 + z)).max() < 1e-12
    assert np.abs(state.velocities[:, 2] - v / DT).max() < 1e-10
    no_air = ClothModel.build(positions, topology, Material(air_damping=0.0))
    undamped = run(no_air, frames, substeps=substeps)[-1]
    newton = 0.5 * g * frames**2  # m, the frame being Blender's unit of time
    # the steps fall h g t / 2 further than Newton (x <- x + h v after v <- v + h g)
    assert abs(undamped.positions[0, 2] - 3.0 - newton - 0.5 * h * g * frames) < 1e-10
    assert np.allclose(undamped.positions[:, :2], positions[:, :2], atol=1e-12)


def test_a_pinned_sheet_settles_hanging_below_its_pins_stretched_little():
    positions, topology = sheet(16, 12, 0.03, origin=(0.0, 0.0, 1.0), vertical=True)
    pinned = np.zeros(len(positions), dtype=bool)
    pinned[:12] = True  # the top row
    model = ClothModel.build(positions, topology, Material(), pinned)
    final = run(model, 48)[-1]
    assert np.array_equal(final.positions[pinned], positions[pinned])
    assert np.all(final.positions[12:, 2] < 1.0) and np.abs(final.positions[:, 1]).max() < 1e-9
    assert np.linalg.norm(final.velocities, axis=1).max() < 0.01  # settled, m/s
    edges = topology.edges
    strain = np.abs(np.linalg.norm(final.positions[edges[:, 1]] - final.positions[edges[:, 0]], axis=1)
                    / np.linalg.norm(positions[edges[:, 1]] - positions[edges[:, 0]], axis=1) - 1.0)
    assert 0.0 < strain.mean() < 0.006 and strain.max() < 0.03


def test_a_long_pinned_strip_is_tethered_to_its_pins():
    """Each vertex of a strip hanging from its top row is tethered to the pin above it, at its
    column's rest length (the shortest path of springs), and the strip stays within its tethers."""
    rows, cols, spacing = 40, 4, 0.02
    positions, topology = sheet(rows, cols, spacing, origin=(0.0, 0.0, 1.0), vertical=True)
    pinned = np.zeros(len(positions), dtype=bool)
    pinned[:cols] = True
    model = ClothModel.build(positions, topology, Material(), pinned)
    row, column = np.divmod(np.arange(len(positions)), cols)
    assert np.array_equal(model.tether_anchors, np.where(pinned, -1, column))
    assert np.allclose(model.tether_lengths[~pinned], 1.01 * spacing * row[~pinned])
    final = run(model, 24)[-1]
    reach = np.linalg.norm(final.positions - positions[column], axis=1)
    assert np.all(reach[~pinned] <= model.tether_lengths[~pinned] + 1e-12)
    assert reach[-1] > spacing * (rows - 1)  # it does stretch, as far as its tether


def test_a_guide_time_of_zero_holds_the_cloth_on_its_guide_and_a_tiny_one_nearly():
    positions, topology = sheet(6, 6, 0.04, origin=(0.0, 0.0, 1.0))
    model = ClothModel.build(positions, topology, Material())
    state_held = state_pulled = dynamics.start(model, positions)
    for frame in range(1, 13):
        guide = positions + np.array([0.02 * frame, 0.0, 0.01 * np.sin(frame)])
        state_held = dynamics.step(model, state_held, guide, (), DT, guide_time=0.0)
        state_pulled = dynamics.step(model, state_pulled, guide, (), DT, guide_time=1e-4)
        assert np.array_equal(state_held.positions, guide)
        assert np.abs(state_pulled.positions - guide).max() < 1e-4
    free = dynamics.step(model, dynamics.start(model, positions), positions, (), DT)
    assert free.positions[:, 2].max() < 1.0  # no guide: it falls
    moving = dynamics.start(model, positions, positions - np.array([0.01, 0.0, 0.0]), DT)
    assert np.allclose(moving.velocities, [0.24, 0.0, 0.0]) and np.array_equal(moving.positions, positions)


@needs_kernels
def test_the_numpy_twin_moves_the_cloth_as_the_kernels_do():
    positions, topology = sheet(10, 10, 0.03, origin=(-0.135, -0.135, 0.3))
    pinned = np.zeros(len(positions), dtype=bool)
    pinned[[0, 9]] = True
    model = ClothModel.build(positions, topology, Material(bending_stiffness=5.0), pinned)
    obstacles, _, _ = sphere_obstacle(0.25, (0.0, 0.0, 0.0), len(positions))
    guide_time = np.where(np.arange(len(positions)) % 3 == 0, 0.2, np.inf)
    guide = positions + np.array([0.0, 0.0, -0.05])
    kernel = run(model, 30, guide, obstacles, KERNELS.dynamics.frame, substeps=10, guide_time=guide_time)
    twin = run(model, 30, guide, obstacles, dynamics_solver.frame, substeps=10, guide_time=guide_time)
    moved = np.abs(kernel[-1].positions - positions).max()
    assert moved > 0.05  # it fell onto the sphere
    for a, b in zip(kernel, twin):
        assert np.abs(a.positions - b.positions).max() < 1e-9
        assert np.abs(a.velocities - b.velocities).max() < 1e-7


def test_no_vertex_is_left_inside_a_sphere_or_a_box_moving_into_the_cloth():
    positions, topology = sheet(12, 12, 0.025, origin=(-0.1375, -0.1375, 0.22))
    model = ClothModel.build(positions, topology, Material())
    clearance = 0.005
    obstacles, sphere, sphere_triangles = sphere_obstacle(0.2, (0.0, 0.0, 0.0), len(positions), clearance)
    state = dynamics.start(model, positions)
    for _ in range(14):  # falls onto the sphere
        state = dynamics.step(model, state, positions, obstacles, DT)
        assert signed_distances(state.positions, sphere, sphere_triangles).min() > 0.5 * clearance
    box, box_triangles = cube(0.1)
    state = dynamics.start(model, positions)
    for frame in range(1, 11):  # a box rising through the cloth from below, 2 cm a frame
        moved_box = box + np.array([0.0, 0.0, 0.1 + 0.02 * frame])
        surface = BodySurface(moved_box, box_triangles, BruteForceSurface(moved_box, box_triangles))
        state = dynamics.step(model, state, positions, [(surface, np.full(len(positions), clearance))], DT)
        # outside, by at least half the clearance where the box's normals turn round its edges
        assert signed_distances(state.positions, moved_box, box_triangles).min() > 0.5 * clearance
    assert state.positions[:, 2].max() > 0.22 + 0.03  # lifted by the box


def test_a_thin_limb_moving_into_the_cloth_pushes_it_to_the_guides_side_not_through():
    """A slab 2 cm thick rises 1.5 cm into a sheet lying 2 mm over it: the sheet's vertices land
    nearer the slab's far face than its near one. The guide, above the slab, says which side is out."""
    positions, topology = sheet(6, 6, 0.02, origin=(-0.05, -0.05, 0.012))
    model = ClothModel.build(positions, topology, Material())
    slab, triangles = cube(0.1)
    slab = slab * np.array([1.0, 1.0, 0.1])  # 20 x 20 x 2 cm, its top at z = 0.01
    clearance = np.full(len(positions), 0.004)
    state = dynamics.start(model, positions)
    risen = slab + np.array([0.0, 0.0, 0.015])
    guide = positions + np.array([0.0, 0.0, 0.015 + 0.004])  # over the risen slab: outside it
    surface = BodySurface(risen, triangles, BruteForceSurface(risen, triangles))
    state = dynamics.step(model, state, guide, [(surface, clearance)], DT, guide_time=np.inf)
    assert state.positions[:, 2].min() > risen[:, 2].max(), "every vertex over the slab, none under it"


@pytest.mark.parametrize("twin", [False, True], ids=["kernels", "numpy twin"])
def test_cloth_squeezed_between_two_obstacles_is_not_flung_by_their_lifts(twin):
    """A sheet between two slabs 6 mm apart (an arm pressed on the torso), each wanting it 4 mm
    clear of it, so it can keep clear of neither: the contacts lift it back and forth every step.
    A lift is no speed: over a second the sheet stays still (under 5 cm/s; it starts at rest, its
    guide still) and between the slabs."""
    if not twin and KERNELS is None:
        pytest.skip("numba is not available here")
    positions, topology = sheet(6, 6, 0.02, origin=(-0.05, -0.05, 0.0))
    model = ClothModel.build(positions, topology, Material())
    slab, triangles = cube(0.1)
    slab = slab * np.array([1.0, 1.0, 0.1])  # 20 x 20 x 2 cm
    below, above = slab - [0.0, 0.0, 0.013], slab + [0.0, 0.0, 0.013]  # faces at z = -3 and +3 mm
    clearance = np.full(len(positions), 0.004)
    obstacles = [(BodySurface(box, triangles, BruteForceSurface(box, triangles)), clearance)
                 for box in (below, above)]
    solve = dynamics_solver.frame if twin else KERNELS.dynamics.frame
    states = run(model, 24, obstacles=obstacles, solve=solve, guide_time=dynamics.RESTING_TIME,
                 substeps=dynamics.steps_per_frame(model))
    fastest = max(np.linalg.norm(state.velocities, axis=1).max() for state in states)
    assert fastest < 0.05, fastest
    heights = np.concatenate([state.positions[:, 2] for state in states])
    assert -0.003 < heights.min() and heights.max() < 0.003


@pytest.mark.parametrize("height", [0.01, 1e-3, 1e-5])
def test_bending_damping_never_turns_a_squashed_hinge_back_faster_than_it_turned(height):
    """Two triangles on an edge 2 cm long, one squashed to ``height`` (as a fold squeezed flat): an
    angle's gradient grows as 1 / height, and explicit damping along it would overshoot, turning
    the hinge back faster than it turned (and faster again at the next update: a blow-up). Over
    the interval its force acts, the hinge's rate of turning that the force leaves (computed here
    from the forces, the corners' masses and their gradients) is never larger than it was."""
    x = np.array([[0.0, 0.0, 0.0], [0.02, 0.0, 0.0], [0.01, height, 0.0], [0.01, -0.01, 0.004]])
    hinges = np.array([[0, 1, 2, 3]])
    masses = np.full(4, 0.3 / 25)
    inverse_mass = 1.0 / masses
    v = np.zeros((4, 3))
    v[2] = [0.0, 0.0, 0.01]  # the squashed triangle's apex moving: the hinge turns
    stiffness, damping, interval = np.zeros(1), np.array([5e-4]), 1.0 / 4
    grads, turning = dynamics_solver.bend_shape(x, hinges, np.zeros(1), np.ones(1), stiffness)
    rate = np.einsum("ri,ri->", grads[0], v)
    arguments = (v, hinges, damping, stiffness, inverse_mass, interval)
    forces = [dynamics_solver.bend_forces(*arguments, grads, turning)]
    if KERNELS is not None:
        force = np.zeros((4, 3))
        KERNELS.dynamics.bend_forces(*arguments, grads.copy(), turning.copy(), force)
        forces.append(force)
    for force in forces:
        left = rate + interval * np.einsum("ri,ri->", grads[0], force * inverse_mass[:, None])
        assert abs(left) <= abs(rate) * (1 + 1e-9), (rate, left)


def test_vertices_thrown_far_faster_than_their_guide_are_put_back_on_it():
    """After a frame, a few vertices moving at 60 m/s (as a body's folded skin can throw them)
    beside a guide moving at 1 m/s are put back on their guide, moving as it does; the others
    keep their own motion; a cloth that fast all over has diverged, naming its fastest vertex."""
    positions, _ = sheet(12, 12, 0.03)
    guide_velocities = np.tile([1.0, 0.0, 0.0], (len(positions), 1))
    velocities = guide_velocities + [0.0, 0.0, 2.0]  # within three times the guide's speed plus 3 m/s
    velocities[[0, 1, 12]] = [0.0, 0.0, 60.0]
    velocities[1, 2] = 61.0
    moved = positions + 0.01
    calmed, calmed_velocities = dynamics._calmed(moved, velocities, positions, guide_velocities)
    thrown = np.zeros(len(positions), dtype=bool)
    thrown[[0, 1, 12]] = True
    assert np.array_equal(calmed[thrown], positions[thrown])
    assert np.array_equal(calmed_velocities[thrown], guide_velocities[thrown])
    assert np.array_equal(calmed[~thrown], moved[~thrown])
    assert np.array_equal(calmed_velocities[~thrown], velocities[~thrown])
    velocities[:, 2] = 60.0
    velocities[1, 2] = 61.0
    with pytest.raises(dynamics.DynamicsDiverged, match="diverged at vertex 1 "):
        dynamics._calmed(moved, velocities, positions, guide_velocities)


def cube(half: float) -> tuple[np.ndarray, np.ndarray]:
    """A closed cube of side 2 ``half`` about the origin, each face split in 8: positions,
    outward triangles."""
    corners = np.array([[x, y, z] for z in (-1, 1) for y in (-1, 1) for x in (-1, 1)], dtype=float) * half
    faces = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    positions, triangles = [corners], []
    for a, b, c, d in faces:  # a centre vertex per face, 4 triangles around it (closed, outward)
        centre = len(np.concatenate(positions))
        positions.append(corners[[a, b, c, d]].mean(axis=0, keepdims=True))
        triangles += [(a, b, centre), (b, c, centre), (c, d, centre), (d, a, centre)]
    return np.concatenate(positions), np.array(triangles, dtype=np.int64)


def test_the_same_inputs_give_the_same_bits():
    positions, topology = sheet(8, 8, 0.03, origin=(-0.1, -0.1, 0.25))
    model = ClothModel.build(positions, topology, Material())
    obstacles, _, _ = sphere_obstacle(0.2, (0.0, 0.0, 0.0), len(positions))
    first, second = run(model, 10, obstacles=obstacles), run(model, 10, obstacles=obstacles)
    assert all(np.array_equal(a.positions, b.positions) and np.array_equal(a.velocities, b.velocities)
               for a, b in zip(first, second))
    before = first[3]
    kept = before.positions.copy(), before.velocities.copy(), before.guide.copy()
    dynamics.step(model, before, positions + 0.01, obstacles, DT)  # a new state, the old one untouched
    after = before.positions, before.velocities, before.guide
    assert all(np.array_equal(a, b) for a, b in zip(kept, after))


@pytest.mark.parametrize("setting, value", [
    ("mass", 0.0), ("mass", -0.3), ("tension_stiffness", -1.0), ("air_damping", np.nan),
    ("shear_damping", np.inf), ("quality", 0), ("quality", 2.5), ("gravity", (0.0, np.nan, -9.81))])
def test_an_unusable_material_is_refused_naming_the_setting(setting, value):
    positions, topology = sheet(3, 3, 0.1)
    with pytest.raises(ValueError, match=f"cloth setting {setting} is"):
        ClothModel.build(positions, topology, Material(**{setting: value}))


def test_a_position_that_is_not_finite_is_refused_naming_the_vertex():
    positions, topology = sheet(4, 4, 0.1)
    model = ClothModel.build(positions, topology)
    guide = positions.copy()
    guide[7, 1] = np.nan
    with pytest.raises(ValueError, match="guide position of cloth vertex 7 is not finite"):
        dynamics.step(model, dynamics.start(model, positions), guide, (), DT)
    with pytest.raises(ValueError, match="guide time of cloth vertex 2 is -1.0"):
        dynamics.step(model, dynamics.start(model, positions), positions, (), DT,
                      guide_time=np.array([0.1, 0.1, -1.0] + [0.1] * 13))
    bad_rest = positions.copy()
    bad_rest[3] = np.inf
    with pytest.raises(ValueError, match="rest position of cloth vertex 3"):
        ClothModel.build(bad_rest, topology)


def test_a_step_that_diverges_says_at_which_vertex():
    positions, topology = sheet(4, 4, 0.1)
    positions = np.vstack([positions, [[0.5, 0.5, 0.0]]])  # vertex 16 in no polygon: nothing holds it
    topology = Topology.from_polygons(17, topology.polygon_sizes, 4 * np.arange(len(topology.polygon_sizes)),
                                      topology.corner_vertices, topology.edges)
    model = ClothModel.build(positions, topology)
    state = dynamics.start(model, positions)
    velocities = np.tile([0.0, 0.0, 50.0], (17, 1))
    velocities[16] = (0.0, 0.0, 5000.0)  # m/s: the whole cloth far faster than its still guide
    with pytest.raises(dynamics.DynamicsDiverged, match="diverged at vertex 16") as raised:
        dynamics.step(model, dynamics.State(state.positions, velocities, state.guide), positions, (), DT)
    assert raised.value.vertex == 16


def test_an_undamped_drop_onto_a_sphere_gains_no_energy():
    """Kinetic, gravity's, the springs' and the bending's energy (Blender's units: kg m2/frame2)
    of a cloth with no damping at all: lost on hitting the sphere, never gained back."""
    positions, topology = sheet(10, 10, 0.03, origin=(-0.135, -0.135, 0.3))
    undamped = Material(air_damping=0.0, tension_damping=0.0, compression_damping=0.0, shear_damping=0.0,
                        bending_damping=0.0)
    model = ClothModel.build(positions, topology, undamped)
    obstacles, _, _ = sphere_obstacle(0.2, (0.0, 0.0, 0.0), len(positions))
    g = 9.81e-3  # m/frame2
    energies = []
    for state in run(model, 40, obstacles=obstacles):
        v = state.velocities * DT  # m/frame
        ends = state.positions[model.springs]
        stretched = np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1) - model.rest_lengths
        stiffness = np.where(stretched >= 0.0, model.stretch_stiffness, model.compress_stiffness)
        angles, _ = hinge_angles(state.positions, model.hinges)
        kinetic = 0.5 * (model.masses * np.einsum("ij,ij->i", v, v)).sum()
        potential = (model.masses * g * state.positions[:, 2]).sum()
        springs = 0.5 * (stiffness * stretched**2).sum()
        bending = (model.bend_stiffness * (1.0 - np.cos(angles - model.rest_angles))).sum()
        energies.append(kinetic + potential + springs + bending)
    energies = np.array(energies)
    lost = energies[0] - energies.min()
    hit = int(np.argmax(energies < energies[0] - 0.5 * lost))
    assert lost > 0.01 and 3 < hit < 10  # it fell onto the sphere
    assert energies.max() <= energies[0] + 1e-12
    assert energies[hit:].max() < energies[hit] + 0.05 * lost


def test_guide_times_go_from_the_resting_time_to_the_hanging_time():
    times = dynamics.guide_times(np.array([1.0, 0.5, 0.0, 2.0, -1.0]))
    assert times[0] == pytest.approx(dynamics.RESTING_TIME)
    assert times[2] == pytest.approx(dynamics.HANGING_TIME)
    assert dynamics.RESTING_TIME < times[1] < dynamics.HANGING_TIME
    assert times[3] == pytest.approx(times[0]) and times[4] == pytest.approx(times[2])
