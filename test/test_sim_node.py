"""sim_node and damper_node on rclpy executors: real-time pacing, closed loop, bad input, sim time."""

import math
import signal
import subprocess
import time

import numpy as np
import pytest
from conftest import node_subprocess_env, python_module_command, spin_until
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from shimmy_ros.nodes.damper_node import DamperNode
from shimmy_ros.nodes.sim_node import SimNode

KICK_RAD_PER_S = 20.0  # takes the trolley (l = 0.05 m, 5 m/s, undamped) into its large limit cycle
DECAY_WITHIN_S = 3.0  # stated settling time of the damped cases: below 10 % of the peak after this


def params(**values):
    return [Parameter(k, value=v) for k, v in values.items()]


class StateRecorder:
    """Subscribe to a caster/state topic and keep (stamp [s], caster angle [rad])."""

    def __init__(self, node, topic):
        self.samples = []
        node.create_subscription(JointState, topic, self._on, QoSProfile(depth=1000))

    def _on(self, msg):
        i = list(msg.name).index("caster")
        self.samples.append((msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec, msg.position[i]))

    def arrays(self):
        data = np.array(self.samples)
        return data[:, 0], data[:, 1]


def test_sixty_seconds_at_500_hz_no_drift_no_loss_and_a_stall_is_caught_up(make_node, executor):
    sim = make_node(SimNode, parameter_overrides=params(publish_clock=False))
    probe = make_node("probe")
    received = []
    probe.create_subscription(JointState, "caster/state", received.append, QoSProfile(depth=1000))
    stalled = []

    def stall():  # a deliberately blocking callback on the same executor, once
        if not stalled:
            stalled.append(time.monotonic())
            time.sleep(0.050)

    probe.create_timer(10.0, stall)
    start = sim._wall_origin
    assert spin_until(executor, lambda: time.monotonic() - start >= 60.0, timeout=75.0)
    # Count and drift are read right after the sim's timer ran, at a known wall time, so the
    # harness's own overshoot past 60 s is not counted against the node.
    count = sim.published
    assert spin_until(executor, lambda: sim.published > count, timeout=1.0)
    lag, published, elapsed = sim.lag(), sim.published, time.monotonic() - start
    assert 60.0 <= elapsed < 61.0
    assert abs(lag) < 0.005, f"simulated time off wall time by {lag * 1e3:.2f} ms"
    expected = elapsed / 0.002  # 30,000 at 60.000 s
    assert abs(published - expected) <= 0.001 * 30_000, (published, expected)
    assert spin_until(executor, lambda: len(received) >= published, timeout=5.0)
    assert len(received) == published  # nothing lost, including the burst after the stall
    stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in received])
    assert np.allclose(np.diff(stamps), 0.002, atol=1e-6)  # one sample per simulated period
    health = sim.stepper.health
    assert stalled and health.late_calls >= 1 and health.caught_up_periods >= 20
    status = sim.health_status()
    values = {kv.key: kv.value for kv in status.values}
    assert int(values["caught_up_periods"]) == health.caught_up_periods


def _run_kick(executor, probe, ns, duration=5.0):
    recorder = StateRecorder(probe, f"{ns}/caster/state")
    kick = probe.create_publisher(Float64, f"{ns}/caster/kick", 10)
    assert spin_until(executor, lambda: kick.get_subscription_count() > 0 and len(recorder.samples) > 10)
    kick.publish(Float64(data=KICK_RAD_PER_S))
    t_kick = recorder.samples[-1][0]
    assert spin_until(executor, lambda: recorder.samples[-1][0] - t_kick >= duration, timeout=duration + 10)
    t, angle = recorder.arrays()
    keep = t >= t_kick
    return t[keep] - t_kick, angle[keep]


def _assert_sustained(t, angle):
    tail = np.abs(angle[t > t[-1] - 1.0])
    assert tail.max() > 0.3, f"expected violent shimmy, tail amplitude {tail.max():.3f} rad"


def _assert_decays(t, angle):
    peak_i = int(np.argmax(np.abs(angle)))
    peak = abs(angle[peak_i])
    late = np.abs(angle[t >= t[peak_i] + DECAY_WITHIN_S])
    assert late.size, f"peak {peak:.3f} rad at {t[peak_i]:.2f} s, run ends at {t[-1]:.2f} s"
    assert late.max() < 0.1 * peak, f"peak {peak:.3f} rad, {late.max():.4f} rad {DECAY_WITHIN_S} s later"


DAMPER_MODES = {
    "off": dict(mode="off"),
    "passive": dict(mode="passive", passive_damping=0.005),
    "scheduled": dict(mode="scheduled", schedule_file="takacs2005_trolley.yaml", towing_speed=5.0),
    "active": dict(mode="active", angle_gain=0.01, rate_gain=0.004),
}


@pytest.mark.parametrize("mode", list(DAMPER_MODES))
def test_closed_loop_in_one_process(make_node, executor, mode):
    ns = f"/loop_{mode}"
    make_node(SimNode, namespace=ns, parameter_overrides=params(publish_clock=False))
    damper = make_node(DamperNode, namespace=ns, parameter_overrides=params(**DAMPER_MODES[mode]))
    probe = make_node("probe")
    t, angle = _run_kick(executor, probe, ns)
    if mode == "off":
        _assert_sustained(t, angle)
    else:
        _assert_decays(t, angle)
        assert damper.commands_sent > 1000


def _ros_args(ns, **values):
    args = ["--ros-args", "-r", f"__ns:={ns}"]
    for k, v in values.items():
        args += ["-p", f"{k}:={v}"]
    return args


@pytest.mark.parametrize("mode", list(DAMPER_MODES))
def test_closed_loop_across_processes(make_node, executor, mode):
    ns = f"/xloop_{mode}"
    procs = [
        subprocess.Popen(
            python_module_command(module, *_ros_args(ns, **extra)),
            env=node_subprocess_env(),
            stderr=subprocess.PIPE,
            text=True,
        )
        for module, extra in (
            ("shimmy_ros.nodes.sim_node", {"publish_clock": "false"}),
            ("shimmy_ros.nodes.damper_node", DAMPER_MODES[mode]),
        )
    ]
    try:
        probe = make_node("probe")
        commands = []
        probe.create_subscription(WrenchStamped, f"{ns}/damper/torque_command", commands.append, 100)
        assert spin_until(executor, lambda: len(commands) > 10, timeout=20.0), "damper not answering"
        t, angle = _run_kick(executor, probe, ns)
    finally:
        for p in procs:
            p.send_signal(signal.SIGINT)
        errors = [p.communicate(timeout=10)[1] for p in procs]
    assert all(p.returncode == 0 for p in procs), errors
    if mode == "off":
        _assert_sustained(t, angle)
    else:
        _assert_decays(t, angle)


def test_out_of_range_parameter_is_refused_and_the_node_keeps_running(make_node, executor):
    sim = make_node(SimNode, parameter_overrides=params(publish_clock=False))
    result = sim.set_parameters([Parameter("params.caster_length", value=-0.01)])[0]
    assert not result.successful and "caster_length" in result.reason and "range" in result.reason
    assert sim.get_parameter("params.caster_length").value == pytest.approx(0.05)
    result = sim.set_parameters([Parameter("params.caster_length", value=0.06)])[0]
    assert result.successful and sim.model.p["caster_length"] == pytest.approx(0.06)
    assert not sim.set_parameters([Parameter("model", value="creep_tyre")])[0].successful
    before = sim.published
    assert spin_until(executor, lambda: sim.published > before + 50)


def test_non_finite_inputs_are_ignored_and_reported(make_node, executor):
    sim = make_node(SimNode, parameter_overrides=params(publish_clock=False))
    probe = make_node("probe")
    cmd = probe.create_publisher(WrenchStamped, "damper/torque_command", 10)
    kick = probe.create_publisher(Float64, "caster/kick", 10)
    assert spin_until(executor, lambda: min(cmd.get_subscription_count(), kick.get_subscription_count()) > 0)
    bad = WrenchStamped()
    bad.wrench.torque.z = math.nan
    cmd.publish(bad)
    kick.publish(Float64(data=math.inf))
    assert spin_until(executor, lambda: sim.rejected_commands == 1 and sim.rejected_kicks == 1)
    assert sim.stepper.running and np.all(np.isfinite(sim.stepper.state))
    status = sim.health_status()
    assert status.level == DiagnosticStatus.WARN and "ignored" in status.message


def test_blow_up_stops_with_error_and_reset_recovers(make_node, executor):
    sim = make_node(SimNode, parameter_overrides=params(publish_clock=False))
    probe = make_node("probe")
    diagnostics = []
    probe.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, 10)
    kick = probe.create_publisher(Float64, "caster/kick", 10)
    assert spin_until(executor, lambda: kick.get_subscription_count() > 0)
    kick.publish(Float64(data=1e4))  # an absurd hammer blow: the wheel is thrown past 90 degrees
    assert spin_until(executor, lambda: not sim.stepper.running)

    def error_reported():
        return any(s.level == DiagnosticStatus.ERROR for d in diagnostics for s in d.status)

    assert spin_until(executor, error_reported, timeout=5.0)
    client = probe.create_client(Trigger, "shimmy_sim/reset")
    assert client.wait_for_service(timeout_sec=5.0)
    future = client.call_async(Trigger.Request())
    executor.spin_until_future_complete(future, timeout_sec=5.0)
    assert future.result().success
    published = sim.published
    assert spin_until(executor, lambda: sim.published > published + 20)
    assert sim.stepper.running and sim.health_status().level != DiagnosticStatus.ERROR


def test_damper_watchdog_trips_when_the_state_stops_and_recovers(make_node, executor):
    damper = make_node(DamperNode, parameter_overrides=params(mode="passive", passive_damping=1.0))
    probe = make_node("probe")
    state_pub = probe.create_publisher(JointState, "caster/state", 10)
    commands = []
    probe.create_subscription(WrenchStamped, "damper/torque_command", commands.append, 100)
    assert spin_until(executor, lambda: state_pub.get_subscription_count() > 0)

    def send():
        state_pub.publish(JointState(name=["caster"], position=[0.0], velocity=[0.5], effort=[0.0]))

    timer = probe.create_timer(0.005, send)
    assert spin_until(executor, lambda: len(commands) > 20 and not damper.controller.stale)
    assert commands[-1].wrench.torque.z < 0  # opposes the rate
    timer.cancel()
    assert spin_until(executor, lambda: damper.controller.stale, timeout=2.0)
    assert spin_until(executor, lambda: commands[-1].wrench.torque.z == 0.0, timeout=2.0)
    assert damper.health_status().level == DiagnosticStatus.WARN
    timer.reset()
    assert spin_until(executor, lambda: not damper.controller.stale and commands[-1].wrench.torque.z < 0)


def test_use_sim_time_node_follows_the_clock_at_five_times_real_time(make_node, executor):
    sim = make_node(SimNode, parameter_overrides=params(real_time_factor=5.0))
    follower = make_node("follower", parameter_overrides=params(use_sim_time=True))
    start = time.monotonic()
    assert spin_until(executor, lambda: sim.stepper.sim_time >= 5.0, timeout=5.0)
    wall = time.monotonic() - start
    assert wall < 1.5, f"5 s of simulated time took {wall:.2f} s of wall time"
    # Stop stepping so the last /clock is known; a few may still be in flight to the follower, and
    # once delivered its clock must read exactly the sim's last stamp and never have run ahead of it.
    executor.remove_node(sim)
    sim_ns = sim.sim_stamp_ns()
    seen_ns = []

    def follower_at_sim_time():
        seen_ns.append(follower.get_clock().now().nanoseconds)
        return seen_ns[-1] == sim_ns

    assert spin_until(executor, follower_at_sim_time, timeout=2.0), (sim_ns - seen_ns[-1]) / 1e6
    assert max(seen_ns) <= sim_ns
    assert abs(sim_ns - sim.clock_origin_ns - 5.0e9) < 0.1e9


def test_two_namespaced_sims_in_one_process_do_not_cross_talk(make_node, executor):
    a = make_node(SimNode, namespace="/a", parameter_overrides=params(publish_clock=False))
    b = make_node(SimNode, namespace="/b", parameter_overrides=params(publish_clock=False))
    probe = make_node("probe")
    rec_a, rec_b = StateRecorder(probe, "/a/caster/state"), StateRecorder(probe, "/b/caster/state")
    kick = probe.create_publisher(Float64, "/a/caster/kick", 10)
    assert spin_until(executor, lambda: kick.get_subscription_count() == 1)
    assert spin_until(executor, lambda: rec_a.samples and rec_b.samples)
    kick.publish(Float64(data=1.0))
    assert spin_until(executor, lambda: len(rec_a.samples) > 200)
    assert np.abs(rec_a.arrays()[1]).max() > 1e-3
    assert np.abs(rec_b.arrays()[1]).max() == 0.0 and np.all(b.stepper.state == 0.0)
    assert a.get_fully_qualified_name() == "/a/shimmy_sim"
