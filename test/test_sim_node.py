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
    """Subscribe to a caster/state topic and keep (stamp [ns], caster angle [rad])."""

    def __init__(self, node, topic):
        self.samples = []
        node.create_subscription(JointState, topic, self._on, QoSProfile(depth=1000))

    def _on(self, msg):
        i = list(msg.name).index("caster")
        self.samples.append((stamp_ns(msg), msg.position[i]))

    def arrays(self):
        """Return stamps [ns] (int64) and caster angles [rad]."""
        return (
            np.array([s for s, _ in self.samples], dtype=np.int64),
            np.array([a for _, a in self.samples]),
        )


PERIOD_NS = 2_000_000  # 500 Hz


def stamp_ns(msg) -> int:
    """Return a header stamp as integer nanoseconds (float seconds near 1.7e9 s keep only ~0.2 us)."""
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def test_sixty_seconds_at_500_hz_no_drift_no_loss_and_a_stall_is_caught_up(
    make_package_node, package_executor
):
    # On the executor the sim runs on in production: on a SingleThreadedExecutor under load the
    # probe, not the sim, fell behind and its 1000-deep queue dropped the oldest samples.
    executor = package_executor
    sim = make_package_node(SimNode, parameter_overrides=params(publish_clock=False))
    probe = make_package_node("probe")
    received = []  # stamps [ns], in arrival order
    # Deep enough for the whole run, so that only the sim could lose a state: a burst or a backlog
    # longer than the probe's queue loses its oldest samples in the probe (seen once at depth 1000,
    # before catch-up came in bounded bursts: the process frozen 2.1 s, 1072 states at once, 72 lost).
    probe.create_subscription(
        JointState, "caster/state", lambda msg: received.append(stamp_ns(msg)), QoSProfile(depth=40_000)
    )
    stalled = []

    def stall():  # a deliberately blocking callback on the same executor, once
        if not stalled:
            stalled.append(time.monotonic())
            time.sleep(0.050)

    probe.create_timer(10.0, stall)
    start = sim._wall_origin
    assert spin_until(executor, lambda: time.monotonic() - start >= 60.0, timeout=75.0)
    # Count and drift are read right after the sim's timer ran, at a known wall time, so the
    # harness's own overshoot past 60 s is not counted against the node; of 20 consecutive
    # readings the least late is used: the process being descheduled between the sim's callback
    # and the reading adds to one reading, a drift of the sim would be in all of them.
    readings = []  # (lag [s], published, elapsed [s])
    for _ in range(20):
        count = sim.published
        assert spin_until(executor, lambda count=count: sim.published > count, timeout=1.0)
        readings.append((sim.lag(), sim.published, time.monotonic() - start))
        assert sim.published == sim.stepper.period_count  # every period integrated was published
    lag, published, elapsed = min(readings)
    sim.timer.cancel()  # no more states: every one published must now arrive
    spin_until(executor, lambda: len(received) >= sim.published, timeout=5.0)
    spin_until(executor, lambda: False, timeout=0.2)  # whatever was still queued for the sim
    spin_until(executor, lambda: len(received) >= sim.published, timeout=5.0)
    health = sim.stepper.health
    stamps = np.array(received, dtype=np.int64)
    steps = np.diff(stamps)
    bad = np.flatnonzero(steps != PERIOD_NS)  # one sample per simulated period, exactly 2 ms apart
    lags_ms = sorted(round(r[0] * 1e3, 3) for r in readings)
    print(
        f"\nTIMING 500hz elapsed={elapsed:.4f} s lags={lags_ms} ms published={sim.published} "
        f"received={len(received)} bad_steps={bad.size} late_calls={health.late_calls} "
        f"caught_up={health.caught_up_periods} max_burst={health.max_burst}"
    )
    assert bad.size == 0, (
        f"{bad.size} steps != {PERIOD_NS} ns ({probe.count_publishers('/caster/state')} publishers): "
        + "; ".join(f"[{i}] {stamps[i]} -> [{i + 1}] {stamps[i + 1]}: {steps[i]} ns" for i in bad[:20])
    )
    assert stamps[0] == sim.clock_origin_ns + PERIOD_NS  # from the first period on
    assert len(received) == sim.published  # nothing lost, including the burst after the stall
    assert 60.0 <= elapsed < 61.0  # the harness's overshoot: measured 3-46 ms
    # No drift: the least late of the readings measured 0.47-1.95 ms with 0-2 CPU hogs beside the
    # test (single readings up to 11.5 ms here, 96 ms on a SingleThreadedExecutor); 5 ms is 2.5 periods.
    assert abs(lag) < 0.005, f"simulated time off wall time by {lag * 1e3:.2f} ms"
    expected = elapsed / 0.002  # 30,000 at 60.000 s
    assert abs(published - expected) <= 0.001 * 30_000, (published, expected)
    # The 50 ms stall alone makes 24 periods caught up; load only adds (measured 216-25,045).
    assert stalled and health.late_calls >= 1 and health.caught_up_periods >= 20
    status = sim.health_status()
    values = {kv.key: kv.value for kv in status.values}
    assert int(values["caught_up_periods"]) == health.caught_up_periods


def _run_kick(executor, probe, ns, duration=5.0):
    recorder = StateRecorder(probe, f"{ns}/caster/state")
    kick = probe.create_publisher(Float64, f"{ns}/caster/kick", 10)
    wall = time.monotonic()
    assert spin_until(executor, lambda: kick.get_subscription_count() > 0 and len(recorder.samples) > 10)
    print(f"\nTIMING kick {ns}: matched after {time.monotonic() - wall:.2f} s")
    kick.publish(Float64(data=KICK_RAD_PER_S))
    kick_ns, duration_ns = recorder.samples[-1][0], round(duration * 1e9)
    wall = time.monotonic()
    assert spin_until(
        executor, lambda: recorder.samples[-1][0] - kick_ns >= duration_ns, timeout=duration + 10
    )
    stamps, angle = recorder.arrays()
    keep = stamps >= kick_ns
    t = (stamps[keep] - kick_ns) * 1e-9  # s after the kick, from integer stamps
    print(
        f"\nTIMING kick {ns}: {duration} s simulated in {time.monotonic() - wall:.2f} s, {keep.sum()} samples"
    )
    return t, angle[keep]


def _assert_sustained(t, angle):
    tail = np.abs(angle[t > t[-1] - 1.0])
    assert tail.max() > 0.3, f"expected violent shimmy, tail amplitude {tail.max():.3f} rad"


def _assert_decays(t, angle):
    peak_i = int(np.argmax(np.abs(angle)))
    peak = abs(angle[peak_i])
    late = np.abs(angle[t >= t[peak_i] + DECAY_WITHIN_S])
    envelope = [
        round(float(np.abs(angle[(t >= k / 2) & (t < (k + 1) / 2)]).max(initial=0.0)), 4) for k in range(10)
    ]
    print(f"TIMING decay: peak {peak:.3f} rad at {t[peak_i]:.3f} s, envelope per 0.5 s {envelope}")
    assert late.size, f"peak {peak:.3f} rad at {t[peak_i]:.2f} s, run ends at {t[-1]:.2f} s"
    assert late.max() < 0.1 * peak, f"peak {peak:.3f} rad, {late.max():.4f} rad {DECAY_WITHIN_S} s later"


DAMPER_MODES = {
    "off": dict(mode="off"),
    "passive": dict(mode="passive", passive_damping=0.005),
    "scheduled": dict(mode="scheduled", schedule_file="takacs2005_trolley.yaml", towing_speed=5.0),
    "active": dict(mode="active", angle_gain=0.01, rate_gain=0.004),
}


@pytest.mark.parametrize("mode", list(DAMPER_MODES))
def test_closed_loop_in_one_process(make_package_node, package_executor, mode):
    # On the executor of the in-process graph: on a SingleThreadedExecutor under load the damper
    # took one state per wait cycle and answered 335-521 of 3500 (one CPU hog beside the test).
    ns = f"/loop_{mode}"
    sim = make_package_node(SimNode, namespace=ns, parameter_overrides=params(publish_clock=False))
    damper = make_package_node(DamperNode, namespace=ns, parameter_overrides=params(**DAMPER_MODES[mode]))
    probe = make_package_node("probe")
    t, angle = _run_kick(package_executor, probe, ns)
    print(f"TIMING damper answered {damper.commands_sent} states, sim published {sim.published}")
    if mode == "off":
        _assert_sustained(t, angle)
    else:
        _assert_decays(t, angle)
        # The loop is closed: the damper answers most of the 2500 states (its queue is 10 deep, so
        # under load it skips some). Measured 2468-2497 with one CPU hog beside the test, 1319-2232
        # with two; 500 (100 Hz) is the least that still counts as answering.
        assert damper.commands_sent > 500


def _ros_args(ns, **values):
    args = ["--ros-args", "-r", f"__ns:={ns}"]
    for k, v in values.items():
        args += ["-p", f"{k}:={v}"]
    return args


@pytest.mark.parametrize("mode", list(DAMPER_MODES))
def test_closed_loop_across_processes(make_package_node, package_executor, mode):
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
        # The probe keeps up with the 500 Hz states on this executor; on a SingleThreadedExecutor
        # under load it fell seconds behind, so the kick's stamp would be read too early.
        probe = make_package_node("probe")
        commands = []
        probe.create_subscription(WrenchStamped, f"{ns}/damper/torque_command", commands.append, 100)
        wall = time.monotonic()
        # Start-up of two Python processes (imports, the model's compiled kernel) and discovery:
        # measured 4.6-9.9 s with one CPU hog beside the test, up to 17.8 s with two.
        assert spin_until(package_executor, lambda: len(commands) > 10, timeout=60.0), "damper not answering"
        print(f"\nTIMING xloop start-up {time.monotonic() - wall:.2f} s")
        t, angle = _run_kick(package_executor, probe, ns)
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


def test_every_command_of_a_burst_reaches_the_sim_and_the_newest_is_applied(make_node, executor):
    """Commands published faster than the sim takes them are all taken, in order (none overwritten)."""
    sim = make_node(SimNode, parameter_overrides=params(publish_clock=False))
    probe = make_node("probe")
    cmd = probe.create_publisher(WrenchStamped, "damper/torque_command", 10)
    assert spin_until(executor, lambda: cmd.get_subscription_count() > 0)
    before = sim.commands_received
    for torque in (1e-4, 2e-4, 3e-4, 4e-4, 5e-4):  # no spin in between: all five wait for the sim
        msg = WrenchStamped()
        msg.wrench.torque.z = torque
        cmd.publish(msg)
    assert spin_until(executor, lambda: sim.commands_received == before + 5)
    assert sim._command_torque == pytest.approx(5e-4)  # the newest, as published
    values = {kv.key: kv.value for kv in sim.health_status().values}
    assert values["commands_received"] == str(before + 5)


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
    wall = time.monotonic()
    assert spin_until(executor, lambda: damper.controller.stale, timeout=2.0)
    stale_s = time.monotonic() - wall
    assert spin_until(executor, lambda: commands[-1].wrench.torque.z == 0.0, timeout=2.0)
    print(f"\nTIMING watchdog stale after {stale_s:.3f} s, command 0 after {time.monotonic() - wall:.3f} s")
    assert damper.health_status().level == DiagnosticStatus.WARN
    timer.reset()
    assert spin_until(executor, lambda: not damper.controller.stale and commands[-1].wrench.torque.z < 0)


def test_use_sim_time_node_follows_the_clock_at_five_times_real_time(make_node, executor):
    # At 100 Hz the pacing and the clock are those of 500 Hz, for a fifth of the CPU: at 500 Hz
    # (2500 periods per wall second) the test process alone needs most of a core, and 5 s of
    # simulated time took 2.8-3.1 s of wall time with two CPU hogs beside it (0.99-1.23 s with one).
    sim = make_node(SimNode, parameter_overrides=params(real_time_factor=5.0, publish_rate=100.0))
    follower = make_node("follower", parameter_overrides=params(use_sim_time=True))
    start = time.monotonic()
    assert spin_until(executor, lambda: sim.stepper.sim_time >= 5.0, timeout=10.0)
    wall = time.monotonic() - start
    print(f"\nTIMING rtf5 wall={wall:.3f} s for 5 s simulated, sim_time={sim.stepper.sim_time:.4f} s")
    # Paced at the factor: 1.0 s for 5 s simulated; 1.5 s would be 3.3 times real time, 5 s would
    # be a sim that ignores the factor.
    assert wall < 1.5, f"5 s of simulated time took {wall:.2f} s of wall time"
    # Stop stepping so the last /clock is known; a few may still be in flight to the follower, and
    # once delivered its clock must read exactly the sim's last stamp and never have run ahead of it.
    executor.remove_node(sim)
    sim_ns = sim.sim_stamp_ns()
    sim.destroy_node()  # no longer on the executor, so the fixture would not destroy it
    seen_ns = []

    def follower_at_sim_time():
        seen_ns.append(follower.get_clock().now().nanoseconds)
        return seen_ns[-1] == sim_ns

    assert spin_until(executor, follower_at_sim_time, timeout=2.0), (sim_ns - seen_ns[-1]) / 1e6
    assert max(seen_ns) <= sim_ns
    # The stamps count simulated time from the origin (5 s here, after 1 s of wall time), past 5 s by
    # at most the last catch-up burst (measured up to 276 periods, 0.55 s, with a CPU hog beside).
    past_ns = sim_ns - sim.clock_origin_ns - 5_000_000_000
    period_ns = 10_000_000  # 100 Hz
    assert 0 <= past_ns < sim.stepper.health.max_burst * period_ns, (past_ns, sim.stepper.health.max_burst)


def test_two_namespaced_sims_in_one_process_do_not_cross_talk(make_package_node, package_executor):
    # Two 500 Hz sims and a probe in one process: on a SingleThreadedExecutor under load the probe
    # took fewer than 200 states of /a in 10 s.
    executor = package_executor
    a = make_package_node(SimNode, namespace="/a", parameter_overrides=params(publish_clock=False))
    b = make_package_node(SimNode, namespace="/b", parameter_overrides=params(publish_clock=False))
    probe = make_package_node("probe")
    rec_a, rec_b = StateRecorder(probe, "/a/caster/state"), StateRecorder(probe, "/b/caster/state")
    kick = probe.create_publisher(Float64, "/a/caster/kick", 10)
    assert spin_until(executor, lambda: kick.get_subscription_count() == 1)
    assert spin_until(executor, lambda: rec_a.samples and rec_b.samples)
    kick.publish(Float64(data=1.0))
    assert spin_until(executor, lambda: len(rec_a.samples) > 200)
    assert np.abs(rec_a.arrays()[1]).max() > 1e-3
    assert np.abs(rec_b.arrays()[1]).max() == 0.0 and np.all(b.stepper.state == 0.0)
    assert a.get_fully_qualified_name() == "/a/shimmy_sim"
