"""The compiled kernels (core/compiled/) against their independent twins: nearest points against
the brute force on bent quads, the passes against the numpy versions, a whole frame both ways;
and the loader (numba imported only when asked, the numpy path where it cannot be)."""

import os
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from cloth_retarget.core import compiled
from cloth_retarget.core.binding import bind
from cloth_retarget.core.body_oriented import body_oriented_cloth
from cloth_retarget.core.collision import (
    BodySurface,
    BruteForceHits,
    BruteForceSurface,
    Proximity,
    push_onto_contact_planes,
)
from cloth_retarget.core.compiled.surface import SurfaceTree
from cloth_retarget.core.mesh import unique_edges
from cloth_retarget.core.options import BindOptions, RetargetOptions
from cloth_retarget.core.retarget import RestState, Retargeter
from cloth_retarget.core.strain import EdgeLengths, NeighborMean

from shapes import cylinder_sleeve, uv_sphere

REPO = Path(__file__).resolve().parents[2]
KERNELS = compiled.load()
needs_kernels = pytest.mark.skipif(KERNELS is None,
                                   reason=f"numba is not installed here: {compiled.reason()}")


@contextmanager
def numpy_path():
    """The fallback, as where numba is missing: objects made inside use numpy (and keep it)."""
    os.environ[compiled.VARIABLE] = "numpy"
    compiled.reset()
    try:
        assert compiled.load() is None
        yield
    finally:
        del os.environ[compiled.VARIABLE]
        compiled.reset()
        assert (compiled.load() is None) == (KERNELS is None)


def bent_quads(rows=14, columns=18, seed=0):
    """A sheet of quads bent out of their planes, fan-triangulated as Topology does (c0, c1, c2),
    (c0, c2, c3): positions (M, 3), triangles (T, 3)."""
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(np.linspace(0, 1, columns), np.linspace(0, 0.8, rows))
    z = 0.15 * np.sin(6 * x) * np.cos(4 * y) + 0.02 * rng.standard_normal(x.shape)
    positions = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    index = np.arange(rows * columns).reshape(rows, columns)
    quads = np.stack([index[:-1, :-1], index[:-1, 1:], index[1:, 1:], index[1:, :-1]], axis=-1).reshape(-1, 4)
    return positions, np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])


def nearest_points(positions, triangles, triangle, barycentric):
    return np.einsum("nc,nci->ni", barycentric, positions[triangles[triangle]])


@needs_kernels
@pytest.mark.parametrize("seed", [0, 1])
def test_nearest_points_on_a_refitted_tree_are_the_brute_forces(seed):
    rest, triangles = bent_quads(seed=seed)
    rng = np.random.default_rng(seed + 10)
    moved = rest + rng.normal(scale=0.03, size=rest.shape)  # the tree was built on another shape
    points = rng.uniform([-0.2, -0.2, -0.3], [1.2, 1.0, 0.3], size=(1500, 3))
    query = SurfaceTree(KERNELS, rest, triangles).at(moved)
    expected = nearest_points(moved, triangles, *BruteForceSurface(moved, triangles)(points))
    for hint in (None, rng.integers(0, len(triangles), len(points))):  # a hint only bounds the search
        triangle, barycentric = query(points, hint)
        assert np.abs(nearest_points(moved, triangles, triangle, barycentric) - expected).max() < 1e-12
        assert np.allclose(barycentric.sum(axis=1), 1.0) and (barycentric > -1e-12).all()


@needs_kernels
def test_degenerate_triangles_give_finite_nearest_points_as_near_as_their_neighbours():
    positions, triangles = bent_quads(seed=3)
    quad = [[40, 41, 59, 58]]  # one quad collapsed onto its first corner: two triangles of zero area,
    positions[quad[0]] = positions[40]  # their neighbours slivers with two equal corners
    corners = positions[triangles]
    area = np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
    proper = triangles[area > 1e-12]
    points = np.random.default_rng(9).uniform([-0.2, -0.2, -0.3], [1.2, 1.0, 0.3], size=(800, 3))
    triangle, barycentric = SurfaceTree(KERNELS, positions, triangles).at(positions)(points)
    nearest = nearest_points(positions, triangles, triangle, barycentric)
    expected = nearest_points(positions, proper, *BruteForceSurface(positions, proper)(points))
    assert np.isfinite(nearest).all() and (area == 0).sum() >= 2
    assert np.abs(np.linalg.norm(nearest - points, axis=1)
                  - np.linalg.norm(expected - points, axis=1)).max() < 1e-12


@needs_kernels
def test_a_compiled_sample_is_body_surfaces_sample():
    body, triangles = uv_sphere(1.0, rings=16, segments=32)
    points = np.random.default_rng(2).normal(scale=0.8, size=(400, 3))
    brute = BodySurface(body, triangles, BruteForceSurface(body, triangles)).sample(points)
    fast = BodySurface(body, triangles, SurfaceTree(KERNELS, body, triangles).at(body)).sample(points)
    for mine, theirs in zip(fast[:3], brute[:3]):
        assert np.abs(mine - theirs).max() < 1e-12
    assert (fast[2] < 0).sum() == (np.linalg.norm(points, axis=1) < 0.99).sum()  # inside is negative


@needs_kernels
def test_a_compiled_proximity_update_queries_and_bounds_as_numpys():
    body, triangles = uv_sphere(1.0, rings=16, segments=32)
    rng = np.random.default_rng(4)
    points = rng.normal(size=(300, 3))
    moved = points + rng.normal(scale=0.05, size=points.shape)
    threshold = rng.uniform(0.0, 0.3, len(points))
    numpy_side = Proximity(BodySurface(body, triangles, BruteForceSurface(body, triangles)), points)
    compiled_side = Proximity(BodySurface(body, triangles, SurfaceTree(KERNELS, body, triangles).at(body)),
                              points)
    expected, got = numpy_side.update(moved, threshold), compiled_side.update(moved, threshold)
    assert np.abs(got - expected).max() < 1e-12
    assert compiled_side.queries == numpy_side.queries > len(points)
    assert np.abs(compiled_side.nearest - numpy_side.nearest).max() < 1e-12


@needs_kernels
def test_compiled_edge_passes_and_means_give_numpys_numbers():
    cloth, triangles = cylinder_sleeve(0.2, 0.4, rings=12, segments=24)
    edges = unique_edges(triangles)
    rng = np.random.default_rng(6)
    stretched = cloth * [1.1, 0.95, 1.2] + rng.normal(scale=0.005, size=cloth.shape)
    lengths = np.linalg.norm(cloth[edges[:, 1]] - cloth[edges[:, 0]], axis=1)
    fixed = np.zeros(len(cloth), dtype=bool)
    fixed[:24] = True
    values = rng.normal(size=(len(cloth), 3))
    fast_edges, fast_mean = EdgeLengths(edges, len(cloth), fixed), NeighborMean(edges, len(cloth))
    with numpy_path():
        slow_edges, slow_mean = EdgeLengths(edges, len(cloth), fixed), NeighborMean(edges, len(cloth))
    for passes in (1, 7):
        assert np.abs(fast_edges.project(stretched, lengths, passes)
                      - slow_edges.project(stretched, lengths, passes)).max() < 1e-14
    assert np.abs(fast_edges.project_accelerated(stretched, lengths, 20)
                  - slow_edges.project_accelerated(stretched, lengths, 20)).max() < 1e-14
    assert np.abs(fast_mean(values) - slow_mean(values)).max() < 1e-15
    smoothed = fast_mean.smooth(values, 5, fixed)
    assert np.abs(smoothed - slow_mean.smooth(values, 5, fixed)).max() < 1e-15
    assert np.array_equal(smoothed[fixed], values[fixed])


@needs_kernels
def test_compiled_contact_planes_and_body_oriented_step_give_numpys_numbers():
    body, body_triangles = uv_sphere(0.3, rings=16, segments=32)
    cloth, _ = uv_sphere(0.305, rings=10, segments=20)
    binding = bind(cloth, body, body_triangles, BindOptions(control_faces=4, max_distance=0.1))
    bent = body * [1.1, 0.9, 1.0] + 0.01 * np.sin(7 * body)
    fast = body_oriented_cloth(binding, bent, body_triangles)
    proximity = Proximity(BodySurface(bent, body_triangles, BruteForceSurface(bent, body_triangles)), fast)
    clearance = np.full(len(cloth), 0.01)
    pushed = push_onto_contact_planes(fast, proximity, clearance, 0.01)
    with numpy_path():
        assert np.abs(fast - body_oriented_cloth(binding, bent, body_triangles)).max() < 1e-15
        expected = push_onto_contact_planes(fast, proximity, clearance, 0.01)
    assert np.abs(pushed - expected).max() < 1e-15 and np.abs(pushed - fast).max() > 1e-3


@needs_kernels
def test_a_frame_compiled_is_the_numpy_frame():
    """The whole frame, every step, both ways on the same inputs (a smaller target body, the
    default options): the same cloth, both exact on the body's own triangles."""
    body, body_triangles = uv_sphere(0.3, rings=16, segments=32)
    cloth, cloth_triangles = uv_sphere(0.34, rings=10, segments=20)
    target_body, target_cloth = body * 0.8, cloth * 0.8
    options = BindOptions(control_faces=4, max_distance=0.1)
    source_binding = bind(cloth, body, body_triangles, options)
    target_binding = bind(target_cloth, target_body, body_triangles, options)
    rest_distance = BodySurface(target_body, body_triangles, BruteForceSurface(target_body, body_triangles)
                                ).sample(target_cloth)[2]
    rest = RestState(source_binding, target_binding, body_triangles, body_triangles, cloth_triangles,
                     unique_edges(cloth_triangles), cloth, target_cloth, rest_distance)
    rng = np.random.default_rng(8)
    moved_body = body + 0.01 * np.sin(5 * body)
    swinging = cloth + rng.normal(scale=0.02, size=cloth.shape)  # details that push into the body
    target = target_body + 0.008 * np.sin(5 * target_body)
    fast = Retargeter(rest, RetargetOptions(), BruteForceHits).frame(
        moved_body, swinging,
        BodySurface(target, body_triangles, SurfaceTree(KERNELS, target_body, body_triangles).at(target)))
    with numpy_path():
        slow = Retargeter(rest, RetargetOptions(), BruteForceHits).frame(
            moved_body, swinging,
            BodySurface(target, body_triangles, BruteForceSurface(target, body_triangles)))
    assert slow.inside_before > 0 and fast.inside_before == slow.inside_before
    assert np.abs(fast.cloth - slow.cloth).max() < 1e-9
    assert np.abs(fast.signed_distance - slow.signed_distance).max() < 1e-9


def test_switched_off_the_numpy_path_runs_and_says_why():
    with numpy_path():
        assert compiled.status().startswith("numpy path") and compiled.VARIABLE in compiled.reason()
        assert list(compiled.compile_all()) == []


def run_python(code: str, **environment: str) -> str:
    env = {**os.environ, **environment}
    done = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True, text=True,
                          check=True)
    return done.stdout.strip()


def test_without_numba_the_loader_gives_the_numpy_path_and_the_reason():
    code = ("import sys; sys.modules['numba'] = None\n"  # as where numba is not installed
            "from cloth_retarget.core import compiled\n"
            "print(compiled.load() is None, compiled.reason())")
    hidden, reason = run_python(code).split(" ", 1)
    assert hidden == "True" and reason.startswith("numba could not be imported (ModuleNotFoundError")


def test_the_core_imports_numba_only_when_the_kernels_are_asked_for():
    code = ("import sys\n"
            "from cloth_retarget.core import retarget, fit, drape, compiled\n"
            "before = 'numba' in sys.modules\n"
            "compiled.load()\n"
            "print(before, 'numba' in sys.modules)")
    assert run_python(code) == f"False {KERNELS is not None}"


@needs_kernels
def test_compiling_reports_each_kernel_and_keeps_them_in_the_cache(tmp_path):
    code = ("from cloth_retarget.core import compiled\n"
            "print(list(compiled.compile_all()))")
    steps = eval(run_python(code, NUMBA_CACHE_DIR=str(tmp_path)))
    assert [done for done, _ in steps] == list(range(1, len(steps) + 1)) and steps[-1][1] == len(steps) > 5
    assert list(tmp_path.rglob("*.nbi")), "numba's cache is empty"
