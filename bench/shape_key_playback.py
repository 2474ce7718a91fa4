"""``python -m bench.shape_key_playback``: playing a shape-key cache against a Mesh Cache.

A grid of about 2,000 vertices moves smoothly (synthetic waves, the same every run) over 250 and
1000 frames. The same frames are played two ways, each alone in a scene of its own: as the
body-oriented shape-key cache the product bakes (:class:`ShapeKeyCache`), and as a PC2 played by
a Mesh Cache modifier on a copy of the mesh (the product's ``apply_mesh_cache``). Each is timed
over the same frames spread across the range, in turns, best of a few passes: ``frame_set`` and a
read of the evaluated positions, which are checked against the data afterwards. An empty scene
gives what changing frame costs with nothing to evaluate.

``--implementation FILE`` times another ``shape_key_cache.py`` the same way, e.g. an earlier one
(``git show REV:cloth_retarget/blender/shape_key_cache.py > /tmp/old.py``).
"""

from __future__ import annotations

import argparse
import importlib.util
import shutil
import sys
import tempfile
import time
from pathlib import Path
from types import ModuleType

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

FRAME_COUNTS = (250, 1000)
VERTICES = 2000
SAMPLES = 200
PASSES = 5
FIRST_FRAME = 1


def grid(vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """A square grid of about ``vertices`` vertices, 1 unit wide: positions (V, 3), quads (Q, 4)."""
    side = max(2, round(vertices ** 0.5))
    x, y = np.meshgrid(np.linspace(-0.5, 0.5, side), np.linspace(-0.5, 0.5, side))
    positions = np.column_stack([x.ravel(), y.ravel(), np.zeros(side * side)])
    corner = (np.arange(side - 1)[:, None] * side + np.arange(side - 1)[None, :]).ravel()
    return positions, np.column_stack([corner, corner + 1, corner + side + 1, corner + side])


def motion(rest: np.ndarray, frames: int) -> np.ndarray:
    """(F, V, 3) float32: travelling waves and a sway, smooth in space and time."""
    t = np.arange(frames)[:, None] / 24.0
    x, y = rest[None, :, 0], rest[None, :, 1]
    wave = 0.05 * np.sin(2 * np.pi * (0.8 * x - 0.5 * t)) * np.cos(2 * np.pi * (0.6 * y + 0.3 * t))
    sway = 0.02 * np.sin(2 * np.pi * 0.2 * t) * (1.0 + y)
    samples = np.repeat(rest[None], frames, axis=0)
    samples[:, :, 0] += sway
    samples[:, :, 2] += wave
    return samples.astype(np.float32)


def _new_mesh(name: str, positions: np.ndarray, quads: np.ndarray):
    import bpy

    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(positions.tolist(), [], quads.tolist())
    return mesh


def _play(scene, obj, picks: np.ndarray, read: np.ndarray | None) -> float:
    """Seconds per frame of ``frame_set`` over ``picks`` (and of reading the evaluated positions
    of ``obj`` into the rows of ``read``, when there is an object)."""
    started = time.perf_counter()
    for row, frame in enumerate(picks):
        scene.frame_set(int(frame))
        if obj is not None:
            evaluated = obj.evaluated_get(scene.view_layers[0].depsgraph).data
            evaluated.attributes["position"].data.foreach_get("vector", read[row])
    return (time.perf_counter() - started) / len(picks)


def measure(frames: int, vertices: int, samples: int = SAMPLES,
            implementation: ModuleType | None = None) -> dict:
    """Per-frame playback of ``frames`` frames of a ``vertices``-vertex grid: the shape-key cache
    (of ``implementation``, by default the product's) against a Mesh Cache, in this bpy process.

    Times in ms per frame (best of :data:`PASSES` passes over ``samples`` frames spread across
    the range); ``ratio`` is shape keys over Mesh Cache; ``bake_seconds`` what adding the frames
    and finishing the cache took. Raises if either plays anything but the data.
    """
    import bpy

    from cloth_retarget.blender.mesh_cache import apply_mesh_cache
    from cloth_retarget.core.pc2 import write_pc2

    if implementation is None:
        from cloth_retarget.blender import shape_key_cache as implementation

    rest, quads = grid(vertices)
    data = motion(rest, frames)
    had_collection = implementation.COLLECTION_NAME in bpy.data.collections
    folder = Path(tempfile.mkdtemp(prefix="bench_shape_keys_"))
    scenes = {side: bpy.data.scenes.new(f"bench {side}") for side in ("shape keys", "Mesh Cache", "empty")}
    mesh_cache = bpy.data.objects.new("bench Mesh Cache", _new_mesh("bench Mesh Cache", rest, quads))
    template = _new_mesh("bench template", rest, quads)
    meshes = [mesh_cache.data.name, template.name]  # by name: an earlier cache takes the template over
    played = None
    try:
        scenes["Mesh Cache"].collection.objects.link(mesh_cache)
        write_pc2(folder / "motion.pc2", data, FIRST_FRAME)
        apply_mesh_cache(mesh_cache, str(folder / "motion.pc2"), FIRST_FRAME, blend_path="")

        started = time.perf_counter()
        cache = implementation.ShapeKeyCache(scenes["shape keys"], "bench shape keys", "bench",
                                             mesh_cache, template, rest)
        for index, positions in enumerate(data):
            cache.add_frame(FIRST_FRAME + index, positions)
        played = cache.finish()
        bake_seconds = time.perf_counter() - started

        picks = np.linspace(FIRST_FRAME, FIRST_FRAME + frames - 1, samples).round().astype(int)
        objects = {"shape keys": played, "Mesh Cache": mesh_cache, "empty": None}
        reads = {side: None if obj is None else np.empty((samples, data.shape[1] * 3), dtype=np.float32)
                 for side, obj in objects.items()}
        best = {side: float("inf") for side in objects}
        for side, obj in objects.items():  # the first evaluation (depsgraph built) is not timed
            _play(scenes[side], obj, picks[-1:], reads[side])
        for _ in range(PASSES):
            for side, obj in objects.items():
                best[side] = min(best[side], _play(scenes[side], obj, picks, reads[side]))
        expected = data[picks - FIRST_FRAME].reshape(samples, -1)
        for side in ("shape keys", "Mesh Cache"):
            error = float(np.abs(reads[side] - expected).max())
            if error > 1e-5:
                raise RuntimeError(f"the {side} played positions {error} away from the data")
    finally:
        if played is not None:
            implementation.remove_object(played)
        bpy.data.objects.remove(mesh_cache)
        for name in meshes:
            mesh = bpy.data.meshes.get(name)
            if mesh is not None and mesh.users == 0:
                bpy.data.meshes.remove(mesh)
        for scene in scenes.values():
            bpy.data.scenes.remove(scene)
        collection = bpy.data.collections.get(implementation.COLLECTION_NAME)
        if not had_collection and collection is not None and not collection.all_objects:
            bpy.data.collections.remove(collection)
        shutil.rmtree(folder, ignore_errors=True)
    return {
        "frames": frames, "vertices": len(rest), "samples": samples,
        "shape_keys_ms": 1e3 * best["shape keys"], "mesh_cache_ms": 1e3 * best["Mesh Cache"],
        "empty_scene_ms": 1e3 * best["empty"], "ratio": best["shape keys"] / best["Mesh Cache"],
        "bake_seconds": bake_seconds,
    }


def load_implementation(path: str) -> ModuleType:
    """A ``shape_key_cache.py`` from anywhere, as a module of its own."""
    spec = importlib.util.spec_from_file_location("bench_shape_key_cache", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, nargs="+", default=list(FRAME_COUNTS))
    parser.add_argument("--vertices", type=int, default=VERTICES)
    parser.add_argument("--implementation", help="another shape_key_cache.py to time")
    args = parser.parse_args(argv)
    import bpy

    implementation = load_implementation(args.implementation) if args.implementation else None
    print(f"Blender {bpy.app.version_string}, shape keys: {args.implementation or 'this one'}")
    print("| frames | vertices | shape keys ms/frame | Mesh Cache ms/frame | shape keys / Mesh Cache "
          "| empty scene ms/frame | bake s |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for frames in args.frames:
        row = measure(frames, args.vertices, implementation=implementation)
        print(f"| {row['frames']} | {row['vertices']} | {row['shape_keys_ms']:.3f} | "
              f"{row['mesh_cache_ms']:.3f} | {row['ratio']:.2f} | {row['empty_scene_ms']:.3f} | "
              f"{row['bake_seconds']:.2f} |", flush=True)


if __name__ == "__main__":
    main()
