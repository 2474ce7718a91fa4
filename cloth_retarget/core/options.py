"""What the user chooses, each defined once: name, label, description, default, range and unit.

The fields of :class:`BindOptions` (step 1) and :class:`RetargetOptions` (steps 2-6) are the one
definition of every option. The add-on's settings and panel, the command's flags, the checks of
a value, the report's options block and the README's option list are all made from
:func:`option_specs`: adding an option is one field here plus its use in the core.

The four inputs of the method (METHOD.md's ``B_S``, ``C_S``, ``B_T``, ``C_T``) are :data:`ROLES`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from enum import Enum
from typing import Any, Mapping


class OptionError(ValueError):
    """A value outside what its option allows; the message names the option."""


class DetailMode(str, Enum):
    WORLD = "WORLD"  #: the paper: add the detail vector in world space
    LOCAL = "LOCAL"  #: rotate it from the source's local cloth frame into the target's


@dataclass(frozen=True)
class OptionSpec:
    """How one option is shown and checked. ``kind`` is bool, int, float or an Enum subclass;
    ``minimum``/``maximum`` are inclusive; ``unit`` is "m" for lengths in Blender units, as
    Blender's own are (metres at a Unit Scale of 1; the panel shows them in the scene's units)."""

    name: str
    label: str
    description: str
    default: Any
    kind: type
    step: str  #: "bind", "transfer", "collision", "dynamics" or "drape": where it acts (groups the panel)
    minimum: float | None = None
    maximum: float | None = None
    unit: str = ""
    flag: str = ""  #: the command-line flag
    choices: tuple[tuple[str, str, str], ...] = ()  #: enum (value, label, description)
    #: names it had before, still read (job files, saved .blend files) and taken as flags
    old_names: tuple[str, ...] = ()

    @property
    def old_flags(self) -> tuple[str, ...]:
        return tuple(_flag_of(name) for name in self.old_names)

    def check(self, value: Any, who: str | None = None) -> Any:
        """``value`` as this option's kind, or :class:`OptionError` naming ``who`` (the flag,
        the label, ...) and what is allowed."""
        who = who or self.label
        if self.kind is bool:
            if not isinstance(value, (bool, int)):
                raise OptionError(f"{who}: expected on or off, not {value!r}")
            return bool(value)
        if isinstance(self.kind, type) and issubclass(self.kind, Enum):
            try:
                return self.kind(str(value.value if isinstance(value, Enum) else value).upper())
            except ValueError:
                allowed = ", ".join(value for value, _, _ in self.choices)
                raise OptionError(f"{who}: {value!r} is not one of {allowed}") from None
        if self.kind is int and (isinstance(value, bool) or not float(value).is_integer()):
            raise OptionError(f"{who}: expected a whole number, not {value!r}")
        number = self.kind(value)
        if not math.isfinite(number):
            raise OptionError(f"{who}: {value!r} is not a finite number")
        if (self.minimum is not None and number < self.minimum) or (
                self.maximum is not None and number > self.maximum):
            raise OptionError(f"{who}: {_plain(number)} is outside {self.range_text()}")
        return number

    def range_text(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        return f"{_plain(self.minimum)}..{_plain(self.maximum)}{unit}"


def _plain(number: float | None) -> str:
    return "" if number is None else f"{number:g}"


def _flag_of(name: str) -> str:
    return "--" + name.replace("_", "-")


def option(default: Any, label: str, description: str, *, step: str, minimum: float | None = None,
           maximum: float | None = None, unit: str = "", flag: str = "",
           choices: tuple[tuple[str, str, str], ...] = (), old_names: tuple[str, ...] = ()) -> Any:
    """A dataclass field that carries its :class:`OptionSpec` (completed by :func:`option_specs`).
    ``old_names``: what the option was called before, still accepted for it."""
    spec = {"label": label, "description": description, "step": step, "minimum": minimum,
            "maximum": maximum, "unit": unit, "flag": flag, "choices": choices, "old_names": old_names}
    return dataclasses.field(default=default, metadata={"option": spec})


@dataclass(frozen=True)
class BindOptions:
    """Step 1, the binding made at the rest frame."""

    control_faces: int = option(
        6, "Control Faces", "Body triangles each cloth vertex is bound to (the k nearest within the "
        "max distance)", step="bind", minimum=1, maximum=32)
    max_distance: float = option(
        0.1, "Max Distance", "Body triangles farther than this from a cloth vertex do not control "
        "it (a vertex with none that close uses its single nearest one)",
        step="bind", minimum=1e-4, maximum=1000.0, unit="m")


@dataclass(frozen=True)
class RetargetOptions:
    """Steps 2-6, every frame. The defaults are the measured best on the demo scenes (README,
    Quality); the paper's method is world details, no scaling, self-collision on, no passes."""

    detail_mode: DetailMode = option(
        DetailMode.WORLD, "Details", "How the source's detail vectors are carried onto the target",
        step="transfer", choices=(
            ("WORLD", "World", "Add the source's detail vectors as they are (the paper)"),
            ("LOCAL", "Local", "Carry details in the local frame of the body-oriented cloth, so "
                               "they turn with the limbs"),
        ))
    scale_details: bool = option(
        True, "Scale Details", "Scale details by how much smaller or larger the target garment is "
        "around each vertex (at most by the bodies' height ratio)", step="transfer")
    body_oriented_smoothing: int = option(
        15, "Body-Oriented Smoothing", "Passes smoothing what both body-oriented cloths do beyond a "
        "rigid motion, over the cloth (a loose skirt does not follow each thigh into the gap "
        "between the legs); 0 is the paper's method", step="transfer", minimum=0, maximum=200)
    collision_offset: float = option(
        0.004, "Collision Offset", "Distance kept between the cloth and the target body (never more "
        "than the target cloth's own distance at rest)",
        step="collision", minimum=0.0, maximum=10.0, unit="m", flag="--offset")
    self_collision: bool = option(
        False, "Self Collision", "Shorten detail vectors that would pierce the body-oriented target "
        "cloth (the paper's step)", step="collision")
    smoothing_passes: int = option(
        4, "Smoothing Passes", "Rounds that smooth the collision correction over the cloth (no dents "
        "or spikes), each followed by pushing the cloth onto its contact planes; 0 is the paper's "
        "method", step="collision", minimum=0, maximum=50)
    strain_passes: int = option(
        20, "Strain Passes", "Accelerated passes moving edge lengths towards the source's at that "
        "frame, scaled to the target garment (no rubber stretch), with pushes onto the contact "
        "planes between them; 0 is the paper's method", step="collision", minimum=0, maximum=200)
    dynamics: bool = option(
        False, "Dynamics", "After the steps above, give each target cloth its own inertia, stretch and "
        "swing: a simulation with the source cloth's material, guided by the retargeted cloth",
        step="dynamics")
    # The drape: the rest shapes the binding and the steps above start from. Off by
    # default: on scenes it was not chosen on it moved the user's own cloth at rest by millimetres
    # to centimetres, put an outer layer inside an inner one and was further from re-simulation on
    # some (bench/drape_effect.py; README, The drape).
    drape: bool = option(
        False, "Drape", "Settle both cloths on their bodies at the rest pose with Blender's cloth solver "
        "first, and retarget against the settled shapes: only the source's motion is carried over, the "
        "target keeps its own drape", step="drape")
    drape_hanging: float = option(
        0.6, "Drape Where Hanging", "Fraction of the drape taken where a cloth hangs away from its body "
        "(where it rests on it, all of it): a swinging part's drape at rest is a poorer guess of the "
        "shape it swings about", step="drape", minimum=0.0, maximum=1.0)
    drape_frames: int = option(
        40, "Drape Frames", "Frames the cloth solver settles each cloth for", step="drape", minimum=1,
        maximum=1000)
    drape_quality: int = option(
        5, "Drape Quality", "Solver steps per frame of the drape, where the source cloth has no cloth "
        "modifier (else all its settings are used)", step="drape", minimum=1, maximum=80)
    drape_mass: float = option(
        0.3, "Drape Mass", "Mass of a cloth vertex in the drape, where the source cloth has no cloth "
        "modifier", step="drape", minimum=0.001, maximum=10.0, unit="kg")
    drape_stiffness: float = option(
        15.0, "Drape Stiffness", "Tension, compression and shear stiffness of the drape, where the "
        "source cloth has no cloth modifier", step="drape", minimum=0.0, maximum=10000.0)
    drape_bending: float = option(
        0.5, "Drape Bending", "Bending stiffness of the drape, where the source cloth has no cloth "
        "modifier", step="drape", minimum=0.0, maximum=10000.0)
    drape_distance: float = option(
        0.004, "Drape Distance", "Collision distance of the cloth in the drape, where the source cloth "
        "has no cloth modifier", step="drape", minimum=0.0001, maximum=100.0, unit="m")


@dataclass(frozen=True)
class RunOptions:
    """How a headless run uses the machine."""

    processes: int = option(
        0, "Processes", "Processes the frames are shared among, this one included (0: as many as pay for "
        "their start, from the job's frames, cells and vertices and the dynamics pass, at most one per "
        "core that other work leaves idle: one for a short job); frames of an unbaked simulation are "
        "computed in one process, in order",
        step="run", minimum=0, maximum=256, old_names=("jobs",))


@dataclass(frozen=True)
class Role:
    name: str
    label: str
    description: str

    @property
    def flag(self) -> str:
        return _flag_of(self.name)


#: The method's four input meshes, in METHOD.md's order.
ROLES: tuple[Role, ...] = (
    Role("source_body", "Source Body", "The body the cloth was simulated or captured on"),
    Role("source_cloth", "Source Cloth", "The animated cloth to retarget"),
    Role("target_body", "Target Body", "The body that gets the cloth"),
    Role("target_cloth", "Target Cloth", "The same garment (same vertices and faces) dressed on the "
         "target body at the rest frame; receives the retargeted motion as a Mesh Cache modifier"),
)
ROLE_NAMES: tuple[str, ...] = tuple(role.name for role in ROLES)


#: Every option set: step 1, steps 2-6, the run.
OPTION_SETS = (BindOptions, RetargetOptions, RunOptions)


def option_specs() -> tuple[OptionSpec, ...]:
    """Every option, binding first, in the order the panel and the help show them."""
    specs = []
    for owner in OPTION_SETS:
        for field in dataclasses.fields(owner):
            spec = dict(field.metadata["option"])
            spec["flag"] = spec["flag"] or _flag_of(field.name)
            specs.append(OptionSpec(name=field.name, default=field.default, kind=type(field.default), **spec))
    return tuple(specs)


def options_from(values: Mapping[str, Any], who: Mapping[str, str] | None = None
                 ) -> tuple[BindOptions, RetargetOptions, RunOptions]:
    """The option sets from ``values`` (option name -> value; missing ones keep their default),
    each checked against its range: :class:`OptionError` names the first bad one by ``who[name]``
    (a flag, say) or its label."""
    values = under_current_names(values, who)
    checked: dict[str, Any] = {}
    for spec in option_specs():
        if spec.name in values:
            checked[spec.name] = spec.check(values[spec.name], (who or {}).get(spec.name))
    return tuple(owner(**{field.name: checked[field.name] for field in dataclasses.fields(owner)
                          if field.name in checked}) for owner in OPTION_SETS)


def under_current_names(values: Mapping[str, Any], who: Mapping[str, str] | None = None
                        ) -> dict[str, Any]:
    """``values`` (option name -> value) with each option's old name (:attr:`OptionSpec.old_names`)
    replaced by its name, other keys as they are; :class:`OptionError` when one option is given
    under two names, naming both by ``who[name]`` (a flag, say) or the name itself."""
    renamed = dict(values)
    for spec in option_specs():
        given = [name for name in (spec.name, *spec.old_names) if name in values]
        if len(given) > 1:
            named = [(who or {}).get(name, name) for name in given]
            old = ", ".join(shown for name, shown in zip(given, named) if name != spec.name)
            raise OptionError(f"{' and '.join(named)}: one option ({spec.label}) given twice, {old} "
                              f"its old name; give only {(who or {}).get(spec.name, spec.name)}")
        if given and given[0] != spec.name:
            renamed[spec.name] = renamed.pop(given[0])
    return renamed


def as_plain(options: BindOptions | RetargetOptions | RunOptions) -> dict[str, Any]:
    """Option name -> value with enums as their strings (for reports)."""
    return {k: v.value if isinstance(v, Enum) else v for k, v in dataclasses.asdict(options).items()}
