"""Inside the real Blender: the run's Alembic and USD files, read back by Blender's own importers,
give the PC2 placed as the target cloth stands in the saved result.

    blender -b --python-exit-code 1 --python check_exports.py -- RESULT.blend TARGET PC2 FILE...

(also ``python check_exports.py -- ...`` with bpy from PyPI). Opens RESULT.blend, takes TARGET's
world matrix at each of the PC2's frames, then imports each FILE (.abc, .usd) into an empty scene
of the same frame rate and compares its mesh (the exporters' name for TARGET) frame by frame.
Prints "E2E-EXPORTS: ok ..." or exits 1 with "E2E-EXPORTS: FAIL ...".
"""

import os
import re
import struct
import sys

import bpy
import numpy as np

args = sys.argv[sys.argv.index("--") + 1:]
blend, target_name, pc2_path = args[0], args[1], os.path.abspath(args[2])
files = [os.path.abspath(f) for f in args[3:]]
TOLERANCE = 1e-5


def fail(message: str) -> None:
    print(f"E2E-EXPORTS: FAIL: {message}", flush=True)
    sys.exit(1)


def read_pc2(path: str) -> tuple[np.ndarray, int]:
    data = open(path, "rb").read()
    header = struct.Struct("<12siiffi")
    signature, _version, points, start, _sampling, count = header.unpack_from(data)
    if signature != b"POINTCACHE2\0":
        fail(f"{path} is not a PC2 file")
    samples = np.frombuffer(data, "<f4", offset=header.size, count=count * points * 3)
    samples = samples.reshape(count, points, 3)
    return samples, int(start)


def world(points: np.ndarray, matrix) -> np.ndarray:
    matrix = np.array(matrix)
    return points.astype(np.float64) @ matrix[:3, :3].T + matrix[:3, 3]


bpy.ops.wm.open_mainfile(filepath=os.path.abspath(blend))
scene = bpy.context.scene
target = bpy.data.objects.get(target_name)
if target is None:
    fail(f"no object '{target_name}' in {blend}")
samples, start = read_pc2(pc2_path)
frames = range(start, start + len(samples))
fps = scene.render.fps, scene.render.fps_base
expected = []
for index, frame in enumerate(frames):
    scene.frame_set(frame)
    expected.append(world(samples[index], target.matrix_world))
expected = np.array(expected)
name = re.sub(r"[^A-Za-z0-9_]", "_", target_name)  # as both exporters write this test's name

said = []
for path in files:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = fps
    importer = bpy.ops.wm.alembic_import if path.endswith(".abc") else bpy.ops.wm.usd_import
    if importer(filepath=path) != {"FINISHED"}:
        fail(f"{path} was not imported")
    meshes = [obj.name for obj in scene.objects if obj.type == "MESH"]
    if meshes != [name]:
        fail(f"{os.path.basename(path)} holds the meshes {meshes}, not '{name}'")
    got = []
    for frame in frames:
        scene.frame_set(frame)
        evaluated = bpy.data.objects[name].evaluated_get(bpy.context.evaluated_depsgraph_get())
        got.append(world(np.array([v.co[:] for v in evaluated.data.vertices]), evaluated.matrix_world))
    got = np.array(got)
    if got.shape != expected.shape:
        fail(f"{os.path.basename(path)}: positions {got.shape}, the PC2's {expected.shape}")
    worst = float(np.linalg.norm(got - expected, axis=2).max())
    if worst > TOLERANCE:
        fail(f"{os.path.basename(path)} is {worst:.2e} m from the PC2 placed as '{target_name}' stands")
    said.append(f"{os.path.basename(path)} {worst:.1e} m")
print(f"E2E-EXPORTS: ok {bpy.app.version_string}: read back, frames {frames[0]}-{frames[-1]} of '{name}' "
      f"from the PC2 placed as '{target_name}' stands: {', '.join(said)}", flush=True)
