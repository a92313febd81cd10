"""Benchmark: closed-loop latency, CPU per node and executor choice of the ROS 2 node graph.

One run measures, prints and writes bench/results/node_graph.json:

1. Loop latency, per caster state: wall time from the sim publishing the state to the sim receiving
   the damper command stamped with that state's stamp (damper mode passive, 0.005 N m s/rad).
   In one process the sim is a subclass of SimNode (``TimedSim``) that records ``time.time_ns()`` on
   entry to ``_publish`` (keyed by the state's stamp) and on entry to ``_on_command`` (keyed by the
   command's stamp); the node files are not touched. Also reported: the time until the command
   takes effect (the next period's torque read). Across processes sim_node and damper_node run as
   ``python -m`` subprocesses and a probe in this process subscribes to both topics: latency there is
   state stamp (simulated time = wall time at real_time_factor 1, the instant the period was due)
   -> command arrival at the probe. A second cross-process variant runs the instrumented sim in this
   process and only the damper as a subprocess, which measures exactly publish -> sim receipt.
2. CPU per node: utime+stime from /proc/<pid>/stat over a 10 s window of sim_node and of
   damper_node (separate processes, running together) at 200, 500 and 1000 Hz, and of the whole
   graph (``python -m shimmy_ros.nodes.graph``) at 1 kHz, with states counted by a probe and the
   sim's ``lag_s`` read from /diagnostics.
3. SingleThreadedExecutor (the peer) vs rclpy.experimental.EventsExecutor: in-process loop latency
   and CPU (time.process_time of this process) of the in-process graph at 1 kHz, each executor
   driven by spin_once in a loop; plus a short cProfile of the in-process graph on each.

Run: ``python bench/bench_node_graph.py`` (about 2.5 min). Set ROS_AUTOMATIC_DISCOVERY_RANGE,
ROS_DOMAIN_ID and ROS_LOG_DIR to isolate the run (defaults: loopback, domain 83, a temp dir).
"""

from __future__ import annotations

import cProfile
import io
import os
import pstats
import signal
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
# The working tree, not an installed copy, is what is benchmarked (here and in the subprocesses).
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "bench"))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_LOCALHOST_ONLY", None)
os.environ.setdefault("ROS_DOMAIN_ID", "83")
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="shimmy_bench_log_"))

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import WrenchStamped  # noqa: E402
from peer_compare import write_result  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.experimental import EventsExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from shimmy_ros.nodes.damper_node import DamperNode  # noqa: E402
from shimmy_ros.nodes.monitor_node import MonitorNode  # noqa: E402
from shimmy_ros.nodes.recorder_node import RecorderNode  # noqa: E402
from shimmy_ros.nodes.sim_node import SimNode  # noqa: E402

RATE_HZ = 1000.0  # loop-latency and executor runs
CPU_RATES_HZ = (200.0, 500.0, 1000.0)
WINDOW_S = 10.0  # CPU windows and in-process graph runs
PAIR_WINDOW_S = 5.0  # in-process sim + damper latency runs
INSTRUMENTED_WINDOW_S = 5.0
PROFILE_WINDOW_S = 3.0
WARMUP_S = 1.0
DAMPER = {"mode": "passive", "passive_damping": 0.005}
LATENCY_TARGET_MS = 2.0
COUNT_TOLERANCE = 0.001  # 10,000 +- 0.1 % states in 10 s at 1 kHz
LAG_LIMIT_PERIODS = 5  # the sim's own "behind real time" warning threshold
CLK_TCK = os.sysconf("SC_CLK_TCK")
EXECUTORS = {"single": SingleThreadedExecutor, "events": EventsExecutor}


def params(**values):
    """Return rclpy Parameters for ``parameter_overrides``."""
    return [Parameter(k, value=v) for k, v in values.items()]


def stamp_ns(stamp) -> int:
    """Return a builtin_interfaces/Time as integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def stats_ms(values_ns) -> dict:
    """Return n, p50, p99, max and mean [ms] of latencies given in ns."""
    v = np.asarray(values_ns, float) / 1e6
    if v.size == 0:
        return {"n": 0}
    return {
        "n": int(v.size),
        "p50_ms": round(float(np.percentile(v, 50)), 4),
        "p99_ms": round(float(np.percentile(v, 99)), 4),
        "max_ms": round(float(v.max()), 4),
        "mean_ms": round(float(v.mean()), 4),
    }


def ratio(a, b):
    """Return a / b rounded, or None when b is 0 or missing."""
    return round(a / b, 3) if a is not None and b else None


class TimedSim(SimNode):
    """SimNode that records when each state is published and when its command arrives and applies."""

    def __init__(self, *args, **kwargs):
        self.pub_wall: dict[int, int] = {}  # state stamp [ns] -> wall time of publication [ns]
        self.cmd_wall: dict[int, int] = {}  # command stamp [ns] -> wall time of first arrival [ns]
        self.applied_wall: list[int] = []  # wall time [ns] of each period's torque read
        super().__init__(*args, **kwargs)

    def _publish(self) -> None:
        self.pub_wall[self.sim_stamp_ns()] = time.time_ns()
        super()._publish()

    def _on_command(self, msg) -> None:
        now = time.time_ns()
        self.cmd_wall.setdefault(stamp_ns(msg.header.stamp), now)
        super()._on_command(msg)

    def _torque_for_period(self) -> float:
        self.applied_wall.append(time.time_ns())
        return super()._torque_for_period()


# ---------------------------------------------------------------------------- process helpers
def cpu_seconds(pid: int) -> float:
    """Return utime + stime [s] of process ``pid`` (all its threads) from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def node_command(module: str, ns: str, **values) -> list[str]:
    """Return the command line of ``python -m module`` in namespace ``ns`` with ``-p`` values."""
    cmd = [sys.executable, "-m", module, "--ros-args", "-r", f"__ns:={ns}"]
    for k, v in values.items():
        cmd += ["-p", f"{k}:={v}"]
    return cmd


@contextmanager
def node_processes(commands: dict[str, list[str]]):
    """Start the node subprocesses; always stop them (SIGINT, then kill after 10 s)."""
    env = dict(
        os.environ,
        PYTHONUNBUFFERED="1",
        PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]),
    )
    procs: dict[str, subprocess.Popen] = {}
    logs = {}
    try:
        for name, cmd in commands.items():
            logs[name] = tempfile.TemporaryFile(mode="w+")
            procs[name] = subprocess.Popen(
                cmd, cwd=REPO, env=env, stdout=logs[name], stderr=subprocess.STDOUT
            )
        yield procs
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for name, p in procs.items():
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=5)
            if p.returncode != 0:
                logs[name].seek(0)
                print(f"  [{name} exited {p.returncode}] {logs[name].read()[-2000:]}", file=sys.stderr)
            logs[name].close()
        node_processes.returncodes = {name: p.returncode for name, p in procs.items()}


@contextmanager
def ros_session(kind: str):
    """Yield (context, executor, add) for a fresh context; destroy everything afterwards."""
    context = Context()
    rclpy.init(args=[], context=context)
    executor = EXECUTORS[kind](context=context)
    nodes = []

    def add(node):
        executor.add_node(node)
        nodes.append(node)
        return node

    try:
        yield context, executor, add
    finally:
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown(timeout_sec=1.0)
        rclpy.try_shutdown(context=context)


def spin_until(executor, predicate, timeout: float) -> bool:
    """Spin until ``predicate()`` or ``timeout`` [s]; return the predicate."""
    deadline = time.monotonic() + timeout
    while not predicate():
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return predicate()
        executor.spin_once(timeout_sec=min(0.05, remaining))
    return True


def spin_for(executor, seconds: float) -> None:
    """Spin for ``seconds`` of wall time."""
    spin_until(executor, lambda: False, seconds)


class DiagnosticsProbe:
    """Keep (wall time, stamp, key-values) of the /diagnostics statuses whose name contains a node name."""

    def __init__(self, node, names: list[str]):
        self.samples: dict[str, list[tuple[int, int, dict]]] = {n: [] for n in names}
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on, 50)

    def _on(self, msg) -> None:
        now = time.time_ns()
        for status in msg.status:
            for name in self.samples:
                if status.name.startswith(name + ":"):
                    values = {kv.key: kv.value for kv in status.values}
                    self.samples[name].append((now, stamp_ns(msg.header.stamp), values))

    def in_window(self, name: str, w0: int, w1: int):
        """Return the samples of ``name`` that arrived in [w0, w1] (wall ns)."""
        return [s for s in self.samples[name] if w0 <= s[0] <= w1]

    def rate(self, name: str, key: str, w0: int, w1: int):
        """Return d(key)/d(stamp) [1/s] between the first and last status in the window."""
        s = self.in_window(name, w0, w1)
        if len(s) < 2:
            return None
        return round((float(s[-1][2][key]) - float(s[0][2][key])) / ((s[-1][1] - s[0][1]) / 1e9), 2)

    def max_lag(self, name: str, w0: int, w1: int):
        """Return the largest lag_s [s] the sim reported in the window."""
        lags = [float(s[2]["lag_s"]) for s in self.in_window(name, w0, w1)]
        return max(lags) if lags else None


# ---------------------------------------------------------------------------- latency analysis
def sim_loop_latency(sim: TimedSim, w0: int, w1: int) -> dict:
    """Loop latency of the states ``sim`` published in [w0, w1) (wall ns)."""
    keys = [k for k, t in sim.pub_wall.items() if w0 <= t < w1]
    matched = [k for k in keys if k in sim.cmd_wall]
    applied = np.array(sim.applied_wall, dtype=np.int64)
    pub = np.array([sim.pub_wall[k] for k in matched], dtype=np.int64)
    arrival = np.array([sim.cmd_wall[k] for k in matched], dtype=np.int64)
    stamps = np.array(matched, dtype=np.int64)
    idx = np.searchsorted(applied, arrival, side="right")
    ok = idx < applied.size
    effect = applied[idx[ok]] - pub[ok]
    return {
        "states_in_window": len(keys),
        "answered_fraction": round(len(matched) / len(keys), 5) if keys else None,
        "publish_to_sim_receipt": stats_ms(arrival - pub),
        "publish_to_effect": stats_ms(effect),
        "stamp_to_publish": stats_ms(pub - stamps),
        "stamp_to_sim_receipt": stats_ms(arrival - stamps),
    }


# ---------------------------------------------------------------------------- in-process runs
def run_in_process(kind: str, graph: bool, window: float, profile: bool = False) -> dict:
    """Sim + damper (and, for ``graph``, monitor and recorder) on one ``kind`` executor at 1 kHz."""
    label = f"{kind}_{'graph' if graph else 'pair'}{'_profile' if profile else ''}"
    ns = f"/inproc_{label}"
    with ros_session(kind) as (context, executor, add):
        sim = add(TimedSim(context=context, namespace=ns, parameter_overrides=params(publish_rate=RATE_HZ)))
        monitor = add(MonitorNode(context=context, namespace=ns)) if graph else None
        damper = add(DamperNode(context=context, namespace=ns, parameter_overrides=params(**DAMPER)))
        if graph:
            add(RecorderNode(context=context, namespace=ns))
        if not spin_until(executor, lambda: len(sim.cmd_wall) > 100, timeout=15.0):
            raise RuntimeError(f"{label}: damper not answering")
        spin_for(executor, WARMUP_S)
        h = sim.stepper.health
        health0 = (h.late_calls, h.caught_up_periods)
        received0 = monitor.received if graph else 0
        sent0 = damper.commands_sent
        profiler = cProfile.Profile() if profile else None
        w0, c0 = time.time_ns(), time.process_time()
        if profiler:
            profiler.enable()
        spin_for(executor, window)
        if profiler:
            profiler.disable()
        w1, c1 = time.time_ns(), time.process_time()
        lag = sim.lag()
        received = monitor.received - received0 if graph else None
        sent = damper.commands_sent - sent0
        spin_for(executor, 0.1)  # collect the commands answering the last states of the window
        wall = (w1 - w0) / 1e9
        out = {
            "executor": kind,
            "nodes": [n.get_name() for n in executor.get_nodes()],
            "window_s": round(wall, 3),
            "cpu_fraction_of_one_core": round((c1 - c0) / wall, 4),
            "states_per_s": round(sum(1 for t in sim.pub_wall.values() if w0 <= t < w1) / wall, 2),
            "monitor_states_received": received,
            "damper_commands_per_s": round(sent / wall, 2),
            "sim_lag_at_end_s": round(lag, 6),
            "late_timer_calls": h.late_calls - health0[0],
            "caught_up_periods": h.caught_up_periods - health0[1],
            **sim_loop_latency(sim, w0, w1),
        }
    if profiler:
        out["profile"] = profile_summary(profiler, window)
    return out


def profile_summary(profiler: cProfile.Profile, window: float, top: int = 15) -> dict:
    """Top functions by own time and by cumulative time, per second of the window."""
    stats = pstats.Stats(profiler, stream=io.StringIO())
    rows = []
    for (file, line, func), (cc, nc, tt, ct, _) in stats.stats.items():
        where = f"{Path(file).name}:{line}({func})" if line else func
        rows.append(
            {
                "function": where,
                "calls_per_s": round(nc / window),
                "tottime_ms_per_s": round(tt / window * 1e3, 2),
                "cumtime_ms_per_s": round(ct / window * 1e3, 2),
            }
        )
    by_tot = sorted(rows, key=lambda r: -r["tottime_ms_per_s"])[:top]
    by_cum = sorted(rows, key=lambda r: -r["cumtime_ms_per_s"])[:top]
    return {"window_s": window, "top_tottime": by_tot, "top_cumtime": by_cum}


def run_instrumented_cross_process(window: float) -> dict:
    """TimedSim in this process (SingleThreadedExecutor), damper_node as a subprocess, 1 kHz."""
    ns = "/xinst"
    with node_processes({"damper": node_command("shimmy_ros.nodes.damper_node", ns, **DAMPER)}):
        with ros_session("single") as (context, executor, add):
            sim = add(
                TimedSim(context=context, namespace=ns, parameter_overrides=params(publish_rate=RATE_HZ))
            )
            if not spin_until(executor, lambda: len(sim.cmd_wall) > 100, timeout=20.0):
                raise RuntimeError("instrumented cross-process: damper not answering")
            spin_for(executor, WARMUP_S)
            w0 = time.time_ns()
            spin_for(executor, window)
            w1 = time.time_ns()
            spin_for(executor, 0.1)
            out = {
                "executor_of_sim": "single",
                "window_s": round((w1 - w0) / 1e9, 3),
                **sim_loop_latency(sim, w0, w1),
            }
    out["returncodes"] = node_processes.returncodes
    return out


# ---------------------------------------------------------------------------- cross-process runs
def run_cross_process_latency(window: float) -> dict:
    """sim_node and damper_node subprocesses at 1 kHz; a probe (EventsExecutor) sees both topics."""
    ns = "/xproc"
    commands = {
        "sim": node_command("shimmy_ros.nodes.sim_node", ns, publish_rate=RATE_HZ),
        "damper": node_command("shimmy_ros.nodes.damper_node", ns, **DAMPER),
    }
    with node_processes(commands) as procs, ros_session("events") as (context, executor, add):
        probe = add(Node("latency_probe", context=context))
        state_at, cmd_at = {}, {}
        probe.create_subscription(
            JointState,
            f"{ns}/caster/state",
            lambda m: state_at.setdefault(stamp_ns(m.header.stamp), time.time_ns()),
            QoSProfile(depth=1000),
        )
        probe.create_subscription(
            WrenchStamped,
            f"{ns}/damper/torque_command",
            lambda m: cmd_at.setdefault(stamp_ns(m.header.stamp), time.time_ns()),
            QoSProfile(depth=1000),
        )
        if not spin_until(executor, lambda: len(cmd_at) > 100, timeout=30.0):
            raise RuntimeError("cross-process: damper not answering")
        spin_for(executor, WARMUP_S)
        cpu0 = {n: cpu_seconds(p.pid) for n, p in procs.items()}
        w0 = time.time_ns()
        spin_for(executor, window)
        w1 = time.time_ns()
        cpu1 = {n: cpu_seconds(p.pid) for n, p in procs.items()}
        spin_for(executor, 0.1)
        keys = [k for k, t in state_at.items() if w0 <= t < w1]
        matched = np.array([k for k in keys if k in cmd_at], dtype=np.int64)
        cmd = np.array([cmd_at[k] for k in matched], dtype=np.int64)
        state = np.array([state_at[k] for k in matched], dtype=np.int64)
        wall = (w1 - w0) / 1e9
        out = {
            "method": "state stamp (sim time = wall time of the instant the period was due, rtf 1) -> "
            "arrival at the probe of the command carrying that stamp; includes the sim's timer "
            "lateness, its integration and publish, sim->damper transport, the damper callback and "
            "publish, damper->probe transport and the probe's own dispatch (EventsExecutor), but not "
            "the sim's dispatch of the command",
            "window_s": round(wall, 3),
            "states_at_probe_per_s": round(len(keys) / wall, 2),
            "answered_fraction": round(matched.size / len(keys), 5) if keys else None,
            "stamp_to_command_at_probe": stats_ms(cmd - matched),
            "stamp_to_state_at_probe": stats_ms(state - matched),
            "state_at_probe_to_command_at_probe": stats_ms(cmd - state),
            "cpu_fraction_of_one_core_with_probe": {n: round((cpu1[n] - cpu0[n]) / wall, 4) for n in procs},
        }
    out["returncodes"] = node_processes.returncodes
    return out


def run_cpu_per_node(rate: float, window: float) -> dict:
    """CPU of sim_node and damper_node subprocesses running together at ``rate`` [Hz]."""
    ns = f"/cpu{int(rate)}"
    commands = {
        "sim": node_command("shimmy_ros.nodes.sim_node", ns, publish_rate=rate),
        "damper": node_command("shimmy_ros.nodes.damper_node", ns, **DAMPER),
    }
    with node_processes(commands) as procs, ros_session("events") as (context, executor, add):
        probe = add(Node("cpu_probe", context=context))
        diag = DiagnosticsProbe(probe, [f"{ns}/shimmy_sim", f"{ns}/shimmy_damper"])
        seen = []
        sub = probe.create_subscription(WrenchStamped, f"{ns}/damper/torque_command", seen.append, 10)
        if not spin_until(executor, lambda: len(seen) > 20, timeout=30.0):
            raise RuntimeError(f"cpu {rate} Hz: damper not answering")
        probe.destroy_subscription(sub)  # only /diagnostics (1 Hz) is watched during the window
        spin_for(executor, WARMUP_S)
        cpu0 = {n: cpu_seconds(p.pid) for n, p in procs.items()}
        w0 = time.time_ns()
        spin_for(executor, window)
        w1 = time.time_ns()
        cpu1 = {n: cpu_seconds(p.pid) for n, p in procs.items()}
        wall = (w1 - w0) / 1e9
        out = {
            "publish_rate_hz": rate,
            "window_s": round(wall, 3),
            "cpu_fraction_of_one_core": {n: round((cpu1[n] - cpu0[n]) / wall, 4) for n in procs},
            "sim_periods_per_s": diag.rate(f"{ns}/shimmy_sim", "periods", w0, w1),
            "damper_commands_per_s": diag.rate(f"{ns}/shimmy_damper", "commands_sent", w0, w1),
            "sim_max_lag_s": diag.max_lag(f"{ns}/shimmy_sim", w0, w1),
        }
    out["returncodes"] = node_processes.returncodes
    return out


def run_graph_process(window: float) -> dict:
    """``python -m shimmy_ros.nodes.graph`` at 1 kHz: CPU, states counted by a probe, lag_s."""
    ns = "/gproc"
    cmd = node_command("shimmy_ros.nodes.graph", ns, publish_rate=RATE_HZ)
    with node_processes({"graph": cmd}) as procs, ros_session("events") as (context, executor, add):
        probe = add(Node("graph_probe", context=context))
        diag = DiagnosticsProbe(probe, [f"{ns}/shimmy_sim", f"{ns}/shimmy_monitor", f"{ns}/shimmy_damper"])
        arrivals, stamps = [], []

        def on_state(msg):
            arrivals.append(time.time_ns())
            stamps.append(stamp_ns(msg.header.stamp))

        probe.create_subscription(JointState, f"{ns}/caster/state", on_state, QoSProfile(depth=1000))
        if not spin_until(executor, lambda: len(arrivals) > 100, timeout=30.0):
            raise RuntimeError("graph process: no states")
        spin_for(executor, WARMUP_S)
        pid = procs["graph"].pid
        cpu0, w0 = cpu_seconds(pid), time.time_ns()
        spin_for(executor, window)
        cpu1, w1 = cpu_seconds(pid), time.time_ns()
        wall = (w1 - w0) / 1e9
        arr = np.array(arrivals, dtype=np.int64)
        st = np.array(stamps, dtype=np.int64)
        inside = (arr >= w0) & (arr < w1)
        expected = RATE_HZ * wall
        count = int(inside.sum())
        lag = diag.max_lag(f"{ns}/shimmy_sim", w0, w1)
        lags = [float(s[2]["lag_s"]) for s in diag.in_window(f"{ns}/shimmy_sim", w0, w1)]
        period_ns = round(1e9 / RATE_HZ)
        sim_in_window = diag.in_window(f"{ns}/shimmy_sim", w0, w1)
        out = {
            "command": " ".join(["python"] + cmd[1:]),
            "window_s": round(wall, 3),
            "cpu_fraction_of_one_core": round((cpu1 - cpu0) / wall, 4),
            "states_received_by_probe": count,
            "states_expected": round(expected),
            "count_error_fraction": round(count / expected - 1, 5),
            "missing_stamps_in_window": int(np.sum(np.diff(st[inside]) // period_ns - 1))
            if count > 1
            else None,
            "sim_lag_s_values": lags,
            "sim_max_lag_s": lag,
            "late_timer_calls_in_window": (
                int(sim_in_window[-1][2]["late_callbacks"]) - int(sim_in_window[0][2]["late_callbacks"])
                if len(sim_in_window) > 1
                else None
            ),
            "monitor_states_per_s": diag.rate(f"{ns}/shimmy_monitor", "states_received", w0, w1),
            "damper_commands_per_s": diag.rate(f"{ns}/shimmy_damper", "commands_sent", w0, w1),
        }
        out["sustained_1khz"] = bool(
            abs(out["count_error_fraction"]) <= COUNT_TOLERANCE
            and lag is not None
            and lag < LAG_LIMIT_PERIODS / RATE_HZ
        )
    out["returncodes"] = node_processes.returncodes
    return out


# ---------------------------------------------------------------------------- main
def main() -> None:
    """Run every measurement once, print a summary and write bench/results/node_graph.json."""
    start = time.monotonic()
    load0 = os.getloadavg()
    result: dict = {"rate_hz": RATE_HZ, "damper": DAMPER, "ros_domain_id": os.environ["ROS_DOMAIN_ID"]}

    print("in-process sim + damper (loop latency) ...", flush=True)
    pair = {kind: run_in_process(kind, graph=False, window=PAIR_WINDOW_S) for kind in EXECUTORS}
    print("in-process graph (sim, monitor, damper, recorder) ...", flush=True)
    graph = {kind: run_in_process(kind, graph=True, window=WINDOW_S) for kind in EXECUTORS}
    print("cProfile of the in-process graph ...", flush=True)
    profiles = {
        kind: run_in_process(kind, graph=True, window=PROFILE_WINDOW_S, profile=True) for kind in EXECUTORS
    }
    print("cross-process latency (probe) ...", flush=True)
    cross = run_cross_process_latency(WINDOW_S)
    print("cross-process latency (instrumented sim in this process, damper subprocess) ...", flush=True)
    cross_inst = run_instrumented_cross_process(INSTRUMENTED_WINDOW_S)
    cpu = {}
    for rate in CPU_RATES_HZ:
        print(f"CPU per node at {rate:g} Hz ...", flush=True)
        cpu[f"{int(rate)}hz"] = run_cpu_per_node(rate, WINDOW_S)
    print("whole graph process at 1 kHz ...", flush=True)
    graph_proc = run_graph_process(WINDOW_S)

    def p99(run, key="publish_to_sim_receipt"):
        return run[key].get("p99_ms")

    def p50(run, key="publish_to_sim_receipt"):
        return run[key].get("p50_ms")

    comparison = {
        "peer": "SingleThreadedExecutor; ratios are EventsExecutor / SingleThreadedExecutor",
        "pair_latency_p50_ratio": ratio(p50(pair["events"]), p50(pair["single"])),
        "pair_latency_p99_ratio": ratio(p99(pair["events"]), p99(pair["single"])),
        "graph_latency_p50_ratio": ratio(p50(graph["events"]), p50(graph["single"])),
        "graph_latency_p99_ratio": ratio(p99(graph["events"]), p99(graph["single"])),
        "graph_cpu_ratio": ratio(
            graph["events"]["cpu_fraction_of_one_core"], graph["single"]["cpu_fraction_of_one_core"]
        ),
    }
    targets = {
        "p99_loop_latency_below_2ms_in_one_process": {
            f"{cfg}_{kind}": {"p99_ms": p99(runs[kind]), "met": bool(p99(runs[kind]) < LATENCY_TARGET_MS)}
            for cfg, runs in (("pair", pair), ("graph", graph))
            for kind in EXECUTORS
        },
        "graph_1khz_sustained_under_one_core": {
            "graph_process_single": {
                "cpu_fraction": graph_proc["cpu_fraction_of_one_core"],
                "sustained": graph_proc["sustained_1khz"],
                "met": bool(graph_proc["sustained_1khz"] and graph_proc["cpu_fraction_of_one_core"] < 1.0),
            },
            **{
                f"in_process_graph_{kind}": {
                    "cpu_fraction": graph[kind]["cpu_fraction_of_one_core"],
                    "states_per_s": graph[kind]["states_per_s"],
                    "met": bool(
                        graph[kind]["cpu_fraction_of_one_core"] < 1.0
                        and abs(graph[kind]["states_per_s"] / RATE_HZ - 1) <= COUNT_TOLERANCE
                        and abs(graph[kind]["sim_lag_at_end_s"]) < LAG_LIMIT_PERIODS / RATE_HZ
                    ),
                }
                for kind in EXECUTORS
            },
        },
    }
    result.update(
        {
            "in_process_pair": pair,
            "in_process_graph": graph,
            "cross_process_probe": cross,
            "cross_process_instrumented_sim": cross_inst,
            "cpu_per_node": cpu,
            "graph_process": graph_proc,
            "executor_comparison": comparison,
            "targets": targets,
            "profiles": {kind: profiles[kind]["profile"] for kind in EXECUTORS},
            "profile_runs_cpu_fraction_with_profiler": {
                k: profiles[k]["cpu_fraction_of_one_core"] for k in EXECUTORS
            },
            "load_average_1min_start_end": [round(load0[0], 2), round(os.getloadavg()[0], 2)],
            "total_run_s": round(time.monotonic() - start, 1),
        }
    )
    path = write_result("node_graph", result)
    print_summary(result)
    print(f"written {path.relative_to(REPO)} in {result['total_run_s']} s")


def print_summary(r: dict) -> None:
    """Print the headline numbers."""

    def lat(d):
        return f"p50 {d.get('p50_ms')} / p99 {d.get('p99_ms')} / max {d.get('max_ms')} ms (n {d.get('n')})"

    print("\nloop latency, publish -> sim receipt of the answering command:")
    for cfg in ("in_process_pair", "in_process_graph"):
        for kind, run in r[cfg].items():
            print(
                f"  {cfg:17s} {kind:6s} {lat(run['publish_to_sim_receipt'])}; to effect {lat(run['publish_to_effect'])}; answered {run['answered_fraction']}"
            )
    ci = r["cross_process_instrumented_sim"]
    print(
        f"  cross-process (sim here, damper subprocess) {lat(ci['publish_to_sim_receipt'])}; stamp->receipt {lat(ci['stamp_to_sim_receipt'])}"
    )
    cp = r["cross_process_probe"]
    print(f"  cross-process probe stamp -> command at probe {lat(cp['stamp_to_command_at_probe'])}")
    print(
        f"    stamp -> state at probe {lat(cp['stamp_to_state_at_probe'])}; state -> command at probe {lat(cp['state_at_probe_to_command_at_probe'])}"
    )
    print("\nCPU fraction of one core (10 s windows):")
    for key, run in r["cpu_per_node"].items():
        print(
            f"  {key:7s} sim {run['cpu_fraction_of_one_core']['sim']}  damper {run['cpu_fraction_of_one_core']['damper']}  periods/s {run['sim_periods_per_s']}  commands/s {run['damper_commands_per_s']}  max lag {run['sim_max_lag_s']} s"
        )
    g = r["graph_process"]
    print(
        f"  graph process 1 kHz: cpu {g['cpu_fraction_of_one_core']}, states {g['states_received_by_probe']} / {g['states_expected']}, max lag_s {g['sim_max_lag_s']}, sustained {g['sustained_1khz']}"
    )
    for kind, run in r["in_process_graph"].items():
        print(
            f"  in-process graph {kind}: cpu {run['cpu_fraction_of_one_core']}, states/s {run['states_per_s']}, lag at end {run['sim_lag_at_end_s']} s"
        )
    print(f"\nEventsExecutor / Single: {r['executor_comparison']}")
    print(f"targets: {r['targets']}")
    for kind, prof in r["profiles"].items():
        print(f"\ncProfile {kind} graph, top own time [ms per s of wall]:")
        for row in prof["top_tottime"][:10]:
            print(f"  {row['tottime_ms_per_s']:8.2f} {row['calls_per_s']:7d}/s  {row['function']}")


if __name__ == "__main__":
    main()
