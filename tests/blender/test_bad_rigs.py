"""Rigs and garments of unusual make: each works, checked against a computation of its own, or is
refused in one line naming the object, with nothing written.

The source skirt here is skinned to the woman's rig as her body is (``skin_by_height``), so where
it should go is known without the product: the target skirt skinned alike to the target's rig,
or, for a target that is the source under an affine map A, A applied to the source skirt.
"""

from __future__ import annotations

import math

import bpy
import numpy as np
import pytest
from mathutils import Vector

from cloth_retarget.blender import binding_store, runs
from cloth_retarget.blender.mesh_io import MeshSample, local_positions
from cloth_retarget.blender.settings import job_from_scene
from cloth_retarget.blender.stages import Driver
from cloth_retarget.cli import command as cli
from cloth_retarget.core.pc2 import read_pc2

import blender_scene
from blender_scene import FRAMES
from brute_force import fan_triangles, inside_by_parity

WOMAN, CHILD = 1.6, 1.0  #: the bodies' heights (blender_scene.build)
#: The target skirt skinned to the child's rig as the body is, against the retarget: how far
#: they may part. The skirt hangs 2.5 cm off the body; the body-oriented cloth carries that
#: offset along the body's normals, the skinned one turns it with the bones: 2 mm at the
#: frames' largest bend, for motions of 12 cm.
SKINNED_TOLERANCE = 0.005


def skinned_source(objects: dict[str, bpy.types.Object]) -> bpy.types.Object:
    """The source skirt moved by the woman's rig as her body is, instead of its captured cache."""
    cloth = objects["source_cloth"]
    cloth.modifiers.clear()
    blender_scene.skin_by_height(cloth, bpy.data.objects["Woman rig"], WOMAN)
    return cloth


def swinging(cloth: bpy.types.Object) -> None:
    """A swing the body does not explain (a detail to carry): a shape key sliding the hem 3 cm
    sideways and back, before the skinning."""
    cloth.shape_key_add(name="Basis")
    key = cloth.shape_key_add(name="swing")
    for vertex, moved in zip(cloth.data.vertices, key.data):
        below = (0.8 - vertex.co.z) / 0.35
        moved.co = vertex.co + Vector((0.03 * below, 0.01 * below, 0.0))
    for frame in range(FRAMES[0], FRAMES[1] + 1):
        key.value = max(0.0, math.sin((frame - FRAMES[0]) / 3.0))
        key.keyframe_insert("value", frame=frame)


def world_at(obj: bpy.types.Object, frame: int) -> np.ndarray:
    bpy.context.scene.frame_set(frame)
    return MeshSample.read(obj, bpy.context.evaluated_depsgraph_get()).world


def retarget(objects: dict[str, bpy.types.Object], output: str) -> tuple[np.ndarray, list[str]]:
    """Retarget ``objects`` into ``output``: the PC2's samples (F, N, 3) and the run's warnings."""
    blender_scene.configure(objects, output)
    report = Driver(runs.retarget(job_from_scene(bpy.context.scene))).run()
    return read_pc2(output)[0].astype(np.float64), report.warnings


def assert_outside_the_body(cloth_world: np.ndarray, body: bpy.types.Object, frame: int) -> None:
    """No vertex of ``cloth_world`` inside ``body`` at ``frame``, by the parity of a ray's crossings."""
    triangles = fan_triangles([tuple(polygon.vertices) for polygon in body.data.polygons])
    inside = inside_by_parity(cloth_world, world_at(body, frame), triangles)
    assert not inside.any(), f"vertices {np.flatnonzero(inside)} inside '{body.name}' at frame {frame}"


def assert_follows_the_child(samples: np.ndarray, objects: dict[str, bpy.types.Object]) -> None:
    """Rest frame the target cloth as made; every frame the target cloth skinned to the child's
    rig as the body is, within :data:`SKINNED_TOLERANCE`, and outside the child's body."""
    target = objects["target_cloth"]
    assert np.abs(samples[0] - local_positions(target.data)).max() < 1e-3, "rest frame: the cloth as made"
    expected = bpy.data.objects.new("Skirt.child skinned", target.data.copy())  # not playing the PC2
    bpy.context.scene.collection.objects.link(expected)
    blender_scene.skin_by_height(expected, bpy.data.objects["Child rig"], CHILD)
    moved = 0.0
    for index, frame in enumerate(range(FRAMES[0], FRAMES[1] + 1)):
        skinned = world_at(expected, frame)
        parted = np.linalg.norm(samples[index] - skinned, axis=1)
        assert parted.max() < SKINNED_TOLERANCE, (frame, int(parted.argmax()), parted.max())
        assert_outside_the_body(samples[index], objects["target_body"], frame)
        moved = max(moved, np.linalg.norm(skinned - samples[0], axis=1).max())
    assert moved > 0.05, "the body moved the cloth"


@pytest.fixture
def skinned_scene(addon, tmp_path) -> dict[str, bpy.types.Object]:
    objects = blender_scene.build(simulated=False, cache_dir=str(tmp_path / "caches"))
    skinned_source(objects)
    return objects


def command_refuses(tmp_path, capsys) -> str:
    """Run the headless command on the scene as it is: its one line of error, after checking that
    it exited 2 and wrote nothing."""
    before = sorted(tmp_path.rglob("*"))
    code = cli.main(["--source-body", "Woman", "--source-cloth", "Skirt", "--target-body", "Child",
                     "--target-cloth", "Skirt.child", "--frames", *map(str, FRAMES), "--rest-frame",
                     str(FRAMES[0]), "--output", str(tmp_path / "skirt.pc2"), "--report",
                     str(tmp_path / "report.json"), "--save", str(tmp_path / "result.blend")])
    errors = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(errors) == 1, errors
    assert sorted(tmp_path.rglob("*")) == before, "nothing written"
    return errors[0]


# -- a rig that cannot move its body ---------------------------------------------------------

def test_a_rig_with_no_deforming_bones_is_refused_in_one_line_and_nothing_is_written(
        skinned_scene, tmp_path, capsys):
    for bone in bpy.data.objects["Child rig"].data.bones:
        bone.use_deform = False
    error = command_refuses(tmp_path, capsys)
    assert ("target body 'Child' is skinned by armature 'Child rig' (modifier 'Armature'), which has no "
            "deforming bones") in error


# -- a motion for bones the target lacks -----------------------------------------------------

def animate_a_bone_the_rig_lacks(rig: bpy.types.Object) -> None:
    """Give ``rig``'s action (its own copy) channels for a bone "tail" that ``rig`` has not, as
    a motion imported for another skeleton has."""
    animation = rig.animation_data
    animation.action = animation.action.copy()
    curves = action_curves(animation)
    for axis in range(3):
        curve = curves.new('pose.bones["tail"].rotation_euler', index=axis)
        curve.keyframe_points.insert(FRAMES[0], 0.0)
        curve.keyframe_points.insert(FRAMES[1], 1.2)
    assert "tail" not in rig.pose.bones and len(curves) == 3 + 3 * len(rig.pose.bones)


def action_curves(animation: bpy.types.AnimData) -> bpy.types.bpy_prop_collection:
    """The F-curves of ``animation``'s action: its slot's channel bag from Blender 4.4 on (slotted
    actions; 5.0 has no other way), the action's own before."""
    if bpy.app.version >= (4, 4, 0):
        from bpy_extras.anim_utils import action_ensure_channelbag_for_slot

        return action_ensure_channelbag_for_slot(animation.action, animation.action_slot).fcurves
    return animation.action.fcurves


def test_a_motion_animating_a_bone_the_target_lacks_leaves_that_part_to_the_rig(skinned_scene, tmp_path):
    """Blender skips the channels of a bone the rig has not: the body moves as its rig's own
    bones move it, and the cloth follows the body, to the byte as without those channels."""
    without, _ = retarget(skinned_scene, str(tmp_path / "without.pc2"))
    body_without = [world_at(skinned_scene["target_body"], frame) for frame in (6, FRAMES[1])]
    animate_a_bone_the_rig_lacks(bpy.data.objects["Child rig"])
    body_with = [world_at(skinned_scene["target_body"], frame) for frame in (6, FRAMES[1])]
    assert all(np.array_equal(a, b) for a, b in zip(body_with, body_without)), "Blender skips them"
    samples, warnings = retarget(skinned_scene, str(tmp_path / "with.pc2"))
    assert not warnings
    assert (tmp_path / "with.pc2").read_bytes() == (tmp_path / "without.pc2").read_bytes()
    assert_follows_the_child(samples, skinned_scene)


def test_body_vertices_weighted_only_to_a_bone_the_rig_lacks_stand_still_and_are_not_refused(
        skinned_scene, tmp_path):
    """The child's upper body skinned to "spine", a bone her rig has not (the hips still name
    one): Blender leaves those vertices where they are while the hips move the rest; the run goes
    on (only a body none of whose groups a deforming bone names is refused)."""
    body = skinned_scene["target_body"]
    body.vertex_groups["chest"].name = "spine"
    hips = body.vertex_groups["hips"].index
    unweighted = [vertex.index for vertex in body.data.vertices
                  if not any(group.group == hips and group.weight > 0 for group in vertex.groups)]
    rest, bent = world_at(body, FRAMES[0]), world_at(body, FRAMES[1])
    assert unweighted and np.array_equal(rest[unweighted], bent[unweighted]), "they stand still"
    assert np.abs(bent - rest).max() > 0.05, "the hips move the rest"
    samples, _ = retarget(skinned_scene, str(tmp_path / "skirt.pc2"))
    assert np.isfinite(samples).all() and len(samples) == FRAMES[1] - FRAMES[0] + 1


# -- a target under a non-uniform scale or a shear ----------------------------------------------

def affine_copy_of_the_source(objects: dict[str, bpy.types.Object], carrier: str
                              ) -> dict[str, bpy.types.Object]:
    """The source's body, rig and skirt (as at the rest frame) again as the target, carried by
    ``carrier``: "rig scaled unevenly" (the rig object scaled (1.2, 1.0, 0.85), the body and the
    skirt its children) or "sheared parents" (all three children of a turned Empty under an
    unevenly scaled one: a matrix with a shear)."""
    scene = bpy.context.scene
    woman, skirt = objects["source_body"], objects["source_cloth"]
    rest = world_at(skirt, FRAMES[0])
    body = woman.copy()
    body.data = woman.data.copy()
    body.name = "Woman.affine"
    rig = bpy.data.objects["Woman rig"].copy()
    rig.name = "Woman.affine rig"
    body.modifiers["Armature"].object = rig
    mesh = bpy.data.meshes.new("Skirt.affine")
    mesh.from_pydata(rest.tolist(), [], [tuple(polygon.vertices) for polygon in skirt.data.polygons])
    cloth = bpy.data.objects.new("Skirt.affine", mesh)
    for obj in (body, rig, cloth):
        scene.collection.objects.link(obj)
    if carrier == "rig scaled unevenly":
        rig.location, rig.scale = (1.0, 0.0, 0.0), (1.2, 1.0, 0.85)
        body.parent = cloth.parent = rig
    else:
        stretch = bpy.data.objects.new("Stretch", None)
        stretch.location, stretch.scale = (1.0, 0.0, 0.0), (1.3, 1.0, 0.8)
        turn = bpy.data.objects.new("Turn", None)
        turn.parent, turn.rotation_euler = stretch, (0.3, 0.0, 0.5)
        for obj in (stretch, turn):
            scene.collection.objects.link(obj)
        body.parent = rig.parent = cloth.parent = turn
    bpy.context.view_layer.update()
    return {**objects, "target_body": body, "target_cloth": cloth}


@pytest.mark.parametrize("carrier", ["rig scaled unevenly", "sheared parents"])
def test_a_target_under_an_uneven_scale_or_a_shear_is_the_source_under_that_map(
        skinned_scene, tmp_path, carrier):
    """The target is the source under A (its cloth's world matrix): its cloth at each frame is A
    applied to the source cloth, within A's departure from the nearest similarity times how far
    the cloth moves. The retarget carries the offsets off the body and the details as lengths
    along the body's normals and its facing (a similarity), where A would stretch them: a map
    whose singular values are s_max, s_min differs from its nearest similarity, scaled by
    (s_max + s_min) / 2, by (s_max - s_min) / (s_max + s_min) of a length."""
    swinging(skinned_scene["source_cloth"])
    objects = affine_copy_of_the_source(skinned_scene, carrier)
    matrix = np.array(objects["target_cloth"].matrix_world)
    linear, offset = matrix[:3, :3], matrix[:3, 3]
    axes = linear.T @ linear
    if carrier == "sheared parents":
        assert np.abs(axes - np.diag(np.diag(axes))).max() > 0.1, "its axes are not at right angles"
    stretch = np.linalg.svd(linear, compute_uv=False)
    departure = (stretch.max() - stretch.min()) / (stretch.max() + stretch.min())
    assert departure > 0.15

    samples, _ = retarget(objects, str(tmp_path / "skirt.pc2"))
    assert np.abs(samples[0] - local_positions(objects["target_cloth"].data)).max() < 1e-3
    source = [world_at(objects["source_cloth"], frame) for frame in range(FRAMES[0], FRAMES[1] + 1)]
    moved = max(np.linalg.norm(frame - source[0], axis=1).max() for frame in source)
    assert moved > 0.1
    for index, frame in enumerate(range(FRAMES[0], FRAMES[1] + 1)):
        body = world_at(objects["target_body"], frame)
        assert np.abs(body - (world_at(objects["source_body"], frame) @ linear.T + offset)).max() < 1e-5
        retargeted = samples[index] @ linear.T + offset
        parted = np.linalg.norm(retargeted - (source[index] @ linear.T + offset), axis=1)
        assert parted.max() <= departure * moved, (frame, parted.max(), departure * moved)
        assert_outside_the_body(retargeted, objects["target_body"], frame)


# -- garments of unusual make ----------------------------------------------------------------

def add_geometry(obj: bpy.types.Object, vertices: list[tuple[float, float, float]],
                 edges: list[tuple[int, int]] = (), faces: list[tuple[int, ...]] = ()) -> None:
    """Add ``vertices`` to ``obj``'s mesh, and ``edges`` and ``faces`` of its vertices, where an
    index -1 - i is the i-th new vertex."""
    import bmesh  # (after bpy)

    mesh = bmesh.new()
    mesh.from_mesh(obj.data)
    new = [mesh.verts.new(vertex) for vertex in vertices]
    mesh.verts.ensure_lookup_table()

    def vertex(index: int):
        return mesh.verts[index] if index >= 0 else new[-1 - index]

    for edge in edges:
        mesh.edges.new([vertex(index) for index in edge])
    for face in faces:
        mesh.faces.new([vertex(index) for index in face])
    mesh.to_mesh(obj.data)
    mesh.free()
    obj.data.update()


def ring(radius: float, z: float, segments: int = 24) -> list[tuple[float, float, float]]:
    return [(radius * math.cos(2 * math.pi * s / segments), radius * math.sin(2 * math.pi * s / segments), z)
            for s in range(segments)]


def with_belt(skirt: bpy.types.Object, radius: float, waist: float, segments: int = 24) -> None:
    """A belt above the skirt: a strip of its own, touching nothing of it (a loose part)."""
    gap = 0.01 * waist / 0.8
    faces = [(-1 - s, -1 - (s + 1) % segments, -1 - segments - (s + 1) % segments, -1 - segments - s)
             for s in range(segments)]
    add_geometry(skirt, ring(radius, waist + 3 * gap) + ring(radius, waist + gap), faces=faces)


def with_fin(skirt: bpy.types.Object, segments: int = 24) -> None:
    """A third face on an edge the skirt's faces share (between its rings 3 and 4): non-manifold."""
    a, b = 3 * segments, 4 * segments
    out = [tuple(skirt.data.vertices[i].co * Vector((1.15, 1.15, 1.0))) for i in (b, a)]
    add_geometry(skirt, out, faces=[(a, b, -1, -2)])


def with_loose_vertex(skirt: bpy.types.Object, segments: int = 24) -> None:
    add_geometry(skirt, [tuple(skirt.data.vertices[5 * segments].co * Vector((1.08, 1.08, 1.0)))])


def with_dangling_edge(skirt: bpy.types.Object, segments: int = 24) -> None:
    tip = tuple(skirt.data.vertices[5 * segments].co * Vector((1.1, 1.1, 1.0)))
    add_geometry(skirt, [tip], edges=[(5 * segments, -1)])


def with_collapsed_face(skirt: bpy.types.Object) -> None:
    """One quad of zero area: its four corners at one point."""
    polygon = skirt.data.polygons[30]
    corner = skirt.data.vertices[polygon.vertices[0]].co.copy()
    for index in polygon.vertices:
        skirt.data.vertices[index].co = corner
    skirt.data.update()


GARMENTS = {  # each made alike on the source skirt and the child's (their radius and waist)
    "loose parts (a skirt and a belt)": lambda skirt, radius, waist: with_belt(skirt, radius - 0.005, waist),
    "three faces on an edge": lambda skirt, radius, waist: with_fin(skirt),
    "a loose vertex": lambda skirt, radius, waist: with_loose_vertex(skirt),
    "a dangling edge": lambda skirt, radius, waist: with_dangling_edge(skirt),
    "a face of zero area": lambda skirt, radius, waist: with_collapsed_face(skirt),
}


@pytest.mark.parametrize("garment", list(GARMENTS))
def test_a_garment_of_loose_parts_or_non_manifold_follows_the_body(addon, tmp_path, garment):
    """Every vertex is bound to the body (the loose vertex and the belt too) and moves with it: the
    retarget is the child's skirt skinned to her rig, outside her body, the rest frame exact."""
    objects = blender_scene.build(simulated=False, cache_dir=str(tmp_path / "caches"))
    GARMENTS[garment](objects["source_cloth"], 0.19, 0.8)
    GARMENTS[garment](objects["target_cloth"], 0.135, 0.5)
    skinned_source(objects)
    samples, _ = retarget(objects, str(tmp_path / "skirt.pc2"))
    count = len(objects["target_cloth"].data.vertices)
    assert samples.shape == (FRAMES[1] - FRAMES[0] + 1, count, 3) and np.isfinite(samples).all()
    weights = binding_store.load(bpy.context.scene).target.weights
    assert len(weights) == count and np.allclose(weights.sum(axis=1), 1.0), "every vertex bound"
    assert_follows_the_child(samples, objects)


@pytest.mark.parametrize("made, message", [("no vertices", "source cloth 'Skirt' has no vertices at the rest "
                                                             "frame 1"),
                                           ("vertices but no faces", "source cloth 'Skirt' has no faces at "
                                                                     "the rest frame 1")])
def test_an_empty_garment_is_refused_in_one_line_and_nothing_is_written(skinned_scene, tmp_path, capsys,
                                                                       made, message):
    for role in ("source_cloth", "target_cloth"):
        cloth = skinned_scene[role]
        mesh = bpy.data.meshes.new(f"{cloth.name} {made}")
        if made == "vertices but no faces":
            mesh.from_pydata([vertex.co[:] for vertex in cloth.data.vertices], [], [])
        cloth.data = mesh
    assert message in command_refuses(tmp_path, capsys)
