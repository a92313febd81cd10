"""Build script of the shimmy_ros ament_python package (colcon and pip)."""

from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "shimmy_ros"
HERE = Path(__file__).resolve().parent


def _share_tree(folder: str) -> list[tuple[str, list[str]]]:
    """Map every file below ``folder`` to share/<package>/<same relative dir>."""
    entries: dict[str, list[str]] = {}
    for path in sorted((HERE / folder).rglob("*")):
        if path.is_file():
            rel = path.relative_to(HERE)
            entries.setdefault(str(Path("share") / PACKAGE / rel.parent), []).append(str(rel))
    return sorted(entries.items())


EXECUTABLES = {
    "sim_node": "shimmy_ros.nodes.entry:sim_node",
    "monitor_node": "shimmy_ros.nodes.entry:monitor_node",
    "damper_node": "shimmy_ros.nodes.entry:damper_node",
    "recorder_node": "shimmy_ros.nodes.entry:recorder_node",
    "graph": "shimmy_ros.nodes.entry:graph",
    "shimmy": "shimmy_ros.cli.main:main",
}

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*", "bench", "bench.*", "examples", "examples.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml", "README.md"]),
        *_share_tree("config"),
    ],
    # The ROS wheels (rclpy, message packages) are deliberately absent: on a ROS system they come
    # from the distribution (package.xml); in the project venv from requirements-ros.txt.
    install_requires=[
        "numpy>=1.26",
        "scipy>=1.11",
        "pyyaml>=6.0",
        "matplotlib>=3.8",
        "mcap>=1.1",
        "mcap-ros2-support>=0.5",
        "tqdm>=4.60",
    ],
    extras_require={"fast": ["numba>=0.60"], "cluster": ["dask[distributed]>=2024.1"]},
    zip_safe=True,
    maintainer="shimmy_ros maintainers",
    maintainer_email="maintainers@shimmy-ros.invalid",
    description="Wheel shimmy simulation, analysis, monitoring and control for ROS 2",
    license="Apache-2.0",
    # pytest is a test dependency only: shimmy_ros.testing imports without it, but for its pytest_plugin.
    tests_require=["pytest"],
    entry_points={"console_scripts": [f"{name} = {target}" for name, target in EXECUTABLES.items()]},
)
