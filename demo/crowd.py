"""The demo's crowd: the source's simulated skirt retargeted, in one run, to eight MakeHuman
characters of other heights and builds (made from the CC0 macro targets), each frame evaluated
once for all of them (one job of many targets; the source's side is shared too without the drape).

No target is simulated (nothing to compare with but the source itself): the table gives each
target's penetration, stretch and jitter against the source's, and the run's cost per
target-frame against a one-target run of the same frames.
"""

from __future__ import annotations

import time
from pathlib import Path

import bpy

from cloth_retarget.blender import runs
from cloth_retarget.blender.jobs import Garment, Job, Target
from cloth_retarget.blender.stages import Driver
from cloth_retarget.core.options import BindOptions, RetargetOptions
from demo import preview

CROWD = ("Tall Woman", "Petite Woman", "Heavy Woman", "Old Woman", "Teen", "Boy", "Slim Man", "Strong Man")


def job_for(scene: bpy.types.Scene, facts: dict, names: tuple[str, ...], frames: tuple[int, int],
            folder: Path) -> Job:
    """The source's skirt on the characters ``names``: one job, a target each."""
    source, characters = facts["characters"][facts["source"]], facts["characters"]
    targets = tuple(Target(bpy.data.objects[characters[name]["body"]],
                           (bpy.data.objects[characters[name]["skirt"]],),
                           (str(folder / f"{name}.pc2"),), RetargetOptions()) for name in names)
    return Job(scene=scene, source_body=bpy.data.objects[source["body"]],
               garments=(Garment(bpy.data.objects[source["skirt"]]),), targets=targets,
               frame_start=frames[0], frame_end=frames[1], rest_frame=frames[0], bind_options=BindOptions())


def run_crowd(scene: bpy.types.Scene, facts: dict, out: Path, preview_frames: list[int],
              tile: tuple[int, int], progress) -> dict:
    """Retarget the skirt to the crowd, one target alone for the cost's comparison, and render the
    contact sheet; the facts for the report."""
    names = tuple(name for name in facts["targets"] if name in CROWD)
    frames = (facts["frame_start"], facts["frame_end"])
    folder = out / "pc2_crowd"
    folder.mkdir()
    started = time.perf_counter()
    crowd = Driver(runs.retarget(job_for(scene, facts, names, frames, folder), rebind=True)).run()
    crowd_seconds = time.perf_counter() - started
    alone_job = job_for(scene, facts, names[:1], frames, out / "alone")
    (out / "alone").mkdir()
    started = time.perf_counter()
    Driver(runs.retarget(alone_job, rebind=True)).run()
    alone_seconds = time.perf_counter() - started
    count = frames[1] - frames[0] + 1
    progress(f"demo: the crowd of {len(names)}: {1000 * crowd_seconds / count / len(names):.1f} ms per "
             f"target-frame, one target alone {1000 * alone_seconds / count:.1f} ms per frame")

    characters = facts["characters"]
    garments = {characters[name]["skirt"] for name in (facts["source"], *names)}
    hidden = {info["skirt_simulated"] for info in characters.values() if info["skirt_simulated"]}
    hidden |= {o.name for o in bpy.data.objects if o.get("cloth_retarget_role")}
    others = {info[key] for name, info in characters.items() if name not in (facts["source"], *names)
              for key in ("body", "skirt")}
    tiles = {(frame, "the crowd"): preview.render_frame(scene, frame, set(), hidden | others, tile, garments)
             for frame in preview_frames}
    preview.contact_sheet(out / "preview_crowd.png", tiles, preview_frames, ["the crowd"],
                          f"The skirt of the {facts['source']} (left, simulated) retargeted to {len(names)} "
                          "characters in one run")
    source_height = characters[facts["source"]]["height"]
    return {
        "targets": {name: {"height_ratio": characters[name]["height"] / source_height, "quality": row.quality}
                    for name, row in zip(names, crowd.rows)},
        "frames": list(frames), "seconds": crowd_seconds, "alone_seconds": alone_seconds,
        "target_frame_ms": 1000 * crowd_seconds / count / len(names),
        "alone_frame_ms": 1000 * alone_seconds / count,
    }
