"""Wheel groups of one graph: several casters, each with its sim, monitor and damper in a namespace.

A ``groups:`` list (of a groups file in config/groups/ or of the graph's parameters) becomes
:class:`WheelGroup` entries, checked: ROS names as namespaces, each namespace once, no per-group
setting of what every sim of one graph shares. A scenario's groups reuse the namespace checks.
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass, field
from pathlib import Path

import yaml

from shimmy_ros.config_paths import config_dir
from shimmy_ros.errors import ParameterError

# sim_node settings every sim of one graph shares: one timeline, one clock source (the first group's)
SHARED_SIM_SETTINGS = ("real_time_factor", "publish_clock")
GROUP_KEYS = {"namespace", "model", "parameter_set", "options", "params", "sim", "damper", "monitor"}


@dataclass(frozen=True)
class WheelGroup:
    """One caster of a graph: its sim, monitor and damper in ``namespace`` ("" the root, else "/name").

    ``model`` and ``parameter_set`` "" keep config/graph.yaml's; ``params`` are the sim's ``params.*``
    [SI], ``options`` its model variants, ``sim`` its other sim_node parameters (not
    :data:`SHARED_SIM_SETTINGS`), ``damper`` and ``monitor`` damper_node and monitor_node parameters.
    """

    namespace: str = ""
    model: str = ""
    parameter_set: str = ""
    params: dict = field(default_factory=dict)
    options: dict = field(default_factory=dict)
    sim: dict = field(default_factory=dict)
    damper: dict = field(default_factory=dict)
    monitor: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        """Return the group as plain data (a run configuration entry)."""
        return asdict(self)


_NAME_TOKEN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def group_namespace(text) -> str:
    """Return the absolute namespace ``/a/b`` of ``text`` ("" for the root); raise ParameterError if bad."""
    tokens = [t for t in str(text).strip().split("/") if t]
    bad = [t for t in tokens if not _NAME_TOKEN.match(t)]
    if bad:
        raise ParameterError(
            f"namespace {text!r}: {bad[0]!r} is no ROS name (a letter or _, then letters, digits or _)"
        )
    return "/" + "/".join(tokens) if tokens else ""


def _unique_namespaces(namespaces) -> None:
    seen: set[str] = set()
    for ns in namespaces:
        if ns in seen:
            raise ParameterError(f"two groups have the namespace {ns or '/'!r}: their topics would mix")
        seen.add(ns)


def _check_group_entry(entry, allowed: set[str], where: str = "") -> None:
    """Refuse a group entry that is no mapping, has no namespace or has keys outside ``allowed``."""
    if not isinstance(entry, dict) or "namespace" not in entry:
        raise ParameterError(f"{where}every group needs a namespace, got {entry!r}")
    unknown = sorted(set(entry) - allowed)
    if unknown:
        raise ParameterError(
            f"{where}group {entry['namespace']!r} has unknown keys {', '.join(unknown)}; "
            f"a group takes {', '.join(sorted(allowed))}"
        )


def wheel_groups(entries) -> tuple[WheelGroup, ...]:
    """Return the checked groups of a ``groups:`` list (dicts with the keys of :class:`WheelGroup`)."""
    if not isinstance(entries, list) or not entries:
        raise ParameterError(f"'groups' must be a non-empty list of groups, got {entries!r}")
    groups = []
    for entry in entries:
        _check_group_entry(entry, GROUP_KEYS)
        maps = {k: entry.get(k) or {} for k in ("params", "options", "sim", "damper", "monitor")}
        for key, value in maps.items():
            if not isinstance(value, dict):
                raise ParameterError(f"group {entry['namespace']!r}: '{key}' must be a mapping")
        shared = sorted(set(maps["sim"]) & set(SHARED_SIM_SETTINGS))
        if shared:
            raise ParameterError(
                f"group {entry['namespace']!r} sets {', '.join(shared)}: every sim of a graph shares them "
                "(one timeline, the first group's /clock); set them for all with -p"
            )
        if any(k.startswith("params.") or k in ("model", "parameter_set") for k in maps["sim"]):
            raise ParameterError(f"group {entry['namespace']!r}: model, parameter_set, params are group keys")
        groups.append(
            WheelGroup(
                namespace=group_namespace(entry["namespace"]),
                model=str(entry.get("model") or ""),
                parameter_set=str(entry.get("parameter_set") or ""),
                params={k: float(v) for k, v in maps["params"].items()},
                options={k: str(v) for k, v in maps["options"].items()},
                sim=dict(maps["sim"]),
                damper=dict(maps["damper"]),
                monitor=dict(maps["monitor"]),
            )
        )
    _unique_namespaces(g.namespace for g in groups)
    return tuple(groups)


def load_groups(path: str | Path) -> tuple[WheelGroup, ...]:
    """Load the ``groups:`` list of a YAML file; a bare name is looked up in config/groups/."""
    path = Path(path)
    if not path.suffix:
        path = config_dir() / "groups" / f"{path}.yaml"
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except OSError as exc:
        raise ParameterError(f"groups file {path}: {exc}") from exc
    if not isinstance(data, dict) or "groups" not in data:
        raise ParameterError(f"groups file {path} has no 'groups' list")
    try:
        return wheel_groups(data["groups"])
    except ParameterError as exc:
        raise ParameterError(f"groups file {path}: {exc}") from exc
