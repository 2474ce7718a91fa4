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
from cloth_retarget.blender.stages import Driver
from demo import makehuman as mh
from demo.blender_objects import (
    add_cloth,
    add_collision,
    add_pin_group,
    add_skinning,
    bake,
    new_armature,
    new_mesh,
    new_object,
)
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
#: What each ``garment`` of :func:`build_demo_scene` dresses the characters in, inner to outer:
#: the outfit is the top over the skirt, its hem over the skirt's waistband.
WORN = {"skirt": ("skirt",), "top": ("top",), "outfit": ("skirt", "top")}

Progress = Callable[[str], object]


@dataclass
class CharacterInfo:
    """Object names and facts of one character (metres). ``skirt`` / ``skirt_simulated`` name the
    (first) garment whichever it is (the top too); ``garment`` / ``garment_simulated`` are
    aliases; ``worn`` / ``worn_simulated`` name each garment of an outfit by its word
    (:data:`GARMENTS`), inner to outer. ``rest_clearance``: the least of the garments'."""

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
    worn: dict[str, str] = field(default_factory=dict)
    worn_simulated: dict[str, str | None] = field(default_factory=dict)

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
    obj, report = Driver(fit_target_cloth(scene, objects, 1, name, "pin")).run()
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
    quality: int | tuple[int, ...] = 10,
    fitting: str = "addon",
    progress: Progress = print,
) -> DemoScene:
    """Reset the file, build the source and ``targets`` wearing ``garment`` ("skirt", "top" or
    "outfit", see :data:`WORN`), each target's garments made as ``fitting`` says
    (:data:`FITTINGS`), bake the cloth (``quality``: the cloth solver's quality steps, of every
    garment or one per garment worn), save to ``path`` if given. In the outfit, each top is
    simulated after the skirt beneath it, the skirt a collider of the top."""
    if fitting not in FITTINGS:
        raise ValueError(f"unknown fitting {fitting!r}; one of {FITTINGS}")
    if garment not in WORN:
        raise ValueError(f"unknown garment {garment!r}; one of {sorted(WORN)}")
    kinds = WORN[garment]
    steps = dict(zip(kinds, quality if isinstance(quality, (tuple, list)) else [quality] * len(kinds),
                     strict=True))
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
    shapes = {"skirt": skirt_topology(src.skirt, knee) if "skirt" in kinds else None,
              "top": top_topology(src) if "top" in kinds else None}
    half = {n: float(np.abs(c.body.vertices[:, 0]).max()) for n, c in chars.items()}
    xs, x = {}, 0.0
    for i, n in enumerate(names):
        x += 0.0 if i == 0 else half[names[i - 1]] + GAP + half[n]
        xs[n] = x
    shift = (xs[names[0]] - half[names[0]] + xs[names[-1]] + half[names[-1]]) / 2
    xs = {n: v - shift for n, v in xs.items()}
    stages["characters (numpy)"] = time.perf_counter() - t0
    made = ([f"skirt of {shapes['skirt'].shape[0]} helper rings x {shapes['skirt'].shape[1]}"]
            if "skirt" in kinds else [])
    made += [f"top of {len(shapes['top'].vertices)} tights helper vertices"] if "top" in kinds else []
    progress(f"demo: {len(names)} MakeHuman characters, {' and '.join(made)} ({time.perf_counter() - t0:.1f} "
             "s)")

    infos: dict[str, CharacterInfo] = {}
    bodies: dict[str, bpy.types.Object] = {}
    # (cloth, its character, its garment) to bake, in order
    cloths: list[tuple[bpy.types.Object, str, str]] = []
    garment_counts: dict[str, set[tuple[int, int]]] = {kind: set() for kind in kinds}
    source_garments: dict[str, bpy.types.Object] = {}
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
        worn, worn_simulated, clearances = {}, {}, []
        body_distance = BodyDistance(c.body.vertices,
                                     c.body.faces) if n == SOURCE or fitting == "hand" else None
        for kind in kinds:
            name = f"{n} {GARMENTS[kind]}"
            if body_distance is not None:
                fit = fit_skirt if kind == "skirt" else fit_top  # the top: the same ease (cm) on every body
                fitted = fit(c, shapes[kind], subdivisions, body_distance)
                cloth = new_object(name, new_mesh(name, fitted.vertices, fitted.faces), coll)
                cloth.parent = rig
                add_pin_group(cloth, fitted.pin)
                weights, clearance = fitted.weights, float(fitted.clearance.min())
            else:  # Cloth Retarget's Fit Target Cloth: the source's garment carried onto this body
                cloth, clearance = fit_with_addon(scene, bodies[SOURCE], source_garments[kind], body, name)
                weights = {}  # the fitted mesh carries the source garment's skin weights and pin group
            garment_counts[kind].add((len(cloth.data.vertices), len(cloth.data.polygons)))
            clearances.append(clearance)
            simulated = None
            if n == SOURCE:
                cloth.color = colours["source"]
                add_skinning(cloth, rig, weights)
                add_cloth(cloth, coll, frames, steps[kind])
                cloths.append((cloth, n, kind))
                source_garments[kind] = cloth
            else:
                cloth.color = colours["target"]
                if simulate_targets:
                    sim = new_object(f"{name} (simulated)", cloth.data.copy(), coll)
                    sim.data.name = sim.name
                    sim.color = colours["simulated"]
                    sim.hide_render = True
                    add_skinning(sim, rig, weights)  # the copy of the garment's mesh brings its pin group
                    add_cloth(sim, coll, frames, steps[kind])
                    cloths.append((sim, n, kind))
                    simulated = sim.name
            worn[GARMENTS[kind]], worn_simulated[GARMENTS[kind]] = cloth.name, simulated
        if len(kinds) > 1:  # the garments beneath collide with the ones over them
            for obj in [bpy.data.objects[worn[GARMENTS[k]]] for k in kinds[:-1]]:
                if obj.modifiers.get("Cloth"):
                    add_collision(obj)
            for obj in [bpy.data.objects[o] for o in list(worn_simulated.values())[:-1] if o]:
                add_collision(obj)
        bodies[n] = body
        first = GARMENTS[kinds[0]]
        infos[n] = CharacterInfo(
            name=n, collection=coll.name, body=body.name, rig=rig.name, skirt=worn[first],
            skirt_simulated=worn_simulated[first], height=c.height_m, body_vertices=c.body.n_verts,
            location_x=xs[n], rest_clearance=min(clearances), worn=worn, worn_simulated=worn_simulated,
        )
        stages[f"build {n}"] = time.perf_counter() - t0
        vertices = " + ".join(str(len(bpy.data.objects[o].data.vertices)) for o in worn.values())
        progress(f"demo: {n}: height {c.height_m:.3f} m, body {c.body.n_verts} verts, garment "
                 f"{vertices} verts ({'source' if n == SOURCE else fitting + ' fitted'}), "
                 f"rest clearance >= {min(clearances) * 1000:.1f} mm ({time.perf_counter() - t0:.1f} s)")
    for kind, counts in garment_counts.items():
        if len(counts) != 1:
            raise RuntimeError(f"the {kind} differs between characters: {counts}")
    (n_verts, n_faces), = garment_counts[kinds[0]]

    xmin = min(xs[n] - half[n] for n in names)
    xmax = max(xs[n] + half[n] for n in names)
    _camera_and_light(scene, xmin, xmax, max(c.height_m for c in chars.values()))

    # bake each cloth alone: only its own cloth modifier on, and only the collisions of its body
    # and of the garments beneath it (baked before it) on
    sim_spf: dict[str, float] = {}
    switchable = [m for o, _, _ in cloths for m in o.modifiers if m.type in ("CLOTH", "COLLISION")]
    switchable += [m for o in bodies.values() for m in o.modifiers if m.type == "COLLISION"]
    for obj, owner, kind in cloths:
        beneath = [o for o, who, k in cloths if who == owner and kinds.index(k) < kinds.index(kind)
                   and (o.name in infos[owner].worn_simulated.values())
                   == (obj.name in infos[owner].worn_simulated.values())]
        on = {obj.modifiers["Cloth"], bodies[owner].modifiers["Collision"],
              *(o.modifiers["Collision"] for o in beneath)}
        for m in switchable:
            m.show_viewport = m.show_render = m in on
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
