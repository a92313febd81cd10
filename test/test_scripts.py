"""scripts/env.sh as a user sources it: the shell it is sourced into keeps its options and survives."""

from __future__ import annotations

import subprocess
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent


def _bash(script: str, tmp_path: Path) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", "-c", script], capture_output=True, text=True, cwd=tmp_path, timeout=60)


def test_a_failed_set_up_returns_1_and_leaves_the_shell_open_with_its_options(tmp_path):
    # A set-up that cannot create the venv (no such python): the interactive user's shell must
    # get status 1 and keep running without errexit/nounset/pipefail switched on behind its back.
    script = (
        f"SHIMMY_VENV={tmp_path / 'venv'} SHIMMY_PYTHON_BOOT={tmp_path / 'no-python'} "
        f"source {REPO_ROOT / 'scripts' / 'env.sh'}; echo status=$?; false; echo options=$-; "
        "set -o | grep -E '^(errexit|nounset|pipefail)'"
    )
    done = _bash(script, tmp_path)
    assert "status=1" in done.stdout, done.stdout + done.stderr
    assert "options=" in done.stdout, "the shell ended after the failing command"
    flags = ("errexit", "nounset", "pipefail")
    options = dict(line.split() for line in done.stdout.splitlines() if line.startswith(flags))
    assert options == {"errexit": "off", "nounset": "off", "pipefail": "off"}
    assert "[setup] failed" in done.stderr


def test_a_script_with_errexit_stops_at_a_failed_set_up(tmp_path):
    script = (
        f"set -e; SHIMMY_VENV={tmp_path / 'venv'} SHIMMY_PYTHON_BOOT={tmp_path / 'no-python'} "
        f"source {REPO_ROOT / 'scripts' / 'env.sh'}; echo went-on"
    )
    done = _bash(script, tmp_path)
    assert done.returncode != 0
    assert "went-on" not in done.stdout
