"""Writes the e2e scenes with bpy from PyPI ($PYTHON): ``make_scenes.py OUT_DIR``.

- OUT_DIR/scene.blend: tests/blender_scene.py's simulated skirt scene, saved WITHOUT the add-on
  registered (the CLI sets the settings itself).
- OUT_DIR/long.blend: the captured skirt scene over 400 frames (a run long enough to stop).
- OUT_DIR/gui.blend: the same scene with the add-on registered and its settings configured
  (output OUT_DIR/gui.pc2), so the panel's Retarget button works as it is.
"""

import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
sys.path[:0] = [os.path.join(REPO, "tests"), REPO]

import bpy  # noqa: E402

import blender_scene  # noqa: E402
import cloth_retarget  # noqa: E402


def main(out: str) -> None:
    out = os.path.abspath(out)
    objects = blender_scene.build(simulated=True)
    names = {role: obj.name for role, obj in objects.items()}
    assert names == {"source_body": "Woman", "source_cloth": "Skirt", "target_body": "Child",
                     "target_cloth": "Skirt.child"}, names
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(out, "scene.blend"))

    objects = blender_scene.build(simulated=False, cache_dir=out)  # the motion holds after frame 12
    bpy.context.scene.frame_end = 400
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(out, "long.blend"))

    cloth_retarget.register()
    try:
        objects = blender_scene.build(simulated=True)
        blender_scene.configure(objects, os.path.join(out, "gui.pc2"))
        bpy.ops.wm.save_as_mainfile(filepath=os.path.join(out, "gui.blend"))
    finally:
        cloth_retarget.unregister()
    print(f"make_scenes: wrote {out}/scene.blend, long.blend and gui.blend with bpy {bpy.app.version_string}")


if __name__ == "__main__":
    main(sys.argv[1])
