"""The table of ``make bench`` (bench/__main__.py): a row per dense garment, then the longer runs,
where a frame goes, the body-oriented step against Surface Deform, the memory and the playback."""

from __future__ import annotations

from bench.dense_garments import LONG_FRAMES


def print_table(throughput: float, rows: list[dict], memory: dict | None, playback: list[dict]) -> None:
    print()
    print(f"Two processes side by side do {throughput:.2f}x the work of one on this machine (a busy loop, no "
          "memory traffic): what any speed-up from --processes 2 or two Dask workers is bounded by.")
    print("| garment | vertices | floor ms/frame | retarget ms/frame (goal <= 2.5x floor at the demo's size) "
          "| compute us per vertex-frame (goal <= 5) | bind + setup s | cloth sim ms/frame | --processes 2 "
          "ms/frame | sim / --processes 2 (goal >= 30 demo, 60 16x) | --processes 2 speedup, 97 frames "
          "(goal >= 1.7) | same PC2 |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |")
    for row in rows:
        print(f"| {row['garment']} | {row['vertices']} | {row['floor_ms']:.1f} | {row['retarget_ms']:.1f} "
              f"({row['retarget_ms'] / row['floor_ms']:.1f}x) | {row['compute_us_per_vertex_frame']:.2f} "
              f"| {row['setup_s']:.2f} | {row['simulation_ms']:.0f} | {row['processes_2_marginal_ms']:.1f} "
              f"| {row['simulation_ms'] / row['processes_2_marginal_ms']:.1f} "
              f"| {row['processes_2_speedup'][97]:.2f} "
              f"| {'yes' if row['same_pc2'] else 'NO'} |")
    print()
    demo = rows[0]
    if LONG_FRAMES in demo["processes_2_speedup"]:
        print(f"{LONG_FRAMES} frames of the demo garment: --processes 2 is "
              f"{demo['processes_2_speedup'][LONG_FRAMES]:.2f}x as fast as --processes 1 "
              f"({demo['commands'][f'processes 1, {LONG_FRAMES} frames']['seconds']:.1f} s and "
              f"{demo['commands'][f'processes 2, {LONG_FRAMES} frames']['seconds']:.1f} s, Blender's start "
              "included)")
    print("Default processes vs one process (--processes 0 / --processes 1 wall seconds, Blender's start "
          "included; goal <= 1, never slower): " + "; ".join(
              f"{row['garment']} {frames} frames {figure['ratio']:.2f} ({figure['processes']} "
              f"process{'es' if figure['processes'] > 1 else ''})"
              for row in rows for frames, figure in sorted(row["default_vs_one"].items())))
    print("The dynamics pass, off and on (this process, ms per frame; cloth sim / with the pass, goal >= 25 "
          "at the demo's size and 50 at 16x with --processes 2): " + "; ".join(
              f"{row['garment']} {row['retarget_ms']:.1f} and {row['with_pass_ms']:.1f} "
              f"({row['with_pass_ms'] / row['retarget_ms']:.1f}x; sim / with the pass "
              f"{row['simulation_ms'] / row['with_pass_ms']:.1f})" for row in rows))
    print("Where a demo frame goes (ms, this process): " + ", ".join(
        f"{name} {ms:.2f}" for name, ms in sorted(demo["stages_ms"].items(), key=lambda kv: -kv[1])
        if name not in ("total", "setup", "finish")) + f"; nearest-point queries per vertex and frame "
        f"{demo['queries_per_vertex_frame']:.2f}")
    print("Body-oriented step against Surface Deform (ms/frame): " + ", ".join(
        f"{row['garment']} {row['body_oriented_ms']:.3f} vs {row['surface_deform_ms']:.3f}" for row in rows))
    if memory is None:
        return
    print(f"{memory['frames']} frames of a {memory['vertices']}-vertex garment with --processes 2 "
          f"({memory['processes']} processes): peak memory {memory['peak_mib']:.0f} MiB, all processes "
          f"together (goal < 2048), {memory['seconds']:.0f} s; on the numpy path ({memory['numpy_frames']} "
          f"frames) {memory['numpy_peak_mib']:.0f} MiB (goal: the kernels' no more)")
    for row in playback:
        print(f"Shape-key cache of {row['frames']} frames ({row['vertices']} vertices): "
              f"{row['shape_keys_ms']:.3f} ms/frame, a Mesh Cache of the same {row['mesh_cache_ms']:.3f} "
              f"({row['ratio']:.2f}x; goal <= 2x)")

