"""Copy the pictures of README.md and docs/ from the runs that make them into docs/images/:

    python tools/docs_images.py        (make docs-images)

From ``make e2e`` (real Blender 5.2 under Xvfb, its screenshots in out/e2e/): the panel before and
after a click on Retarget, and the live preview. From ``make demo`` (out/demo/): the outfit's
contact sheet, the woman's simulated outfit beside its retarget onto the man and the child and
their re-simulations, at half its size (Pillow, which matplotlib brings into .venv/bpy-5.0.1). A
picture whose run has not been made is left as it is, and said so.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
#: Pictures made smaller on the way: their scale.
SCALED = {"outfit.png": 0.5}
#: docs/images/NAME: the file a run writes.
PICTURES = {
    "outfit.png": "out/demo/preview_outfit.png",
    "panel.png": "out/e2e/panel.png",
    "after.png": "out/e2e/after.png",
    "preview.png": "out/e2e/preview_readme.png",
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
