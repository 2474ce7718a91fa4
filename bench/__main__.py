"""``python -m bench`` (``make bench``): speed, measured side by side in one run.

For the demo skirt and a 4x and 16x denser one, on the child target:

- Blender's floor: a pass over the frames that only changes the frame and reads what the
  retarget reads (the lean evaluation, no compute);
- the marginal cost per frame of a headless retarget in this process (the product's
  ``runs.retarget``: every step, collision and quality passes included; Blender's start and
  the file load excluded), from two runs of different lengths; our compute is that less the
  floor, per vertex and frame; the binding and setting up, in seconds;
- the command (``python -m cloth_retarget``) with ``--processes 1``, ``--processes 2`` and the default
  processes (``--processes 0``) on the same saved scene: wall seconds, their ratios, the PC2 files
  compared byte for byte, and the marginal cost per frame with two processes against Blender's
  cloth solver simulating the same garment on the target (the demo's settings);
- the body-oriented deformation (step 2) against Blender's Surface Deform modifier;
- the peak memory, all processes together, of 1000 frames of a 40k-vertex garment with
  ``--processes 2``;
- the body-oriented shape-key cache of 250 and 1000 frames played against a Mesh Cache of the
  same frames (bench/shape_key_playback.py);
- a crowd of targets in one run and on a Dask cluster (bench/crowd.py);
- the live preview's latency on the demo skirt (bench/preview_latency.py);
- the one-time costs of Fit Target Cloth and the drape per target (bench/fit_drape.py);
- the compiled kernels: numba's import, their first compile and their load from numba's cache
  (bench/kernels.py); the peak memory above again on the numpy path (no kernels).

Every figure runs on the compiled kernels (core/compiled/) where numba imports, as the add-on does;
the first line says which path ran.

The dense garments are the demo skirt subdivided further; their source motion is the demo's
simulated skirt subdivided the same way, played as a point cache (a captured cloth).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=REPO / "out" / "bench")
    parser.add_argument("--levels", type=int, nargs="+", default=[0, 1, 2],
                        help="extra subdivisions of the demo skirt: 0 = demo, 1 = 4x, 2 = 16x")
    parser.add_argument("--rows-only", action="store_true",
                        help="only the table's rows (a quick subset: no memory, playback, crowd, preview, "
                        "fit)")
    args = parser.parse_args(argv)
    from bench.throughput import parallel_throughput

    throughput = parallel_throughput()
    print(f"bench: this machine does {throughput:.2f}x the work of one process with two side by side",
          flush=True)
    from bench import kernels as kernel_bench

    compiling = kernel_bench.measure()
    print(f"bench: {compiling['status']}", flush=True)

    import bpy

    import cloth_retarget
    from bench import (
        crowd,
        dense_garments,
        fit_drape,
        preview_latency,
        retarget_speed,
        shape_key_playback,
        speed_table,
    )
    from cloth_retarget.blender import kernels

    for _ in kernels.compile_kernels():  # once per process, as every run does first: not a frame's cost
        pass
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    blend, facts = dense_garments.demo_scene()
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    cloth_retarget.register()
    scene = bpy.context.scene
    garments = dense_garments.add_garments(scene, facts, args.levels, out)

    rows = []
    for case in garments.cases:
        row = retarget_speed.garment_row(scene, garments.saved, case, out)
        rows.append(row)
        print(json.dumps(row), flush=True)
    if args.rows_only:
        speed_table.print_table(throughput, rows, None, [])
        return 0
    memory = retarget_speed.memory_figures(garments.saved, garments.bodies, garments.memory_case, out)
    playback = [shape_key_playback.measure(frames, shape_key_playback.VERTICES)
                for frames in (250, dense_garments.LONG_FRAMES)]
    crowd_figures = crowd.measure(out / "crowd")
    preview = preview_latency.measure()
    fits = [row for garment in ("top", "skirt") for row in fit_drape.measure(garment)]
    (out
     / "bench.json").write_text(json.dumps({"parallel_throughput": throughput, "rows": rows, "memory": memory,
                                                "playback": playback, "crowd": crowd_figures,
                                                "preview": preview,
                                                "fit_drape": fits, "kernels": compiling}, indent=2,
                                               default=str))
    speed_table.print_table(throughput, rows, memory, playback)
    kernel_bench.print_figures(compiling)
    crowd.print_figures(crowd_figures)
    preview_latency.print_figures(preview)
    fit_drape.print_rows(fits)
    cloth_retarget.unregister()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
