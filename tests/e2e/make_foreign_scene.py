"""A scene as it would arrive from elsewhere: MakeHuman characters of different shapes, their
bodies and the source skirt captured as point caches (PC2 played by Mesh Cache modifiers, no
rigs, no simulation, no Cloth Retarget settings), objects moved away from the origin.

    $PYTHON tests/e2e/make_foreign_scene.py OUT_DIR     (bpy 5.0.1 from PyPI)

Writes OUT_DIR/foreign.blend and its caches; prints the object names the command should get.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import bpy
import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from cloth_retarget.core.pc2 import write_pc2  # noqa: E402
from demo.makehuman import fetch_assets  # noqa: E402
from demo.scene import build_demo_scene  # noqa: E402

FRAMES = 25
ROLES = {"Dancer": "Woman", "Dancer Dress": "Woman Skirt", "Kid": "Child", "Kid Dress": "Child Skirt"}


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    fetch_assets()
    built = build_demo_scene(None, frames=FRAMES, subdivisions=1, targets=("Child",),
                             simulate_targets=False, quality=6, progress=lambda message: None)
    scene = bpy.context.scene
    samples = {name: [] for name in ROLES}
    for frame in range(1, FRAMES + 1):
        scene.frame_set(frame)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        for name, original in ROLES.items():
            obj = bpy.data.objects[original].evaluated_get(depsgraph)
            world = np.array(obj.matrix_world)
            local = np.array([v.co[:] for v in obj.data.vertices])
            samples[name].append(local @ world[:3, :3].T + world[:3, 3])  # baked to world space
    shapes = {name: [tuple(p.vertices) for p in bpy.data.objects[original].data.polygons]
              for name, original in ROLES.items()}
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, FRAMES
    offset = np.array([0.5, 2.0, 0.1])  # the new scene has its objects elsewhere
    for name, frames in samples.items():
        frames = np.array(frames) - offset
        mesh = bpy.data.meshes.new(name)
        mesh.from_pydata(frames[0].tolist(), [], shapes[name])
        obj = bpy.data.objects.new(name, mesh)
        obj.location = offset.tolist()
        scene.collection.objects.link(obj)
        if name != "Kid Dress":  # the target garment is dressed at rest, not animated
            path = out / f"{name.replace(' ', '_')}.pc2"
            write_pc2(path, frames.astype(np.float32), start_frame=1)
            modifier = obj.modifiers.new("Capture", "MESH_CACHE")
            modifier.cache_format, modifier.filepath, modifier.frame_start = "PC2", str(path), 1
    bpy.ops.wm.save_as_mainfile(filepath=str(out / "foreign.blend"))
    print(json.dumps({"blend": str(out / "foreign.blend"), "frames": FRAMES,
                      "garment_vertices": built.garment_vertices, "objects": list(ROLES)}))


if __name__ == "__main__":
    main(Path(sys.argv[1]))
