"""monitor_node in a closed graph: levels from the risk map and the estimates, on the wire.

A sim and a monitor on one executor (the package's EventsExecutor), the monitor told the sim's model
and set; what is checked is what arrives on /diagnostics and monitor/estimate. Latencies are wall
times from the event (first state, the kick) to the level's arrival; the bounds leave room for a
loaded 2-core machine (measured: printed as TIMING).
"""

from __future__ import annotations

import math
import time

import pytest
from conftest import spin_until
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from shimmy_ros.estimation.monitor import ESTIMATE_FIELDS
from shimmy_ros.maps.lookup import MapLookup
from shimmy_ros.nodes.monitor_node import MonitorNode
from shimmy_ros.nodes.sim_node import SimNode

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


def params(**values):
    return [Parameter(k, value=v) for k, v in values.items()]


class Watch:
    """The monitor's statuses (level, message, arrival wall time) and its estimate arrays."""

    def __init__(self, node):
        self.statuses: list[tuple[bytes, str, float]] = []
        self.estimates: list[list[float]] = []
        self.labels = ""
        self.states = 0
        self.first_state: float | None = None
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 50)
        node.create_subscription(Float64MultiArray, "monitor/estimate", self._on_estimate, 50)
        node.create_subscription(JointState, "caster/state", self._on_state, 1000)

    def _on_diag(self, msg):
        for s in msg.status:
            if s.name.endswith("shimmy caster"):
                self.statuses.append((s.level, s.message, time.monotonic()))

    def _on_estimate(self, msg):
        self.labels = msg.layout.dim[0].label
        self.estimates.append(list(msg.data))

    def _on_state(self, msg):
        self.states += 1
        if self.first_state is None:
            self.first_state = time.monotonic()

    def first(self, level: bytes, text: str = "", after: float = 0.0):
        """Arrival time of the first status at ``level`` containing ``text`` after ``after``, or None."""
        for lv, message, t in self.statuses:
            if lv == level and text in message and t >= after:
                return t
        return None


def _graph(make_package_node, model, parameter_set, follow=False, **sim):
    """Start a sim and a monitor: told the model and set, or (``follow``) finding them from the sim."""
    sim_node = make_package_node(
        SimNode,
        parameter_overrides=params(model=model, parameter_set=parameter_set, publish_clock=False, **sim),
    )
    told = [] if follow else params(model=model, parameter_set=parameter_set)
    monitor = make_package_node(MonitorNode, parameter_overrides=told)
    return sim_node, monitor


def test_bistable_point_warns_before_the_kick_and_a_large_kick_raises_error(
    make_package_node, package_executor
):
    """The trolley at 2 m/s, l = 0.05 m: bistable on its map (a kick above about 7 rad/s starts shimmy).

    The monitor is not told the model: it asks the sim, and the WARN naming the kick is that map's.
    """
    _graph(
        make_package_node, "rigid_caster", "takacs2005_trolley", follow=True, **{"params.towing_speed": 2.0}
    )
    probe = make_package_node("probe")
    watch = Watch(probe)
    kick = probe.create_publisher(Float64, "caster/kick", 10)
    assert spin_until(package_executor, lambda: watch.first(WARN, "bistable") is not None, timeout=60.0)
    # the sim's speed reaches the monitor from the sim's parameters
    assert spin_until(
        package_executor,
        lambda: watch.estimates and math.isclose(watch.estimates[-1][-1], 2.0, rel_tol=1e-12),
        timeout=20.0,
    )
    warned = watch.first(WARN, "bistable") - watch.first_state
    print(f"\nTIMING monitor first state -> WARN bistable {warned:.2f} s")
    assert warned < 10.0
    assert "kick above" in next(m for lv, m, _ in watch.statuses if lv == WARN)
    assert watch.labels.split(",") == list(ESTIMATE_FIELDS)
    row = dict(zip(ESTIMATE_FIELDS, watch.estimates[-1], strict=True))
    assert row["level"] == 1 and row["region_code"] == 1
    assert math.isclose(row["towing_speed_m_s"], 2.0, rel_tol=1e-12)  # the sim's parameter, passed on
    assert watch.first(ERROR) is None

    assert spin_until(package_executor, lambda: kick.get_subscription_count() > 0, timeout=20.0)
    kicked = time.monotonic()
    kick.publish(Float64(data=15.0))  # rad/s, twice the map's threshold
    assert spin_until(package_executor, lambda: watch.first(ERROR, after=kicked) is not None, timeout=60.0)
    latency = watch.first(ERROR, after=kicked) - kicked
    row = dict(zip(ESTIMATE_FIELDS, watch.estimates[-1], strict=True))
    print(f"TIMING monitor kick -> ERROR {latency:.2f} s; estimate {row}")
    assert latency < 15.0  # growth is seen within a period or two of the kick; sustained after six
    assert row["level"] == 2
    # The estimate settles on the map's stable cycle at this point (same model, other method).
    cycle = MapLookup("rigid_caster", "takacs2005_trolley", {}).query.at(towing_speed=2.0, caster_length=0.05)

    def on_the_cycle():
        last = dict(zip(ESTIMATE_FIELDS, watch.estimates[-1], strict=True))
        return (
            math.isclose(last["amplitude_rad"], cycle["stable_cycle_amplitude"], rel_tol=0.1)
            and math.isclose(last["frequency_hz"], cycle["shimmy_frequency_hz"], rel_tol=0.1)
            and last["level"] == 2
        )

    assert spin_until(package_executor, on_the_cycle, timeout=60.0), (watch.estimates[-1], cycle)


def test_stable_point_is_ok(make_package_node, package_executor):
    _graph(make_package_node, "creep_tyre", "creep_brush_table1")  # l = 0.1 m, 1 m/s: stable on its map
    probe = make_package_node("probe")
    watch = Watch(probe)
    assert spin_until(
        package_executor, lambda: watch.first(OK) is not None and watch.states > 500, timeout=60.0
    )
    assert watch.first(WARN) is None and watch.first(ERROR) is None


def test_a_model_without_a_map_keeps_estimating_and_warns(make_package_node, package_executor):
    _graph(make_package_node, "towed_wheel", "towed_wheel_figs9_11")
    probe = make_package_node("probe")
    watch = Watch(probe)
    assert spin_until(package_executor, lambda: watch.first(WARN, "no valid map") is not None, timeout=60.0)
    assert spin_until(package_executor, lambda: len(watch.estimates) > 5, timeout=30.0)
    row = dict(zip(ESTIMATE_FIELDS, watch.estimates[-1], strict=True))
    assert row["region_code"] == -1 and row["level"] == 1


def _rosbags_bag(path, states: list[bytes], speed: float) -> None:
    """Write the caster states, as a vehicle's joint_states among other joints, with the rosbags library."""
    from geometry_msgs.msg import TwistStamped
    from rclpy.serialization import deserialize_message, serialize_message
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        joints = writer.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=store)
        odom = writer.add_connection("/cmd_vel_stamped", "geometry_msgs/msg/TwistStamped", typestore=store)
        for k, data in enumerate(states):
            msg = deserialize_message(data, JointState)
            msg.name = ["wheel_left", msg.name[0], "wheel_right"]
            msg.position = [0.1 * k, msg.position[0], -0.1 * k]
            msg.velocity = [1.0, msg.velocity[0], -1.0]
            msg.effort = [0.0, msg.effort[0], 0.0]
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            if k % 50 == 0:
                twist = TwistStamped()
                twist.header = msg.header
                twist.twist.linear.x = speed
                writer.write(odom, stamp, serialize_message(twist))
            writer.write(joints, stamp, serialize_message(msg))


def test_shimmy_monitor_on_a_rosbags_bag_gives_the_live_estimates(
    make_package_node, package_executor, tmp_path
):
    """The live monitor's states, rewritten by another writer with the caster among other joints."""
    from conftest import run_shimmy

    _graph(make_package_node, "rigid_caster", "takacs2005_trolley", **{"params.towing_speed": 2.0})
    probe = make_package_node("probe")
    watch = Watch(probe)
    raw: list[bytes] = []
    probe.create_subscription(JointState, "caster/state", raw.append, 10_000, raw=True)
    kick = probe.create_publisher(Float64, "caster/kick", 10)
    assert spin_until(
        package_executor, lambda: watch.first(WARN, "bistable") and kick.get_subscription_count(), 60
    )
    kick.publish(Float64(data=15.0))
    assert spin_until(
        package_executor, lambda: watch.first(ERROR) is not None and len(raw) > 4000, timeout=60.0
    )
    live = dict(zip(ESTIMATE_FIELDS, watch.estimates[-1], strict=True))

    bag = tmp_path / "vehicle"
    _rosbags_bag(bag, raw, 2.0)
    shipped = str(MapLookup("rigid_caster", "takacs2005_trolley", {}).path)
    proc = run_shimmy(
        "monitor", str(bag), "--joint", "caster", "--set", "caster_length=0.05", "--json",
        "--map", shipped, "--out", str(tmp_path / "e.csv"),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    import json

    out = json.loads(proc.stdout)
    assert (
        out["summary"]["state_topic"] == "/joint_states"
        and out["summary"]["speed_topic"] == "/cmd_vel_stamped"
    )
    assert out["summary"]["samples"] == len(raw) and out["summary"]["highest_level"] == "ERROR"
    assert [lv["level"] for lv in out["levels"]][:2] == ["WARN", "ERROR"]
    assert "bistable" in out["levels"][0]["message"]
    offline = {k: out["estimates"][k][-1] for k in ("frequency_hz", "amplitude_rad")}
    print(f"\nlive {live['frequency_hz']:.4f} Hz {live['amplitude_rad']:.4f} rad; offline {offline}")
    assert math.isclose(offline["frequency_hz"], live["frequency_hz"], rel_tol=0.01)
    assert math.isclose(offline["amplitude_rad"], live["amplitude_rad"], rel_tol=0.02)
    assert (tmp_path / "e.csv").read_text().splitlines()[0].split(",") == ["t", *ESTIMATE_FIELDS]


def test_towing_speed_is_read_from_twist_twist_stamped_and_odometry():
    from geometry_msgs.msg import Twist, TwistStamped
    from nav_msgs.msg import Odometry

    from shimmy_ros.estimation.monitor import towing_speed_of

    twist, stamped, odometry = Twist(), TwistStamped(), Odometry()
    twist.linear.x, stamped.twist.linear.x, odometry.twist.twist.linear.x = 1.5, 2.5, 3.5
    speeds = [towing_speed_of(m) for m in (twist, stamped, odometry)]
    assert speeds == pytest.approx([1.5, 2.5, 3.5], rel=1e-12)
