"""The evaluation cases: who wears what, doing what (bpy-free specs).

Every case but the demo's is built by build.py from these specs: a source character wearing
its garments, simulated with Blender's cloth solver; each target dressed in the same meshes at
the rest frame (frame 1) by the product's Fit Target Cloth, re-simulated from there, and
re-simulated again with every vertex of its dressed garments moved 1 mm (the spread).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .blender_parts import ClothSettings
from .skeletons import Proportions


@dataclass(frozen=True)
class Character:
    name: str
    proportions: Proportions


@dataclass(frozen=True)
class Layer:
    """One garment: its kind ("skirt", "cape", "top": long-sleeved, or "trousers"), its top and
    bottom as (joint, offset m) landmarks of the source's rest skeleton (a Left/Right joint: both
    sides' mean), its grid (a top's torso; the trousers' pelvis, waist to crotch, and ``bottom``
    their hem), flare (degrees; the trousers' legs'), clearance (m) and span (degrees about the
    back); the bone it is pinned to; ``gap`` kept from the layer beneath (the previous one), if
    any; ``limb_rows`` the rings of each sleeve or trouser leg."""

    name: str
    kind: str
    top: tuple[str, float]
    bottom: tuple[str, float]
    rows: int
    columns: int
    flare: float
    bone: str
    clearance: float = 0.012
    span: float = 360.0
    gap: float = 0.0
    limb_rows: int = 0


@dataclass(frozen=True)
class Case:
    """A scene: ``motion`` (a name of motions.MOTIONS, or "mocap" for the captured clip on
    rigs imported from it) over ``frames`` frames, the source and its targets, the garments
    inner to outer, their cloth settings, how the targets are dressed ("fit": the product's Fit
    Target Cloth; "own": the same cuts made round each target's body), and the spread's noise
    (m) and seed. ``arms`` and ``legs``: the procedural rigs' rest pose, each limb that many
    degrees out from the body. ``phases``: (name, first, last frame) spans of the motion that
    the regions' table gives distances over."""

    name: str
    description: str
    motion: str
    frames: int
    source: Character
    targets: tuple[Character, ...]
    layers: tuple[Layer, ...]
    cloth: ClothSettings = field(default_factory=ClothSettings)
    dressing: str = "fit"
    noise: float = 0.001
    seed: int = 1
    arms: float = 22.0
    legs: float = 0.0
    phases: tuple[tuple[str, int, int], ...] = ()


WOMAN = Character("Woman", Proportions())
TALL = Character("Tall", Proportions(scale=1.3, girth=1.1, hips=1.1, limbs=1.05))
CHILD = Character("Child", Proportions(scale=0.58, leg=0.88, arm=0.92, neck=0.9, head=1.45, girth=1.12,
                                       hips=1.0, limbs=1.05))
WIDE_MAN = Character("Wide Man", Proportions(scale=1.06, torso=1.05, hip_width=1.3, shoulder_width=1.15,
                                             girth=1.3, hips=1.35, limbs=1.15))

WIDE_SKIRT = Layer("Skirt", "skirt", top=("Hips", 0.08), bottom=("LeftKnee", -0.04), rows=28, columns=72,
                   flare=38.0, bone="Hips")
CAPE = Layer("Cape", "cape", top=("LeftCollar", 0.01), bottom=("LeftKnee", -0.12), rows=44, columns=36,
             flare=7.0, bone="Chest2", clearance=0.015, span=150.0)
INNER_SKIRT = Layer("Inner", "skirt", top=("Hips", 0.08), bottom=("LeftKnee", -0.02), rows=26, columns=64,
                    flare=6.0, bone="Hips", clearance=0.012)
#: A loose long-sleeved top from the base of the neck to the hips, pinned round the neckline; and
#: wide trousers (pinned at the waist) whose legs flare 6 degrees, down to 3 cm above the ankles.
TOP = Layer("Top", "top", top=("LeftCollar", 0.05), bottom=("Hips", -0.03), rows=24, columns=48, flare=4.0,
            bone="Chest2", limb_rows=22)
TROUSERS = Layer("Trousers", "trousers", top=("Hips", 0.08), bottom=("LeftAnkle", 0.03), rows=9, columns=48,
                 flare=6.0, bone="Hips", limb_rows=28)
#: Tops and trousers have parts that meet: each simulation keeps them apart (self-collision), and
#: its limbs move fast through narrow tubes (more collision passes).
SELF_COLLIDING = ClothSettings(self_collision=True, collision_quality=4)
OVERSKIRT = Layer("Outer", "skirt", top=("Hips", 0.08), bottom=("LeftHip", -0.30), rows=18, columns=72,
                  flare=34.0, bone="Hips", clearance=0.027, gap=0.015)

#: Fit Target Cloth dresses the targets but where it squashes an edge to under a quarter of the
#: garment's scale (build.py refuses those): on the captured clip's child a skirt edge to 12 % of
#: its length where the skirt's edges are at 58 % (another is stretched 2.3 times), on the wide
#: man an inner skirt's edge to 24 % where its edges are at 129 %. Those two are dressed "own",
#: which also gives the product target cloths that it did not make (and two layers kept apart).
CASES = (
    Case("mocap_sit", "a captured clip (MocapBank): standing, then sitting down, in a wide skirt; woman to "
         "child",
         "mocap", 96, WOMAN, (CHILD,), (WIDE_SKIRT,), dressing="own"),
    Case("cape_walk_turn", "a walk with a half turn in a cape pinned at the shoulders; woman to wide man",
         "walk_half_turn", 96, WOMAN, (WIDE_MAN,), (CAPE,)),
    Case("skirt_tall_run", "a run with a 90-degree turn in a wide skirt; woman to a 1.3x taller, wider woman",
         "run_turn", 84, WOMAN, (TALL,), (WIDE_SKIRT,)),
    Case("skirt_child_kick", "a front kick and a side kick in a wide skirt; woman to a 0.58x child",
         "kicks", 84, WOMAN, (CHILD,), (WIDE_SKIRT,)),
    Case("layers_wide_man", "two layers (straight skirt under a flared overskirt), a walk with a half turn; "
         "woman to wide-hipped man", "walk_half_turn", 96, WOMAN, (WIDE_MAN,), (INNER_SKIRT, OVERSKIRT),
         dressing="own"),
    Case("top_arms_cross", "a long-sleeved top, the arms raised above the head, then crossed in front; "
         "woman (A-pose at rest) to a 1.3x taller, wider woman and to the wide man", "arms_raise_cross", 96,
         WOMAN, (TALL, WIDE_MAN), (TOP,), cloth=SELF_COLLIDING, arms=45.0,
         phases=(("overhead", 41, 51), ("crossed", 73, 96))),
    Case("trousers_walk_kick", "wide trousers, a walk, a stop and a front kick; woman (legs 8 degrees apart "
         "at rest) to the wide man and to the child", "walk_kick", 96, WOMAN, (WIDE_MAN, CHILD), (TROUSERS,),
         cloth=SELF_COLLIDING, legs=8.0, phases=(("walk", 13, 46), ("kick", 61, 82))),
    Case("cape_run_turn", "a run with a 90-degree turn in a cape pinned at the shoulders; woman to the wide "
         "man and to the child", "run_turn", 84, WOMAN, (WIDE_MAN, CHILD), (CAPE,),
         phases=(("run", 13, 34), ("turn", 35, 56))),
)
