"""`ros2 run` compatibility: executables resolve through the ament index, and a colcon build works.

`ros2 run PKG EXE` runs <prefix>/lib/PKG/EXE where <prefix> = get_package_prefix(PKG) from the
ament index. These tests resolve the executables the same way, after the README's install (the
test command installs the package into the venv and names it in AMENT_PREFIX_PATH), and after a
colcon build into a temporary directory.
"""

import os
import shutil
import signal
import subprocess
import sys
import time
from importlib.metadata import distribution
from pathlib import Path

import pytest
from conftest import REPO_ROOT, node_subprocess_env, spin_until
from sensor_msgs.msg import JointState

PACKAGE = "shimmy_ros"


def _executables() -> list[str]:
    eps = distribution(PACKAGE).entry_points
    names = sorted(ep.name for ep in eps if ep.group == "console_scripts")
    assert names, "installed shimmy_ros declares no console scripts"
    return names


def test_installed_executables_match_setup_py():
    setup_text = (REPO_ROOT / "setup.py").read_text()
    for name in _executables():
        assert f'"{name}":' in setup_text
    assert {"sim_node", "monitor_node", "damper_node", "recorder_node", "graph", "shimmy"} <= set(
        _executables()
    )


def _run_sim_node_until_it_publishes(command, make_node, executor, ns, env=None, cwd=None):
    proc = subprocess.Popen(
        [*command, "--ros-args", "-r", f"__ns:={ns}"],
        env=env or node_subprocess_env(),
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        probe = make_node("probe")
        received = []
        probe.create_subscription(JointState, f"{ns}/caster/state", received.append, 10)
        wall = time.monotonic()
        # Start-up and discovery: measured 3.9 s with one CPU hog, 7.4 s with heavier load.
        ok = spin_until(executor, lambda: len(received) >= 100, timeout=60.0)
        print(f"\nTIMING {ns}: 100 states after {time.monotonic() - wall:.2f} s")
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=10.0)
    assert ok, f"sim_node published {len(received)} states; stderr:\n{err}"
    assert proc.returncode == 0, err
    assert "Traceback" not in err, err


def test_executables_resolve_through_the_ament_index(make_node, executor):
    from ament_index_python.packages import get_package_prefix, get_package_share_directory

    prefix = Path(get_package_prefix(PACKAGE))
    assert (Path(get_package_share_directory(PACKAGE)) / "package.xml").is_file()
    for name in _executables():
        exe = prefix / "lib" / PACKAGE / name
        assert exe.is_file() and os.access(exe, os.X_OK), f"{exe} is not an executable"
    _run_sim_node_until_it_publishes(
        [str(prefix / "lib" / PACKAGE / "sim_node")], make_node, executor, "/ament_run", cwd=prefix
    )


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory):
    """Run `colcon build` of a copy of the source tree; return the install base."""
    colcon = shutil.which("colcon", path=str(Path(sys.executable).parent))
    assert colcon, "colcon not installed in the venv (requirements-dev.txt)"
    work = tmp_path_factory.mktemp("colcon")
    ignore = shutil.ignore_patterns(".venv", ".git", "build", "install", "log", "__pycache__", "*.pyc")
    shutil.copytree(REPO_ROOT, work / "src" / PACKAGE, ignore=ignore)
    proc = subprocess.run(
        [colcon, "--log-base", "log", "build", "--base-paths", "src"]
        + ["--build-base", "build", "--install-base", "install"],
        cwd=work,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return work / "install"


def test_colcon_build_installs_every_executable(colcon_install):
    lib = colcon_install / PACKAGE / "lib" / PACKAGE
    for name in _executables():
        assert (lib / name).is_file() and os.access(lib / name, os.X_OK), f"{lib / name} missing"
    share = colcon_install / PACKAGE / "share"
    assert (share / "ament_index" / "resource_index" / "packages" / PACKAGE).is_file()
    assert (share / PACKAGE / "package.xml").is_file()
    assert sorted((share / PACKAGE / "config" / "models").glob("*.yaml")), "config not installed"


def test_colcon_built_sim_node_starts_under_setup_bash(colcon_install, make_node, executor):
    setup_bash = colcon_install / "setup.bash"
    sim_node = colcon_install / PACKAGE / "lib" / PACKAGE / "sim_node"
    # The built package must be the one that runs, not the copy installed in the venv.
    check = subprocess.run(
        ["bash", "-c", f"source {setup_bash} && python -c 'import shimmy_ros; print(shimmy_ros.__file__)'"],
        env=node_subprocess_env(),
        cwd=colcon_install,  # not the source tree, which would shadow the built package
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert check.returncode == 0, check.stderr
    assert check.stdout.strip().startswith(str(colcon_install)), check.stdout
    _run_sim_node_until_it_publishes(
        ["bash", "-c", f'source {setup_bash} && exec {sim_node} "$@"', "sim_node"],
        make_node,
        executor,
        "/colcon_run",
        cwd=colcon_install,
    )
