"""Copy the pictures of README.md and docs/ from the runs that make them into docs/images/:

    python tools/docs_images.py        (make docs-images)

From ``make e2e`` (real Blender 5.2 under Xvfb, its screenshots in out/e2e/): the panel before and
after a click on Retarget, and the live preview. From ``make demo`` (out/demo/): the outfit's
contact sheet, the woman's simulated outfit beside its retarget onto the man and the child and
their re-simulations, at half its size (Pillow, which matplotlib brings into .venv/bpy-5.0.1). From
``make quality`` (out/looks_simulated/): contact sheets (at 0.6 of their size) and per-frame plots
of some of its targets, for docs/quality.md. A
picture whose run has not been made is left as it is, and said so.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
#: make quality's contact sheets and per-frame plots that docs/quality.md shows.
QUALITY = {
    "quality_demo_man.png": "out/looks_simulated/demo_outfit/contact_Man.png",
    "quality_demo_man_per_frame.png": "out/looks_simulated/demo_outfit/per_frame_Man.png",
    "quality_cape_wide_man.png": "out/looks_simulated/cape_walk_turn/contact_Wide_Man.png",
    "quality_kick_child.png": "out/looks_simulated/skirt_child_kick/contact_Child.png",
    "quality_kick_child_per_frame.png": "out/looks_simulated/skirt_child_kick/per_frame_Child.png",
    "quality_top_tall.png": "out/looks_simulated/top_arms_cross/contact_Tall.png",
    "quality_trousers_wide_man.png": "out/looks_simulated/trousers_walk_kick/contact_Wide_Man.png",
}
#: Pictures made smaller on the way: their scale.
SCALED = {"outfit.png": 0.5, **{name: 0.6 for name in QUALITY if "per_frame" not in name}}
#: docs/images/NAME: the file a run writes.
PICTURES = {
    "outfit.png": "out/demo/preview_outfit.png",
    "panel.png": "out/e2e/panel.png",
    "after.png": "out/e2e/after.png",
    "preview.png": "out/e2e/preview_readme.png",
    **QUALITY,
}


def main() -> int:
    images = REPO / "docs" / "images"
    images.mkdir(parents=True, exist_ok=True)
    for name, made in PICTURES.items():
        source = REPO / made
        if source.exists():
            if name in SCALED:
                from PIL import Image

                with Image.open(source) as picture:
                    size = tuple(round(side * SCALED[name]) for side in picture.size)
                    picture.convert("RGB").resize(size, Image.LANCZOS).save(images / name, optimize=True)
            else:
                shutil.copyfile(source, images / name)
            print(f"docs_images: docs/images/{name} from {made}")
        else:
            print(f"docs_images: {made} is not there (run its make target): docs/images/{name} left as it is")
    return 0


if __name__ == "__main__":
    sys.exit(main())
