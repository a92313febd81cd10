"""The README's Python API example runs as printed and says what it computes."""

import re

import numpy as np
from conftest import REPO_ROOT


def test_python_api_example_runs_and_gives_the_stated_roots():
    text = (REPO_ROOT / "README.md").read_text()
    section = text[text.index("## Python API") :]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)  # noqa: S102 - the project's own documentation
    assert np.isclose(scope["roots"][0].real, 2.57, atol=0.01)  # the README says 2.57 +- 48.6j
    assert np.isclose(abs(scope["roots"][0].imag), 48.6, atol=0.05)
    assert scope["xs"].shape == (1000, 3)
    assert np.all(np.isfinite(scope["x"]))


def test_readme_rules_table_is_the_rules_in_the_code():
    from shimmy_ros.estimation.rules import rules_table

    readme = (REPO_ROOT / "README.md").read_text()
    assert rules_table().strip() in readme
