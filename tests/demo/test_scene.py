"""The demo scene builder (demo/scene.py and the modules it puts together) on reduced scenes: 8
frames, the coarse garment, low cloth quality, both targets; the skirt, then the top. Needs bpy
and the MakeHuman assets (fetch_assets' cache). Each scene is built once and saved; a test of a
scene reopens its file when another scene is loaded."""

from __future__ import annotations

from pathlib import Path

import bpy
import numpy as np
import pytest

from demo import makehuman as mh
from demo import scene as demo
from demo.fitting import REST_CLEARANCE, BodyDistance, fit_skirt, fit_top
from demo.skirt import grid_faces, skirt_topology, subdivide
from demo.top import catmull_clark, top_topology

FRAMES = 8
MID = 5
TARGETS = ("Man", "Child")
CHARACTER_NAMES = ("Woman", *TARGETS)


def _world(obj: bpy.types.Object, evaluated: bool = True) -> np.ndarray:
    """World positions of ``obj``'s evaluated (or original) mesh at the current frame."""
    if evaluated:
        obj = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = obj.data
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    matrix = np.array(obj.matrix_world)
    return co.reshape(-1, 3).astype(np.float64) @ matrix[:3, :3].T + matrix[:3, 3]


def _faces(mesh: bpy.types.Mesh) -> tuple[np.ndarray, np.ndarray]:
    starts = np.empty(len(mesh.polygons), dtype=np.int32)
    mesh.polygons.foreach_get("loop_start", starts)
    loops = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.loops.foreach_get("vertex_index", loops)
    return starts, loops


def _body_distance(obj: bpy.types.Object) -> BodyDistance:
    """Signed distance to the body's evaluated surface in world space at the current frame."""
    starts, loops = _faces(obj.data)
    assert np.all(np.diff(starts) == 4) and len(loops) == 4 * len(starts)
    return BodyDistance(_world(obj), loops.reshape(-1, 4))


def _cloths(label: str = "Skirt") -> list[str]:
    return [f"Woman {label}", *[f"{n} {label} (simulated)" for n in TARGETS]]


def _build(tmp_path_factory: pytest.TempPathFactory, garment: str, quality: int) -> dict:
    """Build and save a reduced scene; remember what the reload must give back."""
    path = tmp_path_factory.mktemp("demo") / f"demo-{garment}.blend"
    lines: list[str] = []
    result = demo.build_demo_scene(path, garment=garment, frames=FRAMES, subdivisions=0, targets=TARGETS,
                                   quality=quality, progress=lines.append)
    scene = bpy.context.scene
    scene.frame_set(MID)
    mid = {name: _world(bpy.data.objects[name]) for name in _cloths(demo.GARMENTS[garment])}
    scene.frame_set(1)
    return {"result": result, "path": path, "lines": lines, "mid": mid}


def _loaded(scene: dict) -> dict:
    if Path(bpy.data.filepath) != scene["path"]:
        bpy.ops.wm.open_mainfile(filepath=str(scene["path"]))
    bpy.context.scene.frame_set(1)
    return scene


@pytest.fixture(scope="module")
def skirt_scene(tmp_path_factory: pytest.TempPathFactory) -> dict:
    return _build(tmp_path_factory, "skirt", 4)


@pytest.fixture
def built(skirt_scene: dict) -> dict:
    """The reduced skirt scene, loaded."""
    return _loaded(skirt_scene)


def test_report_and_names(built: dict) -> None:
    result: demo.DemoScene = built["result"]
    assert result.frame_start == 1 and result.frame_end == FRAMES and result.fps == 24
    assert bpy.context.scene.frame_end == FRAMES
    assert result.garment_vertices == 504 and result.garment_faces == 468
    assert set(result.sim_seconds_per_frame) == set(_cloths())
    assert all(s > 0 for s in result.sim_seconds_per_frame.values())
    assert result.build_seconds > 0 and built["path"].is_file()
    assert len(built["lines"]) >= len(CHARACTER_NAMES) + len(_cloths())
    for name in CHARACTER_NAMES:
        info = result.characters[name]
        coll = bpy.data.collections[name]
        expected = {name, f"{name} Rig", f"{name} Skirt"}
        if name != "Woman":
            expected.add(f"{name} Skirt (simulated)")
        assert {o.name for o in coll.objects} == expected
        assert (info.body, info.rig, info.skirt) == (name, f"{name} Rig", f"{name} Skirt")
        assert bpy.data.objects[info.rig].type == "ARMATURE"
        assert [m.type for m in bpy.data.objects[name].modifiers] == ["ARMATURE", "COLLISION"]
    assert [m.type for m in bpy.data.objects["Woman Skirt"].modifiers] == ["ARMATURE", "CLOTH"]
    for name in TARGETS:
        assert len(bpy.data.objects[f"{name} Skirt"].modifiers) == 0
        simulated = bpy.data.objects[f"{name} Skirt (simulated)"]
        assert [m.type for m in simulated.modifiers] == ["ARMATURE", "CLOTH"]
    # characters side by side along X, the child clearly smaller
    xs = [result.characters[n].location_x for n in CHARACTER_NAMES]
    assert np.all(np.diff(xs) > 0.8)
    assert result.characters["Child"].height < 1.1 < result.characters["Woman"].height
    assert bpy.context.scene.camera is not None


def test_bodies_closed(built: dict) -> None:
    for name in CHARACTER_NAMES:
        mesh = bpy.data.objects[name].data
        edges = np.empty(len(mesh.loops), dtype=np.int32)
        mesh.loops.foreach_get("edge_index", edges)
        assert np.all(np.bincount(edges, minlength=len(mesh.edges)) == 2), name


def test_target_garments_are_the_source_mesh(built: dict) -> None:
    source = bpy.data.objects["Woman Skirt"].data
    faces = _faces(source)
    for name in [f"{n} Skirt" for n in TARGETS] + _cloths()[1:]:
        mesh = bpy.data.objects[name].data
        assert len(mesh.vertices) == len(source.vertices)
        got = _faces(mesh)
        assert np.array_equal(got[0], faces[0]) and np.array_equal(got[1], faces[1]), name


def test_garments_outside_their_bodies_at_rest(built: dict) -> None:
    bpy.context.scene.frame_set(1)
    for name in CHARACTER_NAMES:
        body_distance = _body_distance(bpy.data.objects[name])
        # the source's garment 3 mm out at least; a target's, fitted by the add-on, most of the
        # clearance the fit kept (the source's, scaled as the garment is; measured here on the
        # body's quads, not the fit's triangles)
        least = 0.003 if name == "Woman" else 0.75 * built["result"].characters[name].rest_clearance
        for cloth in (f"{name} Skirt", f"{name} Skirt (simulated)"):
            if cloth in bpy.data.objects:
                dist, _ = body_distance.signed_distance(_world(bpy.data.objects[cloth], evaluated=False))
                assert dist.min() > least > 0.001, (cloth, dist.min())
        pinned = bpy.data.objects[f"{name} Skirt"].vertex_groups["pin"]
        obj = bpy.data.objects[f"{name} Skirt"]
        z = _world(obj, evaluated=False)[:, 2]
        pin = np.array([any(g.group == pinned.index for g in v.groups) for v in obj.data.vertices])
        assert 0 < pin.sum() < len(pin) / 4 and z[pin].min() > np.median(z), name  # the waistband


def test_rest_pose_at_frame_1(built: dict) -> None:
    bpy.context.scene.frame_set(1)
    for name in CHARACTER_NAMES:
        obj = bpy.data.objects[name]
        assert np.abs(_world(obj) - _world(obj, evaluated=False)).max() < 1e-5, name
    skirt = bpy.data.objects["Woman Skirt"]
    assert np.abs(_world(skirt) - _world(skirt, evaluated=False)).max() < 1e-5


def test_dance_moves_every_body_the_same_way(built: dict) -> None:
    scene = bpy.context.scene
    rigs = [bpy.data.objects[f"{n} Rig"] for n in CHARACTER_NAMES]
    ends = ("foot.L", "foot.R", "wrist.L", "wrist.R")
    scene.frame_set(1)
    rest = {r.name: {b: np.array(r.pose.bones[b].head) for b in ends} for r in rigs}
    rest_bodies = {n: _world(bpy.data.objects[n]) for n in CHARACTER_NAMES}
    moved_feet = 0.0
    for frame in range(2, FRAMES + 1):
        scene.frame_set(frame)
        ref = rigs[0].pose.bones
        for rig in rigs[1:]:
            for bone in rig.pose.bones:
                assert np.allclose(bone.rotation_quaternion, ref[bone.name].rotation_quaternion, atol=1e-6)
        woman = rigs[0]
        feet = [np.linalg.norm(np.array(woman.pose.bones[b].head) - rest[woman.name][b]) for b in ends[:2]]
        moved_feet = max(moved_feet, *feet)
        # the hips translation (pose space) scales with height
        heights = [built["result"].characters[n].height for n in CHARACTER_NAMES]
        for rig, h in zip(rigs[1:], heights[1:]):
            assert np.allclose(np.array(rig.pose.bones["root"].location) / h,
                               np.array(woman.pose.bones["root"].location) / heights[0], atol=1e-6)
    assert moved_feet > 0.02
    scene.frame_set(MID)
    for rig, h in zip(rigs, heights):
        hands = max(np.linalg.norm(np.array(rig.pose.bones[b].head) - rest[rig.name][b]) for b in ends[2:])
        assert hands > 0.02 * h / heights[0], rig.name
    for name in CHARACTER_NAMES:
        assert np.linalg.norm(_world(bpy.data.objects[name]) - rest_bodies[name], axis=1).max() > 0.03
    # the rest pose is held at frames 1 and 2
    scene.frame_set(2)
    for name in CHARACTER_NAMES:
        assert np.abs(_world(bpy.data.objects[name]) - rest_bodies[name]).max() < 1e-5


def test_source_sim_moves_and_stays_outside(built: dict) -> None:
    scene = bpy.context.scene
    skirt, body = bpy.data.objects["Woman Skirt"], bpy.data.objects["Woman"]
    scene.frame_set(1)
    rest = _world(skirt)
    for frame in range(2, FRAMES + 1):
        scene.frame_set(frame)
        cloth = _world(skirt)
        dist, _ = _body_distance(body).signed_distance(cloth)
        assert np.mean(dist < -0.001) < 0.02, (frame, np.mean(dist < -0.001))
        assert dist.min() > -0.02, frame
    assert np.linalg.norm(cloth - rest, axis=1).max() > 0.01
    assert np.linalg.norm(cloth - rest, axis=1).min() > 0.0  # everything moves, the waistband too


def test_garment_resolutions() -> None:
    char = mh.build_character(**vars(demo.CHARACTERS["Woman"]))
    knee = char.skeleton.head("lowerleg01.L")[2]
    topology = skirt_topology(char.skirt, knee)
    assert topology.shape == (14, 36)
    counts = {s: fit_skirt(char, topology, s) for s in (0, 1)}
    assert [len(counts[s].vertices) for s in (0, 1)] == [504, 1944]
    g = counts[1]
    assert g.faces.shape == (1872, 4) and g.faces.max() == len(g.vertices) - 1
    # skin weights sum to one; the hem flares out to about FLARE x the hips' half-width
    total = np.zeros(len(g.vertices))
    for idx, w in g.weights.values():
        np.add.at(total, idx, w)
    assert np.allclose(total, 1.0)
    rows, cols = g.grid_shape
    grid = g.vertices.reshape(rows, cols, 3)
    axis = grid[0, :, :2].mean(axis=0)
    hem = np.linalg.norm(grid[-1, :, :2] - axis, axis=1).mean()
    hips = np.linalg.norm(grid[: rows // 2, :, :2] - axis, axis=-1).max()
    assert 1.2 < hem / hips < 1.5
    # outward normals: the first quad corner's normal points away from the axis
    v = g.vertices[g.faces]
    n = np.cross(v[:, 1] - v[:, 0], v[:, 3] - v[:, 0])
    radial = v[:, 0, :2] - axis
    assert np.mean(np.einsum("ij,ij->i", n[:, :2], radial) > 0) > 0.99


def test_saved_file_plays_the_baked_cloth(built: dict) -> None:
    """Last: reopens the file."""
    bpy.ops.wm.open_mainfile(filepath=str(built["path"]))
    scene = bpy.context.scene
    assert (scene.frame_start, scene.frame_end) == (1, FRAMES)
    scene.frame_set(MID)
    for name, before in built["mid"].items():
        cache = bpy.data.objects[name].modifiers["Cloth"].point_cache
        assert cache.is_baked, name
        assert np.abs(_world(bpy.data.objects[name]) - before).max() < 1e-6, name


# --------------------------------------------------------------------------------------------
# The top (garment="top"): the same reduced scene, coarse (1049 vertices), cloth quality 6
# --------------------------------------------------------------------------------------------

TOPS = ["Woman Top", *[f"{n} Top" for n in TARGETS], *_cloths("Top")[1:]]


@pytest.fixture(scope="module")
def top_scene(tmp_path_factory: pytest.TempPathFactory) -> dict:
    # quality 6: at 4 the elbow cuff is pushed into the forearm by this squeezed, fast dance
    return _build(tmp_path_factory, "top", 6)


@pytest.fixture
def top(top_scene: dict) -> dict:
    """The reduced top scene, loaded."""
    return _loaded(top_scene)


def _pinned(obj: bpy.types.Object) -> np.ndarray:
    group = obj.vertex_groups["pin"].index
    return np.array([any(g.group == group for g in v.groups) for v in obj.data.vertices])


def test_top_report_and_names(top: dict) -> None:
    result: demo.DemoScene = top["result"]
    assert result.frame_end == FRAMES and bpy.context.scene.frame_end == FRAMES
    assert result.garment_vertices == 1049 and result.garment_faces == 1008
    assert set(result.sim_seconds_per_frame) == set(_cloths("Top"))
    assert top["path"].is_file()
    for name in CHARACTER_NAMES:
        info = result.characters[name]
        expected = {name, f"{name} Rig",
                    f"{name} Top"} | ({f"{name} Top (simulated)"} if name != "Woman" else set())
        assert {o.name for o in bpy.data.collections[name].objects} == expected
        assert info.skirt == info.garment == f"{name} Top"
        assert info.skirt_simulated == info.garment_simulated == (None if name == "Woman"
                                                                  else f"{name} Top (simulated)")
        assert 0.006 <= info.rest_clearance < 0.012, (name, info.rest_clearance)
    assert [m.type for m in bpy.data.objects["Woman Top"].modifiers] == ["ARMATURE", "CLOTH"]
    for name in TARGETS:
        assert len(bpy.data.objects[f"{name} Top"].modifiers) == 0
        simulated = bpy.data.objects[f"{name} Top (simulated)"]
        assert [m.type for m in simulated.modifiers] == ["ARMATURE", "CLOTH"]
    assert not any(name.endswith("Skirt") for name in bpy.data.objects.keys())
    with pytest.raises(ValueError):
        demo.build_demo_scene(garment="dress")


def test_top_is_the_same_mesh_everywhere(top: dict) -> None:
    source = bpy.data.objects["Woman Top"].data
    faces = _faces(source)
    assert len(mh.boundary_loops(faces[1].reshape(-1, 4))) == 4  # neck, hem, two cuffs
    pin = _pinned(bpy.data.objects["Woman Top"])
    for name in TOPS[1:]:
        obj = bpy.data.objects[name]
        got = _faces(obj.data)
        assert len(obj.data.vertices) == len(source.vertices), name
        assert np.array_equal(got[0], faces[0]) and np.array_equal(got[1], faces[1]), name
        assert np.array_equal(_pinned(obj), pin), name


def test_top_loose_and_outside_at_rest_pinned_at_the_shoulders(top: dict) -> None:
    for name in CHARACTER_NAMES:
        body = bpy.data.objects[name]
        body_distance = _body_distance(body)
        obj = bpy.data.objects[f"{name} Top"]
        rest = _world(obj, evaluated=False)
        dist, _ = body_distance.signed_distance(rest)
        # loose: 1.5-3 cm on the source; a target's, fitted by the add-on, as much as its size
        # scales that (its height against the source's)
        scale = (1.0 if name == "Woman"
                 else top["result"].characters[name].height / top["result"].characters["Woman"].height)
        assert dist.min() > 0.005 * min(scale, 1.0), (name, dist.min())
        assert 0.015 * scale < np.median(dist) < 0.03 * scale, (name, np.median(dist))
        sim = bpy.data.objects.get(f"{name} Top (simulated)")
        if sim is not None:
            assert np.abs(_world(sim, evaluated=False) - rest).max() < 1e-6
        # pinned: the neckline and shoulder tops, above the chest; hem and cuffs free
        pin = _pinned(obj)
        z = rest[:, 2]
        assert 0.05 < pin.mean() < 0.25, (name, pin.mean())
        ground = _world(body, evaluated=False)[:, 2].min()
        height = top["result"].characters[name].height
        assert np.quantile(z[pin] - ground, 0.05) > 0.75 * height, name
        assert z[pin].min() > np.quantile(z, 0.7), name
        starts, loops = _faces(obj.data)
        for loop in mh.boundary_loops(loops.reshape(-1, 4)):
            if z[loop].mean() < z[pin].min():  # the hem and the cuffs
                assert not pin[loop].any(), name
            else:  # the neckline
                assert pin[loop].all(), name


def test_top_sims_move_stay_outside_and_follow_at_the_pins(top: dict) -> None:
    scene = bpy.context.scene
    pin = _pinned(bpy.data.objects["Woman Top"])
    rest = {c: _world(bpy.data.objects[c]) for c in _cloths("Top")}
    for frame in range(2, FRAMES + 1):
        scene.frame_set(frame)
        for cloth, name in zip(_cloths("Top"), CHARACTER_NAMES):
            obj = bpy.data.objects[cloth]
            co = _world(obj)
            dist, _ = _body_distance(bpy.data.objects[name]).signed_distance(co)
            assert np.mean(dist < -0.001) < 0.02 and dist.min() > -0.02, (cloth, frame, dist.min())
            if frame == FRAMES:
                moved = np.linalg.norm(co - rest[cloth], axis=1)
                assert moved.max() > 0.01 and moved[pin].min() > 0.0, cloth
                assert np.median(dist[pin]) > 0.01, cloth  # the pinned part rides on the body
                # the pinned part is where the armature alone puts it
                modifier = obj.modifiers["Cloth"]
                modifier.show_viewport = False
                skinned = _world(obj)
                modifier.show_viewport = True
                assert np.abs(co[pin] - skinned[pin]).max() < 1e-4, cloth
                assert np.linalg.norm(co[~pin] - skinned[~pin], axis=1).max() > 0.005, cloth


def test_top_resolutions_and_subdivision() -> None:
    char = mh.build_character(**vars(demo.CHARACTERS["Woman"]))
    topology = top_topology(char)
    assert len(topology.vertices) == 1049 and topology.faces.shape == (1008, 4)
    assert np.all(np.diff(topology.vertices) > 0) and topology.vertices.max() < char.tights.n_verts
    g = fit_top(char, topology, 1)
    assert len(g.vertices) == 4116 and g.faces.shape == (4032, 4) and g.grid_shape is None
    assert g.clearance.min() >= REST_CLEARANCE - 1e-4
    total = np.zeros(len(g.vertices))
    for idx, w in g.weights.values():
        np.add.at(total, idx, w)
    assert np.allclose(total, 1.0)
    assert 0.05 < g.pin.mean() < 0.25
    # outward faces: the normal points away from the body
    _, normal = BodyDistance(char.body.vertices, char.body.faces).signed_distance(g.vertices[g.faces[:, 0]])
    v = g.vertices[g.faces]
    n = np.cross(v[:, 1] - v[:, 0], v[:, 3] - v[:, 0])
    assert np.mean(np.einsum("ij,ij->i", n, normal) > 0) > 0.97  # (the nearest body point is on
    # the other side of the armpit for a few)
    # the general Catmull-Clark step is the skirt's tensor-product one on the skirt's grid
    rings = skirt_topology(char.skirt, char.skeleton.head("lowerleg01.L")[2]).rings
    grid = char.skirt.vertices[rings]
    fine, quads = catmull_clark(grid.reshape(-1, 3), grid_faces(*rings.shape))
    expected = subdivide(grid, 1).reshape(-1, 3)
    order = np.lexsort(np.round(fine, 9).T)
    assert np.allclose(fine[order], expected[np.lexsort(np.round(expected, 9).T)], atol=1e-12)
    assert quads.shape == (4 * 468, 4) and quads.max() == len(fine) - 1


def test_top_saved_file_plays_the_baked_cloth(top: dict) -> None:
    bpy.ops.wm.open_mainfile(filepath=str(top["path"]))
    bpy.context.scene.frame_set(MID)
    for name, before in top["mid"].items():
        assert bpy.data.objects[name].modifiers["Cloth"].point_cache.is_baked, name
        assert np.abs(_world(bpy.data.objects[name]) - before).max() < 1e-6, name
