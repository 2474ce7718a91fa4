"""Checks a .blend saved by Ctrl+S while a retarget ran in the GUI (gui_long_runs.py):
``blender -b mid_run.blend --python check_saved.py``. It must be the scene as the user had it:
no evaluation scene, the cloth's collision on, our Mesh Cache modifier shown, no cache objects.
Prints one line ``E2E-SAVED ...``; exits 1 on a problem (with --python-exit-code 1)."""

import sys

import bpy

problems = []
scenes = sorted(scene.name for scene in bpy.data.scenes)
if scenes != ["Outfit", "Scene"]:  # gui.blend's own (make_scenes.py)
    problems.append(f"scenes {scenes}: the run's evaluation scene was saved")
cloth = bpy.data.objects["Skirt"].modifiers["Cloth"]
if not cloth.collision_settings.use_collision:
    problems.append("the source cloth was saved with its collision switched off")
modifier = bpy.data.objects["Skirt.child"].modifiers.get("Cloth Retarget")
if modifier is None or not modifier.show_viewport:
    problems.append(f"the target cloth's Mesh Cache modifier was saved muted or missing: {modifier}")
caches = [obj.name for obj in bpy.data.objects if obj.get("cloth_retarget_role")]
if caches:
    problems.append(f"half-made caches saved: {caches}")
body_modifiers = [m.type for m in bpy.data.objects["Woman"].modifiers]
if body_modifiers != ["ARMATURE", "COLLISION"]:
    problems.append(f"the source body's modifiers were saved as {body_modifiers}")
if problems:
    print("E2E-SAVED FAIL: " + "; ".join(problems))
    sys.exit(1)
print(f"E2E-SAVED ok: saved mid-run as the user had it (scenes {scenes}, collision on, Mesh Cache shown, "
      f"{len(bpy.data.objects)} objects)")
