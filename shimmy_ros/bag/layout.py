"""How a rosbag2 bag with MCAP storage is laid out on disk: file name, profile, library, chunk size."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["DEFAULT_CHUNK_SIZE", "LIBRARY", "MCAP_PROFILE", "mcap_file_name"]

MCAP_PROFILE = "ros2"
LIBRARY = "shimmy_ros.bag"
DEFAULT_CHUNK_SIZE = 768 * 1024  # rosbag2's MCAP default chunk size [bytes]


def mcap_file_name(directory: str | os.PathLike[str]) -> str:
    """Name rosbag2 gives the first storage file of a bag directory: ``<dirname>_0.mcap``."""
    return f"{Path(directory).resolve().name}_0.mcap"
