"""The built cases, kept in ``${XDG_CACHE_HOME:-~/.cache}/cloth_retarget/looks_simulated/`` by
a hash of the sources that build them (this module and every module of the repository it
imports, the product's Fit Target Cloth among them), their parameters and Blender's version: a
folder per case with ``scene.blend``, ``motion.npz`` (extract.py) and ``facts.json``, moved into
place whole once everything is written."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from dataclasses import asdict
from pathlib import Path

import bpy

from . import demo_outfit, mocap
from .build import build_case
from .extract import extract
from .scenes import Case

DEMO_CASE = "demo_outfit"


def cache_root() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "cloth_retarget" / "looks_simulated"


def _key(**parameters) -> str:
    from demo.__main__ import scene_cache_key

    return scene_cache_key(Path(__file__), **parameters)


def _stored(folder: Path, progress, make) -> tuple[Path, dict]:
    """The case in ``folder``, made by ``make(progress) -> facts`` (with the scene open) first
    if it is not there yet."""
    facts_file = folder / "facts.json"
    if facts_file.is_file():
        progress(f"reusing {folder}")
        return folder, json.loads(facts_file.read_text())
    folder.parent.mkdir(parents=True, exist_ok=True)
    partial = Path(tempfile.mkdtemp(prefix=".build-", dir=folder.parent))
    try:
        facts = make(progress)
        bpy.ops.wm.save_as_mainfile(filepath=str(partial / "scene.blend"))
        extract(facts, partial / "motion.npz")
        (partial / "facts.json").write_text(json.dumps(facts, indent=1))
        partial.rename(folder)
    finally:
        shutil.rmtree(partial, ignore_errors=True)
    return folder, facts


def cached_case(case: Case, progress) -> tuple[Path, dict]:
    """One of our cases: its folder and facts."""
    folder = cache_root() / case.name / _key(**asdict(case))

    def make(say) -> dict:
        clip = mocap.fetch_clip(cache_root() / "mocap") if case.motion == "mocap" else None
        return build_case(case, clip, say)

    return _stored(folder, progress, make)


def cached_demo_case(progress) -> tuple[Path, dict]:
    """The demo's outfit with its spread: its folder and facts (the demo's scene, built by the
    demo's code into the demo's cache first where it is not there)."""
    blend, demo = demo_outfit.demo_scene(progress)
    folder = cache_root() / DEMO_CASE / _key(demo_scene=blend.parent.name, noise=demo_outfit.NOISE,
                                             seed=demo_outfit.SEED)
    return _stored(folder, progress, lambda say: demo_outfit.build_demo_case(blend, demo, say))
