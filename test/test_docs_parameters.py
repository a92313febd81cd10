"""docs/nodes.md's parameter tables are the nodes' declarations, and every declaration says what it means."""

import re

import pytest
from conftest import REPO_ROOT

from shimmy_ros.nodes import parameter_docs

NODES_PAGE = REPO_ROOT / "docs" / "nodes.md"
WRITE = f"{parameter_docs.COMMAND} --write docs/nodes.md"
# A unit in brackets: [s], [N m s/rad], [1] for a dimensionless number.
UNIT = re.compile(r"\[[^\[\]]+\]")


@pytest.fixture
def declared(ros_context):
    """Return executable -> its node's documented parameters, the nodes made on the test's context."""
    return parameter_docs.node_parameters(ros_context)


def test_the_pages_parameter_tables_are_the_nodes_declarations(declared):
    stale = parameter_docs.stale_blocks(NODES_PAGE.read_text(), declared)
    assert not stale, (
        f"docs/nodes.md: the parameter tables of {', '.join(stale)} differ from the nodes' declarations "
        f"(a parameter or its description changed); run `{WRITE}` and commit the page"
    )


def test_every_parameter_has_a_one_line_description_and_every_double_a_unit(declared):
    assert set(declared) == set(parameter_docs.NODES)
    problems = []
    for executable, docs in declared.items():
        names = [d.name for d in docs]
        assert "autostart" in names and not any(n.startswith(("params.", "qos_overrides.")) for n in names)
        assert "use_sim_time" not in names, "ROS's own parameters are not the package's to document"
        for doc in docs:
            where = f"{executable} {doc.name}"
            if not doc.description.strip() or "\n" in doc.description:
                problems.append(f"{where}: description must be one non-empty line: {doc.description!r}")
            elif doc.type_name == "double" and not UNIT.search(doc.description):
                problems.append(f"{where}: a double's description needs its unit in brackets ([1]: none)")
    assert not problems, "\n".join(problems)
    monitor = {d.name: d for d in declared["monitor_node"]}
    assert monitor["rules.hold_s"].description.endswith("[s]")  # the dataclass fields' own texts
    assert monitor["estimator.band_low_hz"].description.endswith("[Hz]")


def test_check_names_a_stale_table_and_write_restores_it(tmp_path, capsys):
    current = NODES_PAGE.read_text()
    row = "| `publish_rate` | double | `500.0` | state publication rate [Hz] |"
    assert row in current
    page = tmp_path / "nodes.md"
    page.write_text(current.replace(row, "| `publish_rate` | double | `500.0` | how fast |"))
    assert parameter_docs.main(["--check", str(page)]) == 1
    err = capsys.readouterr().err
    assert "sim_node" in err and "damper_node" not in err and f"{parameter_docs.COMMAND} --write" in err
    assert parameter_docs.main(["--write", str(page)]) == 0
    assert page.read_text() == current
    assert parameter_docs.main(["--check", str(page)]) == 0
