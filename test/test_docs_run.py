"""The documentation runs: every ``shimmy`` command and Python block of README.md and docs/*.md.

Each document runs in its own working directory, in order (a later command reads what an earlier one
wrote), with ``config/`` of this checkout linked in and this test run's ROS isolation. A command must
exit 0 (or fail where the text says it does) and print every output line the text quotes.
"""

import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO_ROOT, node_subprocess_env
from doc_blocks import DocBlock, document_blocks, output_matches

DOCUMENTS = [REPO_ROOT / "README.md", *sorted((REPO_ROOT / "docs").glob("*.md"))]
# Documents whose commands start ROS nodes (shimmy run, replay, a harness test) run with the node tests:
# every worker of a run inherits the one ROS domain the controller claimed, so two graphs in two workers
# would hear each other (a main-job bag recorded another run's kicks and clocks).
ROS_DOCUMENTS = {"README.md", "bags.md", "identify.md", "nodes.md", "scenarios.md", "testing.md"}
COMMAND_TIMEOUT_S = 300


def _environment() -> dict[str, str]:
    env = node_subprocess_env()
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    env["MPLBACKEND"] = "Agg"
    return env


def _shared_run(block: DocBlock, workdir: Path, shared_runs) -> subprocess.CompletedProcess:
    """Copy the suite's one run of ``shimmy run ARGS --output NAME`` into ``workdir``; return its process."""
    words = shlex.split(block.runnable_text())
    assert words[:2] == ["shimmy", "run"] and "--output" in words, (
        f"line {block.line}: not a shimmy run --output"
    )
    at = words.index("--output")
    output, args = words[at + 1], words[2:at] + words[at + 2 :]
    directory, proc, _ = shared_runs.run(*args, output=output)
    if proc.returncode == 0:
        shutil.copytree(directory, workdir / output)
    return proc


def _run_block(block: DocBlock, workdir: Path, env: dict[str, str], shared_runs=None) -> str:
    """Run one block; return "" when it did what the document says, else why not."""
    where = f"line {block.line}"
    text = block.runnable_text()
    if block.shared:
        proc = _shared_run(block, workdir, shared_runs)
    elif block.kind == "python" and block.file:
        (workdir / block.file).write_text(text)
        if not block.pytest:
            return ""
        command = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", block.file]
        proc = subprocess.run(command, cwd=workdir, env=env, capture_output=True, text=True, timeout=600)
    elif block.kind == "python":
        proc = subprocess.run(
            [sys.executable, "-"],
            input=text,
            cwd=workdir,
            env=env,
            capture_output=True,
            text=True,
            timeout=COMMAND_TIMEOUT_S,
        )
    else:
        proc = subprocess.run(
            ["bash", "-o", "pipefail", "-c", text],
            cwd=workdir,
            env=env,
            capture_output=True,
            text=True,
            timeout=COMMAND_TIMEOUT_S,
        )
    output = proc.stdout + proc.stderr
    if block.fails != (proc.returncode != 0):
        expected = "a failure" if block.fails else "exit 0"
        said = f"exited {proc.returncode}, the text says {expected}"
        return f"{where}: {text.strip()[:200]!r} {said}:\n{output[-3000:]}"
    mismatch = output_matches(block.expected_output, output)
    if mismatch:
        return f"{where}: {text.strip()[:200]!r}: {mismatch}; it printed:\n{output[-3000:]}"
    return ""


def _document_param(path: Path):
    marks = [pytest.mark.xdist_group("ros")] if path.name in ROS_DOCUMENTS else []
    return pytest.param(path, id=path.name, marks=marks)


@pytest.mark.parametrize("document", [_document_param(p) for p in DOCUMENTS])
def test_every_command_and_python_block_of_the_document_runs_as_written(document, tmp_path, shared_runs):
    blocks = document_blocks(document)
    (tmp_path / "config").symlink_to(REPO_ROOT / "config")
    env = _environment()
    for block in blocks:
        if block.skip:
            continue
        problem = _run_block(block, tmp_path, env, shared_runs)
        assert not problem, f"{document.name} {problem}"


def test_every_skipped_block_says_why_and_most_run():
    for document in DOCUMENTS:
        blocks = document_blocks(document)
        skipped = [b for b in blocks if b.skip]
        assert all(b.skip != "skipped" for b in skipped), f"{document.name}: a doc-run skip without a reason"
        assert len(skipped) <= max(1, len(blocks) // 4), (
            f"{document.name}: {len(skipped)} of {len(blocks)} skipped"
        )


def test_the_runner_reads_commands_continuations_quoted_output_and_directives(tmp_path):
    doc = tmp_path / "doc.md"
    doc.write_text(
        "text\n"
        "```bash\n"
        "ros2 run shimmy_ros sim_node   # not a shimmy command\n"
        "shimmy maps build x --grid a=1:2:3 \\\n"
        "    --out m.nc\n"
        "```\n"
        "<!-- doc-run: replace 1.0 => 2.0; fails -->\n"
        "```console\n"
        "$ shimmy stability m --speed 1.0\n"
        "rightmost root 0.1... 1/s\n"
        "```\n"
        "```console\n"
        "$ shimmy models\n"
        "```\n"
        "<!-- doc-run: pytest test_x.py -->\n"
        "```python\n"
        "def test_x():\n"
        "    pass\n"
        "```\n"
    )
    build, stability, models, code = document_blocks(doc)
    assert build.text == "shimmy maps build x --grid a=1:2:3 --out m.nc" and not build.expected_output
    assert stability.runnable_text() == "shimmy stability m --speed 2.0" and stability.fails
    assert stability.expected_output == ["rightmost root 0.1... 1/s"]
    assert models.text == "shimmy models" and not models.expected_output and not models.fails
    assert code.kind == "python" and code.pytest and code.file == "test_x.py"


def test_quoted_output_must_appear_in_order_with_ellipses_for_what_varies():
    printed = "kick to ERROR 0.068 s\nsettled 0.75 s\n"
    assert output_matches(["kick to ERROR 0.0... s", "settled ... s"], printed) == ""
    assert output_matches(["settled ... s", "kick to ERROR"], printed)  # out of order
    assert output_matches(["kick to ERROR 0.1... s"], printed)  # another value


def test_a_block_that_does_not_do_what_its_document_says_is_reported(tmp_path):
    env = _environment()
    wrong_exit = DocBlock("command", "shimmy maps query no_such_file.nc --speed 1", 1)
    assert "exited 2" in _run_block(wrong_exit, tmp_path, env)
    wrong_output = DocBlock("command", "shimmy models", 2, expected_output=["no such model line"])
    assert "not found" in _run_block(wrong_output, tmp_path, env)


def test_every_document_that_starts_ros_nodes_runs_with_the_node_tests():
    starts_nodes = ("shimmy run", "shimmy replay")
    for document in DOCUMENTS:
        blocks = document_blocks(document)
        ros = [b for b in blocks if b.pytest or any(b.text.startswith(c) for c in starts_nodes)]
        if ros:
            assert document.name in ROS_DOCUMENTS, f"{document.name} line {ros[0].line} starts ROS nodes"
