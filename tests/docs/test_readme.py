"""The README stays true: its option list is the one the options make, its architecture section
names every module of the add-on, and its two commands exist in the Makefile."""

import re
from pathlib import Path

from cloth_retarget.cli import command as cli

REPO = Path(__file__).resolve().parents[2]
README = (REPO / "README.md").read_text()


def section(title: str) -> str:
    return README.split(f"## {title}\n", 1)[1].split("\n## ", 1)[0]


def test_the_option_list_is_made_from_the_option_definitions():
    listed = README.split("tests/docs/test_readme.py checks it -->\n",
                          1)[1].split("<!-- end of options -->", 1)[0]
    assert listed.strip() == cli.option_list_markdown()


def test_the_architecture_section_names_every_module():
    architecture = section("Architecture")
    for path in sorted((REPO / "cloth_retarget").rglob("*.py")):
        if path.name == "__init__.py":
            continue
        assert f"`{path.name}`" in architecture or f"/{path.name}`" in architecture, path.relative_to(REPO)


def test_the_readme_commands_are_make_targets():
    targets = set(re.findall(r"^([a-z0-9.-]+):", (REPO / "Makefile").read_text(), flags=re.M))
    for command in re.findall(r"`?make ([a-z0-9-]+)", README):
        assert command in targets, command
