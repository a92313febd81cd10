"""ros2msg schemas for MCAP channels, built from the installed ``.msg`` files (no ROS import).

A rosbag2 MCAP schema of encoding ``ros2msg`` is the ``.msg`` text of the type followed, for each
nested type (depth first, each type once), by a line of 80 ``=``, a line ``MSG: pkg/Type`` and that
type's ``.msg`` text: the layout rosbag2's message definition cache writes and that rosbags and
``mcap_ros2`` parse. The ``.msg`` files are looked up in ``<prefix>/share/<pkg>/msg/`` for each prefix
of ``AMENT_PREFIX_PATH`` (a sourced ROS install or colcon workspace), then ``sys.prefix`` (the venv
the ROS 2 PyPI wheels install into). The type description hash (``RIHS01_...``, recorded by rosbag2
Jazzy as ``type_description_hash``) is read from the ``.json`` file next to the ``.msg`` when present.
"""

from __future__ import annotations

import functools
import json
import os
import re
import sys
from pathlib import Path

from shimmy_ros.errors import BagError

SEPARATOR = "=" * 80
SCHEMA_ENCODING = "ros2msg"

_PRIMITIVES = frozenset(
    "bool byte char float32 float64 int8 uint8 int16 uint16 int32 uint32 int64 uint64 string wstring".split()
)
_TYPE_NAME = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)/(?:msg/)?([A-Za-z][A-Za-z0-9_]*)$")


class SchemaNotFoundError(BagError, LookupError):
    """The ``.msg`` definition of a type (or of one of its nested types) was not found."""


def split_type_name(type_name: str) -> tuple[str, str]:
    """Split ``pkg/msg/Type`` or ``pkg/Type`` into ``(pkg, Type)``; raise ValueError otherwise."""
    match = _TYPE_NAME.match(type_name.strip())
    if match is None:
        raise ValueError(f"not a ROS 2 message type name: {type_name!r} (expected 'pkg/msg/Type')")
    return match.group(1), match.group(2)


def full_type_name(type_name: str) -> str:
    """Return the rosbag2 spelling ``pkg/msg/Type`` of ``type_name``."""
    pkg, name = split_type_name(type_name)
    return f"{pkg}/msg/{name}"


def interface_prefixes() -> tuple[Path, ...]:
    """Return the prefixes searched for ``share/<pkg>/msg``: ``AMENT_PREFIX_PATH``, then ``sys.prefix``."""
    prefixes = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(Path(sys.prefix))
    return tuple(dict.fromkeys(prefixes))


def _interface_file(pkg: str, name: str, suffix: str, prefixes: tuple[Path, ...]) -> Path | None:
    for prefix in prefixes:
        path = prefix / "share" / pkg / "msg" / f"{name}{suffix}"
        if path.is_file():
            return path
    return None


def _dependencies(pkg: str, text: str) -> list[tuple[str, str]]:
    """Nested (pkg, Type) of the fields and constants of one ``.msg`` text, in order of appearance."""
    deps: list[tuple[str, str]] = []
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        field_type = re.split(r"[\s\[<]", line, maxsplit=1)[0]
        if field_type in _PRIMITIVES:
            continue
        if "/" in field_type:
            dep = split_type_name(field_type)
        elif field_type == "Header":
            dep = ("std_msgs", "Header")  # the ROS 1 shorthand some .msg files still use
        else:
            dep = (pkg, field_type)
        if dep not in deps:
            deps.append(dep)
    return deps


@functools.lru_cache(maxsize=256)
def _definition(type_name: str, prefixes: tuple[Path, ...]) -> str:
    root = split_type_name(type_name)
    seen = {root}
    parts: list[str] = []

    def append(pkg: str, name: str) -> None:
        path = _interface_file(pkg, name, ".msg", prefixes)
        if path is None:
            searched = ", ".join(str(p / "share" / pkg / "msg") for p in prefixes)
            raise SchemaNotFoundError(
                f"no {name}.msg for {pkg}/msg/{name} (needed by {type_name}) in: {searched}; "
                "install the interface package or set AMENT_PREFIX_PATH"
            )
        text = path.read_text(encoding="utf-8")
        body = text.rstrip("\n")
        parts.append(body if (pkg, name) == root else f"{SEPARATOR}\nMSG: {pkg}/{name}\n{body}")
        for dep in _dependencies(pkg, text):
            if dep not in seen:
                seen.add(dep)
                append(*dep)

    append(*root)
    return "\n".join(parts) + "\n"


def message_definition(type_name: str, prefixes: tuple[Path, ...] | None = None) -> str:
    """Full ros2msg schema text of ``type_name`` with every nested definition (see module docstring)."""
    return _definition(full_type_name(type_name), interface_prefixes() if prefixes is None else prefixes)


def type_description_hash(type_name: str, prefixes: tuple[Path, ...] | None = None) -> str:
    """``RIHS01_...`` hash of ``type_name`` from its installed ``.json`` type description, or ``""``."""
    pkg, name = split_type_name(type_name)
    path = _interface_file(pkg, name, ".json", interface_prefixes() if prefixes is None else prefixes)
    if path is None:
        return ""
    try:
        hashes = json.loads(path.read_text(encoding="utf-8")).get("type_hashes", [])
    except (OSError, ValueError):
        return ""
    wanted = f"{pkg}/msg/{name}"
    return next((h.get("hash_string", "") for h in hashes if h.get("type_name") == wanted), "")
