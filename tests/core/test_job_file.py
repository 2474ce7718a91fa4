"""A job file: what the command, Retarget in Background and a shared run's processes read and
write. What is written is read back as it was, TOML for every value (also NaN and names with
quotes, backslashes or non-ASCII letters); paths in a file are relative to it."""

import math

import pytest

from cloth_retarget.core.job_file import JobFileError, JobSpec, TargetSpec, job_file_text, read_job_file


def every_field(tmp_path) -> JobSpec:
    return JobSpec(
        source_body='Ada "the source"',
        garments=(("Ada Skirt", "pin"), ("Ada\\Top ü", "")),
        targets=(
            TargetSpec(
                "Bo",
                ("Bo Skirt", "Bo Top"),
                (str(tmp_path / "a.pc2"), str(tmp_path / "b.pc2")),
                {"collision_offset": 0.005},
            ),
            TargetSpec("Cy", ("Cy Skirt", "Cy Top")),
        ),
        frames=(3, 40),
        rest_frame=3,
        output=str(tmp_path / "out"),
        report=str(tmp_path / "r.json"),
        options={"strain_passes": 7, "self_collision": True, "detail_mode": "LOCAL"},
        save=str(tmp_path / "s.blend"),
        fit=True,
        target_collection="Crowd",
        alembic=str(tmp_path / "x.abc"),
        usd=str(tmp_path / "x.usda"),
    )


def test_a_written_job_file_is_read_back_as_it_was(tmp_path):
    spec = every_field(tmp_path)
    (tmp_path / "job.toml").write_text(job_file_text(spec), encoding="utf-8")
    assert JobSpec(**read_job_file(str(tmp_path / "job.toml"))) == spec


def test_a_value_that_is_not_a_number_survives_the_file(tmp_path):
    spec = JobSpec(
        "Ada",
        (("Ada Skirt", ""),),
        (TargetSpec("Bo", ("Bo Skirt",), (), {"offset": math.nan}),),
        (1, 2),
        1,
        str(tmp_path / "o.pc2"),
    )
    (tmp_path / "job.toml").write_text(job_file_text(spec), encoding="utf-8")
    assert math.isnan(read_job_file(str(tmp_path / "job.toml"))["targets"][0].options["offset"])


def test_paths_in_a_job_file_are_relative_to_it(tmp_path):
    (tmp_path / "relative.toml").write_text(
        'alembic = "out/x.abc"\nusd = "x.usda"\n[[target]]\nbody = "Bo"\n'
    )
    read = read_job_file(str(tmp_path / "relative.toml"))
    assert (read["alembic"], read["usd"]) == (str(tmp_path / "out" / "x.abc"), str(tmp_path / "x.usda"))


@pytest.mark.parametrize(
    "text, says",
    [
        ("frames = [1, 2", "cannot read"),
        ('source_body = "Ada"\n', "has no [[target]] tables"),
        ('colour = "red"\n[[target]]\nbody = "Bo"\n', "unknown keys: colour"),
        ('[[target]]\nbody = "Bo"\nsize = 2\n', "unknown [[target]] keys: size"),
    ],
)
def test_a_bad_job_file_is_refused_naming_it(tmp_path, text, says):
    (tmp_path / "bad.toml").write_text(text)
    with pytest.raises(JobFileError) as refused:
        read_job_file(str(tmp_path / "bad.toml"))
    assert (
        str(refused.value).startswith("--job: ")
        and "bad.toml" in str(refused.value)
        and says in str(refused.value)
    )


def test_a_job_file_written_before_processes_was_renamed_reads_jobs_as_processes(tmp_path):
    (tmp_path / "old.toml").write_text(
        '[options]\njobs = 2\n[[target]]\nbody = "Bo"\n[target.options]\njobs = 3\n'
    )
    read = read_job_file(str(tmp_path / "old.toml"))
    assert read["options"] == {"processes": 2} and read["targets"][0].options == {"processes": 3}


@pytest.mark.parametrize(
    "table, where", [("options", "[options]"), ("target.options", "[[target]] 1's options")]
)
def test_processes_and_jobs_in_one_job_file_table_are_refused_naming_both(tmp_path, table, where):
    (tmp_path / "both.toml").write_text(f'[[target]]\nbody = "Bo"\n[{table}]\nprocesses = 2\njobs = 3\n')
    with pytest.raises(JobFileError) as refused:
        read_job_file(str(tmp_path / "both.toml"))
    message = str(refused.value)
    assert "\n" not in message and message.startswith("--job: ") and "both.toml" in message
    assert f"{where}: processes and jobs: " in message
