"""Renamed options: an option's old name (``OptionSpec.old_names``) is still read as the option,
and the same option under its new and old name at once is refused in one line naming both."""

import pytest

from cloth_retarget.core.options import (
    OptionError,
    RunOptions,
    option_specs,
    options_from,
    under_current_names,
)


def test_processes_was_called_jobs():
    (spec,) = [spec for spec in option_specs() if spec.name == "processes"]
    assert (spec.label, spec.flag, spec.old_names, spec.old_flags) == ("Processes", "--processes", ("jobs",),
                                                                      ("--jobs",))


def test_an_old_name_gives_the_same_options_as_the_new_one():
    assert options_from({"jobs": 3}) == options_from({"processes": 3})
    assert options_from({"jobs": 3})[2] == RunOptions(processes=3)


def test_an_old_name_is_checked_as_the_new_one():
    with pytest.raises(OptionError, match="--processes: 300 is outside 0..256"):
        options_from({"jobs": 300}, who={"processes": "--processes"})


def test_renaming_keeps_every_other_key():
    assert under_current_names({"jobs": 2, "strain_passes": 5, "colour": "red"}) == {
        "processes": 2, "strain_passes": 5, "colour": "red"}


def test_one_option_under_both_names_is_refused_naming_both():
    with pytest.raises(OptionError) as refused:
        options_from({"processes": 2, "jobs": 3}, who={"processes": "--processes", "jobs": "--jobs"})
    message = str(refused.value)
    assert "\n" not in message and message.startswith("--processes and --jobs: ")
    assert "give only --processes" in message
