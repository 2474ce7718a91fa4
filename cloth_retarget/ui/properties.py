"""The settings, a PropertyGroup on the scene: saved in the .blend with everything else.

The four objects come from ``core.options.ROLES`` and every option from ``core.options``'s
definitions (label, description, default, range, unit): nothing here repeats them. Every
setting's ``update`` tells the session (blender/session.py) that it changed: the live preview
follows the settings so.
"""

from __future__ import annotations

from enum import Enum

import bpy
from bpy.props import (
    BoolProperty,
    CollectionProperty,
    EnumProperty,
    FloatProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)

from ..blender.session import settings_changed
from ..core.options import ROLES, OptionSpec, option_specs
from ..core.vertex_quality import MEASURES

#: What every setting says when it changes.
UPDATE = {"update": settings_changed}


def _is_mesh(_self, obj: bpy.types.Object) -> bool:
    return obj.type == "MESH"


def option_property(spec: OptionSpec):
    """The Blender property of one option, with the option's range as hard limits."""
    common = {"name": spec.label, "description": spec.description, **UPDATE}
    if spec.kind is bool:
        return BoolProperty(default=spec.default, **common)
    if issubclass(spec.kind, Enum):
        return EnumProperty(items=list(spec.choices), default=spec.default.value, **common)
    limits = {key: value for key, value in (("min", spec.minimum), ("max", spec.maximum))
              if value is not None}
    if spec.kind is int:
        return IntProperty(default=spec.default, **limits, **common)
    length = {"subtype": "DISTANCE", "unit": "LENGTH"} if spec.unit == "m" else {}
    return FloatProperty(default=spec.default, precision=4, **limits, **length, **common)


def _mesh_pointer(name: str, description: str) -> PointerProperty:
    return PointerProperty(name=name, description=description, type=bpy.types.Object, poll=_is_mesh, **UPDATE)


def property_groups() -> tuple[type[bpy.types.PropertyGroup], ...]:
    """New ``CLOTHRETARGET_PG_cloth``, ``_target``, ``_garment`` and ``_settings`` classes, in the
    order to register them, made at each registration. Their annotations hold the property definitions
    themselves (not strings): they are cleared when unregistered, as bpy 4.2 crashes at exit when
    a pointer property with a poll function outlives its class's registration."""
    cloth = type("CLOTHRETARGET_PG_cloth", (bpy.types.PropertyGroup,), {
        "__module__": __name__, "__annotations__": {
            "cloth": _mesh_pointer("Cloth", "This target's cloth of the outfit's garment: the same garment "
                                            "dressed on its body at the rest frame"),
        }})
    target = type("CLOTHRETARGET_PG_target", (bpy.types.PropertyGroup,), {
        "__module__": __name__, "__annotations__": {
            "body": _mesh_pointer("Body", "Another target's body"),
            "cloth": _mesh_pointer("Cloth", "Another target's cloth: the same garment dressed on that body "
                                            "at the rest frame"),
            "outfit": CollectionProperty(type=cloth, name="Outfit",
                                         description="This target's cloths of the outfit's further garments, "
                                         "in their order"),
        }})
    garment = type("CLOTHRETARGET_PG_garment", (bpy.types.PropertyGroup,), {
        "__module__": __name__, "__annotations__": {
            "source_cloth": _mesh_pointer("Source Cloth", "A garment the source wears over the ones "
                                                          "before it"),
            "target_cloth": _mesh_pointer("Target Cloth", "The same garment dressed on the target body at "
                                                          "the rest frame"),
            "pin_group": StringProperty(name="Pin Group", default="", **UPDATE,
                                        description="Vertex group of this source cloth whose vertices stay "
                                        "where the binding puts them"),
        }})
    annotations = {role.name: _mesh_pointer(role.label, role.description) for role in ROLES}
    annotations.update(
        frame_start=IntProperty(name="Start", description="First frame to retarget", default=1, **UPDATE),
        frame_end=IntProperty(name="End", description="Last frame to retarget (inclusive)", default=250,
                              **UPDATE),
        rest_frame=IntProperty(name="Rest Frame", default=1, **UPDATE,
                               description="Frame where both cloths are in their corresponding, "
                               "wrinkle-free shape"),
        pin_group=StringProperty(
            name="Pin Group", default="", **UPDATE,
            description="Vertex group of the source cloth whose vertices stay where the binding puts them "
            "(e.g. the waistband pinned in the simulation)"),
        output_path=StringProperty(
            name="Output", default="//cloth_retarget.pc2", subtype="FILE_PATH",
            description="PC2 file the retargeted cloth is written to (with more targets, each target "
            "cloth's is <its name>.pc2 in this file's folder)"),
        alembic_path=StringProperty(
            name="Alembic", default="", subtype="FILE_PATH",
            description="Alembic file a Retarget also writes: every target cloth as it plays the result, "
            "over the frames, with its UVs and materials, where it stands (empty: none)"),
        usd_path=StringProperty(
            name="USD", default="", subtype="FILE_PATH",
            description="USD file (.usd, .usda or .usdc) a Retarget also writes, as the Alembic one "
            "(empty: none)"),
        more_targets=CollectionProperty(type=target, name="More Targets",
                                        description="More targets wearing the same source cloth: a crowd"),
        active_target=IntProperty(name="Active Target", default=0, min=0),
        more_garments=CollectionProperty(type=garment, name="Outfit",
                                         description="Garments the source wears over the source cloth, "
                                         "inner to outer: each is kept outside the ones before it"),
        active_garment=IntProperty(name="Active Garment", default=0, min=0),
    )
    annotations.update({spec.name: option_property(spec) for spec in option_specs()})
    annotations.update(preview_properties())
    return cloth, target, garment, type("CLOTHRETARGET_PG_settings", (bpy.types.PropertyGroup,),
                                        {"__annotations__": annotations, "__module__": __name__})


def preview_properties() -> dict:
    """The live preview's measure and each measure's full colour scale (core/vertex_quality.py)."""
    properties = {"preview_measure": EnumProperty(
        name="Measure", description="What the previewed cloth's colours show",
        items=[(item.name, item.label, item.description) for item in MEASURES], default=MEASURES[0].name,
        **UPDATE)}
    for item in MEASURES:
        unit = {"subtype": "DISTANCE", "unit": "LENGTH"} if item.unit == "m" else {"subtype": "PERCENTAGE"}
        properties[item.setting] = FloatProperty(
            name="Scale", description=f"{item.label} at the end of the colour scale", default=item.scale,
            min=1e-4, soft_max=0.5 if item.unit == "m" else 50.0, precision=3, **unit, **UPDATE)
    return properties
