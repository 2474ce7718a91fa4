"""Does Fit Target Cloth keep a garment's proportions? ``python -m bench.fit_proportions``: on
every evaluation scene of bench/looks_simulated already in its cache (the newest build of each
case, the demo's outfit among them; ``make quality`` builds them), each source garment fitted
onto each target body at the rest frame, with the scene's pin group.

Per garment and target: the garment's length relative to its body's height, fitted over
source (1 is kept proportions); the same with the length taken as the vertical extent; and the
shortest fitted edge over its source rest length, relative to the garment's scale (the median
of that ratio over the edges: build.py refuses a dressing under 0.25, whose re-simulation
blows up). Measured here from the meshes alone (:func:`length`, :func:`height`,
:func:`shortest_edge`), not from what the fit says of itself. The scenes' sources and bodies
do not depend on the fit, so a build made before a change of the fit measures it as well.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

#: The goals: a fitted garment's length relative to its body's height within this of the source's
#: (as a share of it), and no fitted edge under this share of its source length times the
#: garment's scale.
KEPT_WITHIN = 0.05
SHORTEST = 0.25
#: The share of a garment's vertices (the highest, the lowest in the source) whose mean heights
#: make its top and its hem.
END_SHARE = 0.05


def height(positions: np.ndarray, up: np.ndarray = np.array([0.0, 0.0, 1.0])) -> float:
    """A body's height: the extent of its vertices (M, 3) along ``up``."""
    return float(np.ptp(positions @ up))


def ends(source: np.ndarray, up: np.ndarray = np.array([0.0, 0.0, 1.0])) -> tuple[np.ndarray, np.ndarray]:
    """A garment's top and hem: its highest and its lowest :data:`END_SHARE` of the vertices of
    its source (N, 3) (the waistband or collar, the hem), as indices."""
    count = max(1, int(round(END_SHARE * len(source))))
    order = np.argsort(source @ up)
    return order[-count:], order[:count]


def length(positions: np.ndarray, source: np.ndarray, up: np.ndarray = np.array([0.0, 0.0, 1.0])) -> float:
    """A garment's length: how far its hem hangs below its top, each the mean height of the
    vertices :func:`ends` picks from the ``source`` (N, 3), in ``positions`` (N, 3) (the source
    itself, or a fit of it: the same vertices). Not the vertical extent: a fitted waistband
    follows its body's waist, level on no body, and one vertex of it would decide that."""
    top, hem = ends(source, up)
    heights = positions @ up
    return float(heights[top].mean() - heights[hem].mean())


def kept_proportion(fitted: np.ndarray, source: np.ndarray, target_body: np.ndarray, source_body: np.ndarray,
                    up: np.ndarray = np.array([0.0, 0.0, 1.0])) -> float:
    """The fitted garment's length relative to its body's height, over the source's (1: kept)."""
    return (length(fitted, source, up) / height(target_body, up)) / (length(source, source, up)
                                                                    / height(source_body, up))


def extent_proportion(fitted: np.ndarray, source: np.ndarray, target_body: np.ndarray,
                      source_body: np.ndarray, up: np.ndarray = np.array([0.0, 0.0, 1.0])) -> float:
    """As :func:`kept_proportion`, the length taken as the vertical extent."""
    return (height(fitted, up) / height(target_body, up)) / (height(source, up) / height(source_body, up))


def shortest_edge(fitted: np.ndarray, source: np.ndarray, edges: np.ndarray) -> float:
    """The shortest fitted edge over its source length (E, 2 edges), over the median of that ratio
    (the garment's scale)."""
    ratio = (np.linalg.norm(fitted[edges[:, 1]] - fitted[edges[:, 0]], axis=1)
             / np.maximum(np.linalg.norm(source[edges[:, 1]] - source[edges[:, 0]], axis=1), 1e-12))
    return float(ratio.min() / np.median(ratio))


def world_positions(obj, depsgraph) -> np.ndarray:
    """``obj``'s evaluated vertices (N, 3), in world space."""
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    local = np.empty(3 * len(mesh.vertices))
    mesh.vertices.foreach_get("co", local)
    evaluated.to_mesh_clear()
    matrix = np.array(evaluated.matrix_world)
    return local.reshape(-1, 3) @ matrix[:3, :3].T + matrix[:3, 3]


def mesh_edges(obj) -> np.ndarray:
    edges = np.empty(2 * len(obj.data.edges), dtype=np.int64)
    obj.data.edges.foreach_get("vertices", edges)
    return edges.reshape(-1, 2)


def cached_scenes() -> list[tuple[str, Path]]:
    """The newest build of each case in bench/looks_simulated's cache: (case, folder)."""
    from bench.looks_simulated.cache import cache_root

    found = []
    for case in sorted(path for path in cache_root().iterdir() if path.is_dir()):
        builds = [folder for folder in case.iterdir() if (folder / "facts.json").is_file()
                  and (folder / "scene.blend").is_file()]
        if builds:
            found.append((case.name, max(builds, key=lambda folder: folder.stat().st_mtime)))
    return found


def fit_and_measure(source_body, source_cloth, target_body, rest_frame: int = 1, pin_group: str = "pin",
                    name: str = "Fitted") -> tuple[dict, object, object]:
    """Fit ``source_cloth`` onto ``target_body`` in the open scene: its measures (kept proportion,
    extent proportion, shortest edge, from the meshes), the fitted object and the fit's report."""
    import bpy

    from cloth_retarget.blender.fitting import fit_target_cloth
    from cloth_retarget.blender.stages import Driver

    scene = bpy.context.scene
    scene.frame_set(rest_frame)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    source_positions, body_positions = (world_positions(body, depsgraph)
                                        for body in (source_body, target_body))
    source = world_positions(source_cloth, depsgraph)
    objects = {"source_body": source_body, "source_cloth": source_cloth, "target_body": target_body}
    obj, report = Driver(fit_target_cloth(scene, objects, rest_frame, name, pin_group)).run()
    fitted = world_positions(obj, bpy.context.evaluated_depsgraph_get())
    measures = {"kept": kept_proportion(fitted, source, body_positions, source_positions),
                "extent": extent_proportion(fitted, source, body_positions, source_positions),
                "shortest": shortest_edge(fitted, source, mesh_edges(source_cloth))}
    return measures, obj, report


def measure_scene(case: str, folder: Path) -> list[dict]:
    """Each source garment of the case in ``folder`` fitted onto each target body."""
    import bpy

    facts = json.loads((folder / "facts.json").read_text())
    bpy.ops.wm.open_mainfile(filepath=str(folder / "scene.blend"))
    source_body = bpy.data.objects[facts["source"]["body"]]
    rows = []
    for target in facts["targets"]:
        body = bpy.data.objects[target["body"]]
        for name in facts["source"]["garments"]:
            measures, obj, report = fit_and_measure(source_body, bpy.data.objects[name], body,
                                                    facts.get("rest_frame", 1), "pin",
                                                    f"{name} on {body.name} (bench fit)")
            rows.append({"case": case, "garment": name, "target": body.name, **measures,
                         "pinned": report.facts["pinned"]})
            bpy.data.objects.remove(obj)
    return rows


def main(argv: list[str]) -> int:
    scenes = cached_scenes()
    if argv:
        scenes = [(case, folder) for case, folder in scenes if case in argv]
    if not scenes:
        print("no evaluation scene cached: build them first (make quality)")
        return 1
    rows = [row for case, folder in scenes for row in measure_scene(case, folder)]
    print()
    print("| case | garment | target | length / height, fitted over source | vertical extent, likewise "
          "| shortest edge / scale | pinned |")
    print("| --- | --- | --- | ---: | ---: | ---: | ---: |")
    for row in rows:
        print(f"| {row['case']} | {row['garment']} | {row['target']} | {row['kept']:.3f} "
              f"| {row['extent']:.3f} | {row['shortest']:.2f} | {row['pinned']} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
