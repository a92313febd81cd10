"""Static checks the test command runs: ruff lint (incl. pep257 docstrings), format, package.xml, layering."""

import re
import subprocess
import sys

from conftest import REPO_ROOT

RUFF = [sys.executable, "-m", "ruff"]


def test_ruff_lint_including_pep257_docstrings():
    proc = subprocess.run([*RUFF, "check", "."], cwd=REPO_ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_ruff_format_is_clean():
    proc = subprocess.run([*RUFF, "format", "--check", "."], cwd=REPO_ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_package_xml_is_valid_format_3_with_runtime_dependencies():
    from catkin_pkg.package import parse_package

    pkg = parse_package(str(REPO_ROOT / "package.xml"))  # validates against the format rules
    assert pkg.package_format == 3
    assert pkg.name == "shimmy_ros"
    assert pkg.get_build_type() == "ament_python"
    exec_deps = {d.name for d in pkg.exec_depends}
    required = {
        "rclpy",
        "std_msgs",
        "sensor_msgs",
        "geometry_msgs",
        "diagnostic_msgs",
        "std_srvs",
        "rosgraph_msgs",
        "python3-numpy",
        "python3-scipy",
        "python3-yaml",
        "python3-mcap",
    }
    assert required <= exec_deps, required - exec_deps


def test_every_imported_ros_message_package_is_declared():
    from catkin_pkg.package import parse_package

    exec_deps = {d.name for d in parse_package(str(REPO_ROOT / "package.xml")).exec_depends}
    used = set()
    for path in (REPO_ROOT / "shimmy_ros").rglob("*.py"):
        text = path.read_text()
        used |= set(re.findall(r"^\s*from (\w+_msgs|\w+_interfaces|std_srvs|rclpy)\b", text, re.M))
    assert used <= exec_deps, used - exec_deps


CORE_PACKAGES = ("models", "integrate", "analysis", "estimation", "control", "bag", "report")


def test_core_never_imports_rclpy_or_the_node_layer():
    pattern = re.compile(r"^\s*(import rclpy|from rclpy|from \w+_msgs|from shimmy_ros\.nodes)", re.M)
    offenders = [
        str(p.relative_to(REPO_ROOT))
        for pkg in CORE_PACKAGES
        for p in (REPO_ROOT / "shimmy_ros" / pkg).rglob("*.py")
        if pattern.search(p.read_text())
    ]
    assert not offenders, f"the pure core imports ROS: {offenders}"


def test_ros_wheels_stay_out_of_install_requires():
    text = (REPO_ROOT / "setup.py").read_text()
    block = text[text.index("install_requires") : text.index("]", text.index("install_requires"))]
    assert "ros-" not in block and "rclpy" not in block
