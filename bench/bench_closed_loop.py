"""Benchmark: the closed loop state -> monitor -> damper (auto) -> torque applied, in one process and across.

One run (about 4-5 min) measures, prints and writes bench/results/closed_loop.json, at publish rates
500 Hz and 1 kHz. The graph: the trolley (rigid_caster / takacs2005_trolley, l = 0.05 m) at 2 m/s,
bistable on its map (the monitor says WARN), torque noise 1e-5 N m; monitor_node (its estimator's
sample rate = the publish rate, 20 estimates/s); damper_node in mode ``auto`` on the map's schedule
times SAFETY_FACTOR (small enough that a 15 rad/s kick starts shimmy, as test/test_damper_auto.py
arranges it), PD gains on ERROR, no slew limit in the way. The peer: the same graph without the
monitor, the damper in mode ``scheduled`` (the law auto applies on WARN), i.e. the path
bench_node_graph.py measures.

(a) Per state: sim publish -> sim receipt of the damper command answering it, and -> the period
    whose torque read takes it (applied); ``sim_loop_latency`` of bench_node_graph.py on a quiet
    window (no kick, the damper steady in ``scheduled``), auto graph vs peer graph.
(b) Escalation: KICKS kicks of 15 rad/s; each makes the monitor raise ERROR, the damper switch to
    ``active`` and the sim apply the first active torque. Measured: the damper's switch (in one
    process: the ERROR estimate's arrival at the damper, ``AutoEvent.time_s`` taken on entry to its
    callback; across processes: the stamp of the damper's /diagnostics message of the switch, taken
    in that callback) -> arrival at the sim of the first command of the new law -> the period that
    applies it. Which law a command came from is read off the wire (the command equals that law's
    torque at the state whose stamp it carries). Also: ERROR estimate at a probe -> applied, kick ->
    ERROR estimate (the monitor's detection), kick -> applied. Between kicks the monitor steps back
    to WARN (its rules' hold) and the damper to ``scheduled`` (its release hold).
CPU: the bench process (sim, monitor, damper, recorder and a probe on one EventsExecutor) over the
1 kHz quiet window, auto graph vs peer (ratio); target: under one core.

In one process: TimedSim (bench_node_graph.py), MonitorNode, DamperNode, RecorderNode (graph.py's
nodes; the recorder writes to a temp dir) and a probe on one EventsExecutor driven by
spin_once(timeout_sec=0.05) as runner.py drives it. Across processes: TimedSim and the probe here,
monitor_node and damper_node as ``python -m`` subprocesses on EventsExecutor (no recorder). Isolation:
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, ROS_DOMAIN_ID (default 88), ROS_LOG_DIR (a temp dir),
OPENBLAS_NUM_THREADS=1 here and in the subprocesses. Run: ``python bench/bench_closed_loop.py``.
"""

from __future__ import annotations

import bisect
import math
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("ROS_DOMAIN_ID", "88")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from bench_node_graph import (  # noqa: E402
    REPO,
    TimedSim,
    Window,
    node_command,
    node_processes,
    params,
    ros_session,
    sim_loop_latency,
    spin_for,
    spin_until,
    stamp_ns,
    stats_ms,
)
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from peer_compare import write_result  # noqa: E402
from rclpy.node import Node  # noqa: E402
from std_msgs.msg import Float64, Float64MultiArray  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from shimmy_ros.estimation.monitor import ESTIMATE_FIELDS  # noqa: E402
from shimmy_ros.maps.lookup import MapLookup  # noqa: E402
from shimmy_ros.models import create_model  # noqa: E402
from shimmy_ros.nodes.damper_node import DamperNode  # noqa: E402
from shimmy_ros.nodes.monitor_node import MonitorNode  # noqa: E402
from shimmy_ros.nodes.recorder_node import RecorderNode  # noqa: E402

RATES_HZ = (500.0, 1000.0)
MODEL, PARAMETER_SET, SPEED_M_S = "rigid_caster", "takacs2005_trolley", 2.0
SAFETY_FACTOR = 0.2  # the map's own 1.5 makes the kick decay: no escalation to time
KP, KD, TORQUE_LIMIT = 2.0, 0.1, 10.0  # active law [N m/rad], [N m s/rad], [N m]
KICK_RAD_S = 15.0  # twice the map's kick threshold here
KICKS = 6
QUIET_WINDOW_S = {500.0: 5.0, 1000.0: 10.0}  # 1 kHz is also the CPU window
WARMUP_S = 1.0
DETECT_TIMEOUT_S = 5.0  # kick -> switch to active
RECOVER_TIMEOUT_S = 20.0  # monitor back to WARN and damper back to scheduled
SETTLE_AFTER_RECOVERY_S = 0.5
SIM = {
    "model": MODEL,
    "parameter_set": PARAMETER_SET,
    "params.towing_speed": SPEED_M_S,
    "initial_caster_angle": 0.02,
    "torque_noise_std": 1e-5,
    "publish_clock": False,
}
DAMPER_AUTO = {
    "mode": "auto",
    "schedule_source": "map",
    "safety_factor": SAFETY_FACTOR,
    "angle_gain": KP,
    "rate_gain": KD,
    "torque_limit": TORQUE_LIMIT,
    "torque_rate_limit": 1e6,
    "auto_release_hold": 1.0,
    "auto_release_amplitude": 2e-3,
}
DAMPER_PEER = {**DAMPER_AUTO, "mode": "scheduled"}
LEVEL, AMPLITUDE = ESTIMATE_FIELDS.index("level"), ESTIMATE_FIELDS.index("amplitude_rad")
WARN, ERROR = 1, 2
SPIN = "constant"  # spin_once(timeout_sec=0.05), as runner.run_nodes


def scheduled_damping() -> float:
    """Return the scheduled law's damping [N m s/rad]: the map's required damping times SAFETY_FACTOR."""
    length = float(create_model(MODEL, PARAMETER_SET).p["caster_length"])
    need = MapLookup(MODEL, PARAMETER_SET, {}).query.at(towing_speed=SPEED_M_S, caster_length=length)
    return SAFETY_FACTOR * float(need["required_damping"])


class LawSim(TimedSim):
    """TimedSim that also keeps each published caster (angle, rate) and each command's torque by stamp."""

    def __init__(self, *args, **kwargs):
        self.state_of: dict[int, tuple[float, float]] = {}
        self.torque_of: dict[int, float] = {}
        self.arrivals: list[tuple[int, int, int]] = []  # (mono, real, stamp) of first arrivals, in order
        super().__init__(*args, **kwargs)
        self._caster = [name for name, _, _ in self._joint_idx].index("caster")

    def _publish(self) -> None:
        super()._publish()
        if self.stepper.running:
            msg = self._state_msg
            self.state_of[stamp_ns(msg.header.stamp)] = (
                msg.position[self._caster],
                msg.velocity[self._caster],
            )

    def _on_command(self, msg) -> None:
        stamp = stamp_ns(msg.header.stamp)
        new = stamp not in self.cmd_at
        super()._on_command(msg)
        if new:
            self.torque_of[stamp] = msg.wrench.torque.z
            self.arrivals.append((*self.cmd_at[stamp], stamp))


class Probe:
    """The monitor's estimates and the damper's auto switches as seen on the wire; kicks and resets."""

    def __init__(self, node: Node, ns: str):
        self.node = node
        self.estimates: list[tuple[int, int, int, float]] = []  # (mono, real, level, amplitude)
        self.switches: list[tuple[int, int, str]] = []  # (arrival mono, stamp [ns], message)
        node.create_subscription(Float64MultiArray, f"{ns}/monitor/estimate", self._on_estimate, 50)
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 50)
        self.damper_status = f"{ns}/shimmy_damper".lstrip("/")
        self.kick_pub = node.create_publisher(Float64, f"{ns}/caster/kick", 10)
        self.reset = node.create_client(Trigger, f"{ns}/shimmy_sim/reset")

    def _on_estimate(self, msg) -> None:
        mono, real = time.monotonic_ns(), time.time_ns()
        self.estimates.append((mono, real, int(msg.data[LEVEL]), float(msg.data[AMPLITUDE])))

    def _on_diag(self, msg) -> None:
        for s in msg.status:
            if s.message.startswith("auto: ") and s.name.lstrip("/").startswith(self.damper_status):
                self.switches.append((time.monotonic_ns(), stamp_ns(msg.header.stamp), s.message))

    def level(self) -> int | None:
        """Return the level of the last estimate (None before the first)."""
        return self.estimates[-1][2] if self.estimates else None

    def law(self) -> str:
        """Return the damper's law after its last switch ('scheduled' before any: auto starts there)."""
        return self.switches[-1][2].split(":")[1].split("->")[1].strip() if self.switches else "scheduled"


class Laws:
    """Tell the scheduled and the active law apart from a command's torque and its state."""

    def __init__(self, damping: float):
        self.damping = damping

    def of(self, torque: float, angle: float, rate: float) -> str | None:
        """Return the one law the torque equals at this state (None: neither, or both alike)."""
        active = min(max(-KP * angle - KD * rate, -TORQUE_LIMIT), TORQUE_LIMIT)
        fits = [
            name
            for name, value in (("scheduled", -self.damping * rate), ("active", active))
            if math.isclose(torque, value, rel_tol=1e-9, abs_tol=1e-15)
        ]
        return fits[0] if len(fits) == 1 else None


def first_applied(sim: LawSim, laws: Laws, law: str, after_mono_ns: int):
    """Return (stamp, arrival (mono, real), applied mono) of the first ``law`` command arriving later."""
    start = bisect.bisect_right(sim.arrivals, (after_mono_ns, math.inf, math.inf))
    for mono, real, stamp in sim.arrivals[start:]:
        state = sim.state_of.get(stamp)
        if state is not None and laws.of(sim.torque_of[stamp], *state) == law:
            i = bisect.bisect_left(sim.applied_at, mono)
            return (stamp, (mono, real), sim.applied_at[i]) if i < len(sim.applied_at) else None
    return None


def kick_once(executor, sim: LawSim, probe: Probe, laws: Laws, damper: DamperNode | None) -> dict:
    """Kick, wait for the switch to active and its first applied torque; return the chain's times."""
    n_switch, n_events = len(probe.switches), len(damper.auto_events) if damper else 0
    kick_mono, kick_real = time.monotonic_ns(), time.time_ns()
    probe.kick_pub.publish(Float64(data=KICK_RAD_S))

    def switched() -> bool:
        return any("-> active" in m for _, _, m in probe.switches[n_switch:])

    if not spin_until(executor, switched, DETECT_TIMEOUT_S, SPIN):
        return {"ok": False, "reason": f"no switch to active within {DETECT_TIMEOUT_S} s"}
    _, switch_real, message = next(s for s in probe.switches[n_switch:] if "-> active" in s[2])
    if damper is not None:  # exact: the ERROR estimate's arrival at the damper (callback entry)
        event = next(e for e in damper.auto_events[n_events:] if e.to_law == "active")
        switch_mono = round(event.time_s * 1e9)
        switch_real = kick_real + (switch_mono - kick_mono)
    else:  # the damper's own stamp (realtime) of its switch, mapped onto this process's monotonic clock
        switch_mono = kick_mono + (switch_real - kick_real)
    found = [None]

    def applied() -> bool:
        found[0] = first_applied(sim, laws, "active", switch_mono)
        return found[0] is not None

    if not spin_until(executor, applied, 1.0, SPIN):
        return {"ok": False, "reason": "no active command applied within 1 s of the switch"}
    _, (arr_mono, _), applied_mono = found[0]
    error_est = next((e for e in probe.estimates if e[0] > kick_mono and e[2] == ERROR), None)
    return {
        "ok": True,
        "message": message,
        "switch_to_applied_ns": applied_mono - switch_mono,
        "switch_to_sim_receipt_ns": arr_mono - switch_mono,
        "sim_receipt_to_applied_ns": applied_mono - arr_mono,
        "error_estimate_at_probe_to_applied_ns": applied_mono - error_est[0] if error_est else None,
        "kick_to_error_estimate_ns": error_est[0] - kick_mono if error_est else None,
        "kick_to_applied_ns": applied_mono - kick_mono,
    }


def recover(executor, sim: LawSim, probe: Probe) -> bool:
    """Wait until the monitor says WARN and the damper is back in scheduled; reset the sim if it stopped."""
    if not sim.stepper.running and probe.reset.wait_for_service(timeout_sec=1.0):
        probe.reset.call_async(Trigger.Request())
    ok = spin_until(
        executor, lambda: probe.level() == WARN and probe.law() == "scheduled", RECOVER_TIMEOUT_S, SPIN
    )
    spin_for(executor, SETTLE_AFTER_RECOVERY_S, SPIN)
    return ok and probe.level() == WARN and probe.law() == "scheduled"


def escalations(executor, sim, probe, laws, damper) -> dict:
    """KICKS kicks, each after recovery; the chain's latencies over the kicks that escalated."""
    runs, misses = [], []
    for _ in range(KICKS):
        if not recover(executor, sim, probe):
            misses.append(f"not back to WARN / scheduled within {RECOVER_TIMEOUT_S} s")
            continue
        run = kick_once(executor, sim, probe, laws, damper)
        (runs if run["ok"] else misses).append(run if run["ok"] else run["reason"])
    keys = [k for k in (runs[0] if runs else {}) if k.endswith("_ns")]
    out = {k[:-3]: stats_ms([r[k] for r in runs if r[k] is not None]) for k in keys}
    out.update(
        {
            "kicks": KICKS,
            "escalated": len(runs),
            "misses": misses,
            "switch_messages": sorted({r["message"] for r in runs}),
        }
    )
    return out


def quiet_window(executor, sim, window_s: float, counters, pids=None) -> tuple[dict, Window]:
    """Per-state loop latency and CPU over a window without kicks."""
    spin_for(executor, WARMUP_S, SPIN)
    with Window(pids, lambda: spin_for(executor, 0.2, SPIN)) as win:
        before = counters()
        spin_for(executor, window_s, SPIN)
        after = counters()
    spin_for(executor, 0.1, SPIN)  # the commands answering the window's last states
    out = {**win.summary(), "cpu_fraction_of_one_core": win.fraction()}
    for name in pids or {}:
        out[f"{name}_cpu_fraction_of_one_core"] = win.fraction(name)
    out.update({f"{k}_per_s": round((after[k] - before[k]) / win.wall, 2) for k in before})
    out.update(sim_loop_latency(sim, win))
    return out, win


def run_in_process(rate: float, with_monitor: bool, laws: Laws, tmp: Path) -> dict:
    """Run the in-process graph at ``rate``: quiet window, then (with the monitor) the kicks."""
    ns = f"/cl_in_{int(rate)}_{int(with_monitor)}"
    with ros_session("events") as (context, executor, add):
        sim = add(LawSim(context=context, namespace=ns, parameter_overrides=params(**SIM, publish_rate=rate)))
        monitor = None
        if with_monitor:
            estimator = {"estimator.sample_rate_hz": rate}
            monitor = add(MonitorNode(context=context, namespace=ns, parameter_overrides=params(**estimator)))
        damper = add(
            DamperNode(
                context=context,
                namespace=ns,
                parameter_overrides=params(**(DAMPER_AUTO if with_monitor else DAMPER_PEER)),
            )
        )
        bag = str(tmp / f"bag{ns.replace('/', '_')}")
        recorder = add(
            RecorderNode(
                context=context,
                namespace=ns,
                parameter_overrides=params(output_dir=bag),
                run_config=sim.run_config,
            )
        )
        probe = Probe(add(Node("closed_loop_probe", context=context, namespace=ns)), ns)
        ready = lambda: len(sim.cmd_at) > 100 and (probe.level() == WARN or not with_monitor)  # noqa: E731
        if not spin_until(executor, ready, 30.0, SPIN):
            raise RuntimeError(f"in-process {ns}: graph not answering (monitor level {probe.level()})")

        def counters():
            c = {"states": sim.published, "commands": damper.commands_sent, "recorded": recorder.received}
            if monitor is not None:
                c["monitor_states"] = monitor.states_received
            return c

        out, _ = quiet_window(executor, sim, QUIET_WINDOW_S[rate], counters)
        out["nodes"] = [n.get_name() for n in executor.get_nodes()]
        out["law_during_window"] = damper.effective_mode
        if with_monitor:
            out["escalation"] = escalations(executor, sim, probe, laws, damper)
    return out


def run_cross_process(rate: float, with_monitor: bool, laws: Laws) -> dict:
    """TimedSim and the probe here; monitor_node and damper_node as subprocesses."""
    ns, codes = f"/cl_x_{int(rate)}_{int(with_monitor)}", {}
    commands = {
        "damper": node_command(
            "shimmy_ros.nodes.damper_node", ns, **(DAMPER_AUTO if with_monitor else DAMPER_PEER)
        )
    }
    if with_monitor:
        commands["monitor"] = node_command(
            "shimmy_ros.nodes.monitor_node", ns, **{"estimator.sample_rate_hz": rate}
        )
    with (
        node_processes(commands, codes, "events") as procs,
        ros_session("events") as (context, executor, add),
    ):
        sim = add(LawSim(context=context, namespace=ns, parameter_overrides=params(**SIM, publish_rate=rate)))
        probe = Probe(add(Node("closed_loop_probe", context=context, namespace=ns)), ns)
        ready = lambda: len(sim.cmd_at) > 100 and (probe.level() == WARN or not with_monitor)  # noqa: E731
        if not spin_until(executor, ready, 40.0, SPIN):
            raise RuntimeError(f"cross-process {ns}: graph not answering (monitor level {probe.level()})")
        pids = {n: p.pid for n, p in procs.items()}
        out, _ = quiet_window(executor, sim, QUIET_WINDOW_S[rate], lambda: {"states": sim.published}, pids)
        if with_monitor:
            out["escalation"] = escalations(executor, sim, probe, laws, None)
    out["returncodes"] = codes
    return out


def p(run: dict, q: str, key: str = "publish_to_effect"):
    return run[key][f"{q}_ms"]


def ratio(a, b):
    return round(a / b, 3) if a is not None and b else None


def main() -> None:
    """Run every configuration once, print a summary and write bench/results/closed_loop.json."""
    start, load0 = time.monotonic(), os.getloadavg()
    laws = Laws(scheduled_damping())
    tmp = Path(tempfile.mkdtemp(prefix="shimmy_closed_loop_"))
    runs: dict = {}
    for placement, fn in (
        ("in_process", lambda r, m: run_in_process(r, m, laws, tmp)),
        ("cross_process", lambda r, m: run_cross_process(r, m, laws)),
    ):
        for rate in RATES_HZ:
            for graph, with_monitor in (("auto", True), ("peer", False)):
                print(f"{placement} {int(rate)} Hz {graph} ...", flush=True)
                runs[f"{placement}_{int(rate)}hz_{graph}"] = fn(rate, with_monitor)
    comparison = {}
    for placement in ("in_process", "cross_process"):
        for rate in RATES_HZ:
            auto, peer = runs[f"{placement}_{int(rate)}hz_auto"], runs[f"{placement}_{int(rate)}hz_peer"]
            esc = auto["escalation"]
            comparison[f"{placement}_{int(rate)}hz"] = {
                "per_state_applied_auto_over_peer": {
                    q: ratio(p(auto, q), p(peer, q)) for q in ("p50", "p99")
                },
                "switch_to_applied_over_per_state_applied_auto": {
                    q: ratio(p(esc, q, "switch_to_applied"), p(auto, q)) for q in ("p50", "p99")
                },
            }
    cpu_auto = runs["in_process_1000hz_auto"]["cpu_fraction_of_one_core"]
    cpu_peer = runs["in_process_1000hz_peer"]["cpu_fraction_of_one_core"]
    result = {
        "graph": {
            "sim": SIM,
            "damper_auto": DAMPER_AUTO,
            "damper_peer": DAMPER_PEER,
            "scheduled_damping_Nms_per_rad": laws.damping,
            "kick_rad_s": KICK_RAD_S,
            "executor": "EventsExecutor, spin_once(timeout_sec=0.05)",
            "ros_domain_id": os.environ["ROS_DOMAIN_ID"],
        },
        "definitions": {
            "publish_to_sim_receipt": "per state: sim publishes the state -> the sim receives the command "
            "stamped with it",
            "publish_to_effect": "per state: sim publishes the state -> the torque read of the period that "
            "takes that command (applied)",
            "switch_to_applied": "escalation: damper's switch to active (in one process the ERROR "
            "estimate's arrival at the damper; across processes the stamp of its /diagnostics switch "
            "message) -> the period applying the first command of the active law",
            "error_estimate_at_probe_to_applied": "the ERROR estimate's arrival at a probe in the sim's "
            "process -> that period",
            "kick_to_error_estimate": "kick published -> first ERROR estimate at the probe (detection)",
        },
        "runs": runs,
        "comparison": comparison,
        "cpu_1khz_in_process": {
            "graph_with_monitor": cpu_auto,
            "graph_without_monitor": cpu_peer,
            "ratio": ratio(cpu_auto, cpu_peer),
            "target_under_one_core_met": bool(cpu_auto < 1.0),
            "other_processes_cores": runs["in_process_1000hz_auto"]["other_processes_cores"],
        },
        "load_average_1min_start_end": [round(load0[0], 2), round(os.getloadavg()[0], 2)],
        "total_run_s": round(time.monotonic() - start, 1),
    }
    path = write_result("closed_loop", result)
    print_summary(result)
    print(f"written {path.relative_to(REPO)} in {result['total_run_s']} s")


def print_summary(r: dict) -> None:
    """Print the headline numbers."""

    def lat(d):
        return f"p50 {d['p50_ms']} / p99 {d['p99_ms']} / max {d['max_ms']} ms (n {d['n']})"

    for name, run in r["runs"].items():
        print(f"\n{name}: cpu {run['cpu_fraction_of_one_core']}, others {run['other_processes_cores']} cores")
        print(f"  state -> applied {lat(run['publish_to_effect'])}, answered {run['answered_fraction']}")
        esc = run.get("escalation")
        if esc:
            print(f"  escalated {esc['escalated']}/{esc['kicks']} {esc['misses']}")
            for key in ("switch_to_applied", "switch_to_sim_receipt", "error_estimate_at_probe_to_applied",
                        "kick_to_error_estimate"):  # fmt: skip
                if key in esc:
                    print(f"  {key}: {lat(esc[key])}")
    print(f"\ncomparison: {r['comparison']}")
    print(f"cpu 1 kHz in one process: {r['cpu_1khz_in_process']}")


if __name__ == "__main__":
    if "--quick" in sys.argv:  # a smoke run of the script itself, not a measurement
        KICKS, QUIET_WINDOW_S = 2, {500.0: 2.0, 1000.0: 2.0}
    sys.exit(main())
