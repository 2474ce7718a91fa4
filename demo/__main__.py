"""``python -m demo``: the main job on the built-in demo scene (what ``make demo`` runs).

Builds (or reuses from the cache) MakeHuman characters dancing in a top over a skirt, simulated
together, dresses the man and the child in them with Fit Target Cloth and retargets the outfit
(demo/outfit.py), and writes into ``out/demo/``: ``demo_outfit.blend`` playing the result, the
PC2 files, ``report.json``, ``report.md`` and ``preview_outfit.png`` (contact sheet).

``--full`` (``make demo-full``) also measures each garment alone with every method and each
addition to the paper on its own (``demo.blend``, the skirt; ``demo_top.blend``, a loose top;
``preview*.png``, ``per_frame*.png``), the Fit Target Cloth against the hand fitting, the
transfer's bounds, and the skirt on a crowd (``demo_crowd.blend``).
"""

from __future__ import annotations

import argparse
import ast
import hashlib
import inspect
import json
import shutil
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Iterator

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


#: The demo scene's builder.
SCENE_BUILDER = REPO / "demo" / "scene.py"


def scene_sources(builder: Path = SCENE_BUILDER) -> list[Path]:
    """The repository's files that building a scene runs: its ``builder`` module and every module
    of the repository it imports, directly or not, with their packages' ``__init__`` (found by
    following the import statements outside functions, so a module new to the build is not
    forgotten)."""
    found: set[Path] = set()
    todo = [builder]
    while todo:
        path = todo.pop()
        if path in found:
            continue
        found.add(path)
        package = path.relative_to(REPO).parent.parts
        for node in _run_on_import(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                modules = [tuple(alias.name.split(".")) for alias in node.names]
            elif isinstance(node, ast.ImportFrom):  # "from m import n": n may be a module of m
                base = package[: len(package) - node.level + 1] if node.level else ()
                base += tuple(node.module.split(".")) if node.module else ()
                modules = [base, *(base + (alias.name,) for alias in node.names)]
            else:
                continue
            for parts in modules:
                for depth in range(1, len(parts) + 1):  # importing a.b.c runs a/__init__, a/b/__init__
                    folder = REPO.joinpath(*parts[:depth])
                    todo += [p for p in (folder.with_suffix(".py"), folder / "__init__.py") if p.is_file()]
    return sorted(found)


def _run_on_import(node: ast.AST) -> Iterator[ast.AST]:
    """The statements below ``node`` that run when its module is imported (not function bodies)."""
    for child in ast.iter_child_nodes(node):
        if not isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            yield child
            yield from _run_on_import(child)


def scene_cache_key(builder: Path = SCENE_BUILDER, /, **parameters) -> str:
    """Changes whenever the scene ``builder``'s code (:func:`scene_sources`) or parameters, or
    Blender's version, do (an older Blender cannot read a newer one's file, and the cloth
    solver's results differ)."""
    import bpy

    digest = hashlib.sha256(json.dumps({**parameters, "blender": bpy.app.version_string},
                                       sort_keys=True).encode())
    for path in scene_sources(builder):
        digest.update(path.relative_to(REPO).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def cached_scene(cache: Path, progress, **parameters) -> tuple[Path, dict]:
    """The demo scene .blend and its facts, built once per builder version and parameters."""
    from demo import makehuman, scene

    # the builder's defaults filled in: callers that leave one out share the scene with those
    # that name it
    defaults = {name: p.default for name, p in inspect.signature(scene.build_demo_scene).parameters.items()
                if p.kind is p.KEYWORD_ONLY and name not in ("progress",)}
    parameters = {**defaults, **parameters}
    folder = cache / "demo" / scene_cache_key(**parameters)
    blend, facts = folder / "scene.blend", folder / "scene.json"
    if blend.exists() and facts.exists():
        progress(f"demo: reusing the scene built earlier ({blend})")
        return blend, json.loads(facts.read_text())
    makehuman.fetch_assets()
    folder.mkdir(parents=True, exist_ok=True)
    built = scene.build_demo_scene(blend, progress=progress, **parameters)
    data = asdict(built)
    data["path"] = str(data["path"])
    facts.write_text(json.dumps(data, indent=2))
    return blend, data


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m demo", description=__doc__)
    parser.add_argument("--out", type=Path, default=REPO / "out" / "demo")
    parser.add_argument("--frames", type=int, default=97, help="scene length (frame 1 is the rest pose)")
    parser.add_argument("--subdivisions", type=int, default=1, help="garment subdivision level")
    parser.add_argument("--quality", type=int, nargs=2, default=(10, 6), metavar=("SKIRT", "TOP"),
                        help="cloth solver quality steps of each garment's simulations")
    parser.add_argument("--targets", nargs="+", default=["Man", "Child"])
    parser.add_argument("--fitting", choices=["addon", "hand"], default="addon",
                        help="the targets' garments: Cloth Retarget's Fit Target Cloth, or the garment's own "
                             "shape fitted onto each body (demo/fitting.py)")
    parser.add_argument("--compare-fitting", action="store_true",
                        help="also retarget onto the other fitting's scene (our default only; built once and "
                             "cached) and compare the two in the report")
    parser.add_argument("--full", action="store_true",
                        help="everything: each garment alone with every method (--garments skirt top), the "
                             "fitting comparison (--compare-fitting) and the crowd (--crowd 8) besides the "
                             "outfit")
    parser.add_argument("--garments", nargs="+", choices=["skirt", "top"],
                        help="garments measured alone with every method (default: none; both with --full)")
    parser.add_argument("--no-outfit", dest="outfit", action="store_false", help="leave the outfit out")
    parser.add_argument("--preview-frames", type=int, nargs="+")
    parser.add_argument("--tile", type=int, nargs=2, default=(1120, 630), help="preview tile size")
    parser.add_argument("--crowd", type=int,
                        help="characters in the crowd wearing the skirt (default: none; 8 with --full)")
    args = parser.parse_args(argv)
    if args.garments is None:
        args.garments = ["skirt", "top"] if args.full else []
    if args.crowd is None:
        args.crowd = 8 if args.full else 0
    args.compare_fitting = args.compare_fitting or args.full

    import bpy

    import cloth_retarget
    from demo import report

    started = time.perf_counter()

    def progress(message: str) -> None:
        print(f"[{time.perf_counter() - started:6.1f} s] {message}", flush=True)

    out = args.out.resolve()
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    cloth_retarget.register()
    garments, scenes, outfit = {}, {}, None
    try:
        if args.outfit:
            outfit, scenes["outfit"] = run_outfit(out, args, progress)
        for garment in args.garments:
            garments[garment], scenes[garment] = run_garment(garment, out, args, progress)
        crowd = run_crowd(out, args, progress) if args.crowd else None
    finally:
        cloth_retarget.unregister()  # bpy 4.2 crashes at exit with the add-on still registered
    data = {"blender_version": bpy.app.version_string, "cloth_retarget": cloth_retarget.__version__,
            "scenes": scenes, "outfit": outfit, "garments": garments, "crowd": crowd,
            "pictures": sorted(path.name for path in out.glob("*.png")),
            "seconds": time.perf_counter() - started}
    (out / "report.json").write_text(json.dumps(data, indent=2, default=float))
    (out / "report.md").write_text(report.write_markdown(data))
    progress(f"demo: wrote {out} in {time.perf_counter() - started:.0f} s")
    print((out / "report.md").read_text())
    return 0


def run_outfit(out: Path, args: argparse.Namespace, progress) -> tuple[dict, dict]:
    """The outfit (demo/outfit.py) in a scene of its own: measured, its contact sheet rendered,
    saved as demo_outfit.blend with the outfit playing on every target."""
    import bpy

    from demo import outfit, preview
    from demo.makehuman import default_cache_dir

    blend, facts = cached_scene(default_cache_dir().parent, progress, frames=args.frames,
                                subdivisions=args.subdivisions, targets=tuple(args.targets),
                                quality=tuple(args.quality), garment="outfit", fitting=args.fitting)
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    bpy.ops.wm.save_as_mainfile(filepath=str(out / "demo_outfit.blend"))  # PC2 paths relative to out/
    result = outfit.run_outfit(facts, out, progress)
    progress("demo: rendering the outfit's preview")
    characters = facts["characters"]
    ours = {name for t in facts["targets"] for name in characters[t]["worn"].values()}
    resim = {name for t in facts["targets"] for name in characters[t]["worn_simulated"].values()}
    hidden = {o.name for o in bpy.data.objects if o.get("cloth_retarget_role")}
    garments = ours | resim | set(characters[facts["source"]]["worn"].values())
    columns = {"retargeted (ours)": (ours, resim | hidden), "simulated on each body": (resim, ours | hidden)}
    frames = args.preview_frames or [facts["frame_start"],
                                     *range(facts["frame_start"] + 32, facts["frame_end"] + 1, 32)]
    tiles = {(frame, label): preview.render_frame(bpy.context.scene, frame, show, hide, tuple(args.tile),
                                                  garments)
             for frame in frames for label, (show, hide) in columns.items()}
    preview.contact_sheet(out / "preview_outfit.png", tiles, frames, list(columns),
                          f"The outfit: {facts['source']} (simulated, left) and its targets; "
                          "retargeted by Cloth Retarget vs simulated on each body")
    for name in hidden | resim:  # in the saved scene: the retargeted outfit plays, the rest is tidy
        bpy.data.objects[name].hide_set(True)
    bpy.context.scene.frame_set(facts["frame_start"])
    bpy.ops.wm.save_as_mainfile(filepath=str(out / "demo_outfit.blend"))
    scene_facts = {"source": facts["source"], "targets": facts["targets"],
                   "frames": [facts["frame_start"], facts["frame_end"]], "rest_frame": facts["frame_start"],
                   "garment_vertices": facts["garment_vertices"], "build_seconds": facts["build_seconds"],
                   "fitting": args.fitting, "simulation_seconds_per_frame": facts["sim_seconds_per_frame"]}
    return result, scene_facts


def run_crowd(out: Path, args: argparse.Namespace, progress) -> dict:
    """The skirt on the crowd (demo/crowd.py), in a scene of its own; saved as demo_crowd.blend."""
    import bpy

    from demo import crowd
    from demo.makehuman import default_cache_dir

    names = crowd.CROWD[: args.crowd]
    blend, facts = cached_scene(default_cache_dir().parent, progress, frames=args.frames,
                                subdivisions=args.subdivisions, targets=names, quality=args.quality[0],
                                garment="skirt", simulate_targets=False)
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    bpy.ops.wm.save_as_mainfile(filepath=str(out / "demo_crowd.blend"))  # PC2 paths relative to out/
    preview_frames = args.preview_frames or [facts["frame_start"], *range(facts["frame_start"] + 32,
                                                                          facts["frame_end"] + 1, 32)]
    result = crowd.run_crowd(bpy.context.scene, facts, out, preview_frames, tuple(args.tile), progress)
    bpy.context.scene.frame_set(facts["frame_start"])
    bpy.ops.wm.save_as_mainfile(filepath=str(out / "demo_crowd.blend"))
    return result


def run_garment(garment: str, out: Path, args: argparse.Namespace, progress) -> tuple[dict, dict]:
    """Build or reuse the scene of one garment, retarget it to every target with every method,
    render its preview and plot, save its .blend (the skirt's is demo.blend)."""
    import bpy

    from demo import evaluate, preview
    from demo.makehuman import default_cache_dir

    suffix = "" if garment == "skirt" else f"_{garment}"
    parameters = dict(frames=args.frames, subdivisions=args.subdivisions, targets=tuple(args.targets),
                      quality=args.quality[0 if garment == "skirt" else 1], garment=garment)
    blend, facts = cached_scene(default_cache_dir().parent, progress, fitting=args.fitting, **parameters)
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    bpy.ops.wm.save_as_mainfile(filepath=str(out / f"demo{suffix}.blend"))  # PC2 paths relative to out/
    (out / f"pc2{suffix}").mkdir()
    scene = bpy.context.scene
    source = facts["characters"][facts["source"]]
    frames = (facts["frame_start"], facts["frame_end"])
    rest = frames[0]
    results_by_target = {}
    for target in facts["targets"]:
        info = facts["characters"][target]
        names = {"source_body": source["body"], "source_cloth": source["skirt"],
                 "target_body": info["body"], "target_cloth": info["skirt"]}
        methods = evaluate.ablation_methods()
        progress(f"demo: retargeting the {garment} from {facts['source']} to {target} ({len(methods)} "
                 "methods)")
        result = evaluate.evaluate_target(
            scene, names, info["skirt_simulated"], frames, rest, methods,
            out / f"pc2{suffix}" / f"{target}.pc2",
            facts["sim_seconds_per_frame"].get(info["skirt_simulated"]), progress, evaluate.REGIONS[garment])
        surface_deform = evaluate.surface_deform_seconds_per_frame(scene, info["skirt"], info["body"],
                                                                   frames, rest)
        ours = result.methods["ours (default)"]
        results_by_target[target] = {
            "methods": {name: asdict(method) for name, method in result.methods.items()},
            "height_ratio": info["height"] / source["height"],
            "timing": {
                "surface_deform": surface_deform,
                "body_oriented": ours.stage_seconds.get("body_oriented", float("nan")) / 2,
                "body_oriented_smoothing": ours.stage_seconds.get("body_oriented_smoothing", 0.0),
                "retarget": result.product_seconds_per_frame,
                "evaluation": result.evaluation_seconds_per_frame,
                "resimulation": result.resimulation_seconds_per_frame,
            },
            "bind": result.bind,
            "bounds": result.bounds,
        }
        progress(f"demo: {target}: ours {100 * ours.quality['penetration_rate']:.4f} % inside, stretch "
                 f"{ours.quality['stretch']:.4f} (source {ours.quality['source_stretch']:.4f}); "
                 f"Surface Deform {1000 * surface_deform:.2f} ms/frame")

    progress(f"demo: rendering the {garment}'s preview")
    preview_frames = args.preview_frames or [frames[0], *range(frames[0] + 32, frames[1] + 1, 32)]
    hidden_caches = {o.name for o in bpy.data.objects if o.get("cloth_retarget_role")}
    targets = [facts["characters"][t] for t in facts["targets"]]
    ours_shown = {t["skirt"] for t in targets}
    resim_shown = {t["skirt_simulated"] for t in targets}
    columns = {"retargeted (ours)": (ours_shown, resim_shown | hidden_caches),
               "simulated on each body": (resim_shown, ours_shown | hidden_caches)}
    garments = ours_shown | resim_shown | {facts["characters"][facts["source"]]["skirt"]}
    tiles = {(frame, label): preview.render_frame(scene, frame, show, hide, tuple(args.tile), garments)
             for frame in preview_frames for label, (show, hide) in columns.items()}
    preview.contact_sheet(out / f"preview{suffix}.png", tiles, preview_frames, list(columns),
                          f"The {garment}: {facts['source']} (simulated, left) and its targets; "
                          "retargeted by Cloth Retarget vs simulated on each body")
    preview.plot_per_frame(out / f"per_frame{suffix}.png", {
        target: {name: m["per_frame"] for name, m in data["methods"].items()}
        for target, data in results_by_target.items()}, list(range(frames[0], frames[1] + 1)))

    for name in hidden_caches:  # in the saved scene: the retargeted cloth plays, the rest is tidy
        bpy.data.objects[name].hide_set(True)
    for target in targets:
        bpy.data.objects[target["skirt_simulated"]].hide_set(True)
    scene.frame_set(frames[0])
    bpy.ops.wm.save_as_mainfile(filepath=str(out / f"demo{suffix}.blend"))
    scene_facts = {"source": facts["source"], "targets": facts["targets"], "frames": list(frames),
                   "rest_frame": rest, "garment_vertices": facts["garment_vertices"],
                   "build_seconds": facts["build_seconds"], "fitting": args.fitting,
                   "simulation_seconds_per_frame": facts["sim_seconds_per_frame"]}
    if args.compare_fitting:
        other = "hand" if args.fitting == "addon" else "addon"
        compared = compare_fitting(garment, out, parameters, other, progress)
        for target, data in results_by_target.items():
            data["fitting"] = {args.fitting: {name: _summary(data["methods"][name])
                                              for name in compared[target]},
                               other: compared[target]}
    return results_by_target, scene_facts


def _summary(result: dict) -> dict:
    """What the fitting comparison keeps of a method's result."""
    return {key: result[key] for key in ("quality", "distance_to_resim", "region_distances")}


def compare_fitting(garment: str, out: Path, parameters: dict, fitting: str, progress) -> dict:
    """Our default, and it with the drape switched the other way, retargeted onto the scene
    whose targets' garments ``fitting`` made (each measured against its own re-simulation, which
    starts from that garment): per target, per method name, what :func:`_summary` keeps."""
    import bpy

    from demo import evaluate
    from demo.makehuman import default_cache_dir

    blend, facts = cached_scene(default_cache_dir().parent, progress, fitting=fitting, **parameters)
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    folder = out / f"pc2_{garment}_{fitting}_fitted"
    folder.mkdir()
    source = facts["characters"][facts["source"]]
    frames = (facts["frame_start"], facts["frame_end"])
    # our default and it with the drape switched, with the baselines the pass computes anyway
    methods = [m for m in evaluate.ablation_methods()
               if m.kind in ("naive", "body_oriented", "drape", "product",
                                                                    "resim")]
    compared_methods = [m for m in methods if m.kind in ("drape", "product")]
    compared = {}
    for target in facts["targets"]:
        info = facts["characters"][target]
        names = {"source_body": source["body"], "source_cloth": source["skirt"],
                 "target_body": info["body"], "target_cloth": info["skirt"]}
        progress(f"demo: the {garment} on {target}, {fitting} fitted: our default, and with the drape "
                 "switched")
        result = evaluate.evaluate_target(bpy.context.scene, names, info["skirt_simulated"], frames,
                                          frames[0], methods, folder / f"{target}.pc2", None, progress,
                                          evaluate.REGIONS[garment])
        compared[target] = {m.name: _summary(asdict(result.methods[m.name])) for m in compared_methods}
    shutil.rmtree(folder)
    return compared


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
