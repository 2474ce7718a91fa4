"""The outfit: the woman's top over her skirt (its hem over the skirt's waistband), simulated
together with Blender's cloth solver (the skirt a collider of the top), carried onto every target.

Each target's garments are made by Fit Target Cloth and the outfit is simulated on each target
the same way as the reference. For each target and garment: the paper's method and our default
retargeted on their own (demo/evaluate.py's pass, against that garment of the re-simulated
outfit); then the whole outfit in one run of every target (what a user runs). The outfit table
counts the vertex-frames of the top more than 1 mm inside the skirt, for the source, each
re-simulation, the garments retargeted on their own and the outfit, measured here and not by
the product: on Blender's BVH tree of the skirt at each frame, behind its outward face at the
nearest point (beside its rim, where the nearest point is on an open edge, counts as outside).
"""

from __future__ import annotations

import time
from dataclasses import asdict
from pathlib import Path

import bpy
import numpy as np
from mathutils import Vector
from mathutils.bvhtree import BVHTree

from cloth_retarget.blender import runs
from cloth_retarget.blender.jobs import Garment, Job, Target
from cloth_retarget.blender.stages import Driver
from cloth_retarget.core.pc2 import read_pc2
from demo import evaluate

#: The outfit's garments, inner to outer, by the object name's word (demo/scene.py's GARMENTS).
LAYERS = ("Skirt", "Top")
#: Deeper than this behind the garment beneath counts as inside it (docs/method.md's 1 mm).
INSIDE = 1e-3
#: What each garment is measured with on its own: demo/evaluate.py's baselines (its pass computes
#: them anyway), the paper's method, our default, the re-simulation.
METHODS = [evaluate.Method("naive displacement", "naive"),
           evaluate.Method("body-oriented only", "body_oriented"),
           evaluate.Method("paper", "variant", evaluate.PAPER), evaluate.Method("ours (default)", "product"),
           evaluate.Method("re-simulation", "resim")]


def fan_triangles(mesh: bpy.types.Mesh) -> np.ndarray:
    """Each polygon fanned from its first corner (T, 3)."""
    return np.array([(p.vertices[0], p.vertices[i], p.vertices[i + 1]) for p in mesh.polygons
                     for i in range(1, len(p.vertices) - 1)], dtype=np.int64)


def open_edges(mesh: bpy.types.Mesh) -> set[tuple[int, int]]:
    """The edges (sorted vertex pairs) of one polygon only: the garment's rims."""
    count: dict[tuple[int, int], int] = {}
    for polygon in mesh.polygons:
        for a, b in polygon.edge_keys:
            count[(a, b)] = count.get((a, b), 0) + 1
    return {edge for edge, n in count.items() if n == 1}


def world_positions(obj: bpy.types.Object, depsgraph: bpy.types.Depsgraph) -> np.ndarray:
    """The evaluated mesh's vertices in world space (V, 3)."""
    mesh = obj.evaluated_get(depsgraph).data
    local = np.empty(3 * len(mesh.vertices))
    mesh.vertices.foreach_get("co", local)
    matrix = np.array(obj.matrix_world)
    return local.reshape(-1, 3) @ matrix[:3, :3].T + matrix[:3, 3]


class Beneath:
    """The garment beneath (its triangles, rims and outward side) and, frame by frame, how far
    behind it each vertex of the garment over it is."""

    def __init__(self, mesh: bpy.types.Mesh, rest: np.ndarray, body_rest: np.ndarray,
                 body_triangles: np.ndarray):
        self.triangles = fan_triangles(mesh)
        rims = open_edges(mesh)
        # a triangle's edge i runs from its corner i to corner i + 1: is it a rim?
        self.rim = np.array([[tuple(sorted((t[i], t[(i + 1) % 3]))) in rims for i in range(3)]
                             for t in self.triangles.tolist()])
        # and is its corner i on a rim (a triangle may touch the rim at a corner only)?
        on_rim = np.zeros(len(mesh.vertices), dtype=bool)
        on_rim[np.array(sorted(rims)).ravel()] = True
        self.rim_corner = on_rim[self.triangles]
        self.outward = self._outward(rest, body_rest, body_triangles)

    def _outward(self, rest: np.ndarray, body_rest: np.ndarray, body_triangles: np.ndarray) -> float:
        """+1 where the triangles wind with their normals away from the body at rest, else -1."""
        body = BVHTree.FromPolygons(body_rest.tolist(), body_triangles.tolist())
        corners = rest[self.triangles]
        normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        centres = corners.mean(axis=1)
        away = np.array([body.find_nearest(Vector(c))[0] for c in centres.tolist()])
        return 1.0 if np.einsum("ti,ti->t", normals, centres - away).sum() > 0 else -1.0

    def depth(self, over: np.ndarray, beneath: np.ndarray) -> np.ndarray:
        """How far (m, (N,), 0 where outside or beside the rim) each vertex of ``over`` (N, 3) is
        behind the garment beneath, at ``beneath`` (M, 3) at the same frame: along the outward
        vertex normals interpolated at the nearest point (docs/method.md's side of a surface)."""
        tree = BVHTree.FromPolygons(beneath.tolist(), self.triangles.tolist())
        hits = [tree.find_nearest(Vector(p)) for p in over.tolist()]
        nearest = np.array([hit[0] for hit in hits])
        index = np.array([hit[2] for hit in hits])
        corners = beneath[self.triangles[index]]
        faces = np.cross(beneath[self.triangles[:, 1]] - beneath[self.triangles[:, 0]],
                         beneath[self.triangles[:, 2]] - beneath[self.triangles[:, 0]])
        vertex_normals = np.zeros_like(beneath)
        for i in range(3):
            np.add.at(vertex_normals, self.triangles[:, i], faces)
        vertex_normals /= np.maximum(np.linalg.norm(vertex_normals, axis=1, keepdims=True), 1e-30)
        normal = self.outward * np.einsum("nc,nci->ni", barycentric(nearest, corners),
                                          vertex_normals[self.triangles[index]])
        behind = -np.einsum("ni,ni->n", over - nearest,
                            normal) / np.maximum(np.linalg.norm(normal, axis=1), 1e-30)
        beside = self._beside_rim(nearest, corners, self.rim[index], self.rim_corner[index])
        return np.where(beside, 0.0, np.maximum(behind, 0.0))

    @staticmethod
    def _beside_rim(nearest: np.ndarray, corners: np.ndarray, rim: np.ndarray,
                    rim_corner: np.ndarray) -> np.ndarray:
        """Whether each nearest point lies on a rim edge or rim corner of its triangle (within
        10 um: the tree works in single precision)."""
        on = (rim_corner & (np.linalg.norm(corners - nearest[:, None], axis=2) < 1e-5)).any(axis=1)
        for i in range(3):
            start, edge = corners[:, i], corners[:, (i + 1) % 3] - corners[:, i]
            t = np.clip(np.einsum("ni,ni->n", nearest - start, edge) / np.einsum("ni,ni->n", edge, edge), 0,
                        1)
            gap = np.linalg.norm(start + t[:, None] * edge - nearest, axis=1)
            on |= rim[:, i] & (gap < 1e-5)
        return on


def barycentric(points: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """The barycentric weights (N, 3) of points (N, 3) on their triangles (N, 3 corners, 3)."""
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    v0, v1, v2 = b - a, c - a, points - a
    d00, d01, d11 = (np.einsum("ni,ni->n", x, y) for x, y in ((v0, v0), (v0, v1), (v1, v1)))
    d20, d21 = np.einsum("ni,ni->n", v2, v0), np.einsum("ni,ni->n", v2, v1)
    denominator = np.maximum(d00 * d11 - d01 * d01, 1e-30)
    w1, w2 = (d11 * d20 - d01 * d21) / denominator, (d00 * d21 - d01 * d20) / denominator
    return np.stack([1 - w1 - w2, w1, w2], axis=1)


def inside_rate(beneath: Beneath, over: np.ndarray, under: np.ndarray) -> tuple[float, float]:
    """The share of vertex-frames of ``over`` (F, N, 3) more than 1 mm behind ``under`` (F, M, 3),
    and the deepest (m)."""
    depths = np.array([beneath.depth(o, u) for o, u in zip(over, under)])
    return float(np.count_nonzero(depths > INSIDE) / depths.size), float(depths.max())


def played(pc2: Path, cloth: bpy.types.Object) -> np.ndarray:
    """A PC2's frames (F, N, 3) in world space, as ``cloth`` plays them."""
    samples = read_pc2(pc2)[0].astype(np.float64)
    matrix = np.array(cloth.matrix_world)
    return samples @ matrix[:3, :3].T + matrix[:3, 3]


def evaluated_motion(names: list[str], frames: range) -> dict[str, np.ndarray]:
    """Each object's evaluated world positions (F, V, 3) over ``frames``, in one pass."""
    scene = bpy.context.scene
    motion: dict[str, list[np.ndarray]] = {name: [] for name in names}
    for frame in frames:
        scene.frame_set(frame)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        for name in names:
            motion[name].append(world_positions(bpy.data.objects[name], depsgraph))
    return {name: np.array(positions) for name, positions in motion.items()}


def retarget_outfit(facts: dict, folder: Path) -> tuple[dict, float]:
    """The outfit on every target in one run of our default (each target cloth's PC2 in
    ``folder``, each left playing): the report's rows by (target, garment), and its seconds."""
    characters, source = facts["characters"], facts["characters"][facts["source"]]
    objects = bpy.data.objects
    targets = tuple(Target(objects[characters[t]["body"]],
                           tuple(objects[characters[t]["worn"][g]] for g in LAYERS),
                           tuple(str(folder / f"{characters[t]['worn'][g]}.pc2") for g in LAYERS))
                    for t in facts["targets"])
    job = Job(bpy.context.scene, objects[source["body"]],
              tuple(Garment(objects[source["worn"][g]]) for g in LAYERS),
              targets, facts["frame_start"], facts["frame_end"], facts["frame_start"])
    report = Driver(runs.retarget(job)).run()
    rows = {(facts["targets"][row.target], LAYERS[row.garment]): row for row in report.rows}
    return rows, report.seconds["total"]


def run_outfit(scene_facts: dict, out: Path, progress) -> dict:
    """Every measure of the outfit (see the module's notes), by target and garment."""
    facts = scene_facts
    characters, source = facts["characters"], facts["characters"][facts["source"]]
    frames = range(facts["frame_start"], facts["frame_end"] + 1)
    alone_folder, outfit_folder = out / "pc2_outfit" / "alone", out / "pc2_outfit"
    alone_folder.mkdir(parents=True)
    results: dict[str, dict] = {}
    for target in facts["targets"]:
        info = characters[target]
        results[target] = {"garments": {}}
        for garment in LAYERS:
            names = {"source_body": source["body"], "source_cloth": source["worn"][garment],
                     "target_body": info["body"], "target_cloth": info["worn"][garment]}
            progress(f"demo: the outfit's {garment.lower()} on {target}, on its own: the paper's method and "
                     "ours")
            result = evaluate.evaluate_target(bpy.context.scene, names, info["worn_simulated"][garment],
                                              (frames.start, frames.stop - 1), frames.start, METHODS,
                                              alone_folder / f"{info['worn'][garment]}.pc2", None, progress)
            results[target]["garments"][garment] = {
                "methods": {name: {key: asdict(m)[key] for key in ("quality", "distance_to_resim")}
                            for name, m in result.methods.items()}}
    progress("demo: the outfit on every target in one run")
    clock = time.perf_counter()
    rows, seconds = retarget_outfit(facts, outfit_folder)
    progress(f"demo: the outfit retargeted in {seconds:.1f} s ({time.perf_counter() - clock:.1f} s)")

    body_rest = {}
    names = [source["worn"][g] for g in LAYERS]
    for target in facts["targets"]:
        names += [characters[target]["worn_simulated"][g] for g in LAYERS]
    motion = evaluated_motion(names, frames)
    bpy.context.scene.frame_set(frames.start)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    for name in [source["body"], *(characters[t]["body"] for t in facts["targets"])]:
        body_rest[name] = world_positions(bpy.data.objects[name], depsgraph)
    skirt_mesh = bpy.data.objects[source["worn"]["Skirt"]].data
    body_triangles = fan_triangles(bpy.data.objects[source["body"]].data)

    def layer(character: dict, over: np.ndarray, under: np.ndarray) -> dict:
        beneath = Beneath(skirt_mesh, under[0], body_rest[character["body"]], body_triangles)
        rate, worst = inside_rate(beneath, over, under)
        return {"rate": rate, "worst_depth": worst}

    source_layer = layer(source, motion[source["worn"]["Top"]], motion[source["worn"]["Skirt"]])
    progress(f"demo: the source's top inside its skirt: {100 * source_layer['rate']:.3f} % of vertex-frames")
    for target in facts["targets"]:
        info = characters[target]
        cloths = {g: bpy.data.objects[info["worn"][g]] for g in LAYERS}
        resim = {g: motion[info["worn_simulated"][g]] for g in LAYERS}
        alone = {g: played(alone_folder / f"{info['worn'][g]}.pc2", cloths[g]) for g in LAYERS}
        outfit = {g: played(outfit_folder / f"{info['worn'][g]}.pc2", cloths[g]) for g in LAYERS}
        results[target]["layers"] = {
            "source": source_layer, "re-simulation": layer(info, resim["Top"], resim["Skirt"]),
            "on their own": layer(info, alone["Top"], alone["Skirt"]),
            "outfit": layer(info, outfit["Top"], outfit["Skirt"])}
        for garment in LAYERS:
            row = rows[(target, garment)]
            results[target]["garments"][garment]["outfit"] = {
                "quality": row.quality,
                "distance_to_resim": float(np.linalg.norm(outfit[garment] - resim[garment], axis=2).mean()),
                "alone_distance_to_resim": float(np.linalg.norm(alone[garment]
                                                                - resim[garment], axis=2).mean()),
                "warnings": list(row.warnings)}
        progress(f"demo: {target}: top inside the skirt "
                 f"{100 * results[target]['layers']['outfit']['rate']:.3f} % in the outfit, "
                 f"{100 * results[target]['layers']['on their own']['rate']:.3f} % on their own, "
                 f"{100 * results[target]['layers']['re-simulation']['rate']:.3f} % re-simulated")
    return {"targets": results, "frames": [frames.start, frames.stop - 1], "seconds": seconds,
            "height_ratios": {t: characters[t]["height"] / source["height"] for t in facts["targets"]}}
