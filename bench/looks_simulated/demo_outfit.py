"""The demo's own outfit as a case: the scene ``make demo`` builds (demo/scene.py: MakeHuman
characters dancing, the woman's top over her skirt simulated together, the man and the child
dressed by Fit Target Cloth and re-simulated), with its spread added: each target's outfit
simulated again from its dressed garments with every vertex moved 1 mm.

The spread is baked as the demo bakes its re-simulations: the skirt first, then the top with
only its own Cloth modifier, the body's collision and the skirt's switched on (demo/scene.py
switches the skirt's Cloth modifier off meanwhile, so the top meets the skirt as skinned, not
as simulated; the spread does the same, to be the re-simulation's twin).
"""

from __future__ import annotations

import time
from pathlib import Path

import bpy
import numpy as np

from .blender_parts import bake, copy_cloth
from .build import noise

#: ``make demo``'s scene (demo/__main__.py's defaults for the outfit).
DEMO_PARAMETERS = {"frames": 97, "subdivisions": 1, "targets": ("Man", "Child"), "quality": (10, 6),
                   "garment": "outfit", "fitting": "addon"}
LAYERS = ("Skirt", "Top")
NOISE, SEED = 0.001, 1


def demo_scene(progress) -> tuple[Path, dict]:
    """The demo's outfit scene and facts (built by the demo's code into its cache, or reused)."""
    from demo.__main__ import cached_scene
    from demo.makehuman import default_cache_dir

    return cached_scene(default_cache_dir().parent, progress, **DEMO_PARAMETERS)


def _spread_twin(resim: bpy.types.Object, dressed: bpy.types.Object, name: str, offsets: np.ndarray,
                 colliders: bpy.types.Collection) -> bpy.types.Object:
    """A copy of the dressed garment moved by ``offsets`` at rest, with the re-simulation's
    modifiers and settings, colliding with ``colliders``."""
    obj = dressed.copy()
    obj.data = dressed.data.copy()
    obj.name = obj.data.name = name
    for key in list(obj.keys()):
        del obj[key]
    resim.users_collection[0].objects.link(obj)
    rest = np.empty(3 * len(obj.data.vertices))
    obj.data.vertices.foreach_get("co", rest)
    obj.data.vertices.foreach_set("co", (rest.reshape(-1, 3) + offsets).ravel())
    obj.data.update()
    for modifier in resim.modifiers:
        made = obj.modifiers.new(modifier.name, modifier.type)
        if modifier.type == "ARMATURE":
            made.object = modifier.object
        elif modifier.type == "CLOTH":
            copy_cloth(modifier, made)
            made.collision_settings.collection = colliders
        elif modifier.type == "COLLISION":
            obj.collision.thickness_outer = resim.collision.thickness_outer
            obj.collision.cloth_friction = resim.collision.cloth_friction
    return obj


def build_demo_case(blend: Path, demo: dict, progress) -> dict:
    """Open the demo's scene, add and bake each target's spread; the case's facts (as
    build.build_case gives them)."""
    started = time.perf_counter()
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    scene = bpy.context.scene
    objects = bpy.data.objects
    characters = demo["characters"]
    source = characters[demo["source"]]
    cloths = {m for o in objects for m in o.modifiers if m.type in ("CLOTH", "COLLISION")}
    description = ("the demo's outfit (make demo): MakeHuman woman dancing in a top over a skirt; to the man "
                   "and the child")
    facts = {"case": {"name": "demo_outfit", "description": description, "noise": NOISE, "seed": SEED},
             "frames": [demo["frame_start"], demo["frame_end"]], "rest_frame": demo["frame_start"],
             "source": {"name": demo["source"], "body": source["body"], "rig": source["rig"],
                        "garments": [source["worn"][g] for g in LAYERS]},
             "layers": list(LAYERS), "hems": None, "targets": [], "seconds": {"simulations": {}},
             "vertices": {g: len(objects[source["worn"][g]].data.vertices) for g in LAYERS},
             "body_vertices": {n: len(objects[characters[n]["body"]].data.vertices)
                               for n in (demo["source"], *demo["targets"])}}
    for index, target in enumerate(demo["targets"]):
        info = characters[target]
        body = objects[info["body"]]
        colliders = bpy.data.collections.new(f"{target} colliders spread")
        scene.collection.children.link(colliders)
        colliders.objects.link(body)
        entry = {"name": target, "body": info["body"], "rig": info["rig"], "garments": []}
        twins = []
        for k, garment in enumerate(LAYERS):
            dressed, resim = objects[info["worn"][garment]], objects[info["worn_simulated"][garment]]
            twin = _spread_twin(resim, dressed, f"{dressed.name} (spread)",
                                noise(len(dressed.data.vertices), NOISE, SEED + 100 * index + k), colliders)
            # as demo/scene.py bakes: this cloth, the body's collision and those of the layers beneath
            on = {twin.modifiers["Cloth"], body.modifiers["Collision"],
                  *(t.modifiers["Collision"] for t in twins)}
            for modifier in cloths | {m for t in [*twins, twin] for m in t.modifiers
                                      if m.type in ("CLOTH", "COLLISION")}:
                modifier.show_viewport = modifier.show_render = modifier in on
            seconds = bake(scene, twin)
            facts["seconds"]["simulations"][twin.name] = seconds
            progress(f"demo_outfit: simulated {twin.name}: {seconds:.1f} s")
            if k < len(LAYERS) - 1:
                colliders.objects.link(twin)
            twins.append(twin)
            entry["garments"].append({"cloth": dressed.name, "resim": resim.name, "spread": twin.name})
        for modifier in cloths | {m for t in twins for m in t.modifiers if m.type in ("CLOTH", "COLLISION")}:
            modifier.show_viewport = modifier.show_render = True
        facts["targets"].append(entry)
    scene.frame_set(demo["frame_start"])
    facts["seconds"]["build"] = time.perf_counter() - started
    facts["seconds"]["demo_build"] = demo.get("build_seconds", 0.0)
    return facts

