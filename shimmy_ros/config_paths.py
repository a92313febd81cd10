"""Where the package's config/ folder is: source checkout, installed share/ or AMENT_PREFIX_PATH."""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

PACKAGE_NAME = "shimmy_ros"


def config_dir() -> Path:
    """Return the config/ directory, preferring $SHIMMY_ROS_CONFIG_DIR, then the source tree.

    A source checkout wins over an installed copy so that edits to config/ take effect
    without reinstalling; an installed package (pip, colcon) finds share/shimmy_ros/config.
    """
    candidates: list[Path] = []
    if os.environ.get("SHIMMY_ROS_CONFIG_DIR"):
        candidates.append(Path(os.environ["SHIMMY_ROS_CONFIG_DIR"]))
    candidates.append(Path(__file__).resolve().parent.parent / "config")
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            candidates.append(Path(prefix) / "share" / PACKAGE_NAME / "config")
    candidates.append(Path(sys.prefix) / "share" / PACKAGE_NAME / "config")
    for path in candidates:
        if (path / "models").is_dir():
            return path
    raise FileNotFoundError(
        "cannot find shimmy_ros config/ (looked in: " + ", ".join(str(p) for p in candidates) + ")"
    )


def file_sha256(path: str | os.PathLike[str]) -> str:
    """Return the SHA-256 of a file's bytes (a bag stores it for each config file a run used)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
