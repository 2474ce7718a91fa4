"""The command's arguments before any run: --help, -h and --version without a scene, every other
argument error in one line with exit 2, and --report written only where it is asked for."""

import json
import subprocess
import sys
import tomllib

import bpy
import pytest

import cloth_retarget
from cloth_retarget.cli import command as cli
from cloth_retarget.core.options import options_from

import blender_scene
from commands import REPO, skirt_command


def module(*flags):
    """``python -m cloth_retarget FLAGS``, as a user types it."""
    return subprocess.run([sys.executable, "-m", "cloth_retarget", *map(str, flags)], cwd=REPO,
                          capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def scene_file(addon, tmp_path_factory):
    path = tmp_path_factory.mktemp("arguments") / "scene.blend"
    blender_scene.build(simulated=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


@pytest.mark.parametrize("flag", ["--help", "-h"])
def test_help_needs_no_scene_and_goes_to_stdout(flag):
    done = module(flag)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("usage: python -m cloth_retarget SCENE.blend --source-body OBJECT")
    assert "--report OUT.json" in done.stdout and "--target-collection" in done.stdout
    assert "error" not in done.stderr


def test_version_needs_no_scene_and_is_the_manifests():
    manifest = tomllib.loads((REPO / "blender_manifest.toml").read_text())
    assert cloth_retarget.__version__ == manifest["version"]
    done = module("--version")
    assert done.returncode == 0 and done.stdout == f"cloth_retarget {manifest['version']}\n", done.stderr


@pytest.mark.parametrize("flag", ["--help", "-h", "--version"])
def test_the_registered_command_prints_help_and_version_without_a_scene(addon, capsys, flag):
    bpy.ops.wm.read_homefile(use_empty=True)  # no .blend open, as in 'blender -b -c cloth_retarget --help'
    assert cli.main([flag]) == 0
    out, err = capsys.readouterr()
    version = f"cloth_retarget {cloth_retarget.__version__}\n"
    assert out.startswith(version if flag == "--version" else "usage: cloth_retarget ") and err == ""


@pytest.mark.parametrize("flags", [[], ["--bogus"], ["--source-body"]],
                         ids=["nothing", "a flag", "a flag for a run"])
def test_no_scene_is_one_line_and_exit_2(flags):
    done = module(*flags)
    assert done.returncode == 2 and done.stdout == ""
    assert len(done.stderr.splitlines()) == 1 and "usage: python -m cloth_retarget SCENE.blend" in done.stderr


@pytest.mark.parametrize("flags, message", [
    (["--bogus"], "unrecognized arguments: --bogus"),
    (["--frames", "1"], "--frames: expected 2 arguments"),
    (["--detail-mode", "sideways"], "invalid choice: 'sideways'"),
    (["--source-body", "Woman"], "--frames is required"),
])
def test_an_argument_error_with_a_scene_is_one_line_and_exit_2(scene_file, flags, message):
    done = module(scene_file, *flags)
    errors = [line for line in done.stderr.splitlines() if "cloth_retarget" in line]
    assert done.returncode == 2 and len(errors) == 1 and message in errors[0], done.stderr
    assert "usage" not in done.stdout


def without_report(args: list[str]) -> list[str]:
    at = args.index("--report")
    return args[:at] + args[at + 2:]


def test_a_run_without_report_writes_its_pc2_and_no_report(scene_file, tmp_path):
    args = without_report(skirt_command(scene_file, tmp_path, dry=True))
    done = subprocess.run(args, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert sorted(path.name for path in tmp_path.iterdir()) == ["skirt.pc2"]
    assert [line for line in done.stdout.splitlines() if line.startswith("cloth_retarget: wrote ")] == [
        f"cloth_retarget: wrote {tmp_path / 'skirt.pc2'} (12 frames), penetration 0.0000 %"]


def test_a_farms_plan_without_report_joins_without_one(scene_file, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    args = without_report(skirt_command(scene_file, out, dry=True)) + ["--plan", str(tmp_path / "tasks.json")]
    assert subprocess.run(args, cwd=REPO, capture_output=True, timeout=300).returncode == 0
    plan = json.loads((tmp_path / "tasks.json").read_text())
    for task in [*plan["tasks"], plan["join"]]:
        ran = subprocess.run(task["command"], cwd=plan["cwd"], capture_output=True, text=True, timeout=300)
        assert ran.returncode == 0, ran.stderr
    assert sorted(path.name for path in out.iterdir()) == ["skirt.pc2"]


RUN = ["--source-body", "Woman", "--source-cloth", "Skirt", "--target-body", "Child", "--target-cloth",
       "Skirt.child", "--frames", "1", "12", "--rest-frame", "1"]


def processes_given(flags: list[str]) -> int:
    """The processes option the flags (and the job file they name) give the run."""
    spec = cli.spec_from(cli.build_parser().parse_args(flags))
    return options_from(spec.options)[2].processes


def test_the_old_jobs_flag_and_job_file_key_give_the_same_processes(tmp_path):
    run = [*RUN, "--output", str(tmp_path / "out.pc2")]
    assert processes_given([*run, "--jobs", "3"]) == processes_given([*run, "--processes", "3"]) == 3
    (tmp_path / "job.toml").write_text('[options]\njobs = 2\n[[target]]\nbody = "Child"\n'
                                       'cloth = "Skirt.child"\n')
    job = [*run[:4], *run[8:], "--job", str(tmp_path / "job.toml")]  # the target from the file
    assert processes_given(job) == 2
    assert processes_given([*job, "--processes", "4"]) == processes_given([*job, "--jobs", "4"]) == 4, \
        "a flag, old or new, wins over the file"


def test_processes_and_jobs_both_given_are_refused_in_one_line(scene_file, tmp_path):
    done = module(scene_file, *RUN, "--output", tmp_path / "out.pc2", "--processes", "2", "--jobs", "3")
    errors = [line for line in done.stderr.splitlines() if "cloth_retarget" in line]
    assert done.returncode == 2 and len(errors) == 1, done.stderr
    assert "--processes and --jobs: " in errors[0] and "give only --processes" in errors[0]
    assert list(tmp_path.iterdir()) == [], "nothing written"
