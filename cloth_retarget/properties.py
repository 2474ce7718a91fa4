"""The settings, a PropertyGroup on the scene: saved in the .blend with everything else."""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty, StringProperty

from .core.detail import DetailMode
from .core.retarget import RetargetOptions

_DEFAULTS = RetargetOptions()


def _is_mesh(_self, obj: bpy.types.Object) -> bool:
    return obj.type == "MESH"


def _mesh_pointer(name: str, description: str) -> PointerProperty:
    return PointerProperty(name=name, description=description, type=bpy.types.Object, poll=_is_mesh)


class CLOTHRETARGET_PG_settings(bpy.types.PropertyGroup):
    source_body: _mesh_pointer("Source Body", "The body the cloth was simulated or captured on")
    source_cloth: _mesh_pointer("Source Cloth", "The animated cloth to retarget")
    target_body: _mesh_pointer("Target Body", "The body that gets the cloth")
    target_cloth: _mesh_pointer(
        "Target Cloth", "The same garment dressed on the target body at the rest frame; "
        "receives the retargeted motion as a Mesh Cache modifier")
    frame_start: IntProperty(name="Start", description="First frame to retarget", default=1)
    frame_end: IntProperty(name="End", description="Last frame to retarget (inclusive)", default=250)
    rest_frame: IntProperty(
        name="Rest Frame", default=1,
        description="Frame where both cloths are in their corresponding, wrinkle-free shape")
    control_faces: IntProperty(
        name="Control Faces", default=6, min=1, max=32,
        description="Body triangles each cloth vertex is bound to")
    max_distance: FloatProperty(
        name="Max Distance", default=0.1, min=1e-4, subtype="DISTANCE", unit="LENGTH",
        description="Body triangles farther than this from a cloth vertex do not control it "
        "(a vertex with none that close uses its single nearest one)")
    collision_offset: FloatProperty(
        name="Collision Offset", default=_DEFAULTS.collision_offset, min=0.0, subtype="DISTANCE",
        unit="LENGTH", description="Distance kept between the cloth and the target body")
    detail_mode: EnumProperty(
        name="Details", default=_DEFAULTS.detail_mode.value,
        items=[
            (DetailMode.WORLD.value, "World", "Add the source's detail vectors as they are (the paper)"),
            (DetailMode.LOCAL.value, "Local",
             "Carry details in the local frame of the body-oriented cloth, so they turn with the limbs"),
        ],
    )
    scale_details: BoolProperty(
        name="Scale Details", default=_DEFAULTS.scale_details,
        description="Scale details by how much smaller or larger the target garment is around "
        "each vertex (at most by the bodies' height ratio)")
    self_collision: BoolProperty(
        name="Self Collision", default=_DEFAULTS.self_collision,
        description="Shorten detail vectors that would pierce the body-oriented target cloth")
    body_oriented_smoothing: IntProperty(
        name="Body-Oriented Smoothing", default=_DEFAULTS.body_oriented_smoothing, min=0, max=200,
        description="Passes smoothing the body-oriented cloths' motion over the cloth, source and "
        "target alike (a loose skirt does not follow each thigh into the gap between the legs); "
        "0 is the paper's method")
    smoothing_passes: IntProperty(
        name="Smoothing Passes", default=_DEFAULTS.smoothing_passes, min=0, max=50,
        description="Rounds that smooth the collision correction over the cloth (no dents or "
        "spikes), each followed by pushing the cloth out again; 0 is the paper's method")
    strain_passes: IntProperty(
        name="Strain Passes", default=_DEFAULTS.strain_passes, min=0, max=50,
        description="Rounds that restore edge lengths towards the target cloth's rest lengths "
        "(no rubber stretch), each followed by pushing the cloth out again")
    pin_group: StringProperty(
        name="Pin Group", default="",
        description="Vertex group of the source cloth whose vertices stay where the binding "
        "puts them (e.g. the waistband pinned in the simulation)")
    output_path: StringProperty(
        name="Output", default="//cloth_retarget.pc2", subtype="FILE_PATH",
        description="PC2 file the retargeted cloth is written to")


CLASSES = (CLOTHRETARGET_PG_settings,)
