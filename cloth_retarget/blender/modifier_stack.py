"""Which of a cloth's modifiers make the cloth the method reads, and where its result plays.

What a cloth simulation moves is its cage: the mesh as it leaves the last simulation or cache
modifier (Cloth, Mesh Cache, Mesh Sequence Cache, ...), and the deformers after it. A modifier
after those that changes the topology (a Subdivision Surface for render smoothing, a Solidify)
makes a mesh of other vertices, which neither the binding nor the other cloth knows: it and
everything after it are *left out* of what is read (switched off in viewports while a run reads
the cloth, evaluation.py). On the target cloth, the retarget's Mesh Cache goes just before them,
so that they act on its result, as modifiers the artist adds later do.
"""

from __future__ import annotations

import bpy

#: Modifiers that make a cloth's motion: its simulation or the cache it plays.
MOTION = {"CLOTH", "SOFT_BODY", "MESH_CACHE", "MESH_SEQUENCE_CACHE"}
#: Modifiers that move vertices or change their data, never the topology.
KEEP_TOPOLOGY = {
    "ARMATURE", "CAST", "CURVE", "DISPLACE", "HOOK", "LAPLACIANDEFORM", "LATTICE", "MESH_DEFORM",
    "SHRINKWRAP", "SIMPLE_DEFORM", "SMOOTH", "CORRECTIVE_SMOOTH", "LAPLACIANSMOOTH", "SURFACE_DEFORM",
    "WARP", "WAVE", "DATA_TRANSFER", "NORMAL_EDIT", "WEIGHTED_NORMAL", "UV_PROJECT", "UV_WARP",
    "VERTEX_WEIGHT_EDIT", "VERTEX_WEIGHT_MIX", "VERTEX_WEIGHT_PROXIMITY", "COLLISION", "DYNAMIC_PAINT",
    "PARTICLE_SYSTEM", "SURFACE", *MOTION,
}
#: Deformers that pose a cloth as a motion does: after the cache they would move its result again.
POSING = {"ARMATURE", "MESH_DEFORM", "SURFACE_DEFORM", "LATTICE", "CURVE", "HOOK", "LAPLACIANDEFORM"}


def _counted(modifier: bpy.types.Modifier, ignore: bpy.types.Modifier | None) -> bool:
    return modifier.show_viewport and modifier != ignore


def first_left_out(obj: bpy.types.Object, ignore: bpy.types.Modifier | None = None) -> int | None:
    """Index in ``obj``'s stack of the first modifier left out of what is read: the first one
    switched on in viewports that may change the topology after the last motion modifier (of
    all, where there is none); None when nothing is left out. ``ignore``: a modifier that does
    not count (the retarget's own Mesh Cache)."""
    modifiers = list(obj.modifiers)
    motion = [index for index, modifier in enumerate(modifiers)
              if modifier.type in MOTION and _counted(modifier, ignore)]
    after = motion[-1] + 1 if motion else 0
    return next((index for index in range(after, len(modifiers)) if _counted(modifiers[index], ignore)
                 and modifiers[index].type not in KEEP_TOPOLOGY), None)


def left_out(obj: bpy.types.Object, ignore: bpy.types.Modifier | None = None) -> list[bpy.types.Modifier]:
    """The modifiers of ``obj`` left out of what is read (see :func:`first_left_out`): the first
    one that may change the topology after its motion and every one after it, switched on."""
    first = first_left_out(obj, ignore)
    if first is None:
        return []
    return [modifier for modifier in list(obj.modifiers)[first:] if _counted(modifier, ignore)]


def left_out_note(who: str, modifiers: list[bpy.types.Modifier]) -> str:
    """The report's line for a cloth (``who``: "source cloth 'Skirt'") read without ``modifiers``."""
    names = ", ".join(f"'{modifier.name}'" for modifier in modifiers)
    return (f"{who}: modifier{'s' if len(modifiers) > 1 else ''} {names} left out of what is read (from "
            f"'{modifiers[0].name}' on, they change its vertices: the cage is what is retargeted)")


def cache_place(obj: bpy.types.Object, cache: bpy.types.Modifier) -> int:
    """Where in ``obj``'s stack the Mesh Cache ``cache`` plays the retarget (the index it should
    have, the others keeping their order): just before what is left out of what is read, so that
    those act on its result, but after every deformer that poses the cloth (which would move it
    again); last when nothing is left out."""
    others = [modifier for modifier in obj.modifiers if modifier != cache]
    first = first_left_out(obj, ignore=cache)
    place = len(others) if first is None else others.index(list(obj.modifiers)[first])
    posing = [index for index, modifier in enumerate(others) if modifier.show_viewport
              and modifier.type in POSING]
    return max(place, posing[-1] + 1) if posing else place


def blocking_note(who: str, modifier: bpy.types.Modifier) -> str:
    """The line for a cloth (``who``) whose Mesh Cache plays nothing because of ``modifier``."""
    return (f"{who}: modifier '{modifier.name}' changes its vertices before the Cloth Retarget cache, which "
            "then plays nothing: move it below the cache")


def blocking(obj: bpy.types.Object, cache: bpy.types.Modifier) -> list[bpy.types.Modifier]:
    """The modifiers of ``obj`` switched on between its motion and the Mesh Cache ``cache`` that
    may change the topology: the cache then meets a mesh of other vertices and plays nothing."""
    modifiers = list(obj.modifiers)
    first = first_left_out(obj, ignore=cache)
    position = modifiers.index(cache)
    if first is None or first > position:
        return []
    return [modifier for modifier in modifiers[first:position] if modifier.show_viewport
            and modifier.type not in KEEP_TOPOLOGY]
