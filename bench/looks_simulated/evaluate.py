"""One target of one case measured: each garment's rows (the source cloth, each product row,
the re-simulation, the spread) against the re-simulation, from the case's ``motion.npz`` and
the rows' PC2 files."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import measures
from .product import played
from .regions import region_labels, region_rows
from .surfaces import Surface, inside, outward_sign
from .table import RESIM, SOURCE, SPREAD


def garment_rows(motion, facts: dict, target: dict, k: int, product_rows: dict[str, Path]
                 ) -> dict[str, np.ndarray]:
    """Garment ``k``'s positions (F, N, 3) by row, the source first and the spread last."""
    cloth = target["garments"][k]["cloth"]
    rows = {SOURCE: motion[f"pos:{facts['source']['garments'][k]}"].astype(np.float64)}
    for name, folder in product_rows.items():
        rows[name] = played(folder, cloth, motion[f"matrix:{cloth}"])
    rows[RESIM] = motion[f"pos:{target['garments'][k]['resim']}"].astype(np.float64)
    rows[SPREAD] = motion[f"pos:{target['garments'][k]['spread']}"].astype(np.float64)
    return rows


def hem_of(motion, facts: dict, cloth: str, k: int) -> np.ndarray:
    """Garment ``k``'s hem: as built (a cape's bottom edge), else its lowest boundary loop."""
    if facts.get("hems"):
        return np.array(facts["hems"][k])
    return measures.lowest_loop(motion[f"tris:{cloth}"], motion[f"rest:{cloth}"])


def _self_and_regions(motion, facts: dict, target: dict, k: int, rows: dict[str, np.ndarray],
                      parts: np.ndarray, results: dict) -> dict:
    """A garment of parts (a top, trousers): each row's vertex-frames inside another part of it
    (into ``results``), and its regions' distances (regions.py)."""
    cloth = target["garments"][k]["cloth"]
    triangles, rest = motion[f"tris:{cloth}"], motion[f"rest:{cloth}"]
    body = motion[f"pos:{target['body']}"][facts["rest_frame"] - facts["frames"][0]].astype(np.float64)
    # the dressed cloth's triangles wind out of the body, as the source's were made (tubes.py)
    outward = outward_sign(rest, triangles, body, motion[f"tris:{target['body']}"])
    depths = {name: measures.self_penetration(p, triangles, parts, outward) for name, p in rows.items()}
    for name, depth in depths.items():
        results[name]["self"] = {"rate": float(np.mean(depth > measures.PART_INSIDE)),
                                 "worst": float(depth.max())}
    kind = facts["case"]["layers"][k]["kind"]
    labels, names = region_labels(kind, parts, rest)
    phases = [tuple(phase) for phase in facts["case"].get("phases", ())]
    product = {name: p for name, p in rows.items() if name not in (SOURCE, RESIM)}
    return {"names": names, "rows": region_rows(product, rows[RESIM], rows[SPREAD], labels, names, phases,
                                                 facts["frames"][0], depths)}


def evaluate_target(motion, facts: dict, target: dict, product_rows: dict[str, Path]) -> dict:
    """Every measure of every garment and row on ``target`` (see the README of the package),
    with the per-frame series the plots draw."""
    rest = facts["rest_frame"] - facts["frames"][0]
    source = facts["source"]
    body = motion[f"pos:{target['body']}"].astype(np.float64)
    source_body = motion[f"pos:{source['body']}"].astype(np.float64)
    body_surface = Surface(motion[f"tris:{target['body']}"], open_surface=False)
    source_surface = Surface(motion[f"tris:{source['body']}"], open_surface=False)
    roots = {SOURCE: motion[f"root:{source['rig']}"]}
    target_roots = motion[f"root:{target['rig']}"]
    garments, all_rows = [], []
    for k, layer in enumerate(facts["layers"]):
        cloth = target["garments"][k]["cloth"]
        rows = garment_rows(motion, facts, target, k, product_rows)
        all_rows.append(rows)
        edges, hem = motion[f"edges:{cloth}"], hem_of(motion, facts, cloth, k)
        reference = rows[RESIM]
        results = {}
        sideways = {name: measures.hem_sideways(p, hem, roots.get(name, target_roots), rest)
                    for name, p in rows.items()}
        for name, positions in rows.items():
            strain = measures.stretch(measures.edge_strain(positions, edges, positions[rest]))
            results[name] = {
                "distance": None if name == SOURCE else measures.distance(positions, reference),
                "stretch": strain["mean"], "p99": strain["p99"], "stretch_per_frame": strain["per_frame"],
                "hem": measures.hem_timing(sideways[name], sideways[RESIM]), "hem_sideways": sideways[name],
                "jitter": measures.jitter(positions),
                "rest_mm": None if name == SOURCE else
                1000 * measures.rest_offset(positions, motion[f"rest:{cloth}"], rest),
            }
        penetration = inside(body_surface, {name: (p, body) for name, p in rows.items() if name != SOURCE})
        penetration |= inside(source_surface, {SOURCE: (rows[SOURCE], source_body)})
        for name, value in penetration.items():
            results[name]["inside"] = value
        garment = {"layer": layer, "cloth": cloth, "vertices": reference.shape[1], "rows": results}
        parts = (facts.get("parts") or [None] * len(facts["layers"]))[k]
        if parts is not None:
            garment["regions"] = _self_and_regions(motion, facts, target, k, rows, np.array(parts), results)
        garments.append(garment)
    for k in range(1, len(garments)):  # each layer against the one beneath, in the same row
        beneath = motion[f"tris:{target['garments'][k - 1]['cloth']}"]
        body_triangles = motion[f"tris:{target['body']}"]
        sign = outward_sign(all_rows[k - 1][RESIM][rest], beneath, body[rest], body_triangles)
        layered = inside(Surface(beneath, open_surface=True, outward=sign),
                         {name: (p, all_rows[k - 1][name]) for name, p in all_rows[k].items()})
        for name, value in layered.items():
            garments[k]["rows"][name]["layer"] = value
    for garment in garments:
        reference = garment["rows"][RESIM]
        spread = float(garment["rows"][SPREAD]["distance"].mean())
        for row in garment["rows"].values():
            if row["distance"] is not None:
                row["distance_per_frame"] = row["distance"]
                row["distance"] = float(row["distance"].mean())
                row["over_spread"] = row["distance"] / spread
            for key in ("stretch", "p99", "jitter"):
                row[f"{key}_ratio"] = row[key] / reference[key]
    return {"target": target["name"], "garments": garments}
