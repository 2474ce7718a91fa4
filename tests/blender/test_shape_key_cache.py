"""The shape-key cache inside Blender: what it plays, what it keeps, and what it leaves behind.

Every check compares with the positions fed in (or the template mesh), never with the cache's own
reading of itself.
"""

import os
import tempfile

import bmesh  # after bpy, which makes it importable
import bpy
import numpy as np
import pytest

from cloth_retarget.blender import bindings, runs
from cloth_retarget.blender.settings import job_from_scene
from cloth_retarget.blender.shape_key_cache import ShapeKeyCache, cache_objects
from cloth_retarget.blender.stages import Driver

import blender_scene

FIRST, LAST = 3, 14  # not starting at 1: an offset between scene frames and keys would show
DATA = ("objects", "meshes", "shape_keys", "actions")


@pytest.fixture
def cloth() -> bpy.types.Object:
    """A 6x5 grid with a UV map and two materials (the second on half the faces)."""
    scene = blender_scene.empty_scene()
    mesh = bpy.data.meshes.new("Cloth")
    bm = bmesh.new()
    bmesh.ops.create_grid(bm, x_segments=6, y_segments=5, size=0.5, calc_uvs=True)
    bm.to_mesh(mesh)
    bm.free()
    for name in ("Cotton", "Lining"):
        mesh.materials.append(bpy.data.materials.new(name))
    mesh.polygons.foreach_set("material_index", np.arange(len(mesh.polygons)) % 2)
    obj = bpy.data.objects.new("Cloth", mesh)
    scene.collection.objects.link(obj)
    return obj


def rest_of(obj: bpy.types.Object) -> np.ndarray:
    positions = np.empty(len(obj.data.vertices) * 3, dtype=np.float32)
    obj.data.vertices.foreach_get("co", positions)
    return positions.reshape(-1, 3).astype(np.float64)


def motion(rest: np.ndarray, frames: range, phase: float = 0.0) -> dict[int, np.ndarray]:
    """A smooth, different shape per frame (waves travelling over the grid, a drift upwards)."""
    shapes = {}
    for frame in frames:
        wave = np.sin(4.0 * rest[:, 0] + 0.7 * frame + phase) * np.cos(3.0 * rest[:, 1] - 0.4 * frame)
        offset = np.column_stack([0.03 * wave, 0.02 * np.roll(wave, 1), 0.1 * wave + 0.01 * frame])
        shapes[frame] = rest + offset
    return shapes


def bake(cloth: bpy.types.Object, shapes: dict[int, np.ndarray], role: str = "body_oriented_target"
         ) -> ShapeKeyCache:
    cache = ShapeKeyCache(bpy.context.scene, f"{cloth.name} body-oriented", role, cloth, cloth.data,
                          rest_of(cloth))
    for frame, positions in shapes.items():
        cache.add_frame(frame, positions)
    return cache


def played(obj: bpy.types.Object, frame: int, subframe: float = 0.0) -> np.ndarray:
    bpy.context.scene.frame_set(frame, subframe=subframe)
    mesh = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    positions = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.attributes["position"].data.foreach_get("vector", positions)
    return positions.reshape(-1, 3)


def key_data(obj: bpy.types.Object, name: str) -> np.ndarray:
    block = obj.data.shape_keys.key_blocks[name]
    positions = np.empty(len(block.data) * 3, dtype=np.float32)
    block.data.foreach_get("co", positions)
    return positions.reshape(-1, 3)


def counts() -> dict[str, int]:
    return {name: len(getattr(bpy.data, name)) for name in DATA}


def temporary_files() -> list[str]:
    """Files in the system's temporary folder, and open files of this process there (Linux)."""
    folder = tempfile.gettempdir()
    found = [os.path.join(folder, name) for name in os.listdir(folder) if name.startswith("cloth_retarget")]
    if os.path.isdir("/proc/self/fd"):
        for fd in os.listdir("/proc/self/fd"):
            try:
                target = os.readlink(f"/proc/self/fd/{fd}")
            except OSError:  # closed meanwhile (the listing's own descriptor)
                continue
            if target.startswith(folder + os.sep):
                found.append(target)
    return sorted(found)


def test_nothing_is_in_blender_data_before_finish(cloth):
    before, files = counts(), temporary_files()
    cache = bake(cloth, motion(rest_of(cloth), range(FIRST, LAST + 1)))
    assert counts() == before, "a .blend saved mid-bake holds nothing of it"
    obj = cache.finish()
    assert counts() == {name: before[name] + 1 for name in DATA}
    assert obj.data.shape_keys.animation_data.action is not None
    assert temporary_files() == files, "the frames' file is gone"


def test_every_frame_plays_its_own_key(cloth):
    shapes = motion(rest_of(cloth), range(FIRST, LAST + 1))
    obj = bake(cloth, shapes).finish()
    for frame in (FIRST, FIRST + 1, 8, LAST - 1, LAST):
        assert np.abs(played(obj, frame) - shapes[frame]).max() < 1e-6, f"frame {frame}"
        assert np.abs(key_data(obj, f"frame {frame}") - shapes[frame]).max() < 1e-6, f"key of frame {frame}"


def test_between_frames_it_moves_linearly_from_one_frame_to_the_next(cloth):
    shapes = motion(rest_of(cloth), range(FIRST, LAST + 1))
    obj = bake(cloth, shapes).finish()
    for frame, subframe in ((FIRST, 0.5), (7, 0.25), (LAST - 1, 0.75)):
        expected = (1.0 - subframe) * shapes[frame] + subframe * shapes[frame + 1]
        assert np.abs(played(obj, frame, subframe) - expected).max() < 1e-6, f"frame {frame + subframe}"


def test_before_and_after_the_range_it_holds_the_first_and_last_frame(cloth):
    shapes = motion(rest_of(cloth), range(FIRST, LAST + 1))
    obj = bake(cloth, shapes).finish()
    assert np.abs(played(obj, FIRST - 2) - shapes[FIRST]).max() < 1e-6
    assert np.abs(played(obj, LAST + 5) - shapes[LAST]).max() < 1e-6


def test_each_frame_is_a_shape_key_to_inspect_alone(cloth):
    rest = rest_of(cloth)
    shapes = motion(rest, range(FIRST, LAST + 1))
    obj = bake(cloth, shapes).finish()
    names = [block.name for block in obj.data.shape_keys.key_blocks]
    assert names == ["Rest"] + [f"frame {frame}" for frame in range(FIRST, LAST + 1)]
    assert np.abs(key_data(obj, "Rest") - rest).max() < 1e-6
    obj.show_only_shape_key = True  # the pin in the Shape Keys panel shows the active key alone
    obj.active_shape_key_index = names.index("frame 6")
    assert np.abs(played(obj, 11) - shapes[6]).max() < 1e-6


def test_the_cache_mesh_has_the_templates_faces_uvs_and_materials(cloth):
    template = cloth.data
    obj = bake(cloth, motion(rest_of(cloth), range(FIRST, LAST + 1))).finish()
    mesh = obj.data
    assert mesh != template and template.shape_keys is None, "the template is read, not taken"
    assert [tuple(p.vertices) for p in mesh.polygons] == [tuple(p.vertices) for p in template.polygons]
    assert sorted(tuple(sorted(e.vertices)) for e in mesh.edges) == sorted(
        tuple(sorted(e.vertices)) for e in template.edges)
    assert mesh.uv_layers.keys() == template.uv_layers.keys()
    for ours, theirs in zip(mesh.uv_layers, template.uv_layers):
        assert np.allclose([d.uv for d in ours.data], [d.uv for d in theirs.data], atol=0)
    assert list(mesh.materials) == list(template.materials)
    assert [p.material_index for p in mesh.polygons] == [p.material_index for p in template.polygons]
    assert not mesh.validate(), "nothing for Blender to correct"


def test_rebaking_replaces_the_cache_of_the_same_role(cloth):
    rest = rest_of(cloth)
    before = counts()
    bake(cloth, motion(rest, range(FIRST, LAST + 1))).finish()
    second = motion(rest, range(FIRST, LAST + 1), phase=1.0)
    obj = bake(cloth, second).finish()
    assert cache_objects(cloth) == [obj] and obj.name == "Cloth body-oriented"
    assert counts() == {name: before[name] + 1 for name in DATA}, "the old mesh, keys and action went too"
    assert np.abs(played(obj, 9) - second[9]).max() < 1e-6
    bake(cloth, second, role="body_oriented_source").finish()
    assert len(cache_objects(cloth)) == 2, "another role is another cache"


def test_discarding_leaves_nothing(cloth):
    before, files = counts(), temporary_files()
    cache = bake(cloth, motion(rest_of(cloth), range(FIRST, LAST + 1)))
    cache.discard_unless_finished()
    assert counts() == before and not cache_objects()
    assert temporary_files() == files


def test_frames_must_come_in_order_and_in_the_mesh_shape(cloth):
    rest = rest_of(cloth)
    cache = bake(cloth, {5: rest})
    with pytest.raises(ValueError):
        cache.add_frame(5, rest)
    with pytest.raises(ValueError):
        cache.add_frame(6, rest[:-1])
    cache.discard_unless_finished()


def test_a_bake_in_progress_has_nothing_in_blender_data(addon, tmp_path):
    """Mid-run (the GUI's modal bake between two frames) a save would find no half-made cache."""
    objects = blender_scene.build(simulated=False, cache_dir=str(tmp_path))
    blender_scene.configure(objects, str(tmp_path / "skirt.pc2"))
    job = job_from_scene(bpy.context.scene)
    Driver(bindings.bind(job)).run()
    data = {name: set(getattr(bpy.data, name).keys()) for name in ("meshes", "shape_keys", "actions")}
    task = Driver(runs.bake(job))
    for _ in range(3):
        assert task.step()
        assert {name: set(getattr(bpy.data, name).keys()) for name in data} == data
        assert not cache_objects()
    task.run()
    assert len(cache_objects()) == 2
