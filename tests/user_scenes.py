"""Scenes shaped as users make them, built here another way than the demo's and than
blender_scene's one layout: characters (a capsule body skinned to a two-bone rig, in a flared
skirt skinned to the hips) turned about the vertical, moved, under a parent Empty, FBX-scaled or
with their transforms applied; a baked simulation of one or two layers of skirts, an Alembic or
point cache of it; a decimated body. And the product's public surfaces driven on them: the
headless command, in this process or as a new one.

Every character is made at the origin, then placed (:class:`Placement`): the rigid transform it
applies is known, so a test can move the unplaced character's result itself.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import bpy
import numpy as np

from cloth_retarget.cli import command as cli
from cloth_retarget.core.pc2 import read_pc2

from blender_scene import capsule, play_from_pc2, rig

FRAMES = (1, 16)
REST_FRAME = 1  # the rigs hold their rest pose at frames 1 and 2; the simulations start at 1
REPO = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Placement:
    """Where a character stands and how the user put it there.

    ``turn`` degrees about the vertical and ``move`` (x, y metres) make the character's world
    transform; ``how`` says what carries it:

    - ``"rig"``: the armature object, body and cloths its children;
    - ``"empty"``: a parent Empty over the rig;
    - ``"fbx"``: as FBX imports: a parent Empty scaled 0.01, the meshes and bones 100 times larger;
    - ``"applied"``: the rig's transform applied (Ctrl A) to the rig, body and cloths: their
      objects at the origin, their meshes and bones where the character stands.
    """

    turn: float = 0.0
    move: tuple[float, float] = (0.0, 0.0)
    how: str = "rig"

    def matrix(self) -> np.ndarray:
        """The rigid transform (4, 4) from the character made at the origin to where it stands."""
        angle = math.radians(self.turn)
        matrix = np.eye(4)
        matrix[:2, :2] = [[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]]
        matrix[:2, 3] = self.move
        return matrix


HOME = Placement()


@dataclass(frozen=True)
class Figure:
    """A character's proportions: its capsule body and the resolution it is made at."""

    radius: float
    height: float
    segments: int
    rings: int


ADA = Figure(radius=0.15, height=1.65, segments=28, rings=20)  # the source
BO = Figure(radius=0.19, height=1.85, segments=20, rings=14)  # the targets: broader, taller, coarser

#: The source figure's skirt: a cone of quads flared from the hips (rings top to bottom), soft
#: enough to fall in folds when simulated.
SKIRT_SEGMENTS, SKIRT_RINGS = 20, 7
SKIRT_TOP, SKIRT_BOTTOM = (0.162, 0.87), (0.30, 0.45)  # (radius, height) of its top and bottom rings
#: How far outside the skirt an overskirt is dressed.
LAYER_GAP = 0.01


@dataclass
class Character:
    body: bpy.types.Object
    rig: bpy.types.Object
    cloths: dict[str, bpy.types.Object]  #: by garment: "Skirt", ...

    @property
    def cloth(self) -> bpy.types.Object:
        return self.cloths["Skirt"]


def empty_scene(frames: tuple[int, int] = FRAMES) -> bpy.types.Scene:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = frames
    scene.render.fps = 24
    return scene


def skirt(name: str, figure: Figure, outside: float = 0.0, scale: float = 1.0) -> bpy.types.Object:
    """The source's skirt dressed on ``figure`` at the origin (graded as the figure is to
    :data:`ADA`: radii by the bodies' radii, heights by their heights), ``outside`` metres
    further out; faces facing out, its top ring the vertex group "pin"."""
    rows = []
    for ring in range(SKIRT_RINGS):
        share = ring / (SKIRT_RINGS - 1)
        radius, height = (top + share * (bottom - top) for top, bottom in zip(SKIRT_TOP, SKIRT_BOTTOM))
        radius, height = radius * figure.radius / ADA.radius + outside, height * figure.height / ADA.height
        rows += [(radius * math.cos(angle), radius * math.sin(angle), height)
                 for angle in np.linspace(0, 2 * math.pi, SKIRT_SEGMENTS, endpoint=False)]
    ring = SKIRT_SEGMENTS
    faces = [(r * ring + s, (r + 1) * ring + s, (r + 1) * ring + (s + 1) % ring, r * ring + (s + 1) % ring)
             for r in range(SKIRT_RINGS - 1) for s in range(ring)]
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata((np.array(rows) * scale).tolist(), [], faces)
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    obj.vertex_groups.new(name="pin").add(list(range(ring)), 1.0, "REPLACE")
    return obj


def character(name: str, figure: Figure, placement: Placement = HOME,
              garments: dict[str, float] | None = None, frames: tuple[int, int] = FRAMES) -> Character:
    """A skinned capsule ``name`` dancing over ``frames``, dressed in ``garments`` (name: how
    far outside the skirt; "<name> <garment>" objects; by default a skirt, ``{}`` for none),
    placed as ``placement`` says."""
    scale = 100.0 if placement.how == "fbx" else 1.0
    body = capsule(name, figure.radius * scale, figure.height * scale, figure.segments, figure.rings)
    armature = rig(body, figure.height * scale, frames=frames)
    cloths = {garment: skirt(f"{name} {garment}", figure, outside, scale)
              for garment, outside in ({"Skirt": 0.0} if garments is None else garments).items()}
    for cloth in cloths.values():  # skinned to the hips, so that a simulation's pins follow them
        cloth.vertex_groups.new(name="hips").add(list(range(len(cloth.data.vertices))), 1.0, "REPLACE")
        cloth.modifiers.new("Armature", "ARMATURE").object = armature
    for child in (body, *cloths.values()):
        child.parent = armature
    root = armature
    if placement.how in ("empty", "fbx"):
        root = bpy.data.objects.new(f"{name} root", None)
        bpy.context.scene.collection.objects.link(root)
        armature.parent = root
        if placement.how == "fbx":
            root.scale = (0.01, 0.01, 0.01)
    root.rotation_euler.z = math.radians(placement.turn)
    root.location.xy = placement.move
    if placement.how == "applied":
        for obj in bpy.context.scene.objects:
            obj.select_set(obj in (armature, body, *cloths.values()))
        bpy.ops.object.transform_apply(location=True, rotation=True, scale=True)
    bpy.context.view_layer.update()
    return Character(body, armature, cloths)


def simulate(character: Character, frames: tuple[int, int] = FRAMES) -> None:
    """Blender's cloth solver on the character's garments (pinned by their group "pin"),
    colliding with the body and, outer with inner, with each other (an inner garment is a
    collider: a Collision modifier after its Cloth); baked."""
    character.body.modifiers.new("Collision", "COLLISION")
    cloths = list(character.cloths.values())
    for cloth in cloths:
        modifier = cloth.modifiers.new("Cloth", "CLOTH")
        modifier.settings.quality = 6
        modifier.settings.bending_stiffness = 0.05
        modifier.settings.vertex_group_mass = "pin"
        modifier.collision_settings.distance_min = 0.004
        modifier.point_cache.frame_start, modifier.point_cache.frame_end = frames
        if cloth is not cloths[-1]:
            cloth.modifiers.new("Collision", "COLLISION")
            cloth.collision.thickness_outer = 0.002
    with bpy.context.temp_override(scene=bpy.context.scene):
        bpy.ops.ptcache.bake_all(bake=True)


def first_in_stack(obj: bpy.types.Object, name: str, kind: str) -> bpy.types.Modifier:
    """A new modifier at the top of ``obj``'s stack, before its skinning."""
    modifier = obj.modifiers.new(name, kind)
    with bpy.context.temp_override(object=obj):
        bpy.ops.object.modifier_move_to_index(modifier=name, index=0)
    return modifier


def decimate(body: bpy.types.Object, ratio: float) -> None:
    """A Decimate at the top of ``body``'s stack (the skin weights go with the vertices kept):
    a lighter body of other triangles."""
    first_in_stack(body, "Decimate", "DECIMATE").ratio = ratio


def play_cached(cloth: bpy.types.Object, world: np.ndarray, path: Path) -> None:
    """``cloth`` plays the world positions ``world`` (F, N, 3) from a point cache in its object
    space (its modifiers replaced by a Mesh Cache): a cache made elsewhere, placed as the
    object is."""
    cloth.modifiers.clear()
    inverse = np.linalg.inv(np.array(cloth.matrix_world))
    play_from_pc2(cloth, transformed(world, inverse).astype(np.float32), str(path), FRAMES[0])


def to_alembic(cloth: bpy.types.Object, path: Path) -> bpy.types.Object:
    """``cloth`` exported to Alembic over :data:`FRAMES` and imported again: a new object played
    by a Mesh Sequence Cache modifier (no vertex groups: Alembic keeps none)."""
    for obj in bpy.context.scene.objects:
        obj.select_set(obj == cloth)
    bpy.context.view_layer.objects.active = cloth
    bpy.ops.wm.alembic_export(filepath=str(path), start=FRAMES[0], end=FRAMES[1], selected=True, flatten=True)
    before = set(bpy.data.objects)
    bpy.ops.wm.alembic_import(filepath=str(path))
    (imported,) = set(bpy.data.objects) - before
    return imported


def world_positions(obj: bpy.types.Object, frame: int) -> np.ndarray:
    """``obj``'s evaluated vertices (V, 3) in world space at ``frame`` of the user's scene."""
    bpy.context.scene.frame_set(frame)
    evaluated = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    return transformed(np.array([v.co[:] for v in evaluated.data.vertices]), np.array(evaluated.matrix_world))


def motion(obj: bpy.types.Object) -> np.ndarray:
    """``obj``'s evaluated world positions (F, V, 3) over :data:`FRAMES`."""
    return np.array([world_positions(obj, frame) for frame in range(FRAMES[0], FRAMES[1] + 1)])


def transformed(points: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    return points @ matrix[:3, :3].T + matrix[:3, 3]


def polygons(obj: bpy.types.Object) -> list[tuple[int, ...]]:
    """The polygons of ``obj``'s evaluated mesh (its modifiers may change them)."""
    mesh = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    return [tuple(polygon.vertices) for polygon in mesh.polygons]


# --- the product, driven as a user drives it -------------------------------------------------


@dataclass
class Run:
    """What a run of the headless command did."""

    code: int
    #: what it said: its errors and warnings (run_here), or all its output, Blender's own
    #: messages included (run_process)
    lines: list[str]
    report: dict | None  #: its JSON report, when it wrote one


def flags(source_cloth: str, pairs: list[tuple[str, str]], output: Path, *extra: str, source_body: str = "Ada"
          ) -> list[str]:
    """The command's flags retargeting ``source_cloth`` on ``source_body`` to the (target body,
    target cloth) ``pairs`` over :data:`FRAMES`, writing ``output`` (a folder for a crowd) and
    its report beside it; otherwise the defaults, and ``extra``."""
    args = ["--source-body", source_body, "--source-cloth", source_cloth]
    for body, cloth in pairs:
        args += ["--target-body", body, "--target-cloth", cloth]
    report = output / "report.json" if len(pairs) > 1 else output.with_suffix(".json")
    return [*args, "--frames", str(FRAMES[0]), str(FRAMES[1]), "--rest-frame", str(REST_FRAME),
            "--output", str(output), "--report", str(report), *extra]


def run_here(scene_file: Path, args: list[str]) -> Run:
    """The command in this process on ``scene_file`` (opened first), its frames in this process
    alone (``--processes 1``: no second process to start)."""
    bpy.ops.wm.open_mainfile(filepath=str(scene_file))
    errors = io.StringIO()
    with contextlib.redirect_stderr(errors):
        code = cli.main([*args, "--processes", "1"])
    return Run(code, errors.getvalue().splitlines(), _report(args))


def run_process(scene_file: Path, args: list[str], env: dict[str, str] | None = None) -> Run:
    """The command as a new process: ``python -m cloth_retarget SCENE.blend ...``."""
    done = subprocess.run([sys.executable, "-m", "cloth_retarget", str(scene_file), *args], cwd=REPO,
                          capture_output=True, text=True, timeout=300, env=env)
    return Run(done.returncode, (done.stdout + done.stderr).splitlines(), _report(args))


def _report(args: list[str]) -> dict | None:
    path = Path(args[args.index("--report") + 1])
    return json.loads(path.read_text()) if path.exists() else None


def played_world(pc2: Path, cloth: bpy.types.Object) -> np.ndarray:
    """A PC2 written for ``cloth`` (F, N, 3, its object space) in world space, as the cloth is
    placed in the open scene."""
    samples, _, _ = read_pc2(pc2)
    return transformed(samples.astype(np.float64), np.array(cloth.matrix_world))


class Layout:
    """A panel's layout that keeps the texts it is asked to show (and ignores the rest)."""

    def __init__(self):
        self.texts: list[str] = []

    def label(self, text: str = "", **_) -> None:
        self.texts.append(text)

    def __getattr__(self, name: str):
        return lambda *args, **kwargs: self  # column(), prop(), operator(), ...


def panel_texts() -> list[str]:
    """The texts the add-on's main panel shows now."""
    from cloth_retarget.ui.panel import CLOTHRETARGET_PT_main

    layout = Layout()
    CLOTHRETARGET_PT_main.draw(SimpleNamespace(layout=layout), bpy.context)
    return layout.texts
