"""rosbag2 ``metadata.yaml``, offered-QoS serialisation and the run configuration stored in a bag.

``metadata.yaml`` follows rosbag2 Jazzy (version 9): ``offered_qos_profiles`` in it is a YAML list of
profiles whose policies are lower-case names (``keep_last``, ``reliable``...) and whose durations are
``{sec, nsec}``; the MCAP channel carries the same list serialised as a YAML string under the
``offered_qos_profiles`` key (the ros2 MCAP profile requires a string there). rosbags (0.11) reads both
the list and the string form and, when matching channels to topics, requires the two to parse to the
same profiles, so both are produced from one list here. MCAP chunk compression is internal to the
storage file, so ``compression_format``/``compression_mode`` are empty, as rosbag2 writes them for an
MCAP storage preset with zstd chunks.

The run configuration (the dict that reproduces a run) is stored as an MCAP metadata record named
``shimmy_ros/run``: MCAP metadata values must be strings, so string values are stored as they are and
every other value (numbers, booleans, None, nested dicts and lists, numpy scalars/arrays) as JSON; the
reserved key ``_json_keys`` lists the JSON-encoded keys so the dict decodes back exactly.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from shimmy_ros.errors import BagError

METADATA_FILE = "metadata.yaml"
ROSBAG2_VERSION = 9
ROS_DISTRO = "jazzy"
RUN_CONFIG_RECORD = "shimmy_ros/run"
_JSON_KEYS = "_json_keys"

# rmw enum values (rmw/types.h) -> rosbag2 v9 names, for profiles given with integer policies.
_POLICY_NAMES = {
    "history": ("system_default", "keep_last", "keep_all", "unknown"),
    "reliability": ("system_default", "reliable", "best_effort", "unknown", "best_available"),
    "durability": ("system_default", "transient_local", "volatile", "unknown", "best_available"),
    "liveliness": (
        "system_default",
        "automatic",
        "manual_by_node",
        "manual_by_topic",
        "unknown",
        "best_available",
    ),
}
_DURATIONS = ("deadline", "lifespan", "liveliness_lease_duration")
_DEFAULT_QOS = {
    "history": "keep_last",
    "depth": 10,
    "reliability": "reliable",
    "durability": "volatile",
    "deadline": {"sec": 0, "nsec": 0},
    "lifespan": {"sec": 0, "nsec": 0},
    "liveliness": "system_default",
    "liveliness_lease_duration": {"sec": 0, "nsec": 0},
    "avoid_ros_namespace_conventions": False,
}


class BagMetadataError(BagError, ValueError):
    """A QoS profile or run configuration cannot be stored in a bag."""


def _policy(key: str, value: Any) -> str:
    names = _POLICY_NAMES[key]
    if hasattr(value, "name") and not isinstance(value, str):  # an enum, e.g. rclpy's QoS*Policy
        value = value.name
    if isinstance(value, bool) or not isinstance(value, (int, str)):
        raise BagMetadataError(f"QoS {key} {value!r} is neither a policy name nor an rmw enum value")
    if isinstance(value, int):
        if not 0 <= value < len(names):
            raise BagMetadataError(f"QoS {key} value {value} is not an rmw {key} policy")
        return names[value]
    name = value.lower()
    if name not in names:
        raise BagMetadataError(f"QoS {key} {value!r} is not one of {names}")
    return name


def _duration(key: str, value: Any) -> dict[str, int]:
    if isinstance(value, Mapping):
        return {"sec": int(value["sec"]), "nsec": int(value["nsec"])}
    if hasattr(value, "nanoseconds"):  # rclpy.duration.Duration
        value = value.nanoseconds
    if isinstance(value, bool) or not isinstance(value, int):
        raise BagMetadataError(f"QoS {key} {value!r} is not a duration ({{sec, nsec}} or nanoseconds)")
    return {"sec": value // 1_000_000_000, "nsec": value % 1_000_000_000}


def qos_profile_dict(profile: Any) -> dict[str, Any]:
    """One offered QoS profile as a rosbag2 v9 dict.

    ``profile`` is a dict with rosbag2 keys (missing keys take rclpy's defaults) or any object with
    the attributes of ``rclpy.qos.QoSProfile`` (policies as enums, durations with ``nanoseconds``).
    """
    if isinstance(profile, Mapping):
        unknown = set(profile) - set(_DEFAULT_QOS)
        if unknown:
            raise BagMetadataError(f"unknown QoS keys {sorted(unknown)}; allowed: {sorted(_DEFAULT_QOS)}")
        source = {**_DEFAULT_QOS, **profile}
    else:
        try:
            source = {key: getattr(profile, key) for key in _DEFAULT_QOS}
        except AttributeError as exc:
            raise BagMetadataError(f"{profile!r} is not a QoS profile: {exc}") from None
    out: dict[str, Any] = {}
    for key in _DEFAULT_QOS:
        value = source[key]
        if key in _POLICY_NAMES:
            out[key] = _policy(key, value)
        elif key in _DURATIONS:
            out[key] = _duration(key, value)
        elif key == "depth":
            out[key] = int(value)
        else:
            out[key] = bool(value)
    return out


def qos_profile_list(qos: Any) -> list[dict[str, Any]]:
    """Offered QoS profiles (None, one profile or a sequence of them) as a list of rosbag2 v9 dicts."""
    if qos is None:
        return []
    if isinstance(qos, (list, tuple)):
        return [qos_profile_dict(p) for p in qos]
    return [qos_profile_dict(qos)]


def qos_to_yaml_string(profiles: list[dict[str, Any]]) -> str:
    """Serialise profiles for the MCAP channel's ``offered_qos_profiles`` (YAML; ``""`` if none)."""
    if not profiles:
        return ""
    return yaml.safe_dump(profiles, sort_keys=False, default_flow_style=False).strip()


def qos_from_yaml_string(text: str) -> list[dict[str, Any]]:
    """Inverse of :func:`qos_to_yaml_string` (tolerates v8 integer policies); ``[]`` when unparsable."""
    if not text:
        return []
    try:
        loaded = yaml.safe_load(text)
        return qos_profile_list(loaded) if isinstance(loaded, list) else []
    except (yaml.YAMLError, BagMetadataError, KeyError, TypeError, ValueError):
        return []


def _json_default(value: Any) -> Any:
    if hasattr(value, "tolist"):  # numpy scalars and arrays
        return value.tolist()
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if isinstance(value, (set, frozenset)):
        return sorted(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def encode_run_config(config: Mapping[str, Any]) -> dict[str, str]:
    """Encode a run configuration as MCAP metadata (string to string); see the module docstring."""
    out: dict[str, str] = {}
    json_keys: list[str] = []
    for key, value in config.items():
        if not isinstance(key, str):
            raise BagMetadataError(f"run configuration key {key!r} is not a string")
        if key == _JSON_KEYS:
            raise BagMetadataError(f"run configuration key {_JSON_KEYS!r} is reserved")
        if isinstance(value, str):
            out[key] = value
            continue
        try:
            out[key] = json.dumps(value, default=_json_default, allow_nan=True, sort_keys=False)
        except (TypeError, ValueError) as exc:
            raise BagMetadataError(f"run configuration value of {key!r} cannot be stored: {exc}") from None
        json_keys.append(key)
    if json_keys:
        out[_JSON_KEYS] = json.dumps(json_keys)
    return out


def decode_run_config(record: Mapping[str, str]) -> dict[str, Any]:
    """Inverse of :func:`encode_run_config`."""
    json_keys = set(json.loads(record.get(_JSON_KEYS, "[]")))
    return {k: (json.loads(v) if k in json_keys else v) for k, v in record.items() if k != _JSON_KEYS}


def group_run_config(config: Mapping[str, Any], name: str) -> dict[str, Any]:
    """Return the run configuration of the wheel group that topic or namespace ``name`` belongs to.

    A bag of several groups keeps each group's configuration under ``groups`` by namespace; the
    group whose namespace holds ``name`` (the longest such) is returned over the shared entries.
    A one-group configuration, or a name in no group, comes back as it is.
    """
    groups = config.get("groups")
    if not isinstance(groups, Mapping):
        return dict(config)
    name = "/" + name.strip("/")
    inside = [ns for ns in groups if name == ns or name.startswith(ns.rstrip("/") + "/")]
    if not inside:
        return dict(config)
    shared = {k: v for k, v in config.items() if k != "groups"}
    return shared | dict(groups[max(inside, key=len)])


@dataclass
class TopicRecord:
    """What ``metadata.yaml`` says about one topic."""

    name: str
    type_name: str
    serialization_format: str = "cdr"
    offered_qos_profiles: list[dict[str, Any]] = field(default_factory=list)
    type_description_hash: str = ""
    message_count: int = 0


def bag_metadata(
    file_name: str,
    topics: Iterable[TopicRecord],
    start_ns: int | None,
    end_ns: int | None,
) -> dict[str, Any]:
    """Build the ``metadata.yaml`` mapping of a single-file MCAP bag (``start_ns=None`` if empty)."""
    topics = list(topics)
    count = sum(t.message_count for t in topics)
    start = start_ns if start_ns is not None and count else 0
    duration = max(0, end_ns - start_ns) if start_ns is not None and end_ns is not None and count else 0
    return {
        "rosbag2_bagfile_information": {
            "version": ROSBAG2_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": t.name,
                        "type": t.type_name,
                        "serialization_format": t.serialization_format,
                        "offered_qos_profiles": t.offered_qos_profiles,
                        "type_description_hash": t.type_description_hash,
                    },
                    "message_count": t.message_count,
                }
                for t in topics
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [file_name],
            "files": [
                {
                    "path": file_name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": count,
                }
            ],
            "custom_data": None,
            "ros_distro": ROS_DISTRO,
        }
    }


def dump_metadata(metadata: Mapping[str, Any]) -> str:
    """``metadata.yaml`` text of a mapping from :func:`bag_metadata`."""
    return yaml.safe_dump(dict(metadata), sort_keys=False, default_flow_style=False)


def write_metadata_file(directory: str | os.PathLike[str], metadata: Mapping[str, Any]) -> Path:
    """Write ``metadata.yaml`` atomically (temporary file, fsync, rename) and return its path."""
    path = Path(directory) / METADATA_FILE
    tmp = path.with_name(f".{METADATA_FILE}.tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(dump_metadata(metadata))
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return path


def read_metadata_file(directory: str | os.PathLike[str]) -> dict[str, Any] | None:
    """Return ``rosbag2_bagfile_information`` of ``metadata.yaml``, or None if absent or unreadable."""
    try:
        loaded = yaml.safe_load((Path(directory) / METADATA_FILE).read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError, UnicodeDecodeError):
        return None
    if not isinstance(loaded, dict) or not isinstance(loaded.get("rosbag2_bagfile_information"), dict):
        return None
    return loaded["rosbag2_bagfile_information"]


def topic_record_from_channel(channel: Any, schema: Any, message_count: int) -> TopicRecord:
    """TopicRecord of an MCAP channel record (and its schema record, or None) written by a ros2 writer."""
    meta = getattr(channel, "metadata", {}) or {}
    return TopicRecord(
        name=channel.topic,
        type_name=schema.name if schema is not None else "",
        serialization_format=channel.message_encoding,
        offered_qos_profiles=qos_from_yaml_string(meta.get("offered_qos_profiles", "")),
        type_description_hash=meta.get("topic_type_hash", ""),
        message_count=message_count,
    )
