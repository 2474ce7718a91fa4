"""``python -m bench.preview_latency``: the live preview's latency on the demo skirt (goal: 50 ms).

The demo scene as the user has it (all three characters, their collision modifiers, the baked
simulations of the references), the preview on for the woman's skirt on the man and on the child.
A frame change is timed from ``frame_set`` to the preview object evaluated with the new frame's
cloth, the scene's own evaluation included (in the viewport the redraw follows): in order over
the frames, as playback goes; back and forth by one to three frames, as scrubbing does; and
jumping anywhere, the worst case (the last frame's nearest triangles, which speed the queries up,
are then far off). Blender's own part is the same frame changes with the preview off.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

TARGETS = ("Man", "Child")


def demo_scene() -> dict:
    """The demo scene that ``make bench`` uses (cached), opened; its facts."""
    import bpy

    from demo.__main__ import cached_scene
    from demo.makehuman import default_cache_dir

    blend, facts = cached_scene(default_cache_dir().parent, print, frames=97, subdivisions=1,
                                targets=TARGETS, quality=10, garment="skirt")
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    return facts


def frame_changes(frames: list[int], shown=None) -> tuple[np.ndarray, np.ndarray]:
    """Milliseconds of each change to ``frames`` until the scene, preview included, is evaluated,
    and of the preview's (``shown``) frame-change handler in it."""
    import bpy

    scene, seconds, handler = bpy.context.scene, [], []
    for frame in frames:
        started = time.perf_counter()
        scene.frame_set(frame)
        bpy.context.view_layer.update()  # the preview's mesh, written by the frame-change handler
        seconds.append(time.perf_counter() - started)
        if shown is not None:
            assert shown.frame == frame and not shown.problem, shown.problem
            handler.append(shown.seconds)
    return 1000 * np.array(seconds), 1000 * np.array(handler)


def measure() -> list[dict]:
    """Per target: the latency (ms) in order and jumping, Blender's own part, the handler's."""
    import bpy

    from cloth_retarget.blender import preview

    facts = demo_scene()
    scene = bpy.context.scene
    first, last = facts["frame_start"], facts["frame_end"]
    in_order = list(range(first + 1, last + 1))
    rng = np.random.default_rng(0)
    # scrubbing: back and forth a few frames at a time; jumping: anywhere (the worst case)
    scrubbing = np.clip(last // 2 + np.cumsum(rng.choice([-3, -2, -1, 1, 2, 3], 60)), first, last).tolist()
    jumps = [int(frame) for frame in rng.permutation(np.arange(first, last + 1))[:40]]
    source = facts["characters"][facts["source"]]
    settings = scene.cloth_retarget
    settings.source_body, settings.source_cloth = (bpy.data.objects[source["body"]],
                                                   bpy.data.objects[source["skirt"]])
    settings.frame_start, settings.frame_end, settings.rest_frame = first, last, first
    rows = []
    for name in TARGETS:
        target = facts["characters"][name]
        settings.target_body, settings.target_cloth = (bpy.data.objects[target["body"]],
                                                       bpy.data.objects[target["skirt"]])
        scene.frame_set(first)
        blender, _ = frame_changes(in_order)
        scene.frame_set(first)
        started = time.perf_counter()
        shown = preview.start(scene)
        setup = time.perf_counter() - started
        ordered, handler = frame_changes(in_order, shown)
        scrubbed, _ = frame_changes([int(frame) for frame in scrubbing], shown)
        jumping, _ = frame_changes(jumps, shown)
        preview.stop()
        rows.append({"target": name, "vertices": len(shown.result.cloth), "setup_s": setup,
                     "in_order_ms": float(np.median(ordered)),
                     "in_order_p95_ms": float(np.percentile(ordered, 95)),
                     "scrubbing_ms": float(np.median(scrubbed)), "jumping_ms": float(np.median(jumping)),
                     "jumping_max_ms": float(jumping.max()), "load": os.getloadavg()[0],
                     "blender_ms": float(np.median(blender)), "handler_ms": float(np.median(handler))})
    return rows


def print_figures(rows: list[dict]) -> None:
    for row in rows:
        print(f"Live preview, the demo skirt ({row['vertices']} vertices) on the {row['target'].lower()}: a "
              f"frame change shows the retargeted cloth in {row['in_order_ms']:.1f} ms playing (95th "
              f"percentile {row['in_order_p95_ms']:.1f}), {row['scrubbing_ms']:.1f} ms scrubbing, "
              f"{row['jumping_ms']:.1f} ms jumping anywhere (at most {row['jumping_max_ms']:.1f}); goal <= "
              f"50. Of it Blender's own frame change {row['blender_ms']:.1f} ms, the preview's handler "
              f"{row['handler_ms']:.1f} ms; turning it on {row['setup_s']:.2f} s (medians; this machine's "
              f"load average {row['load']:.1f} on {os.cpu_count()} cores)")


if __name__ == "__main__":
    import cloth_retarget

    cloth_retarget.register()
    try:
        print_figures(measure())
    finally:
        cloth_retarget.unregister()
