"""The last retarget's worst frames (core/worst_frames.py), kept in the .blend for the panel.

Stored as a JSON string on the scene (``scene["cloth_retarget_worst_frames"]``), so they are
still listed when the file is opened again; Clear removes them with the rest.
"""

from __future__ import annotations

import json

import bpy

from ..core.worst_frames import WORST_MEASURES, WorstFrame, worst_frames

KEY = "cloth_retarget_worst_frames"


def remember(scene: bpy.types.Scene, report: dict) -> None:
    """Keep the worst frames of ``report`` (a run report's ``as_dict()``, or the command's JSON)."""
    found = worst_frames(report)
    scene[KEY] = json.dumps({name: [[worst.frame, worst.value, worst.target] for worst in frames]
                             for name, frames in found.items()})


def load(scene: bpy.types.Scene) -> dict[str, list[WorstFrame]]:
    """The stored worst frames by measure name (empty lists when none are stored)."""
    stored = json.loads(scene.get(KEY, "{}"))
    return {measure.name: [WorstFrame(int(frame), float(value), str(target))
                           for frame, value, target in stored.get(measure.name, [])]
            for measure in WORST_MEASURES}


def clear(scene: bpy.types.Scene) -> bool:
    """Forget them; True if there were any."""
    return scene.pop(KEY, None) is not None
