"""What a built scene plays, read once and kept beside it (``motion.npz``), so that measuring
and drawing need no Blender scene: every body's and simulated garment's world positions per
frame, each rig's root bone per frame, the dressed target cloths at rest and their transforms
(a PC2 is in its cloth's object space), and the meshes' triangles and edges."""

from __future__ import annotations

from pathlib import Path

import bpy
import numpy as np

from .blender_parts import edges, mesh_positions, triangles, world_positions


def root_bone(rig: bpy.types.Object) -> bpy.types.PoseBone:
    """The rig's root bone: the pelvis (``Hips`` on ours and the capture's, ``root`` on MakeHuman's)."""
    return next(bone for bone in rig.pose.bones if bone.parent is None)


def scene_objects(facts: dict) -> dict[str, list[str]]:
    """The objects of a case's facts by what is read of them: "moving" (bodies and simulated
    garments, per frame), "dressed" (target cloths: their rest shape and transform), "rigs"."""
    source, targets = facts["source"], facts["targets"]
    moving = [source["body"], *source["garments"]]
    for target in targets:
        moving += [target["body"], *(g[kind] for g in target["garments"] for kind in ("resim", "spread"))]
    dressed = [g["cloth"] for target in targets for g in target["garments"]]
    return {"moving": moving, "dressed": dressed, "rigs": [source["rig"], *(t["rig"] for t in targets)]}


def extract(facts: dict, path: Path) -> None:
    """Read the open scene over the case's frames into ``path`` (an .npz: "pos:<object>" (F, N,
    3), "root:<rig>" (F, 4, 4, its root bone), "rest:<cloth>" (N, 3), "matrix:<cloth>" (4, 4),
    "tris:<object>", "edges:<object>"; float32 positions)."""
    names = scene_objects(facts)
    objects = bpy.data.objects
    scene = bpy.context.scene
    first, last = facts["frames"]
    positions: dict[str, list[np.ndarray]] = {name: [] for name in names["moving"]}
    roots: dict[str, list[np.ndarray]] = {name: [] for name in names["rigs"]}
    for frame in range(first, last + 1):
        scene.frame_set(frame)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        for name in names["moving"]:
            positions[name].append(world_positions(objects[name], depsgraph).astype(np.float32))
        for name in names["rigs"]:
            rig = objects[name]
            roots[name].append(np.array(rig.matrix_world @ root_bone(rig).matrix))
    scene.frame_set(facts["rest_frame"])
    data = {f"pos:{name}": np.array(frames) for name, frames in positions.items()}
    data |= {f"root:{name}": np.array(frames) for name, frames in roots.items()}
    for name in names["dressed"]:
        data[f"rest:{name}"] = mesh_positions(objects[name])
        data[f"matrix:{name}"] = np.array(objects[name].matrix_world)
    for name in [*names["moving"], *names["dressed"]]:
        data[f"tris:{name}"] = triangles(objects[name].data)
        data[f"edges:{name}"] = edges(objects[name].data)
    np.savez(path, **data)
