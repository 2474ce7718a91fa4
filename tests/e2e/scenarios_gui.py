"""The e2e's GUI scenarios: each a Blender of its own under Xvfb in the chroot, driven by real clicks
and keys (gui_*.py), then what it left checked here: its screenshots, PC2 files and saved .blend
files, and the machine's processes."""

from __future__ import annotations

import json
import sys

import host_checks
from context import E2E, REPO
from harness import Failure

sys.path.insert(0, str(REPO / "tests"))
import processes  # noqa: E402  (tests/processes.py)

PNG = b"\x89PNG\r\n\x1a\n"


def pngs(e2e: E2E, *names: str) -> str:
    """The screenshots ``names`` in out/e2e/ are PNG files; their paths, for the line that says so."""
    for name in names:
        path = e2e.out / name
        if not path.is_file() or path.read_bytes()[:8] != PNG:
            raise Failure(f"{path} is not a PNG")
    return ", ".join(str(e2e.out / name) for name in names)


def result(e2e: E2E, name: str) -> dict:
    return json.loads((e2e.out / f"{name}_result.json").read_text())


def best_effort(e2e: E2E, name: str, what: str) -> str:
    return f", {e2e.out / name} ({what})" if (e2e.out / name).is_file() else ""


def panel_and_click(e2e: E2E) -> None:
    """The sidebar tab, a real click on Retarget, the result; the Outfit scene's Retarget clicked."""
    e2e.gui("gui_click.py", "gui", "gui.blend")
    e2e.ok(host_checks.check_pc2(str(e2e.out / "gui.pc2"), 192, 12, 1))
    e2e.check_mode(e2e.out / "gui.pc2")
    shots = pngs(e2e, "panel.png", "panel_click.png", "after.png", "outfit.png")
    r = result(e2e, "gui")
    v = r["verify"]
    tabs = " > ".join(map(str, r["tabs_seen"]))
    timings = ", ".join(f"{name} {seconds:.1f} s" for name, seconds in r["timings"].items())
    e2e.ok(f"clicked Retarget at {r['click']} (tabs via ctrl+Tab: {tabs}); modal seen running: "
           f"{r['seen_running']}, progress.png: {r['progress_shot']}; '{v['target']}' plays "
           f"{v['modifier_filepath']} (matches within {max(v['playback_error'].values()):.1e}); GUI timings "
           f"{timings}; {v['kernels']}")
    e2e.ok(f"the Outfit scene's Retarget clicked: {', '.join(r['outfit']['cloths'])} each play their PC2")
    progress = best_effort(e2e, "progress.png", "status bar while running")
    e2e.ok(f"screenshots: {shots} (the button found){progress}")


def preview(e2e: E2E) -> None:
    """Live Preview clicked on, three frames clicked in the timeline, Stretch and Push, a worst frame,
    off by a click and by ctrl+z."""
    e2e.gui("gui_preview.py", "gui_preview", "gui.blend")
    shots = pngs(e2e, *(f"preview_frame{frame}.png" for frame in (3, 7, 11)), "preview_scale.png",
                 "preview_stretch.png", "preview_push.png", "preview_worst_frame.png", "preview_readme.png")
    p = result(e2e, "gui_preview")["preview"]
    frames = p["frames"].values()
    pixels = ", ".join(str(frame["counts"]["distance"]) for frame in frames)
    times = ", ".join(str(round(frame["ms"])) for frame in frames)
    e2e.ok(f"Live Preview clicked on; timeline clicks to frames {', '.join(p['frames'])}: the cloth moved "
           f"{100 * p['moved_m']:.1f} cm ({p['pixels_changed']} pixels), the distance colours on it "
           f"({pixels} pixels), the preview in {times} ms; the scale typed from 3 to 6 cm moved their "
           f"median hue from {p['scale_hue'][0]:.0f} to {p['scale_hue'][1]:.0f} degrees; Stretch and Push "
           f"clicked: {p['stretch']['stretch']} and {p['push']['push']} pixels of their colours, "
           f"{p['stretch']['distance']} and {p['push']['distance']} of the distance's left; the worst "
           f"frame's button went to frame {p['worst_frame_clicked']}; off by a click and by ctrl+z: "
           f"{p['off']}")
    e2e.ok(f"screenshots: {shots}")


def save_during_run(e2e: E2E) -> None:
    """ctrl+s during a long run saves the user's scene (checked headless) and the run goes on."""
    e2e.gui("gui_long_runs.py", "gui_save", "gui.blend")
    ran = e2e.must(e2e.script("saved-mid-run", "check_saved.py", blend=e2e.out / "mid_run.blend"),
                   "the .blend saved with ctrl+s during a run is not the user's scene (see above)")
    e2e.assert_clean("saved-mid-run")
    e2e.say(" ".join(ran.lines("E2E-SAVED")))
    samples = result(e2e, "gui_save")["save_during_run"]["samples"]
    e2e.ok(f"ctrl+s during a run: it went on to {samples} frames")


def undo_during_run(e2e: E2E) -> None:
    """ctrl+z during a long run cancels it, leaving nothing."""
    e2e.gui("gui_long_runs.py", "gui_undo", "gui.blend")
    scenes = result(e2e, "gui_undo")["undo_during_run"]["scenes"]
    e2e.ok(f"ctrl+z during a run cancelled it, scenes left {scenes}, nothing written")


def retarget_to_selected(e2e: E2E) -> None:
    """Three characters selected by clicks, Retarget to Selected clicked, each cloth plays its PC2
    (in the GUI and headless from the saved copy); ctrl+z takes the run away."""
    e2e.gui("gui_selected.py", "gui_selected", "selected.blend")
    for cloth in ("Ada Skirt on Bo", "Ada Skirt on Cy", "Di Skirt"):
        name = "selected-playback-" + cloth.replace(" ", "-")
        ran = e2e.must(e2e.script(name, "check_playback.py", cloth, e2e.out / "selected" / f"{cloth}.pc2",
                                  1, 2, 8, 16, blend=e2e.out / "selected_result.blend"),
                       f"selected_result.blend: '{cloth}' does not play its PC2 (see above)")
        e2e.assert_clean(name)
        e2e.say(" ".join(ran.lines("E2E-PLAYBACK")))
    shots = pngs(e2e, "selected_panel.png", "selected_after.png")
    r = result(e2e, "gui_selected")
    run, cloths = r["run"], r["verify"]["cloths"]
    playing = "; ".join(f"'{name}' ({'fitted' if c['fitted'] else 'its own'}) plays its PC2 within "
                        f"{max(c['playback_error'].values()):.1e}, moving {100 * c['moved']:.1f} cm"
                        for name, c in cloths.items())
    e2e.ok(f"Bo's body, Cy's armature and Di's body selected by clicks at {r['points']}; Retarget to "
           f"Selected clicked at {r['click']}, done in {run['seconds']} s (seen running: "
           f"{run['seen_running']}); {playing}; ctrl+z left {r['undone']}")
    e2e.ok(f"screenshots: {shots}{best_effort(e2e, 'selected_progress.png', 'status bar while running')}")


def background_lifecycle(e2e: E2E) -> None:
    """Retarget in Background clicked, then File > Open (Load UI off, then on) and File > Quit while
    it runs: nothing of the run left (gui_background.py), here too once that Blender is gone."""
    blend = str(e2e.out / "background.blend")
    e2e.gui("gui_background.py", "gui_background", "background.blend")
    left = [pid for pid in processes.running() if blend in processes.arguments(pid)]
    written = sorted(path.name for path in (e2e.out / "background" / "out").iterdir())
    if left or written:
        raise Failure(f"after the background runs: processes on {blend} {left}, written {written}")
    r = result(e2e, "gui_background")
    for key, how in (("load_ui_off", "File > Open with Load UI off"), ("load_ui_on", "File > Open")):
        run, after = r[key]["run"], r[key]["after"]
        progress = run["progress"]
        e2e.ok(f"Retarget in Background clicked at {run['click']}, {progress['done']}/{progress['total']} "
               f"frames in {run['seconds_to_frames']} s ({len(run['processes'])} processes); {how} in "
               f"{r[key]['opened']['seconds']} s: no process of it left, its job folder gone, nothing "
               f"written, nothing tracked, status text cleared, {after['timer_events']} TIMER events of a "
               f"timer left (the probe saw {r['control_timer_events']} of one in 1.5 s), {after['file']} "
               "clean with no Mesh Cache, Retarget and Retarget in Background usable")
    quit_run = r["quit"]["run"]
    e2e.ok(f"File > Quit during a background run ({len(quit_run['processes'])} processes): Blender quit "
           f"(exit {r['quit']['exit']}), no process of it left, nothing written")
    e2e.ok(f"screenshots: {pngs(e2e, 'background_running.png', 'background_opened.png')}")
