"""The headless command, run as a new process: ``python -m cloth_retarget SCENE.blend ...``."""

import contextlib
import io
import json
import os
import re
import signal
import subprocess
from pathlib import Path

import bpy
import numpy as np
import pytest

from cloth_retarget.cli import command as cli
from cloth_retarget.core.pc2 import read_pc2
from cloth_retarget.core.retarget import Retargeter

import blender_scene
from blender_scene import FRAMES
from commands import REPO, skirt_command
from processes import arguments, children


@pytest.fixture(scope="module")
def scene_file(addon, tmp_path_factory):
    folder = tmp_path_factory.mktemp("cli")
    blender_scene.build(simulated=True)
    blender_scene.tube("Scarf", 0.1, 1.2, 1.4, segments=16, rings=4)  # another garment
    path = folder / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def test_a_retarget_writes_pc2_report_and_blend(scene_file, tmp_path):
    done = skirt_command(scene_file, tmp_path, "--save", str(tmp_path / "result.blend"),
                   "--bake-body-oriented", frames=(2, 11), rest=2)
    assert done.returncode == 0, done.stderr
    samples, start, _ = read_pc2(tmp_path / "skirt.pc2")
    assert samples.shape[0] == 10 and start == 2.0, "--frames is inclusive, first sample is START"
    report = json.loads((tmp_path / "report.json").read_text())
    for measure in ("penetration_rate", "worst_depth", "detail_ratio", "stretch", "source_stretch",
                    "jitter", "source_jitter"):
        assert isinstance(report["rows"][0]["quality"][measure], float), measure
    assert report["rows"][0]["quality"]["penetration_rate"] == 0.0
    assert {"evaluate", "body_oriented", "body_collision", "total"} <= set(report["seconds"])
    # the saved scene plays the PC2 on the target cloth through its Mesh Cache modifier
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "result.blend"))
    target = bpy.data.objects["Skirt.child"]
    modifier = target.modifiers["Cloth Retarget"]
    assert modifier.filepath == "//skirt.pc2"
    scene = bpy.context.scene
    for index, frame in enumerate(range(2, 12)):
        scene.frame_set(frame)
        mesh = target.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
        played = np.array([v.co for v in mesh.vertices])
        assert np.abs(played - samples[index]).max() < 1e-6
    assert scene.cloth_retarget.target_body.name == "Child"
    assert len([o for o in bpy.data.objects if o.get("cloth_retarget_role")]) == 2


BAD = {
    "missing object": ({"target-body": "Nobody"}, "no object named 'Nobody'"),
    "not a mesh": ({"target-body": "Child rig"}, "'Child rig' is not a mesh (it is a armature)"),
    "other cloth mesh": ({"target-cloth": "Scarf"}, "must be the same mesh"),
    "same object twice": ({"target-cloth": "Child"}, "'Child' is both the target body and the target cloth"),
    "empty range": ({"frames": (8, 4)}, "frame range 8..4 is empty"),
    "outside the scene": ({"frames": (1, 99)}, "outside the scene's 1..12"),
    "rest outside range": ({"rest": 20}, "rest frame 20 is outside the frame range"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_exits_non_zero_with_one_line_and_writes_nothing(scene_file, tmp_path, case):
    overrides, message = BAD[case]
    overrides = dict(overrides)
    frames = overrides.pop("frames", FRAMES)
    rest = overrides.pop("rest", FRAMES[0])
    done = skirt_command(scene_file, tmp_path, frames=frames, rest=rest, **overrides)
    errors = [line for line in done.stderr.splitlines() if "cloth_retarget" in line]
    assert done.returncode == 2
    assert len(errors) == 1 and message in errors[0], done.stderr
    assert list(tmp_path.iterdir()) == []


def test_an_unwritable_output_is_refused(scene_file, tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    done = skirt_command(scene_file, locked / "missing")
    assert done.returncode == 2 and "does not exist" in done.stderr
    assert list(locked.iterdir()) == []


def test_a_missing_scene_file_is_refused(tmp_path):
    done = skirt_command(tmp_path / "nothing.blend", tmp_path)
    assert done.returncode == 2 and "no .blend file at" in done.stderr


def test_every_option_flag_reaches_the_retarget(scene_file, tmp_path):
    done = skirt_command(scene_file, tmp_path, "--body-oriented-smoothing", "7", "--smoothing-passes", "2",
                   "--strain-passes", "3", "--no-scale-details", "--self-collision", "--offset", "0.006",
                   "--detail-mode", "local")
    assert done.returncode == 0, done.stderr
    options = json.loads((tmp_path / "report.json").read_text())["rows"][0]["options"]
    assert options["collision_offset"] == pytest.approx(0.006)  # a float property: single precision
    assert options == {**options, "body_oriented_smoothing": 7, "smoothing_passes": 2, "strain_passes": 3,
                       "scale_details": False, "self_collision": True, "detail_mode": "LOCAL"}


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_stopped_run_leaves_the_earlier_results_as_they_were(long_scene_file, tmp_path, signum):
    out = tmp_path / "out"
    out.mkdir()
    earlier = skirt_command(long_scene_file, out, "--save", str(out / "result.blend"), frames=(1, 12))
    assert earlier.returncode == 0, earlier.stderr
    before = {path.name: path.read_bytes() for path in out.iterdir()}
    assert set(before) == {"skirt.pc2", "report.json", "result.blend"}
    args = skirt_command(long_scene_file, out, "--save", str(out / "result.blend"), frames=(1, 400), dry=True)
    process = subprocess.Popen(args, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for line in process.stdout:  # stop it in the middle of the frames
        done = re.search(r"retarget (\d+)/400", line)
        if done and 80 <= int(done.group(1)) < 300:
            process.send_signal(signum)
            break
    else:
        pytest.fail("the run ended before it could be stopped in the middle")
    _, stderr = process.communicate(timeout=120)
    errors = [line for line in stderr.splitlines() if "cloth_retarget" in line]
    assert process.returncode == 128 + signum
    assert len(errors) == 1 and f"stopped by {signal.Signals(signum).name}" in errors[0], stderr
    assert {path.name: path.read_bytes()
            for path in out.iterdir()} == before, "as they were, no temporary file"


def test_a_stop_wrapped_by_compiled_code_still_stops_the_run(scene_file, tmp_path, monkeypatch):
    """A signal handled while numba's dispatcher calls back into Python reaches the command as the
    SystemError the dispatcher raises from it (seen in make e2e): it is still a stop."""
    out = tmp_path / "out"
    out.mkdir()
    assert skirt_command(scene_file, out, frames=(1, 12)).returncode == 0
    before = {path.name: path.read_bytes() for path in out.iterdir()}
    frames_done = []

    def frame_then_stopped(self, *args, **kwargs):
        if len(frames_done) == 3:
            try:
                raise cli.Stopped(signal.SIGTERM)
            except cli.Stopped as stopped:
                raise SystemError("CPUDispatcher(<function sample>) returned a result with an exception "
                                  "set") from stopped
        frames_done.append(True)
        return real_frame_from(self, *args, **kwargs)

    real_frame_from = Retargeter.frame_from
    monkeypatch.setattr(Retargeter, "frame_from", frame_then_stopped)
    bpy.ops.wm.open_mainfile(filepath=str(scene_file))
    errors = io.StringIO()
    with contextlib.redirect_stderr(errors):
        code = cli.main(skirt_command(scene_file, out, "--processes", "1", frames=(1, 12), dry=True)[4:])
    lines = [line for line in errors.getvalue().splitlines() if "cloth_retarget" in line]
    assert code == 128 + signal.SIGTERM and len(frames_done) == 3
    assert lines == ["cloth_retarget: stopped by SIGTERM: nothing was written"], errors.getvalue()
    assert {path.name: path.read_bytes()
            for path in out.iterdir()} == before, "as they were, no temporary file"


def test_frames_shared_among_processes_give_the_same_result_bit_for_bit(long_scene_file, tmp_path):
    results = {}
    for count in (1, 2):
        out = tmp_path / f"processes{count}"
        out.mkdir()
        done = skirt_command(long_scene_file, out, "--processes", str(count), "--bake-body-oriented",
                             "--save", str(out / "result.blend"), frames=(1, 120))
        assert done.returncode == 0, done.stderr
        assert sorted(p.name for p in out.iterdir()) == ["report.json", "result.blend", "skirt.pc2"], \
            "the chunks are gone"
        results[count] = ((out / "skirt.pc2").read_bytes(), json.loads((out / "report.json").read_text()))
    (serial, serial_report), (shared, shared_report) = results[1], results[2]
    assert shared_report["processes"] == 2 and serial_report["processes"] == 1
    assert shared == serial
    assert (shared_report["rows"][0]["quality"]
            == serial_report["rows"][0]["quality"]), "the very same measures"
    assert shared_report["rows"][0]["per_frame"] == serial_report["rows"][0]["per_frame"]
    caches = {}
    for count in (1, 2):  # and the same body-oriented shape-key caches
        bpy.ops.wm.open_mainfile(filepath=str(tmp_path / f"processes{count}" / "result.blend"))
        cache = next(o for o in bpy.data.objects if o.get("cloth_retarget_role") == "body_oriented_target")
        blocks = cache.data.shape_keys.key_blocks
        caches[count] = np.array([[v.co[:] for v in block.data] for block in blocks])
    assert np.array_equal(caches[1], caches[2]) and len(caches[1]) == 121


def test_a_worker_killed_in_the_middle_leaves_its_chunks_to_the_others(long_scene_file, tmp_path):
    serial = tmp_path / "serial"
    serial.mkdir()
    assert skirt_command(long_scene_file, serial, "--processes", "1", frames=(1, 200)).returncode == 0
    out = tmp_path / "shared"
    out.mkdir()
    args = skirt_command(long_scene_file, out, "--processes", "2", frames=(1, 200), dry=True)
    process = subprocess.Popen(args, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    killed = None
    for line in process.stdout:
        workers = [pid for pid in children(process.pid) if worker_frames(pid)]
        if workers and killed is None:
            killed = workers[0]
            os.kill(killed, signal.SIGKILL)
    _, stderr = process.communicate(timeout=120)
    assert killed is not None, "a worker was running"
    assert process.returncode == 0, stderr
    assert (out / "skirt.pc2").read_bytes() == (serial / "skirt.pc2").read_bytes()


def worker_frames(pid: int) -> bool:
    """True once the worker process ``pid`` has claimed a chunk (it is computing frames)."""
    command_line = arguments(pid)
    if "--worker" not in command_line:
        return False
    folder = Path(command_line[command_line.index("--worker") + 1])
    return len(list(folder.glob("*.claim"))) >= 2


def test_a_bad_frame_in_a_workers_chunk_fails_the_run_with_its_line(addon, tmp_path):
    blender_scene.build(simulated=False, cache_dir=str(tmp_path), frames=(1, 160))
    cloth = bpy.data.objects["Skirt"]
    path = bpy.path.abspath(cloth.modifiers["Captured"].filepath)
    samples, start, _ = read_pc2(path)
    broken = samples.copy()
    broken[150 - int(start), 7, 0] = np.nan  # in the last chunk: the worker's, or this process's
    blender_scene.write_foreign_pc2(path, broken, start)
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "broken.blend"))
    out = tmp_path / "out"
    out.mkdir()
    done = skirt_command(tmp_path / "broken.blend", out, "--processes", "2", frames=(1, 160))
    errors = [line for line in done.stderr.splitlines() if "cloth_retarget" in line]
    assert done.returncode == 2 and len(errors) == 1, done.stderr
    assert ("source cloth 'Skirt' has a coordinate that is not a finite number at frame 150 (vertex 7)"
            in errors[0])
    assert list(out.iterdir()) == []
