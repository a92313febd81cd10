"""The monitor's raised rules, read from its ``/diagnostics``, for the damper's ``auto`` reasons.

``monitor/estimate`` carries the monitor's level but not why; its status on ``/diagnostics``
(``<monitor>: shimmy <joint>``) has the raised rules, highest level first, in the key ``rules``.
:class:`MonitorStatus` keeps the last of those of the monitor whose estimates the node receives
(the nodes publishing its ``monitor/estimate``, so a namespace or a remap picks the same monitor)
and gives the rules at one level, so an auto change names the rule that fired.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from diagnostic_msgs.msg import DiagnosticArray

from shimmy_ros.estimation.rules import RULES
from shimmy_ros.nodes.base import fully_qualified

_RULE_LEVELS = {rule.name: int(rule.level) for rule in RULES}
# The graph is asked again for the monitor's name at most this often [s] (a status of another name)
_REFRESH_S = 0.2


class MonitorStatus:
    """The rules of the last status of the monitor publishing ``estimate_topic`` (see the module docstring).

    ``on_rules(rules)`` is called with every such status's raised rules.
    """

    def __init__(self, node, estimate_topic: str, on_rules: Callable[[tuple[str, ...]], None]):
        """Subscribe ``node`` to /diagnostics (destroyed on the node's cleanup)."""
        self.node = node
        self.topic = node.resolve_topic_name(estimate_topic)
        self.rules: tuple[str, ...] | None = None  # raised, highest level first; None: no status yet
        self._on_rules = on_rules
        self._monitors: set[str] = set()
        self._refreshed_s = -float("inf")
        node.managed_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 50)

    def rules_at(self, level: int) -> tuple[str, ...] | None:
        """Return the raised rules at ``level`` if the last status is at that level, else None."""
        if self.rules is None:
            return None
        levels = [_RULE_LEVELS.get(r, 1) for r in self.rules]
        if max(levels, default=0) != level:
            return None  # the status of the estimate's level is still on its way
        return tuple(r for r, lv in zip(self.rules, levels, strict=True) if lv == level)

    def _is_monitor(self, fqn: str) -> bool:
        now = time.monotonic()
        if fqn not in self._monitors and now - self._refreshed_s > _REFRESH_S:
            self._refreshed_s = now
            infos = self.node.get_publishers_info_by_topic(self.topic)
            self._monitors = {fully_qualified(i.node_name, i.node_namespace) for i in infos}
        return fqn in self._monitors

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            fqn, sep, concern = status.name.partition(": ")
            if not sep or not concern.startswith("shimmy ") or not self._is_monitor(fqn):
                continue
            listed = next((kv.value for kv in status.values if kv.key == "rules"), None)
            if listed is None:  # no verdict yet ("starting", "no caster state")
                continue
            self.rules = tuple(r for r in listed.split(",") if r and r != "none")
            self._on_rules(self.rules)
