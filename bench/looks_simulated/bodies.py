"""Bodies from skeletons: a graph along the bones, given a radius at each point, skinned by
Blender's Skin modifier and smoothed by Subdivision Surface, remeshed in voxels into one clean
closed surface (all applied), then deformed by the character's armature.

The skin weights are made on the graph, not guessed from the finished surface: each point of
a bone's segment belongs to that bone, blended with the neighbouring bone over the 30 % of the
segment next to a joint. The Skin and Subdivision modifiers carry vertex groups over to the
surface they make, and the remeshed body takes them from that surface at its nearest point, so
each surface point gets the weights of the part of the graph it was made around: a hand
hanging beside the hip never moves the hip.
"""

from __future__ import annotations

from dataclasses import dataclass

import bpy
import numpy as np

from .blender_parts import new_object
from .skeletons import Skeleton

#: The graph's spacing along a bone (m): the skin gets a ring of vertices at each point.
SPACING = 0.035
#: The share of a segment next to a joint over which its weights blend with the next bone's.
BLEND = 0.3


@dataclass(frozen=True)
class Graph:
    """Points (P, 3) joined by ``edges`` (E, 2), each with its skin radii (P, 2) and weights
    (bone name -> (P,) weights); ``roots`` a point of each of its parts (where the Skin modifier
    starts)."""

    points: np.ndarray
    edges: np.ndarray
    radii: np.ndarray
    weights: dict[str, np.ndarray]
    roots: tuple[int, ...]


def _nodes(skeleton: Skeleton) -> tuple[np.ndarray, dict[str, int]]:
    """The graph's joints: every bone head and every leaf's tail, coincident ones merged (a
    collar and the neck start at one point): their positions and each key's node."""
    keys = list(skeleton.names) + [f"{name}.end" for i, name in enumerate(skeleton.names)
                                   if i not in skeleton.parents]
    positions = np.array([skeleton.tails[skeleton.index(key[:-4])] if key.endswith(".end")
                          else skeleton.head(key) for key in keys])
    nodes, node_of = [], {}
    for key, position in zip(keys, positions):
        match = next((n for n, p in enumerate(nodes) if np.linalg.norm(p - position) < 1e-3), None)
        if match is None:
            nodes.append(position)
            match = len(nodes) - 1
        node_of[key] = match
    return np.array(nodes), node_of


def _node_weights(skeleton: Skeleton, node_of: dict[str, int], count: int) -> list[dict[str, float]]:
    """Each node's weights: the root and leaf ends their own bone's; a joint with one bone
    starting there half its parent's and half that bone's; a joint where several start (a
    branch) its parent's."""
    weights: list[dict[str, float]] = [{} for _ in range(count)]
    for i, name in enumerate(skeleton.names):
        node = node_of[name]
        parent = skeleton.parents[i]
        starting = {b for b in skeleton.names if node_of[b] == node}
        if parent < 0:
            weights[node] = {name: 1.0}
        elif len(starting) == 1:
            weights[node] = {skeleton.names[parent]: 0.5, name: 0.5}
        else:
            weights[node] = {skeleton.names[parent]: 1.0}
        if i not in skeleton.parents:
            weights[node_of[f"{name}.end"]] = {name: 1.0}
    return weights


def _blend(a: dict[str, float], b: dict[str, float], t: float) -> dict[str, float]:
    return {bone: (1 - t) * a.get(bone, 0.0) + t * b.get(bone, 0.0) for bone in {*a, *b}}


def _branches_apart(segments: dict[tuple[int, int], str], nodes: np.ndarray
                    ) -> list[tuple[tuple[int, int], str, bool]]:
    """The segments, each after the one arriving at its start, and whether it starts from a
    copy of its start: where more than two segments meet at a joint (the collars and the neck
    at the spine's top, the spine and the legs at the root), the first one leaving it (the most
    in line with the one arriving) goes on from the joint and the others from a copy of it, a
    part of its own (the Skin modifier's hulls where three or more meet leave holes or fold
    over; the remesh joins the parts)."""
    arriving = {end: start for start, end in segments}
    order, todo = [], [key for key in segments if key[0] not in arriving]
    while todo:
        start, end = todo.pop(0)
        order.append((start, end))
        incoming = nodes[end] - nodes[start]
        leaving = [key for key in segments if key[0] == end]
        leaving.sort(key=lambda key: -np.dot(incoming, nodes[key[1]] - nodes[key[0]])
                     / max(np.linalg.norm(nodes[key[1]] - nodes[key[0]]), 1e-12))
        todo += leaving
    first_leaving, leaving_count = {}, {}
    for start, end in order:
        first_leaving.setdefault(start, end)
        leaving_count[start] = leaving_count.get(start, 0) + 1
    split = {start for start, count in leaving_count.items() if (start in arriving) + count > 2}
    return [((start, end), segments[(start, end)], start in split and first_leaving[start] != end)
            for start, end in order]


def skin_graph(skeleton: Skeleton, radii: dict[str, np.ndarray]) -> Graph:
    """The graph along ``skeleton``'s segments (parent joint to joint, owned by the parent
    bone; a leaf's joint to its end), sampled every :data:`SPACING`, radii interpolated
    between the joints' (``radii`` by joint name or "<bone>.end", merged joints the widest)."""
    nodes, node_of = _nodes(skeleton)
    node_radii = np.zeros((len(nodes), 2))
    for key, node in node_of.items():
        node_radii[node] = np.maximum(node_radii[node], radii[key])
    node_weights = _node_weights(skeleton, node_of, len(nodes))
    segments = {}
    for i, name in enumerate(skeleton.names):
        if skeleton.parents[i] >= 0:
            parent = skeleton.names[skeleton.parents[i]]
            segments.setdefault((node_of[parent], node_of[name]), parent)
        if i not in skeleton.parents:
            segments[(node_of[name], node_of[f"{name}.end"])] = name
    points, point_radii, point_weights = list(nodes), list(node_radii), list(node_weights)
    edges, copies = [], {}  # a joint's copy, where the segments leaving it are split in two parts
    for (start, end), owner, from_copy in _branches_apart(segments, nodes):
        if from_copy:
            if start not in copies:
                points.append(nodes[start])
                point_radii.append(node_radii[start])
                point_weights.append(node_weights[start])
                copies[start] = len(points) - 1
            start = copies[start]
        steps = max(2, int(np.ceil(np.linalg.norm(nodes[end] - points[start]) / SPACING)))
        previous = start
        for k in range(1, steps):
            f = k / steps
            points.append(points[start] + f * (nodes[end] - points[start]))
            point_radii.append(point_radii[start] + f * (node_radii[end] - point_radii[start]))
            own = {owner: 1.0}
            point_weights.append(_blend(point_weights[start], own, min(f / BLEND, 1.0)) if f < 0.5
                                 else _blend(own, node_weights[end], max((f - 1 + BLEND) / BLEND, 0.0)))
            edges.append((previous, len(points) - 1))
            previous = len(points) - 1
        edges.append((previous, end))
    bones = sorted({bone for w in point_weights for bone in w})
    weights = {bone: np.array([w.get(bone, 0.0) for w in point_weights]) for bone in bones}
    return Graph(np.array(points), np.array(edges), np.array(point_radii), weights, (0, *copies.values()))


def body_object(name: str, graph: Graph, collection: bpy.types.Collection, voxel: float) -> bpy.types.Object:
    """The body skinned around ``graph`` (Skin, then Subdivision Surface), remeshed in voxels of
    ``voxel`` (m) into one closed surface without folds (the Skin modifier's hulls at branches
    fold over, which turns a body's normals inside out there), its weights taken from the
    skinned surface's (the graph's) at the nearest point."""
    scaffold = bpy.data.meshes.new(f"{name} scaffold")
    scaffold.from_pydata(graph.points.tolist(), graph.edges.tolist(), [])
    helper = new_object(f"{name} scaffold", scaffold, collection)
    for bone, weights in graph.weights.items():
        group = helper.vertex_groups.new(name=bone)
        for value in np.unique(weights[weights > 0]):
            group.add(np.flatnonzero(weights == value).tolist(), float(value), "REPLACE")
    skin = helper.modifiers.new("Skin", "SKIN")
    skin.use_smooth_shade = True
    for vertex, radius in zip(scaffold.skin_vertices[0].data, graph.radii):
        vertex.radius = radius.tolist()
    for root in graph.roots:
        scaffold.skin_vertices[0].data[root].use_root = True
    helper.modifiers.new("Subdivision", "SUBSURF").levels = 1
    depsgraph = bpy.context.evaluated_depsgraph_get()
    skinned = new_object(f"{name} skinned", bpy.data.meshes.new_from_object(
        helper.evaluated_get(depsgraph), preserve_all_data_layers=True, depsgraph=depsgraph), collection)
    remeshed = new_object(f"{name} remeshed", skinned.data.copy(), collection)
    remesh = remeshed.modifiers.new("Remesh", "REMESH")
    remesh.mode, remesh.voxel_size, remesh.use_smooth_shade = "VOXEL", voxel, True
    transfer = remeshed.modifiers.new("Weights", "DATA_TRANSFER")
    transfer.object, transfer.use_vert_data = skinned, True
    transfer.data_types_verts = {"VGROUP_WEIGHTS"}
    transfer.vert_mapping = "POLYINTERP_NEAREST"
    transfer.layers_vgroup_select_src, transfer.layers_vgroup_select_dst = "ALL", "NAME"
    depsgraph = bpy.context.evaluated_depsgraph_get()
    mesh = bpy.data.meshes.new_from_object(remeshed.evaluated_get(depsgraph), preserve_all_data_layers=True,
                                           depsgraph=depsgraph)
    mesh.name = name
    body = new_object(name, mesh, collection)  # the mesh brings the vertex groups' names
    for obj in (helper, skinned, remeshed):
        data = obj.data
        bpy.data.objects.remove(obj)
        bpy.data.meshes.remove(data)
    return body


def new_armature(name: str, skeleton: Skeleton, collection: bpy.types.Collection) -> bpy.types.Object:
    """An armature of ``skeleton``'s bones (edit mode needs the object active)."""
    rig = new_object(name, bpy.data.armatures.new(name), collection)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    bones = []
    for i, bone_name in enumerate(skeleton.names):
        bone = rig.data.edit_bones.new(bone_name)
        bone.head, bone.tail = skeleton.heads[i].tolist(), skeleton.tails[i].tolist()
        if skeleton.parents[i] >= 0:
            bone.parent = bones[skeleton.parents[i]]
        bones.append(bone)
    bpy.ops.object.mode_set(mode="OBJECT")
    return rig


def skeleton_of(rig: bpy.types.Object) -> Skeleton:
    """The rest bones of ``rig`` (in its object space), parents before children."""
    bones = list(rig.data.bones)
    names = tuple(b.name for b in bones)
    parents = tuple(names.index(b.parent.name) if b.parent else -1 for b in bones)
    heads, tails = np.array([b.head_local for b in bones]), np.array([b.tail_local for b in bones])
    return Skeleton(names, parents, heads, tails)


def set_skeleton(rig: bpy.types.Object, skeleton: Skeleton) -> None:
    """Move ``rig``'s rest bones to ``skeleton``'s heads and tails (rolls kept; the bones
    disconnected, so that a head moves alone)."""
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    for name, head, tail in zip(skeleton.names, skeleton.heads, skeleton.tails):
        bone = rig.data.edit_bones[name]
        bone.use_connect = False
        bone.head, bone.tail = head.tolist(), tail.tolist()
    bpy.ops.object.mode_set(mode="OBJECT")


def skin_to(obj: bpy.types.Object, rig: bpy.types.Object) -> None:
    """``obj`` parented to ``rig`` and deformed by it through its vertex groups."""
    obj.parent = rig
    obj.modifiers.new("Armature", "ARMATURE").object = rig
