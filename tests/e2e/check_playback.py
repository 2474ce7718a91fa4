"""Inside the real Blender: the saved result plays the PC2 through its Mesh Cache modifier.

    blender -b RESULT.blend --python-exit-code 1 --python check_playback.py -- TARGET PC2 FRAME...

Compares TARGET's evaluated vertices (object space) at each FRAME with the PC2's samples.
Prints "E2E-PLAYBACK: ok ..." or exits 1 with "E2E-PLAYBACK: FAIL ...".
"""

import os
import struct
import sys

import bpy
import numpy as np

args = sys.argv[sys.argv.index("--") + 1:]
target_name, pc2_path, frames = args[0], os.path.abspath(args[1]), [int(f) for f in args[2:]]
TOLERANCE = 1e-5


def fail(message: str) -> None:
    print(f"E2E-PLAYBACK: FAIL: {message}", flush=True)
    sys.exit(1)


def read_pc2(path: str):
    """cloth_retarget.core.pc2.read_pc2 when the add-on is importable here, else numpy."""
    for name in ("bl_ext.user_default.cloth_retarget.cloth_retarget.core.pc2", "cloth_retarget.core.pc2"):
        try:
            module = __import__(name, fromlist=["read_pc2"])
            return module.read_pc2(path) + (name,)
        except ImportError:
            continue
    data = open(path, "rb").read()
    header = struct.Struct("<12siiffi")
    signature, _version, points, start, sampling, count = header.unpack_from(data)
    if signature != b"POINTCACHE2\0":
        fail(f"{path} is not a PC2 file")
    samples = np.frombuffer(data, "<f4", offset=header.size, count=count * points * 3)
    return samples.reshape(count, points, 3), start, sampling, "numpy"


target = bpy.data.objects.get(target_name)
if target is None:
    fail(f"no object '{target_name}' in {bpy.data.filepath}")
modifier = target.modifiers.get("Cloth Retarget")
if modifier is None or modifier.type != "MESH_CACHE":
    fail(f"'{target_name}' has no Mesh Cache modifier named 'Cloth Retarget': "
         f"{[(m.name, m.type) for m in target.modifiers]}")
if target.modifiers[-1] != modifier:
    fail(f"the 'Cloth Retarget' modifier is not last on '{target_name}'")
cache_file = os.path.abspath(bpy.path.abspath(modifier.filepath))
if cache_file != pc2_path:
    fail(f"the modifier plays {modifier.filepath!r} = {cache_file}, not {pc2_path}")
if not os.path.isfile(cache_file):
    fail(f"the modifier's file {cache_file} does not exist")
samples, start, sampling, reader = read_pc2(cache_file)
scene = bpy.context.scene
errors = {}
for frame in frames:
    index = int(round((frame - start) / sampling))
    if not 0 <= index < len(samples):
        fail(f"frame {frame} is outside the PC2 ({len(samples)} samples from {start})")
    scene.frame_set(frame)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    mesh = target.evaluated_get(depsgraph).to_mesh()
    played = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", played)
    target.evaluated_get(depsgraph).to_mesh_clear()
    played = played.reshape(-1, 3)
    if played.shape != samples[index].shape:
        fail(f"frame {frame}: evaluated mesh has {played.shape} vertices, PC2 sample {samples[index].shape}")
    errors[frame] = float(np.abs(played - samples[index]).max())
# the retargeted cloth moves: samples differ from each other
motion = float(np.abs(samples[-1] - samples[0]).max())
bad = {f: e for f, e in errors.items() if not e < TOLERANCE}
if bad:
    fail(f"evaluated '{target_name}' differs from the PC2 at frames {bad} (tolerance {TOLERANCE})")
if not motion > 1e-3:
    fail(f"the PC2 barely moves ({motion:.2e}): first and last samples are the same")
print(f"E2E-PLAYBACK: ok '{target_name}' plays {os.path.basename(cache_file)} ({modifier.filepath}) "
      f"read with {reader}: frames {frames} match within {max(errors.values()):.1e}; "
      f"the cloth moves up to {motion:.3f} between first and last sample", flush=True)
