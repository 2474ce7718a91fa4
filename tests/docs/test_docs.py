"""The front page and docs/ stay true: every relative link resolves (the file, and the #anchor
to a heading of it), the user's guide's option list is the one the options make, the
architecture page names every module of the add-on, and the README's make commands exist."""

import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PAGES = [REPO / "README.md", REPO / "CHANGELOG.md", *sorted((REPO / "docs").glob("*.md"))]
#: Pages colleagues keep, linked from measurements.md before they land: checked once they exist.
PENDING = {REPO / "docs" / "quality.md", REPO / "docs" / "measurements-dynamics.md"}
LINK = re.compile(r"!?\[(?:[^\]]|\n)*?\]\(([^)\s]+)\)")


def anchors(page: Path) -> set[str]:
    """GitHub's anchors of a page's headings: lower case, punctuation but '-' and '_' dropped,
    spaces made '-'."""
    text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)
    return {re.sub(r"[^\w\- ]", "", title.strip().lower()).replace(" ", "-")
            for title in re.findall(r"^#+ (.+)$", text, flags=re.M)}


def links(page: Path) -> list[str]:
    text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)  # code is not linked
    return [target for target in LINK.findall(text) if not re.match(r"[a-z]+:", target)]


@pytest.mark.parametrize("page", PAGES, ids=lambda page: str(page.relative_to(REPO)))
def test_every_relative_link_resolves(page):
    for target in links(page):
        path, _, anchor = target.partition("#")
        linked = (page.parent / path).resolve() if path else page
        if linked in PENDING and not linked.exists():
            continue
        assert linked.exists(), f"{page.name}: {target}"
        if anchor:
            assert linked.suffix == ".md" and anchor in anchors(linked), f"{page.name}: {target}"


def test_the_readme_is_the_front_page_only():
    assert len((REPO / "README.md").read_text().splitlines()) <= 150


def test_the_option_list_is_made_from_the_option_definitions():
    pytest.importorskip("bpy")
    from cloth_retarget.cli import command as cli

    guide = (REPO / "docs" / "user-guide.md").read_text()
    listed = guide.split("tests/docs/test_docs.py checks it -->\n", 1)[1]
    listed = listed.split("<!-- end of options -->", 1)[0]
    assert listed.strip() == cli.option_list_markdown()


def test_the_architecture_page_lists_every_module_and_only_those():
    """The tree of docs/architecture.md, a module a line, is the package's tree."""
    page = (REPO / "docs" / "architecture.md").read_text()
    block = page.split("<!-- modules: checked by tests/docs/test_docs.py -->\n```\n", 1)[1].split("```", 1)[0]
    listed, folders = [], []
    for line in block.splitlines():
        indent, name = (len(line) - len(line.lstrip())) // 2, line.split()[0]
        folders[indent:] = [name.rstrip("/")] if name.endswith("/") else []
        if name.endswith(".py"):
            listed.append("/".join(folders[:indent] + [name]))
    modules = sorted(str(path.relative_to(REPO)) for path in (REPO / "cloth_retarget").rglob("*.py"))
    assert sorted(listed) == modules


def test_the_readme_commands_are_make_targets():
    targets = set(re.findall(r"^([a-z0-9.-]+):", (REPO / "Makefile").read_text(), flags=re.M))
    for page in PAGES:
        for command in re.findall(r"`make ([a-z0-9-]+)", page.read_text()):
            assert command in targets, (page.name, command)
