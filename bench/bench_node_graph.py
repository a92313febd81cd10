"""Benchmark: closed-loop latency, CPU per node and executor choice of the ROS 2 node graph.

One run (about 3.5 min) measures, prints and writes bench/results/node_graph.json. Publish rate
1 kHz unless stated, damper mode passive (0.005 N m s/rad), sim_node defaults otherwise.

1. Loop latency, per caster state: wall time from the sim publishing the state to the sim receiving
   the damper command stamped with that state's stamp. The sim is ``TimedSim``, a subclass of SimNode
   (the node files are not touched) recording the monotonic clock (intervals, windows) and the
   realtime clock (compared with stamps) on entry to ``_publish`` (keyed by the state's stamp), on
   entry to ``_on_command`` (keyed by the command's stamp) and at each period's torque read (when
   the command takes effect). In one process: sim + damper, and the
   whole graph (sim, monitor, damper, recorder, as graph.py), on one executor. Across processes:
   (a) TimedSim here and damper_node as a subprocess, the exact publish -> receipt measure; (b)
   sim_node and damper_node as ``python -m`` subprocesses and a probe here on both topics: state
   stamp (simulated time = wall time the period was due, at real_time_factor 1) -> arrival of the
   command at the probe.
2. CPU per node: utime+stime from /proc/<pid>/stat over 10 s windows of sim_node and damper_node
   (separate processes running together) at 200, 500 and 1000 Hz, and of the whole graph
   (``python -m shimmy_ros.nodes.graph -p publish_rate:=1000.0``), with states counted by a probe,
   the sim's ``lag_s`` and the monitor's and damper's counters read from /diagnostics.
3. SingleThreadedExecutor (the peer) vs rclpy.experimental.EventsExecutor, everywhere above: in this
   process Single is driven by spin_once() without a timeout (what ``executor.spin()`` does) and
   EventsExecutor by spin_once(timeout_sec=0.05); subprocesses get $SHIMMY_ROS_EXECUTOR (read by
   runner.make_executor). Then a short cProfile of the in-process graph on each executor.

Every window also records the CPU used by all other processes (other_processes_cores): other work
on the machine competes with the nodes. Run: ``python bench/bench_node_graph.py``. Isolation:
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, ROS_DOMAIN_ID (default 83), ROS_LOG_DIR (default a temp dir).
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
from rclpy.experimental import EventsExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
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
SHORT_WINDOW_S = 5.0  # in-process sim + damper, instrumented cross-process
PROFILE_WINDOW_S = 3.0
WARMUP_S = 1.0
SETTLE_S = 0.2  # spin between a window's process scan and its start
SPIN_TIMEOUT_S = 0.05  # constant, so SingleThreadedExecutor reuses its ready-callback generator
DAMPER = {"mode": "passive", "passive_damping": 0.005}
LATENCY_TARGET_MS = 2.0
COUNT_TOLERANCE = 0.001  # 10,000 +- 0.1 % states in 10 s at 1 kHz
LAG_LIMIT_PERIODS = 5  # the sim's own "behind real time" warning threshold
CLK_TCK = os.sysconf("SC_CLK_TCK")
EXECUTORS = {"single": SingleThreadedExecutor, "events": EventsExecutor}
# Single is driven like executor.spin() (graph.py); EventsExecutor with a timeout (its spin() never returns).
DEFAULT_SPIN = {"single": "none", "events": "constant"}
SPIN_MODES = {
    "none": "spin_once() without a timeout, as executor.spin()",
    "constant": f"spin_once(timeout_sec={SPIN_TIMEOUT_S})",
}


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
        return {"n": 0, "p50_ms": None, "p99_ms": None, "max_ms": None, "mean_ms": None}
    return {
        "n": int(v.size),
        "p50_ms": round(float(np.percentile(v, 50)), 4),
        "p99_ms": round(float(np.percentile(v, 99)), 4),
        "max_ms": round(float(v.max()), 4),
        "mean_ms": round(float(v.mean()), 4),
    }


def ratio(a, b):
    """Return a / b rounded, or None when either is missing or b is 0."""
    return round(a / b, 3) if a is not None and b else None


def within(value, expected) -> bool:
    """Return whether ``value`` is within COUNT_TOLERANCE of ``expected``."""
    return value is not None and abs(value / expected - 1) <= COUNT_TOLERANCE


def now_ns() -> tuple[int, int]:
    """Return (monotonic, realtime) [ns]: monotonic for intervals and windows, realtime against stamps."""
    return time.monotonic_ns(), time.time_ns()


class TimedSim(SimNode):
    """SimNode that records when each state is published and when its command arrives and applies."""

    def __init__(self, *args, **kwargs):
        self.pub_at: dict[int, tuple[int, int]] = {}  # state stamp [ns] -> now_ns() at publication
        self.cmd_at: dict[int, tuple[int, int]] = {}  # command stamp [ns] -> now_ns() at first arrival
        self.applied_at: list[int] = []  # monotonic [ns] of each period's torque read
        super().__init__(*args, **kwargs)

    def _publish(self) -> None:
        self.pub_at[self.sim_stamp_ns()] = now_ns()
        super()._publish()

    def _on_command(self, msg) -> None:
        now = now_ns()
        self.cmd_at.setdefault(stamp_ns(msg.header.stamp), now)
        super()._on_command(msg)

    def _torque_for_period(self) -> float:
        self.applied_at.append(time.monotonic_ns())
        return super()._torque_for_period()


# ---------------------------------------------------------------------------- measurement helpers
def cpu_seconds(pid: int) -> float:
    """Return utime + stime [s] of process ``pid`` (all its threads) from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def all_processes_cpu() -> dict[int, float]:
    """Return utime + stime [s] of every process on the machine, by pid (those readable now)."""
    out = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            out[int(stat.parent.name)] = cpu_seconds(int(stat.parent.name))
        except (OSError, ValueError, IndexError):
            pass
    return out


class Window:
    """Wall time and CPU over a window: this process, the named processes and everything else.

    "Everything else" (other_processes_cores) sums the CPU of all other processes alive at both ends
    of the window: the competition for the machine's cores. (Per-process accounting is used
    because /proc/stat's tick-sampled totals were seen to under-count on this VM.)
    """

    def __init__(self, pids: dict[str, int] | None = None, settle=None):
        """``settle()`` runs between the (slow, ~10 ms) process scan and the start of the window."""
        self.pids = pids or {}
        self.settle = settle

    def __enter__(self):
        self.s0 = time.monotonic_ns()
        self.all = all_processes_cpu()
        if self.settle is not None:
            self.settle()  # let the executor catch up with what arrived during the scan
        self.proc = {n: cpu_seconds(p) for n, p in self.pids.items()}
        self.cpu = time.process_time()
        self.m0, self.r0 = now_ns()
        return self

    def __exit__(self, *exc):
        self.m1, self.r1 = now_ns()
        self.cpu = time.process_time() - self.cpu
        self.proc = {n: cpu_seconds(p) - self.proc[n] for n, p in self.pids.items()}
        after = all_processes_cpu()
        mine = {os.getpid(), *self.pids.values()}
        other = sum(after[p] - t for p, t in self.all.items() if p in after and p not in mine)
        self.other_cores = other / ((time.monotonic_ns() - self.s0) / 1e9)

    @property
    def wall(self) -> float:
        """Window length [s] (monotonic clock)."""
        return (self.m1 - self.m0) / 1e9

    def inside(self, mono_ns) -> bool:
        """Return whether a monotonic time [ns] lies in the window."""
        return self.m0 <= mono_ns < self.m1

    def summary(self) -> dict:
        """Window length, realtime-vs-monotonic rate and the cores used by other processes."""
        return {
            "window_s": round(self.wall, 3),
            # Stamps are realtime-based: a realtime clock slewed against monotonic biases stamp -> X.
            "realtime_minus_monotonic_ppm": round(((self.r1 - self.r0) / (self.m1 - self.m0) - 1) * 1e6, 1),
            "other_processes_cores": round(self.other_cores, 3),
            "machine_cores": os.cpu_count(),
        }

    def fraction(self, name: str | None = None) -> float:
        """CPU fraction of one core of this process (``None``) or of the process ``name``."""
        return round((self.cpu if name is None else self.proc[name]) / self.wall, 4)


def node_command(module: str, ns: str, **values) -> list[str]:
    """Return the command line of ``python -m module`` in namespace ``ns`` with ``-p`` values."""
    cmd = [sys.executable, "-m", module, "--ros-args", "-r", f"__ns:={ns}"]
    for k, v in values.items():
        cmd += ["-p", f"{k}:={v}"]
    return cmd


@contextmanager
def node_processes(commands: dict[str, list[str]], returncodes: dict, executor: str):
    """Start the node subprocesses on ``executor`` (runner.make_executor's $SHIMMY_ROS_EXECUTOR).

    They are always stopped (SIGINT, then kill after 10 s); exit statuses go into ``returncodes``.
    """
    env = dict(os.environ, PYTHONUNBUFFERED="1", SHIMMY_ROS_EXECUTOR=executor)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), os.environ.get("PYTHONPATH")) if p)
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
            returncodes[name] = p.returncode
            if p.returncode != 0:
                logs[name].seek(0)
                tail = logs[name].read().strip().splitlines()[-1:]
                print(f"  [{name} exited {p.returncode} on SIGINT: {tail}]", file=sys.stderr)
                returncodes[f"{name}_error"] = tail[0] if tail else ""
            logs[name].close()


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


def spin_until(executor, predicate, timeout: float, mode: str = "constant") -> bool:
    """Spin until ``predicate()`` or ``timeout`` [s]; return the predicate.

    ``mode`` is how spin_once is called: "none" without a timeout (what executor.spin() does; only
    for graphs with a 1 kHz timer, which always wakes it) or "constant" with SPIN_TIMEOUT_S.
    """
    deadline = time.monotonic() + timeout
    while not predicate():
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return predicate()
        if mode == "none":
            executor.spin_once()
        else:
            executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
    return True


def spin_for(executor, seconds: float, mode: str = "constant") -> None:
    """Spin for ``seconds`` of wall time."""
    spin_until(executor, lambda: False, seconds, mode)


class DiagnosticsProbe:
    """Keep (wall time, stamp, key-values) of the /diagnostics statuses of the named nodes."""

    def __init__(self, node, names: list[str]):
        self.samples: dict[str, list[tuple[int, int, dict]]] = {n: [] for n in names}
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on, 50)

    def _on(self, msg) -> None:
        now = time.monotonic_ns()
        for status in msg.status:
            for name in self.samples:
                if status.name.startswith(name + ":"):
                    values = {kv.key: kv.value for kv in status.values}
                    self.samples[name].append((now, stamp_ns(msg.header.stamp), values))

    def in_window(self, name: str, win: Window):
        """Return the samples of ``name`` that arrived in the window."""
        return [s for s in self.samples[name] if win.inside(s[0])]

    def rate(self, name: str, key: str, win: Window):
        """Return d(key)/d(stamp) [1/s] between the first and last status in the window."""
        s = self.in_window(name, win)
        if len(s) < 2:
            return None
        return round((float(s[-1][2][key]) - float(s[0][2][key])) / ((s[-1][1] - s[0][1]) / 1e9), 2)

    def delta(self, name: str, key: str, win: Window):
        """Return the change of ``key`` between the first and last status in the window."""
        s = self.in_window(name, win)
        return int(float(s[-1][2][key]) - float(s[0][2][key])) if len(s) > 1 else None

    def lags(self, name: str, win: Window) -> list[float]:
        """Return the lag_s values [s] the sim reported in the window."""
        return [float(s[2]["lag_s"]) for s in self.in_window(name, win)]


# ---------------------------------------------------------------------------- latency analysis
def sim_loop_latency(sim: TimedSim, win: Window) -> dict:
    """Loop latency of the states ``sim`` published in the window."""
    keys = [k for k, t in sim.pub_at.items() if win.inside(t[0])]
    matched = [k for k in keys if k in sim.cmd_at]
    applied = np.array(sim.applied_at, dtype=np.int64)
    pub = np.array([sim.pub_at[k] for k in matched], dtype=np.int64).reshape(-1, 2)
    arrival = np.array([sim.cmd_at[k] for k in matched], dtype=np.int64).reshape(-1, 2)
    stamps = np.array(matched, dtype=np.int64)
    idx = np.searchsorted(applied, arrival[:, 0], side="right")
    ok = idx < applied.size
    return {
        "states_in_window": len(keys),
        "answered_fraction": round(len(matched) / len(keys), 5) if keys else None,
        "publish_to_sim_receipt": stats_ms(arrival[:, 0] - pub[:, 0]),
        "publish_to_effect": stats_ms(applied[idx[ok]] - pub[ok, 0]),
        "stamp_to_publish": stats_ms(pub[:, 1] - stamps),
        "stamp_to_sim_receipt": stats_ms(arrival[:, 1] - stamps),
    }


def profile_rows(profiler: cProfile.Profile, window: float) -> list[dict]:
    """Every profiled function's calls, own and cumulative time, per second of the window."""
    stats = pstats.Stats(profiler, stream=io.StringIO())
    rows = []
    for (file, line, func), (_cc, nc, tt, ct, _) in stats.stats.items():
        rows.append(
            {
                "function": f"{Path(file).name}:{line}({func})" if line else func,
                "calls_per_s": round(nc / window),
                "tottime_ms_per_s": round(tt / window * 1e3, 3),
                "cumtime_ms_per_s": round(ct / window * 1e3, 3),
            }
        )
    return rows


def profile_summary(profiler: cProfile.Profile, window: float, top: int = 15) -> dict:
    """Top functions by own time and by cumulative time, per second of the window."""
    rows = profile_rows(profiler, window)
    rows = [r for r in rows if "bench_node_graph" not in r["function"] or "TimedSim" in r["function"]]
    return {
        "window_s": window,
        "note": "times with the profiler on (inflated, compare ranks); ms of CPU per s of wall",
        "top_tottime": sorted(rows, key=lambda r: -r["tottime_ms_per_s"])[:top],
        "top_cumtime": sorted(rows, key=lambda r: -r["cumtime_ms_per_s"])[:top],
    }


# ---------------------------------------------------------------------------- in-process runs
def run_in_process(
    kind: str, graph: bool, window: float, profile: bool = False, mode: str | None = None
) -> dict:
    """Sim + damper (and, for ``graph``, monitor and recorder, as graph.py) on one executor, 1 kHz."""
    mode = mode or DEFAULT_SPIN[kind]
    ns = f"/inproc_{kind}_{int(graph)}{int(profile)}_{mode}"
    with ros_session(kind) as (context, executor, add):
        sim = add(TimedSim(context=context, namespace=ns, parameter_overrides=params(publish_rate=RATE_HZ)))
        monitor = add(MonitorNode(context=context, namespace=ns)) if graph else None
        damper = add(DamperNode(context=context, namespace=ns, parameter_overrides=params(**DAMPER)))
        recorder = add(RecorderNode(context=context, namespace=ns)) if graph else None
        if not spin_until(executor, lambda: len(sim.cmd_at) > 100, timeout=15.0, mode=mode):
            raise RuntimeError(f"in-process {kind}: damper not answering")
        spin_for(executor, WARMUP_S, mode)
        h = sim.stepper.health
        profiler = cProfile.Profile() if profile else None
        with Window(settle=lambda: spin_for(executor, SETTLE_S, mode)) as win:
            before = (h.late_calls, h.caught_up_periods, damper.commands_sent)
            counts = (monitor.received, recorder.received) if graph else (0, 0)
            if profiler:
                profiler.enable()
            spin_for(executor, window, mode)
            if profiler:
                profiler.disable()
            lag = sim.lag()
            received = (monitor.received - counts[0], recorder.received - counts[1]) if graph else None
            sent = damper.commands_sent - before[2]
            late = (h.late_calls - before[0], h.caught_up_periods - before[1])
        spin_for(executor, 0.1, mode)  # collect the commands answering the last states of the window
        states = sum(1 for t in sim.pub_at.values() if win.inside(t[0]))
        out = {
            "executor": kind,
            "spin_once_timeout": SPIN_MODES[mode],
            "nodes": [n.get_name() for n in executor.get_nodes()],
            **win.summary(),
            "cpu_fraction_of_one_core": win.fraction(),
            "states_per_s": round(states / win.wall, 2),
            "monitor_states_per_s": round(received[0] / win.wall, 2) if graph else None,
            "recorder_states_per_s": round(received[1] / win.wall, 2) if graph else None,
            "damper_commands_per_s": round(sent / win.wall, 2),
            "sim_lag_at_end_s": round(lag, 6),
            "late_timer_calls": late[0],
            "caught_up_periods": late[1],
            **sim_loop_latency(sim, win),
        }
    rates = [out["states_per_s"], out["damper_commands_per_s"]]
    if graph:
        rates += [out["monitor_states_per_s"], out["recorder_states_per_s"]]
    out["every_node_kept_up"] = bool(
        all(within(r, RATE_HZ) for r in rates) and abs(lag) < LAG_LIMIT_PERIODS / RATE_HZ
    )
    if profiler:
        out["profile"] = profile_summary(profiler, window)
    return out


def run_instrumented_cross_process(kind: str, window: float) -> dict:
    """TimedSim in this process and damper_node as a subprocess, both on ``kind`` executors, 1 kHz."""
    ns, codes, mode = f"/xinst_{kind}", {}, DEFAULT_SPIN[kind]
    damper_cmd = {"damper": node_command("shimmy_ros.nodes.damper_node", ns, **DAMPER)}
    with node_processes(damper_cmd, codes, kind) as procs, ros_session(kind) as (context, executor, add):
        sim = add(TimedSim(context=context, namespace=ns, parameter_overrides=params(publish_rate=RATE_HZ)))
        if not spin_until(executor, lambda: len(sim.cmd_at) > 100, timeout=20.0, mode=mode):
            raise RuntimeError("instrumented cross-process: damper not answering")
        spin_for(executor, WARMUP_S, mode)
        with Window({"damper": procs["damper"].pid}, lambda: spin_for(executor, SETTLE_S, mode)) as win:
            spin_for(executor, window, mode)
        spin_for(executor, 0.1, mode)
        out = {
            "method": "TimedSim in the benchmark process, damper_node as a subprocess: sim publish -> "
            "sim receipt, both read in one process",
            "executor": kind,
            **win.summary(),
            "cpu_fraction_of_one_core": {"sim_process": win.fraction(), "damper": win.fraction("damper")},
            **sim_loop_latency(sim, win),
        }
    out["returncodes"] = codes
    return out


# ---------------------------------------------------------------------------- cross-process runs
def run_cross_process_latency(kind: str, window: float) -> dict:
    """sim_node and damper_node subprocesses on ``kind``, 1 kHz; a probe (EventsExecutor) sees both topics."""
    ns, codes = f"/xproc_{kind}", {}
    commands = {
        "sim": node_command("shimmy_ros.nodes.sim_node", ns, publish_rate=RATE_HZ),
        "damper": node_command("shimmy_ros.nodes.damper_node", ns, **DAMPER),
    }
    with node_processes(commands, codes, kind) as procs, ros_session("events") as (context, executor, add):
        probe = add(Node("latency_probe", context=context))
        state_at, cmd_at = {}, {}

        def on_state(msg):
            state_at.setdefault(stamp_ns(msg.header.stamp), now_ns())

        def on_command(msg):
            cmd_at.setdefault(stamp_ns(msg.header.stamp), now_ns())

        probe.create_subscription(JointState, f"{ns}/caster/state", on_state, QoSProfile(depth=1000))
        probe.create_subscription(
            WrenchStamped, f"{ns}/damper/torque_command", on_command, QoSProfile(depth=1000)
        )
        if not spin_until(executor, lambda: len(cmd_at) > 100, timeout=30.0):
            raise RuntimeError("cross-process: damper not answering")
        spin_for(executor, WARMUP_S)
        with Window({n: p.pid for n, p in procs.items()}, lambda: spin_for(executor, SETTLE_S)) as win:
            spin_for(executor, window)
        spin_for(executor, 0.1)
        keys = [k for k, t in state_at.items() if win.inside(t[0])]
        matched = np.array([k for k in keys if k in cmd_at], dtype=np.int64)
        cmd = np.array([cmd_at[k] for k in matched], dtype=np.int64).reshape(-1, 2)
        state = np.array([state_at[k] for k in matched], dtype=np.int64).reshape(-1, 2)
        out = {
            "method": "state stamp (sim time = wall time of the instant the period was due, rtf 1) -> "
            "arrival at the probe of the command carrying that stamp; includes the sim's timer "
            "lateness, its integration and publish, sim->damper transport, the damper's queueing, callback "
            "and publish, damper->probe transport and the probe's own dispatch (EventsExecutor), but not "
            "the sim's dispatch of the command",
            "executor_of_the_nodes": kind,
            **win.summary(),
            "states_at_probe_per_s": round(len(keys) / win.wall, 2),
            "answered_fraction": round(matched.size / len(keys), 5) if keys else None,
            "stamp_to_command_at_probe": stats_ms(cmd[:, 1] - matched),
            "stamp_to_state_at_probe": stats_ms(state[:, 1] - matched),
            "state_at_probe_to_command_at_probe": stats_ms(cmd[:, 0] - state[:, 0]),
            "cpu_fraction_of_one_core_with_probe": {n: win.fraction(n) for n in procs},
            "probe_cpu_fraction": win.fraction(),
        }
    out["returncodes"] = codes
    return out


def run_cpu_per_node(kind: str, rate: float, window: float) -> dict:
    """CPU of sim_node and damper_node subprocesses (on ``kind``) running together at ``rate`` [Hz]."""
    ns, codes = f"/cpu{int(rate)}_{kind}", {}
    commands = {
        "sim": node_command("shimmy_ros.nodes.sim_node", ns, publish_rate=rate),
        "damper": node_command("shimmy_ros.nodes.damper_node", ns, **DAMPER),
    }
    with node_processes(commands, codes, kind) as procs, ros_session("events") as (context, executor, add):
        probe = add(Node("cpu_probe", context=context))
        sim_name, damper_name = f"{ns}/shimmy_sim", f"{ns}/shimmy_damper"
        diag = DiagnosticsProbe(probe, [sim_name, damper_name])
        seen = []
        sub = probe.create_subscription(WrenchStamped, f"{ns}/damper/torque_command", seen.append, 10)
        if not spin_until(executor, lambda: len(seen) > 20, timeout=30.0):
            raise RuntimeError(f"cpu {rate} Hz: damper not answering")
        probe.destroy_subscription(sub)  # only /diagnostics (1 Hz) is watched during the window
        spin_for(executor, WARMUP_S)
        with Window({n: p.pid for n, p in procs.items()}, lambda: spin_for(executor, SETTLE_S)) as win:
            spin_for(executor, window)
        lags = diag.lags(sim_name, win)
        out = {
            "publish_rate_hz": rate,
            "executor": kind,
            **win.summary(),
            "cpu_fraction_of_one_core": {n: win.fraction(n) for n in procs},
            "sim_periods_per_s": diag.rate(sim_name, "periods", win),
            "damper_commands_per_s": diag.rate(damper_name, "commands_sent", win),
            "sim_max_lag_s": max(lags) if lags else None,
            "sim_late_timer_calls": diag.delta(sim_name, "late_callbacks", win),
        }
    out["returncodes"] = codes
    return out


def run_graph_process(kind: str, window: float) -> dict:
    """``python -m shimmy_ros.nodes.graph`` on ``kind`` at 1 kHz: CPU, states at a probe, lag_s, counters."""
    ns, codes = f"/gproc_{kind}", {}
    cmd = node_command("shimmy_ros.nodes.graph", ns, publish_rate=RATE_HZ, **DAMPER)
    with (
        node_processes({"graph": cmd}, codes, kind) as procs,
        ros_session("events") as (context, executor, add),
    ):
        probe = add(Node("graph_probe", context=context))
        names = {k: f"{ns}/shimmy_{k}" for k in ("sim", "monitor", "damper")}
        diag = DiagnosticsProbe(probe, list(names.values()))
        arrivals, stamps, cmd_at = [], [], {}

        def on_state(msg):
            arrivals.append(time.monotonic_ns())
            stamps.append(stamp_ns(msg.header.stamp))

        def on_command(msg):
            cmd_at.setdefault(stamp_ns(msg.header.stamp), time.time_ns())

        probe.create_subscription(JointState, f"{ns}/caster/state", on_state, QoSProfile(depth=1000))
        probe.create_subscription(
            WrenchStamped, f"{ns}/damper/torque_command", on_command, QoSProfile(depth=1000)
        )
        if not spin_until(executor, lambda: len(arrivals) > 100, timeout=30.0):
            raise RuntimeError("graph process: no states")
        spin_for(executor, WARMUP_S)
        with Window({"graph": procs["graph"].pid}, lambda: spin_for(executor, SETTLE_S)) as win:
            spin_for(executor, window)
        arr, st = np.array(arrivals, dtype=np.int64), np.array(stamps, dtype=np.int64)
        inside = (arr >= win.m0) & (arr < win.m1)
        expected = RATE_HZ * win.wall
        count = int(inside.sum())
        lags = diag.lags(names["sim"], win)
        spin_for(executor, 0.1)
        answered = np.array([k for k in st[inside] if k in cmd_at], dtype=np.int64)
        out = {
            "command": f"SHIMMY_ROS_EXECUTOR={kind} " + " ".join(["python", *cmd[1:]]),
            **win.summary(),
            "cpu_fraction_of_one_core": win.fraction("graph"),
            "probe_cpu_fraction": win.fraction(),
            "states_received_by_probe": count,
            "states_expected": round(expected),
            "count_error_fraction": round(count / expected - 1, 5),
            "missing_stamps_in_window": int(np.sum(np.diff(st[inside]) // round(1e9 / RATE_HZ) - 1))
            if count > 1
            else None,
            "sim_lag_s_values": lags,
            "sim_max_lag_s": max(lags) if lags else None,
            "sim_late_timer_calls": diag.delta(names["sim"], "late_callbacks", win),
            "monitor_states_per_s": diag.rate(names["monitor"], "states_received", win),
            "damper_commands_per_s": diag.rate(names["damper"], "commands_sent", win),
            "stamp_to_command_at_probe": stats_ms(
                np.array([cmd_at[k] for k in answered], np.int64) - answered
            ),
            "stamp_to_command_method": "state stamp -> arrival at the probe of the damper command with that "
            "stamp (the probe subscribes to both topics, so the graph process also serves it)",
        }
    out["sim_sustained_1khz"] = bool(
        abs(out["count_error_fraction"]) <= COUNT_TOLERANCE
        and out["sim_max_lag_s"] is not None
        and out["sim_max_lag_s"] < LAG_LIMIT_PERIODS / RATE_HZ
    )
    out["every_node_kept_up"] = bool(
        out["sim_sustained_1khz"]
        and within(out["monitor_states_per_s"], RATE_HZ)
        and within(out["damper_commands_per_s"], RATE_HZ)
    )
    out["returncodes"] = codes
    return out


# ---------------------------------------------------------------------------- main
def p_ms(run: dict, q: str, key: str = "publish_to_sim_receipt"):
    """Return percentile ``q`` ('p50'/'p99') [ms] of a latency entry."""
    return run[key][f"{q}_ms"]


def main() -> None:
    """Run every measurement once, print a summary and write bench/results/node_graph.json."""
    start = time.monotonic()
    load0 = os.getloadavg()
    result: dict = {
        "rate_hz": RATE_HZ,
        "damper": DAMPER,
        "model": "sim_node defaults (rigid_caster, takacs2005_trolley), publish_clock on",
        "ros_domain_id": os.environ["ROS_DOMAIN_ID"],
        "spin_modes": {k: SPIN_MODES[m] for k, m in DEFAULT_SPIN.items()},
    }
    print("in-process sim + damper (loop latency) ...", flush=True)
    pair = {kind: run_in_process(kind, graph=False, window=SHORT_WINDOW_S) for kind in EXECUTORS}
    print("in-process graph (sim, monitor, damper, recorder) ...", flush=True)
    graph = {kind: run_in_process(kind, graph=True, window=WINDOW_S) for kind in EXECUTORS}
    print("cProfile of the in-process graph ...", flush=True)
    profiles = {k: run_in_process(k, graph=True, window=PROFILE_WINDOW_S, profile=True) for k in EXECUTORS}
    print("cross-process latency (probe; instrumented sim here + damper subprocess) ...", flush=True)
    cross = {kind: run_cross_process_latency(kind, WINDOW_S) for kind in EXECUTORS}
    cross_inst = {kind: run_instrumented_cross_process(kind, SHORT_WINDOW_S) for kind in EXECUTORS}
    print("CPU per node ...", flush=True)
    cpu = {f"{int(rate)}hz_events": run_cpu_per_node("events", rate, WINDOW_S) for rate in CPU_RATES_HZ}
    cpu["1000hz_single"] = run_cpu_per_node("single", RATE_HZ, WINDOW_S)
    print("whole graph process at 1 kHz ...", flush=True)
    graph_proc = {kind: run_graph_process(kind, WINDOW_S) for kind in EXECUTORS}

    def ratios(events: dict, single: dict, key: str = "publish_to_sim_receipt") -> dict:
        return {q: ratio(events[key][f"{q}_ms"], single[key][f"{q}_ms"]) for q in ("p50", "p99")}

    cpu_e, cpu_s = (
        cpu["1000hz_events"]["cpu_fraction_of_one_core"],
        cpu["1000hz_single"]["cpu_fraction_of_one_core"],
    )
    comparison = {
        "peer": "SingleThreadedExecutor; ratios are EventsExecutor / SingleThreadedExecutor",
        "in_process_pair_latency": ratios(pair["events"], pair["single"]),
        "in_process_graph_latency": ratios(graph["events"], graph["single"]),
        "in_process_graph_cpu": ratio(
            graph["events"]["cpu_fraction_of_one_core"], graph["single"]["cpu_fraction_of_one_core"]
        ),
        "in_process_graph_damper_commands_per_s": {k: graph[k]["damper_commands_per_s"] for k in EXECUTORS},
        "cross_process_instrumented_latency": ratios(cross_inst["events"], cross_inst["single"]),
        "cross_process_probe_latency": ratios(cross["events"], cross["single"], "stamp_to_command_at_probe"),
        "sim_node_cpu_1khz": ratio(cpu_e["sim"], cpu_s["sim"]),
        "damper_node_cpu_1khz": ratio(cpu_e["damper"], cpu_s["damper"]),
        "graph_process_cpu_1khz": ratio(
            graph_proc["events"]["cpu_fraction_of_one_core"], graph_proc["single"]["cpu_fraction_of_one_core"]
        ),
    }
    targets = {
        "p99_loop_latency_below_2ms_in_one_process": {
            f"{cfg}_{kind}": {
                "p99_ms": runs[kind]["publish_to_sim_receipt"]["p99_ms"],
                "answered_fraction": runs[kind]["answered_fraction"],
                "met": bool(
                    runs[kind]["publish_to_sim_receipt"]["p99_ms"] is not None
                    and runs[kind]["publish_to_sim_receipt"]["p99_ms"] < LATENCY_TARGET_MS
                ),
            }
            for cfg, runs in (("pair", pair), ("graph", graph))
            for kind in EXECUTORS
        },
        "graph_1khz_sustained_under_one_core": {
            **{
                f"graph_process_{kind}": {
                    "cpu_fraction": run["cpu_fraction_of_one_core"],
                    "sim_sustained": run["sim_sustained_1khz"],
                    "every_node_kept_up": run["every_node_kept_up"],
                    "met": bool(run["every_node_kept_up"] and run["cpu_fraction_of_one_core"] < 1.0),
                }
                for kind, run in graph_proc.items()
            },
            **{
                f"in_process_graph_{kind}": {
                    "cpu_fraction": run["cpu_fraction_of_one_core"],
                    "every_node_kept_up": run["every_node_kept_up"],
                    "met": bool(run["every_node_kept_up"] and run["cpu_fraction_of_one_core"] < 1.0),
                }
                for kind, run in graph.items()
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
        return f"p50 {d['p50_ms']} / p99 {d['p99_ms']} / max {d['max_ms']} ms (n {d['n']})"

    print("\nloop latency at 1 kHz, sim publish -> sim receipt of the answering command:")
    runs = [
        (f"in-process {cfg} {k}", run)
        for cfg in ("pair", "graph")
        for k, run in r[f"in_process_{cfg}"].items()
    ]
    runs += [(f"cross-process {k}", run) for k, run in r["cross_process_instrumented_sim"].items()]
    for label, run in runs:
        print(f"  {label:27s} {lat(run['publish_to_sim_receipt'])}, answered {run['answered_fraction']}")
        print(
            f"  {'':27s} to effect {lat(run['publish_to_effect'])}; "
            f"others {run['other_processes_cores']} cores"
        )
    for kind, cp in r["cross_process_probe"].items():
        print(
            f"  cross-process probe, nodes on {kind}: stamp -> command {lat(cp['stamp_to_command_at_probe'])}"
        )
        print(f"    stamp -> state {lat(cp['stamp_to_state_at_probe'])}")
        print(f"    state -> command {lat(cp['state_at_probe_to_command_at_probe'])}")
    print("\nCPU fraction of one core (10 s windows):")
    for key, run in r["cpu_per_node"].items():
        c = run["cpu_fraction_of_one_core"]
        print(
            f"  {key:14s} sim {c['sim']}  damper {c['damper']}  periods/s {run['sim_periods_per_s']}  "
            f"commands/s {run['damper_commands_per_s']}  max lag {run['sim_max_lag_s']} s  "
            f"others {run['other_processes_cores']} cores"
        )
    for kind, g in r["graph_process"].items():
        print(
            f"  graph process {kind}: cpu {g['cpu_fraction_of_one_core']}, "
            f"states {g['states_received_by_probe']} / {g['states_expected']}, "
            f"max lag_s {g['sim_max_lag_s']}, monitor {g['monitor_states_per_s']}/s, "
            f"damper {g['damper_commands_per_s']}/s, others {g['other_processes_cores']} cores"
        )
        print(f"    stamp -> command at probe {lat(g['stamp_to_command_at_probe'])}")
    for kind, run in r["in_process_graph"].items():
        print(
            f"  in-process graph {kind}: cpu {run['cpu_fraction_of_one_core']}, "
            f"states/s {run['states_per_s']}, monitor {run['monitor_states_per_s']}/s, "
            f"damper {run['damper_commands_per_s']}/s, lag at end {run['sim_lag_at_end_s']} s"
        )
    print(f"\nEventsExecutor / Single: {r['executor_comparison']}")
    print(f"targets: {r['targets']}")
    for kind, prof in r["profiles"].items():
        print(f"\ncProfile {kind} graph, top own time [ms of CPU per s, profiler on]:")
        for row in prof["top_tottime"][:12]:
            print(f"  {row['tottime_ms_per_s']:8.2f} {row['calls_per_s']:7d}/s  {row['function']}")


if __name__ == "__main__":
    main()
