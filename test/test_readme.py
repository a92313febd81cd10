"""README.md is a front door, and the reference pages say what the code does."""

import re

import numpy as np
from conftest import REPO_ROOT

DOCS = REPO_ROOT / "docs"


def test_python_api_example_runs_and_gives_the_stated_roots():
    text = (DOCS / "analysis.md").read_text()
    section = text[text.index("## The Python API") :]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    scope: dict = {}
    exec(compile(code, "docs/analysis.md", "exec"), scope)  # noqa: S102 - the project's own documentation
    assert np.isclose(scope["roots"][0].real, 2.57, atol=0.01)  # the page says 2.57 +- 48.6j
    assert np.isclose(abs(scope["roots"][0].imag), 48.6, atol=0.05)
    assert scope["xs"].shape == (1000, 3)
    assert np.all(np.isfinite(scope["x"]))


def test_monitor_page_rules_table_is_the_rules_in_the_code():
    from shimmy_ros.estimation.rules import rules_table

    assert rules_table().strip() in (DOCS / "monitor.md").read_text()


def test_readme_is_a_front_door_of_at_most_250_lines_linking_every_reference_page():
    readme = (REPO_ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= 250
    for heading in (
        "## Two commands",
        "## A five-minute tour",
        "## On a ROS 2 system",
        "## In a vehicle stack",
    ):
        assert heading in readme
    pages = sorted(p.name for p in DOCS.glob("*.md"))
    assert pages, "no reference pages in docs/"
    for name in pages:
        assert f"](docs/{name})" in readme, f"README.md does not link docs/{name}"


def test_every_reference_page_starts_by_saying_what_it_is_for():
    for page in DOCS.glob("*.md"):
        lines = page.read_text().splitlines()
        assert lines[0].startswith("# "), f"{page.name}: no title"
        first_paragraph = next(line for line in lines[1:] if line.strip())
        assert first_paragraph.startswith("This page is for"), f"{page.name}: {first_paragraph!r}"


def test_relative_links_of_readme_and_docs_point_at_files_that_exist():
    for page in [REPO_ROOT / "README.md", *DOCS.glob("*.md")]:
        for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", page.read_text()):
            if "://" in target:
                continue
            assert (page.parent / target).exists(), f"{page.name} links {target}, which does not exist"
