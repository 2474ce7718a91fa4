"""Writes the e2e scenes with bpy from PyPI ($PYTHON): ``make_scenes.py OUT_DIR``.

- OUT_DIR/scene.blend: tests/blender_scene.py's simulated skirt scene, saved WITHOUT the add-on
  registered (the CLI sets the settings itself).
- OUT_DIR/long.blend: the captured skirt scene over 400 frames (a run long enough to stop).
- OUT_DIR/gui.blend: the same scene with the add-on registered and its settings configured
  (output OUT_DIR/gui.pc2), so the panel's Retarget button works as it is.
- OUT_DIR/outfit.blend: an outfit, tests/user_scenes.py's: Ada in a skirt and an overskirt
  simulated together, Bo dressed in his; in gui.blend too, as its scene "Outfit", configured
  (the overskirt in the Outfit list; the PC2s in OUT_DIR/outfit_gui/).
- OUT_DIR/selected.blend: tests/user_scenes.py's Ada dancing in her simulated skirt (the source,
  picked in the settings, output OUT_DIR/selected/) and three characters in a row beside her for
  Retarget to Selected: Bo and Cy undressed (Cy's armature drawn in front, to be clicked), Di in
  her own skirt, listed under More Targets.
- OUT_DIR/background.blend: the captured skirt scene configured for a long Retarget in Background
  (20000 frames, slow strain passes, two processes; output OUT_DIR/background/out/, empty), and
  OUT_DIR/other.blend, the same scene: the file opened while that run goes on.
"""

import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
sys.path[:0] = [os.path.join(REPO, "tests"), REPO]

import bpy  # noqa: E402

import cloth_retarget  # noqa: E402

import blender_scene  # noqa: E402
import user_scenes  # noqa: E402
from user_scenes import ADA, BO, Placement, character  # noqa: E402

#: Retarget to Selected's characters, and the objects clicked to select them.
SELECTED = ("Bo", "Cy", "Di")
CLICKED = ("Bo", "Cy rig", "Di")


def selected_scene(out: str) -> None:
    """OUT_DIR/selected.blend (see the module's notes); the add-on is registered."""
    user_scenes.empty_scene()
    ada = character("Ada", ADA)
    user_scenes.simulate(ada)
    for index, name in enumerate(SELECTED):
        character(name, BO, Placement(20 * index, (1.2 * (index + 1), 0.0)),
                  garments=None if name == "Di" else {})
    bpy.data.objects["Cy rig"].show_in_front = True
    settings = bpy.context.scene.cloth_retarget
    settings.source_body, settings.source_cloth, settings.pin_group = ada.body, ada.cloth, "pin"
    settings.frame_start, settings.frame_end = user_scenes.FRAMES
    settings.rest_frame = user_scenes.REST_FRAME
    os.makedirs(os.path.join(out, "selected"), exist_ok=True)
    settings.output_path = os.path.join(out, "selected", "skirt.pc2")
    listed = settings.more_targets.add()
    listed.body, listed.cloth = bpy.data.objects["Di"], bpy.data.objects["Di Skirt"]
    for obj in bpy.context.scene.objects:
        obj.select_set(False)
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(out, "selected.blend"))


def background_scene(out: str) -> None:
    """OUT_DIR/background.blend and other.blend (see the module's notes); the add-on is registered."""
    folder = os.path.join(out, "background")
    os.makedirs(os.path.join(folder, "out"), exist_ok=True)
    objects = blender_scene.build(simulated=False, cache_dir=folder)  # the motion holds after frame 12
    blender_scene.configure(objects, os.path.join(folder, "out", "skirt.pc2"))
    bpy.context.scene.frame_end = 20000  # never ends before the file goes, on an idle machine too
    settings = bpy.context.scene.cloth_retarget
    settings.frame_end, settings.strain_passes, settings.processes = 20000, 200, 2
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(out, "other.blend"), copy=True)
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(out, "background.blend"))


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

    user_scenes.empty_scene()
    outfit = {"Skirt": 0.0, "Overskirt": user_scenes.LAYER_GAP}
    user_scenes.simulate(user_scenes.character("Ada", user_scenes.ADA, garments=outfit))
    user_scenes.character("Bo", user_scenes.BO, garments=outfit)
    outfit_file = os.path.join(out, "outfit.blend")
    bpy.ops.wm.save_as_mainfile(filepath=outfit_file)

    cloth_retarget.register()
    try:
        objects = blender_scene.build(simulated=True)
        blender_scene.configure(objects, os.path.join(out, "gui.pc2"))
        main = bpy.context.scene
        with bpy.data.libraries.load(outfit_file, link=False) as (_, appended):
            appended.scenes = ["Scene"]
        scene = appended.scenes[0]
        scene.name = "Outfit"
        settings, objects = scene.cloth_retarget, bpy.data.objects
        settings.source_body, settings.source_cloth = objects["Ada"], objects["Ada Skirt"]
        settings.target_body, settings.target_cloth = objects["Bo"], objects["Bo Skirt"]
        settings.pin_group, settings.rest_frame = "pin", 1
        settings.frame_start, settings.frame_end = user_scenes.FRAMES
        os.makedirs(os.path.join(out, "outfit_gui"), exist_ok=True)
        settings.output_path = os.path.join(out, "outfit_gui", "outfit.pc2")
        garment = settings.more_garments.add()
        garment.source_cloth, garment.target_cloth, garment.pin_group = (objects["Ada Overskirt"],
                                                                         objects["Bo Overskirt"], "pin")
        assert bpy.context.scene == main
        bpy.ops.wm.save_as_mainfile(filepath=os.path.join(out, "gui.blend"))
        selected_scene(out)
        background_scene(out)
    finally:
        cloth_retarget.unregister()
    print(f"make_scenes: wrote {out}/scene.blend, long.blend, gui.blend, outfit.blend, selected.blend, "
          f"background.blend and other.blend with bpy {bpy.app.version_string}")


if __name__ == "__main__":
    main(sys.argv[1])
