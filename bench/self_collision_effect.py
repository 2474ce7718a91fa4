"""``python -m bench.self_collision_effect``: does our default of leaving out the paper's
self-collision cut make any garment further from its re-simulation than with the cut, on top of
every other default (no default may make a measured case worse)?

The demo's ablation adds each change to the paper's method alone; this measures the one default
it found further there (on the child's garments) against our full default instead. It uses the
outfit demo's scene (built by ``make demo`` and cached, else built here): each of its garments on
each target retargeted on its own, our default through the product's path and the same with
``self_collision=True``, each measured against the garment re-simulated on that target by
demo/evaluate.py (mean vertex distance, stretch over the source's, penetration). Prints one line
per garment and target.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
OUT = REPO / "out" / "bench" / "self_collision_effect"


def main() -> int:
    import bpy

    import cloth_retarget
    from demo import evaluate
    from demo.__main__ import cached_scene
    from demo.evaluate import DEFAULT, Method
    from demo.makehuman import default_cache_dir

    # the scene make demo builds (its garments' solver quality too)
    blend, facts = cached_scene(default_cache_dir().parent, print, garment="outfit", quality=(10, 6))
    methods = [Method("naive displacement", "naive"), Method("body-oriented only", "body_oriented"),
               Method("ours (default)", "product", DEFAULT),
               Method("ours + self-collision cut", "variant", replace(DEFAULT, self_collision=True)),
               Method("re-simulation", "resim")]
    OUT.mkdir(parents=True, exist_ok=True)
    cloth_retarget.register()
    try:
        bpy.ops.wm.open_mainfile(filepath=str(blend))
        characters, source = facts["characters"], facts["characters"][facts["source"]]
        for target in facts["targets"]:
            info = characters[target]
            for garment, cloth in info["worn"].items():
                names = {"source_body": source["body"], "source_cloth": source["worn"][garment],
                         "target_body": info["body"], "target_cloth": cloth}
                result = evaluate.evaluate_target(
                    bpy.context.scene, names, info["worn_simulated"][garment],
                    (facts["frame_start"], facts["frame_end"]), facts["frame_start"], methods,
                    OUT / f"{target} {garment}.pc2", None, lambda _message: None)
                cells = []
                for name in ("ours (default)", "ours + self-collision cut"):
                    measured = result.methods[name]
                    quality = measured.quality
                    cells.append(f"{name} {100 * measured.distance_to_resim:.4f} cm, stretch "
                                 f"{quality['stretch'] / quality['source_stretch']:.3f}x, inside "
                                 f"{100 * quality['penetration_rate']:.4f} %")
                print(f"{target}, {garment.lower()}: " + "; ".join(cells), flush=True)
    finally:
        cloth_retarget.unregister()
    return 0


if __name__ == "__main__":
    sys.exit(main())
