"""report.md: the demo's tables, from the same numbers as report.json."""

from __future__ import annotations

import math

GOALS = {  # the bar our default is held to on the demo, checked and printed with the tables
    "penetration_rate": 0.0001,
    "worst_depth": 0.002,
    "stretch_ratio": 3.0,
    "jitter_vs_resim": 1.2,
    "closer_than_paper": 0.0,  #: fraction nearer the re-simulation than the paper's method, ...
    "closer_than_paper_much_resized": 0.4,  #: ... and where the target is much smaller or larger
}
#: Target height over source height outside this range: "much smaller or larger" (the stricter goal).
SIMILAR_SIZE = (0.8, 1.25)


def _number(value: float, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return f"{value:.{digits}g}"


def method_table(target: str, results: dict) -> list[str]:
    resim = results.get("re-simulation")
    resim_jitter = resim["quality"]["jitter"] if resim else float("nan")
    regions = list(next(iter(results.values())).get("region_distances", {}))
    lines = [
        f"### {target}",
        "",
        "| method | inside > 1 mm (% vertex-frames) | worst depth (mm) | detail ratio | stretch | "
        "stretch / source's | jitter / source's | jitter / re-sim's | distance to re-sim (cm) | "
        + "".join(f"over the {region} (cm) | " for region in regions) + "compute ms per frame |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | " + "---: | " * len(regions)
        + "---: |",
    ]
    for name, result in results.items():
        quality = result["quality"]
        distances = result.get("region_distances", {})
        region_cells = "".join(f"| {_number(100 * distances.get(region, float('nan')))} "
                               for region in regions)
        lines.append(
            f"| {name} | {_number(100 * quality['penetration_rate'])} "
            f"| {_number(1000 * quality['worst_depth'])} | {_number(quality['detail_ratio'])} "
            f"| {_number(quality['stretch'])} "
            f"| {_number(quality['stretch'] / max(quality['source_stretch'], 1e-12))} "
            f"| {_number(quality['jitter'] / max(quality['source_jitter'], 1e-12))} "
            f"| {_number(quality['jitter'] / resim_jitter if resim_jitter else float('nan'))} "
            f"| {_number(100 * result['distance_to_resim'])} "
            f"{region_cells}"
            f"| {_number(1000 * result['compute_seconds_per_frame'])} |"
        )
    return lines


def goal_check(results: dict, height_ratio: float, default: str = "ours (default)") -> list[str]:
    """The goals (GOALS) for our default on one target, each with its number and a verdict."""
    ours, paper, resim = results[default]["quality"], results["paper"], results.get("re-simulation")
    rows = [
        ("penetration <= 0.01 %", 100 * ours["penetration_rate"],
         ours["penetration_rate"] <= GOALS["penetration_rate"]),
        ("worst depth <= 2 mm", 1000 * ours["worst_depth"], ours["worst_depth"] <= GOALS["worst_depth"]),
        ("stretch <= 3x source's", ours["stretch"] / ours["source_stretch"],
         ours["stretch"] <= GOALS["stretch_ratio"] * ours["source_stretch"]),
    ]
    if resim is not None:
        jitter_ratio = ours["jitter"] / resim["quality"]["jitter"]
        closer = 1 - results[default]["distance_to_resim"] / paper["distance_to_resim"]
        resized = not SIMILAR_SIZE[0] <= height_ratio <= SIMILAR_SIZE[1]
        wanted = GOALS["closer_than_paper_much_resized" if resized else "closer_than_paper"]
        rows += [
            ("jitter <= 1.2x re-sim's", jitter_ratio, jitter_ratio <= GOALS["jitter_vs_resim"]),
            (f"closer to re-sim than the paper (fraction; goal > {wanted:g}, target height "
             f"{height_ratio:.2f}x the source's)", closer, closer > wanted),
        ]
    return [f"- {label}: {_number(value)} {'(met)' if met else '(NOT met)'}" for label, value, met in rows]


#: The goals the drape was added for, each case against our default without it ("today's").
DRAPE_GOALS = {("top", "Child"): ("distance at most 0.565 cm", lambda d, today: d["all"] <= 0.00565),
               ("top", "Man"): ("over the chest at least 15 % closer than without it",
                                lambda d, today: d["chest"] <= 0.85 * today["chest"]),
               ("skirt", "Man"): ("distance at most 1.45 cm", lambda d, today: d["all"] <= 0.0145)}
#: No case further from re-simulation than without the drape by more than this fraction.
DRAPE_WORSE = 0.01


def drape_pair(names) -> tuple[str, str] | None:
    """Of our methods' ``names``, the one with the drape and the one without: our default and
    the ablation's row with the drape switched the other way (demo/evaluate.py); None without
    that row."""
    if "ours + drape" in names:
        return "ours + drape", "ours (default)"
    if "ours - drape" in names:
        return "ours (default)", "ours - drape"
    return None


def drape_check(garment: str, target: str, results: dict) -> list[str]:
    """The drape's goals (DRAPE_GOALS) on one case: the drape's row against the one without."""
    pair = drape_pair(results)
    if pair is None:
        return []
    draped_name, plain_name = pair
    draped, plain = results[draped_name], results[plain_name]

    def distances(result: dict) -> dict:
        return {"all": result["distance_to_resim"], **result.get("region_distances", {})}

    with_drape, today = distances(draped), distances(plain)
    rows = []
    if (garment, target) in DRAPE_GOALS:
        label, met = DRAPE_GOALS[garment, target]
        rows.append((label, 100 * with_drape["all"], met(with_drape, today)))
    for region, value in with_drape.items():
        worse = value / today[region] - 1
        rows.append((f"{'distance' if region == 'all' else 'over the ' + region}: "
                     f"{_number(100 * today[region])} -> {_number(100 * value)} cm, worse by at most 1 % "
                     "(fraction)", worse, worse <= DRAPE_WORSE))
    quality = draped["quality"]
    rows.append(("penetration 0 with the drape", 100 * quality["penetration_rate"],
                 quality["penetration_rate"] == 0))
    rows.append(("stretch <= 3x source's with the drape", quality["stretch"] / quality["source_stretch"],
                 quality["stretch"] <= GOALS["stretch_ratio"] * quality["source_stretch"]))
    return ["", f"The drape ({draped_name} against {plain_name}):"] + [
        f"- {label}: {_number(value)} {'(met)' if met else '(NOT met)'}" for label, value, met in rows]


def fitting_lines(target: str, fitting: dict) -> list[str]:
    """Our methods on the scene fitted by the add-on against the one fitted by hand (each
    measured against its own re-simulation). Fit Target Cloth's goal is for the fit alone (the method
    without the drape): within 5 % of the hand fitting, penetration 0."""
    if not fitting or "addon" not in fitting or "hand" not in fitting:
        return []
    addon, hand = fitting["addon"], fitting["hand"]
    _, without_drape = drape_pair(addon)
    rows = []
    for method in addon:  # our default and it with the drape switched: one of them is without it
        alone = method == without_drape
        for label, key in (("distance to re-sim (cm)", "distance"), ("stretch / source's", "stretch"),
                           ("inside > 1 mm (% vertex-frames)", "penetration")):
            values = []
            for result in (hand[method], addon[method]):
                quality = result["quality"]
                values.append({"distance": 100 * result["distance_to_resim"],
                               "stretch": quality["stretch"] / quality["source_stretch"],
                               "penetration": 100 * quality["penetration_rate"]}[key])
            goal = "-"
            if alone and key in ("distance", "stretch"):
                goal = "met" if values[1] <= 1.05 * values[0] else "NOT met"
            elif alone and key == "penetration":
                goal = "met" if values[1] == 0 else "NOT met"
            rows.append(f"| {target} | {method} | {label} | {_number(values[0])} | {_number(values[1])} | "
                        f"{goal} |")
    return rows


def bounds_line(bounds: dict[str, float], paper_distance: float) -> list[str]:
    """How near any per-vertex rescaling of our transfer could get (demo/bounds.py)."""
    if not bounds:
        return []

    def cm_and_gain(key: str) -> str:
        gain = _number(100 * (1 - bounds[key] / paper_distance), 2)
        return f"{_number(100 * bounds[key])} cm ({gain}% closer than the paper)"

    return [f"- bounds, fitted to the re-simulation itself (no method can know them): our transfer before "
            f"collisions is {cm_and_gain('transferred')}; with the best per-vertex offset "
            f"{cm_and_gain('fitted_offset')}; with the best per-vertex offset and detail scale "
            f"{cm_and_gain('fitted_offset_and_scale')}"]


def crowd_table(crowd: dict | None) -> list[str]:
    """The skirt on the crowd: one run for every target (demo/crowd.py)."""
    if not crowd:
        return []
    lines = ["## The crowd", "",
             f"The skirt retargeted from the source to {len(crowd['targets'])} characters in one run, frames "
             f"{crowd['frames'][0]}-{crowd['frames'][1]}: {_number(crowd['target_frame_ms'])} ms per "
             f"target-frame, against {_number(crowd['alone_frame_ms'])} ms per frame for one of them alone "
             f"({_number(crowd['target_frame_ms'] / crowd['alone_frame_ms'], 2)}x; each frame is evaluated "
             "once for all, and the source's side is computed once for all targets without the drape; with "
             "it, each target's). No target is simulated: stretch and jitter are against the source's.", "",
             "| character | height / source's | inside > 1 mm (% vertex-frames) | worst depth (mm) | stretch "
             "/ source's | jitter / source's |", "| --- | ---: | ---: | ---: | ---: | ---: |"]
    for name, row in crowd["targets"].items():
        quality = row["quality"]
        lines.append(f"| {name} | {_number(row['height_ratio'], 2)} | "
                     f"{_number(100 * quality['penetration_rate'])} | "
                     f"{_number(1000 * quality['worst_depth'])} | "
                     f"{_number(quality['stretch'] / max(quality['source_stretch'], 1e-12))} | "
                     f"{_number(quality['jitter'] / max(quality['source_jitter'], 1e-12))} |")
    return lines + [""]


def write_markdown(report: dict) -> str:
    lines = ["# Cloth Retarget demo report", ""]
    lines += [
        f"Blender {report['blender_version']}, Cloth Retarget {report['cloth_retarget']}. Each garment is "
        "simulated on the source (Blender's cloth solver), retargeted to every target, and simulated "
        "directly on every target as the reference. Measures as defined in docs/method.md: distances in "
        "scene units (m); stretch is the mean |len/len0 - 1| over edges and frames; jitter the mean second "
        "difference over body height; distance to re-sim the mean vertex distance to the garment simulated "
        "on that target. Compute ms per frame: each method's own steps on the evaluated meshes (all methods "
        "share one evaluation of the scene per frame); re-simulation: Blender's cloth solver on the target, "
        "its body's evaluation included. Our default, through the add-on with everything included, is timed "
        "under each table. Our default: scaled details, smoothed collision correction, strain passes, no "
        "self-collision cut (docs/measurements.md).",
        "",
    ]
    lines += outfit_tables(report.get("outfit"))
    for garment, targets in report["garments"].items():
        scene = report["scenes"][garment]
        lines += [f"## The {garment}", "",
                  f"{scene['garment_vertices']} vertices, {scene['source']} to "
                  f"{', '.join(scene['targets'])}, frames {scene['frames'][0]}-{scene['frames'][1]} at 24 "
                  f"fps, rest frame {scene['rest_frame']}.",
                  ""]
        fitting_rows = [row for target, data in targets.items()
                        for row in fitting_lines(target, data.get("fitting"))]
        if fitting_rows:
            lines += [f"Target garments: {scene.get('fitting', 'addon')} fitted. Our methods on the scenes "
                      "whose targets' garments Cloth Retarget's Fit Target Cloth made and on those the demo "
                      "fitted by hand (each against its own re-simulation; goal for the fit alone, without "
                      "the drape: distance and stretch within 5 %, penetration 0):", "",
                      "| target | method | measure | hand fitted | add-on fitted | goal |",
                      "| --- | --- | --- | ---: | ---: | --- |", *fitting_rows, ""]
        for target, data in targets.items():
            lines += method_table(target, data["methods"])
            lines += ["", "Goals for our default:"] + goal_check(data["methods"], data["height_ratio"])
            lines += drape_check(garment, target, data["methods"])
            lines += bounds_line(data.get("bounds", {}), data["methods"]["paper"]["distance_to_resim"]) + [""]
            timing = data["timing"]
            lines += [
                f"Per frame: Blender's Surface Deform modifier {_number(1000 * timing['surface_deform'])} "
                f"ms, our body-oriented step {_number(1000 * timing['body_oriented'])} ms (smoothing both "
                "body-oriented cloths, beyond the paper: "
                f"{_number(1000 * timing.get('body_oriented_smoothing', 0.0))} ms); our default through the "
                f"add-on, everything included, {_number(1000 * timing['retarget'])} ms (of which evaluating "
                f"the scene and building the BVH tree about {_number(1000 * timing['evaluation'])} ms); "
                f"cloth re-simulation {_number(1000 * timing['resimulation'])} ms "
                f"({_number(timing['resimulation'] / timing['retarget'])}x the retarget).",
                "",
            ]
    lines += crowd_table(report.get("crowd"))
    pictures = report.get("pictures", [])
    kinds = [kind for prefix, kind in (("preview", "contact sheets: `preview*.png`"),
                                       ("per_frame", "penetration and stretch per frame: `per_frame*.png`"))
             if any(name.startswith(prefix) for name in pictures)]
    lines += ["Pictures: " + ", ".join(f"`{name}`" for name in pictures)
              + (f" ({'; '.join(kinds)})" if kinds else "")
              + ".", ""]
    return "\n".join(lines)


#: The outfit's goals, against each garment retargeted on its own.
OUTFIT_GOALS = {"distance_within": 0.03}


def outfit_tables(outfit: dict | None) -> list[str]:
    """The outfit (demo/outfit.py): each garment's quality, and the top inside the skirt."""
    if not outfit:
        return []
    first, last = outfit["frames"]
    lines = ["## The outfit", "",
             "The top over the skirt, simulated together on the source (the skirt a collider of the top), "
             f"frames {first}-{last}; each target's garments made by Fit Target Cloth, the outfit "
             "re-simulated on each target as the reference. The outfit is retargeted in one run of every "
             f"target ({_number(outfit['seconds'])} s); each garment on its own with the paper's method and "
             "ours.",
             "", "| target, garment | method | inside the body > 1 mm (% vertex-frames) | stretch / source's "
             "| jitter / re-sim's | distance to re-sim (cm) |", "| --- | --- | ---: | ---: | ---: | ---: |"]
    for target, data in outfit["targets"].items():
        for garment, measured in data["garments"].items():
            resim_jitter = measured["methods"]["re-simulation"]["quality"]["jitter"]
            rows = [(name, measured["methods"][name]) for name in ("paper", "ours (default)")]
            rows.append(("ours, the outfit", {"quality": measured["outfit"]["quality"],
                                              "distance_to_resim": measured["outfit"]["distance_to_resim"]}))
            for name, result in rows:
                quality = result["quality"]
                lines.append(f"| {target}, {garment.lower()} | {name} | "
                             f"{_number(100 * quality['penetration_rate'])} | "
                             f"{_number(quality['stretch'] / max(quality['source_stretch'], 1e-12))} | "
                             f"{_number(quality['jitter'] / resim_jitter)} | "
                             f"{_number(100 * result['distance_to_resim'])} |")
    lines += ["",
              "The top more than 1 mm inside the skirt (% of vertex-frames, and the deepest in mm), measured "
              "on Blender's BVH tree of the skirt at each frame (beside its rim counts as outside):", "",
              "| target | source | re-simulation | retargeted on their own | the outfit |",
              "| --- | ---: | ---: | ---: | ---: |"]
    for target, data in outfit["targets"].items():
        cells = [f"{_number(100 * data['layers'][key]['rate'])} "
                 f"({_number(1000 * data['layers'][key]['worst_depth'])})"
                 for key in ("source", "re-simulation", "on their own", "outfit")]
        lines.append(f"| {target} | " + " | ".join(cells) + " |")
    lines += ["", "Goals for the outfit:"]
    for target, data in outfit["targets"].items():
        layers = data["layers"]
        checks = [("top inside the skirt <= the source's", 100 * layers["outfit"]["rate"],
                   layers["outfit"]["rate"] <= layers["source"]["rate"])]
        for garment, measured in data["garments"].items():
            ours, own = measured["outfit"], measured["methods"]["ours (default)"]
            quality, resim_jitter = ours["quality"], measured["methods"]["re-simulation"]["quality"]["jitter"]
            checks += [
                (f"{garment.lower()} inside the body = 0", 100 * quality["penetration_rate"],
                 quality["penetration_rate"] == 0.0),
                (f"{garment.lower()} distance to re-sim within 3 % of its own retarget's (cm)",
                 100 * ours["distance_to_resim"],
                 ours["distance_to_resim"] <= (1 + OUTFIT_GOALS["distance_within"])
                 * own["distance_to_resim"]),
                (f"{garment.lower()} stretch <= 3x source's", quality["stretch"] / quality["source_stretch"],
                 quality["stretch"] <= GOALS["stretch_ratio"] * quality["source_stretch"]),
                (f"{garment.lower()} jitter <= 1.2x re-sim's", quality["jitter"] / resim_jitter,
                 quality["jitter"] <= GOALS["jitter_vs_resim"] * resim_jitter),
            ]
        lines += [f"- {target}, {label}: {_number(value)} ({'met' if ok else 'NOT met'})"
                  for label, value, ok in checks]
    return lines + [""]
