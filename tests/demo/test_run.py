"""``python -m demo`` on reduced scenes (9 frames, coarse garments, one target): the demo's whole
path (the outfit, the skirt with every method, the fitting comparison and the crowd), from
building the MakeHuman scenes to the report, the pictures and .blend files that play."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import bpy
import numpy as np
import pytest

from cloth_retarget.core.pc2 import read_pc2

REPO = Path(__file__).resolve().parents[2]
FRAMES = 9


@pytest.fixture(scope="module")
def demo_out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("demo_run") / "demo"
    done = subprocess.run(
        [sys.executable, "-m", "demo", "--out", str(out), "--frames", str(FRAMES), "--subdivisions", "0",
         "--targets", "Child", "--garments", "skirt", "--quality", "4", "4", "--preview-frames", "1", "9",
         "--tile", "240", "135", "--crowd", "2", "--compare-fitting"],
        cwd=REPO, capture_output=True, text=True, timeout=900,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return out


@pytest.mark.parametrize("builder", ["demo.scene", "bench.drape_scenes"])
def test_the_scene_cache_key_hashes_every_module_the_scene_builder_imports(builder: str) -> None:
    from demo.__main__ import scene_sources

    listing = (f"import sys, {builder}\n"
               "print(*(getattr(m, '__file__', None) for m in list(sys.modules.values())), sep=chr(10))")
    imported = subprocess.run([sys.executable, "-c", listing], cwd=REPO, capture_output=True, text=True,
                              check=True)
    files = {Path(f).resolve() for f in imported.stdout.splitlines()
             if Path(f).is_absolute()}  # not bpy's "[bl_ext]" modules
    # the repository's own modules, not those of a virtual environment kept in it (.venv)
    ours = {f for f in files if f.is_relative_to(REPO) and not f.relative_to(REPO).parts[0].startswith(".")}
    assert REPO / "demo" / "makehuman.py" in ours and REPO / "cloth_retarget" / "core" / "mesh.py" in ours
    assert ours == set(scene_sources(REPO.joinpath(*builder.split(".")).with_suffix(".py")))


def test_report_has_every_method_and_its_goals(demo_out: Path) -> None:
    report = json.loads((demo_out / "report.json").read_text())
    methods = report["garments"]["skirt"]["Child"]["methods"]
    assert {"naive displacement", "body-oriented only", "paper", "ours (default)",
            "re-simulation"} <= set(methods)
    for name, result in methods.items():
        assert result["quality"]["frames"] == FRAMES, name
        assert np.isfinite(result["distance_to_resim"]), name
    assert methods["re-simulation"]["distance_to_resim"] == 0.0
    markdown = (demo_out / "report.md").read_text()
    assert "### Child" in markdown and "Goals for our default:" in markdown and "Surface Deform" in markdown
    # the drape switched the other way (on: it is off by default), with its own pass, and both fittings
    # compared
    assert {"ours + drape",
            "ours (default)"} <= set(methods) and "The drape (ours + drape against" in markdown
    fitting = report["garments"]["skirt"]["Child"]["fitting"]
    assert set(fitting) == {"addon", "hand"} and set(fitting["hand"]) == {"ours (default)", "ours + drape"}
    assert (fitting["hand"]["ours (default)"]["distance_to_resim"]
            != fitting["addon"]["ours (default)"]["distance_to_resim"])
    assert "| Child | ours (default) | distance to re-sim (cm) |" in markdown


def test_the_crowd_is_retargeted_in_one_run(demo_out: Path) -> None:
    crowd = json.loads((demo_out / "report.json").read_text())["crowd"]
    assert list(crowd["targets"]) == ["Tall Woman", "Petite Woman"]
    for name, row in crowd["targets"].items():
        samples, start, _ = read_pc2(demo_out / "pc2_crowd" / f"{name}.pc2")
        assert len(samples) == FRAMES and start == 1.0 and np.isfinite(samples).all()
        assert row["quality"]["penetration_rate"] == 0.0, name
    assert "## The crowd" in (demo_out / "report.md").read_text()


def test_the_outfit_is_measured_against_each_garment_alone_and_plays(demo_out: Path) -> None:
    report = json.loads((demo_out / "report.json").read_text())
    child = report["outfit"]["targets"]["Child"]
    assert set(child["garments"]) == {"Skirt", "Top"}
    assert set(child["layers"]) == {"source", "re-simulation", "on their own", "outfit"}
    for garment, measured in child["garments"].items():
        assert {"paper", "ours (default)", "re-simulation"} <= set(measured["methods"]), garment
        assert (measured["outfit"]["quality"]["frames"] == FRAMES
                and np.isfinite(measured["outfit"]["distance_to_resim"]))
    assert "layer_penetration_rate" in child["garments"]["Top"]["outfit"]["quality"]
    markdown = (demo_out / "report.md").read_text()
    assert "## The outfit" in markdown and "Goals for the outfit:" in markdown
    bpy.ops.wm.open_mainfile(filepath=str(demo_out / "demo_outfit.blend"))
    for name in ("Child Skirt", "Child Top"):
        modifier = bpy.data.objects[name].modifiers["Cloth Retarget"]
        assert modifier.filepath == f"//pc2_outfit/{name}.pc2"
        samples, _, _ = read_pc2(demo_out / "pc2_outfit" / f"{name}.pc2")
        assert len(samples) == FRAMES and np.isfinite(samples).all()


def test_pictures_are_written(demo_out: Path) -> None:
    for name in ("preview.png", "per_frame.png", "preview_crowd.png", "preview_outfit.png"):
        assert (demo_out / name).stat().st_size > 10_000, name


def test_saved_blend_plays_the_pc2_through_the_mesh_cache(demo_out: Path) -> None:
    bpy.ops.wm.open_mainfile(filepath=str(demo_out / "demo.blend"))
    cloth = bpy.data.objects["Child Skirt"]
    modifier = cloth.modifiers["Cloth Retarget"]
    assert modifier.type == "MESH_CACHE" and modifier.filepath == "//pc2/Child.pc2"
    samples, start, _ = read_pc2(demo_out / "pc2" / "Child.pc2")
    assert start == 1.0 and len(samples) == FRAMES
    scene = bpy.context.scene
    for frame in (1, 5, FRAMES):
        scene.frame_set(frame)
        mesh = cloth.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
        played = np.empty(3 * len(mesh.vertices), dtype=np.float32)
        mesh.vertices.foreach_get("co", played)
        np.testing.assert_allclose(played.reshape(-1, 3), samples[frame - 1], atol=1e-6)
