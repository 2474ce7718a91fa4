"""The demo scene: MakeHuman characters dancing in a flared skirt (or a loose top), built with Blender
as a module.

A source woman wears a knee-length flared skirt simulated with Blender's cloth solver and baked into
the .blend. Each target (a heavier man, a child) gets the same garment, vertex for vertex, fitted
to its own body at rest by Cloth Retarget's Fit Target Cloth ("Man Skirt", no modifiers: what the
retarget writes onto; ``fitting="hand"``: the garment's own shape fitted onto that body as the
source's is, demo/fitting.py), and the same garment simulated directly on its body from that
fitted shape with identical settings ("Man Skirt (simulated)", hidden in renders: the reference a
retarget is compared with). All rigs are the MakeHuman default
skeleton and play the same pose-bone rotations; root translations scale with body height.

    cd /work/main && .venv/bpy-5.0.1/bin/python -c "from pathlib import Path; \\
        from demo.scene import build_demo_scene; build_demo_scene(Path('out/demo.blend'))"

The top (``garment="top"``) makes objects "Woman Top", "Man Top", "Man Top (simulated)", ...
This module puts the scene together; the parts are in their own modules: the garments' shapes
(:mod:`demo.skirt`, :mod:`demo.top`), fitting them onto each body at rest (:mod:`demo.fitting`),
the dance (:mod:`demo.dance`) and the Blender objects, modifiers and bakes
(:mod:`demo.blender_objects`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import bpy
import numpy as np
from mathutils import Vector

from cloth_retarget.blender.fitting import fit_target_cloth
from cloth_retarget.blender.stages import Task
from demo import makehuman as mh
from demo.blender_objects import (add_cloth, add_collision, add_pin_group, add_skinning, bake, new_armature,
                                  new_mesh, new_object)
from demo.dance import animate, dance_keys
from demo.fitting import BodyDistance, fit_skirt, fit_top
from demo.skirt import skirt_topology
from demo.top import top_topology


@dataclass(frozen=True)
class CharacterSpec:
    """MakeHuman macro sliders (0..1) of one character."""

    gender: float
    age: float
    muscle: float
    weight: float
    height: float = 0.5


#: Source first; the targets are shaped with macro targets only. After the man and the child, the
#: crowd (demo/crowd.py): heights and builds around the source's.
CHARACTERS: dict[str, CharacterSpec] = {
    "Woman": CharacterSpec(gender=0.0, age=0.5, muscle=0.5, weight=0.5, height=0.55),
    "Man": CharacterSpec(gender=1.0, age=0.5, muscle=0.6, weight=0.85),
    "Child": CharacterSpec(gender=0.5, age=0.1, muscle=0.5, weight=0.5),
    "Tall Woman": CharacterSpec(gender=0.0, age=0.55, muscle=0.5, weight=0.45, height=0.95),
    "Petite Woman": CharacterSpec(gender=0.1, age=0.45, muscle=0.4, weight=0.4, height=0.1),
    "Heavy Woman": CharacterSpec(gender=0.0, age=0.6, muscle=0.4, weight=0.95, height=0.5),
    "Old Woman": CharacterSpec(gender=0.05, age=0.95, muscle=0.3, weight=0.6, height=0.35),
    "Teen": CharacterSpec(gender=0.4, age=0.3, muscle=0.45, weight=0.4, height=0.5),
    "Boy": CharacterSpec(gender=0.9, age=0.15, muscle=0.5, weight=0.5),
    "Slim Man": CharacterSpec(gender=1.0, age=0.5, muscle=0.4, weight=0.3, height=0.7),
    "Strong Man": CharacterSpec(gender=1.0, age=0.45, muscle=0.95, weight=0.7, height=0.6),
}
SOURCE = "Woman"

FPS = 24
#: Gap between neighbouring characters' bounding boxes (m).
GAP = 0.3
#: The garments :func:`build_demo_scene` makes -> the object name's word.
GARMENTS = {"skirt": "Skirt", "top": "Top"}

Progress = Callable[[str], object]


@dataclass
class CharacterInfo:
    """Object names and facts of one character (metres). ``skirt`` / ``skirt_simulated`` name the
    garment whichever it is (the top too); ``garment`` / ``garment_simulated`` are aliases."""

    name: str
    collection: str
    body: str
    rig: str
    skirt: str
    skirt_simulated: str | None
    height: float
    body_vertices: int
    location_x: float
    rest_clearance: float

    @property
    def garment(self) -> str:
        return self.skirt

    @property
    def garment_simulated(self) -> str | None:
        return self.skirt_simulated


@dataclass
class DemoScene:
    """What :func:`build_demo_scene` made. ``sim_seconds_per_frame``: cloth object -> wall seconds
    per simulated frame (bake time / frames, the scene evaluation included)."""

    path: Path | None
    source: str
    targets: tuple[str, ...]
    characters: dict[str, CharacterInfo]
    frame_start: int
    frame_end: int
    fps: int
    garment_vertices: int
    garment_faces: int
    sim_seconds_per_frame: dict[str, float] = field(default_factory=dict)
    build_seconds: float = 0.0
    stage_seconds: dict[str, float] = field(default_factory=dict)


def fit_with_addon(scene: bpy.types.Scene, source_body: bpy.types.Object, source_garment: bpy.types.Object,
                   target_body: bpy.types.Object, name: str) -> tuple[bpy.types.Object, float]:
    """The target's garment made by Cloth Retarget's Fit Target Cloth from the source's at the
    rest frame (1), pinned where the source's is: the object and its clearance from the body."""
    objects = {"source_body": source_body, "source_cloth": source_garment, "target_body": target_body}
    obj, report = Task(fit_target_cloth(scene, objects, 1, name, "pin")).run()
    return obj, report.facts["min_distance"]


def _camera_and_light(scene: bpy.types.Scene, xmin: float, xmax: float, top: float) -> None:
    cam = new_object("Camera", bpy.data.cameras.new("Camera"), scene.collection)
    cam.data.lens = 50.0
    half_w = math.atan(cam.data.sensor_width / 2 / cam.data.lens)
    half_h = math.atan(cam.data.sensor_width * 9 / 16 / 2 / cam.data.lens)
    centre = Vector(((xmin + xmax) / 2, 0.0, top / 2))
    dist = 1.1 * max((xmax - xmin) / 2 / math.tan(half_w), top / 2 / math.tan(half_h)) + 0.3
    pitch = math.radians(8.0)
    cam.location = centre + Vector((0.0, -dist * math.cos(pitch), dist * math.sin(pitch)))
    cam.rotation_euler = (centre - cam.location).to_track_quat("-Z", "Y").to_euler()
    scene.camera = cam
    sun = new_object("Sun", bpy.data.lights.new("Sun", "SUN"), scene.collection)
    sun.data.energy = 3.0
    sun.rotation_euler = (math.radians(50), 0.0, math.radians(-30))
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.render.resolution_x, scene.render.resolution_y = 960, 540
    scene.display.shading.color_type = "OBJECT"


#: How a target's garment is made: "addon" fits the source's with Cloth Retarget's Fit Target
#: Cloth (blender/fitting.py), "hand" fits the garment's own shape onto the target as the source's
#: is (demo/fitting.py).
FITTINGS = ("addon", "hand")


def build_demo_scene(
    path: Path | None = None,
    *,
    garment: str = "skirt",
    frames: int = 97,
    subdivisions: int = 1,
    targets: tuple[str, ...] = ("Man", "Child"),
    simulate_targets: bool = True,
    quality: int = 10,
    fitting: str = "addon",
    progress: Progress = print,
) -> DemoScene:
    """Reset the file, build the source and ``targets`` wearing ``garment`` ("skirt" or "top",
    see :data:`GARMENTS`), each target's garment made as ``fitting`` says (:data:`FITTINGS`),
    bake the cloth, save to ``path`` if given."""
    if fitting not in FITTINGS:
        raise ValueError(f"unknown fitting {fitting!r}; one of {FITTINGS}")
    if garment not in GARMENTS:
        raise ValueError(f"unknown garment {garment!r}; one of {sorted(GARMENTS)}")
    label = GARMENTS[garment]
    t_start = time.perf_counter()
    stages: dict[str, float] = {}
    names = (SOURCE, *[t for t in targets if t != SOURCE])
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, frames
    scene.render.fps, scene.render.fps_base = FPS, 1.0
    scene.frame_set(1)

    t0 = time.perf_counter()
    chars = {n: mh.build_character(**vars(CHARACTERS[n])) for n in names}
    src = chars[SOURCE]
    knee = float(np.mean([src.skeleton.head(f"lowerleg01.{s}")[2] for s in "LR"]))
    if garment == "skirt":
        topology = skirt_topology(src.skirt, knee)
    else:
        top = top_topology(src)
    half = {n: float(np.abs(c.body.vertices[:, 0]).max()) for n, c in chars.items()}
    xs, x = {}, 0.0
    for i, n in enumerate(names):
        x += 0.0 if i == 0 else half[names[i - 1]] + GAP + half[n]
        xs[n] = x
    shift = (xs[names[0]] - half[names[0]] + xs[names[-1]] + half[names[-1]]) / 2
    xs = {n: v - shift for n, v in xs.items()}
    stages["characters (numpy)"] = time.perf_counter() - t0
    if garment == "skirt":
        progress(f"demo: {len(names)} MakeHuman characters, garment {topology.shape[0]} helper rings "
                 f"x {topology.shape[1]} ({time.perf_counter() - t0:.1f} s)")
    else:
        progress(f"demo: {len(names)} MakeHuman characters, top of {len(top.vertices)} tights helper "
                 f"vertices ({time.perf_counter() - t0:.1f} s)")

    infos: dict[str, CharacterInfo] = {}
    bodies: dict[str, bpy.types.Object] = {}
    cloths: list[bpy.types.Object] = []
    garment_counts: set[tuple[int, int]] = set()
    keys = None
    colours = {"body": (0.80, 0.62, 0.52, 1.0), "source": (0.75, 0.12, 0.15, 1.0),
               "target": (0.15, 0.35, 0.75, 1.0), "simulated": (0.20, 0.60, 0.30, 1.0)}
    for n in names:
        t0 = time.perf_counter()
        c = chars[n]
        coll = bpy.data.collections.new(n)
        scene.collection.children.link(coll)
        rig = new_armature(f"{n} Rig", c.skeleton, coll)
        rig.location = (xs[n], 0.0, 0.0)
        body = new_object(n, new_mesh(n, c.body.vertices, c.body.faces), coll)
        body.color = colours["body"]
        add_skinning(body, rig, c.body_weights)
        add_collision(body)
        if keys is None:  # the dance is made on the source rig and played on every rig
            rest = {b.name: b.matrix_local.to_quaternion() for b in rig.data.bones}
            keys = dance_keys(c.skeleton, rest, frames)
            to_local = rig.data.bones["root"].matrix_local.to_3x3().inverted()
        animate(rig, keys, c.height_m / src.height_m, to_local)
        skirt_name = f"{n} {label}"
        simulated = None
        if n == SOURCE or fitting == "hand":
            body_distance = BodyDistance(c.body.vertices, c.body.faces)
            if garment == "skirt":
                fitted = fit_skirt(c, topology, subdivisions, body_distance)
            else:
                fitted = fit_top(c, top, subdivisions, body_distance)  # the same ease (cm) on every body
            skirt = new_object(skirt_name, new_mesh(skirt_name, fitted.vertices, fitted.faces), coll)
            skirt.parent = rig
            add_pin_group(skirt, fitted.pin)
            weights, clearance = fitted.weights, float(fitted.clearance.min())
        else:  # Cloth Retarget's Fit Target Cloth: the source's garment carried onto this body
            skirt, clearance = fit_with_addon(scene, bodies[SOURCE], source_garment, body, skirt_name)
            weights = {}  # the fitted mesh carries the source garment's skin weights and pin group
        garment_counts.add((len(skirt.data.vertices), len(skirt.data.polygons)))
        if n == SOURCE:
            skirt.color = colours["source"]
            add_skinning(skirt, rig, weights)
            add_cloth(skirt, coll, frames, quality)
            cloths.append(skirt)
            source_garment = skirt
        else:
            skirt.color = colours["target"]
            if simulate_targets:
                sim_name = f"{n} {label} (simulated)"
                sim = new_object(sim_name, skirt.data.copy(), coll)
                sim.data.name = sim_name
                sim.color = colours["simulated"]
                sim.hide_render = True
                add_skinning(sim, rig, weights)  # the copy of the garment's mesh brings its pin group
                add_cloth(sim, coll, frames, quality)
                cloths.append(sim)
                simulated = sim.name
        bodies[n] = body
        infos[n] = CharacterInfo(
            name=n, collection=coll.name, body=body.name, rig=rig.name, skirt=skirt.name,
            skirt_simulated=simulated, height=c.height_m, body_vertices=c.body.n_verts,
            location_x=xs[n], rest_clearance=clearance,
        )
        stages[f"build {n}"] = time.perf_counter() - t0
        progress(f"demo: {n}: height {c.height_m:.3f} m, body {c.body.n_verts} verts, garment "
                 f"{len(skirt.data.vertices)} verts ({'source' if n == SOURCE else fitting + ' fitted'}), "
                 f"rest clearance >= {clearance * 1000:.1f} mm ({time.perf_counter() - t0:.1f} s)")
    if len(garment_counts) != 1:
        raise RuntimeError(f"garments differ between characters: {garment_counts}")
    (n_verts, n_faces), = garment_counts

    xmin = min(xs[n] - half[n] for n in names)
    xmax = max(xs[n] + half[n] for n in names)
    _camera_and_light(scene, xmin, xmax, max(c.height_m for c in chars.values()))

    # bake each cloth alone (the others' cloth and the other bodies' collisions switched off)
    sim_spf: dict[str, float] = {}
    switchable = [m for o in cloths for m in o.modifiers if m.type == "CLOTH"]
    switchable += [m for o in bodies.values() for m in o.modifiers if m.type == "COLLISION"]
    for obj in cloths:
        owner = next(n for n, i in infos.items() if obj.name in (i.skirt, i.skirt_simulated))
        mine = {obj.modifiers["Cloth"].name: obj, "Collision": bodies[owner]}
        for m in switchable:
            on = mine.get(m.name) is m.id_data
            m.show_viewport = m.show_render = on
        t = bake(scene, obj)
        sim_spf[obj.name] = t / frames
        stages[f"simulate {obj.name}"] = t
        progress(f"demo: simulated {obj.name}: {frames} frames in {t:.1f} s ({t / frames:.3f} s/frame)")
    for m in switchable:
        m.show_viewport = m.show_render = True
    scene.frame_set(1)

    if path is not None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        bpy.ops.wm.save_as_mainfile(filepath=str(path))
        stages["save"] = time.perf_counter() - t0
    total = time.perf_counter() - t_start
    progress(f"demo: built in {total:.1f} s" + (f", saved {path}" if path else ""))
    return DemoScene(
        path=path, source=SOURCE, targets=names[1:], characters=infos, frame_start=1, frame_end=frames,
        fps=FPS, garment_vertices=n_verts, garment_faces=n_faces, sim_seconds_per_frame=sim_spf,
        build_seconds=total, stage_seconds=stages,
    )
