"""The paper's own quality on a scene made elsewhere (run.py's scenario "foreign scene quality"),
with bpy from PyPI:

    $PYTHON check_foreign.py REPORT.json PC2 FOREIGN.blend TARGET_CLOTH

At most 0.05 % of vertex-frames more than 1 mm inside the target body, and at the rest frame the
target cloth as it was dressed. Prints "E2E-FOREIGN: ok ..." or exits 1 with "E2E-FOREIGN: FAIL ...".
"""

import json
import struct
import sys

import bpy
import numpy as np

HEADER = struct.Struct("<12siiffi")


def fail(message: str) -> None:
    print(f"E2E-FOREIGN: FAIL: {message}", flush=True)
    sys.exit(1)


def main(report_path: str, pc2: str, blend: str, target_cloth: str) -> None:
    with open(report_path) as file:
        quality = json.load(file)["rows"][0]["quality"]
    if quality["penetration_rate"] > 0.0005:
        fail(f"{report_path}: penetration_rate {quality['penetration_rate']:.6f} > 0.05 %")
    bpy.ops.wm.open_mainfile(filepath=blend)
    dressed = np.array([v.co[:] for v in bpy.data.objects[target_cloth].data.vertices])
    with open(pc2, "rb") as file:
        data = file.read()
    _, _, points, _, _, _ = HEADER.unpack_from(data)
    rest = np.frombuffer(data, "<f4", count=points * 3, offset=HEADER.size).reshape(points, 3)
    error = float(np.abs(rest - dressed).max())
    if error > 1e-5:
        fail(f"{pc2}: the rest frame differs from '{target_cloth}' by {error:.2e}")
    print(f"E2E-FOREIGN: ok: scene made elsewhere: penetration_rate {quality['penetration_rate']:.6f} "
          f"(<= 0.0005), worst depth {1000 * quality['worst_depth']:.2f} mm, "
          f"stretch {quality['stretch']:.4f} (source {quality['source_stretch']:.4f}); "
          f"rest frame = '{target_cloth}' within {error:.1e}",
          flush=True)


if __name__ == "__main__":
    main(*sys.argv[1:])
