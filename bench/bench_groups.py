"""Benchmark: several caster groups in one graph process against one graph process per group.

One run (about 3-4 min) measures, prints and writes bench/results/groups.json. For N = 1, 2 and 4
wheel groups (the trolley, rigid_caster / takacs2005_trolley at l = 0.05 m and 5 m/s, each group
from its own initial angle, damper passive 2e-6 N m s/rad so every state is answered with a torque,
the monitor as configured in config/graph.yaml) at 500 Hz:

- one process: ``python -m shimmy_ros.nodes.graph --groups FILE`` with the N groups (one
  EventsExecutor, one /clock, one recorder and bag), exactly as the package runs it;
- the peer: N processes ``python -m shimmy_ros.nodes.graph --groups FILE_k``, one group each (its own
  sim, monitor, damper and recorder: N bags; only the first publishes /clock, ``-p
  publish_clock:=false`` on the others; every recorder records /clock and /diagnostics too).

Over a window of WINDOW_S after WARMUP_S (compilation, discovery, the monitor's map), per group:
states in the bag with stamps in the window against the 500 Hz expected (the sim and the recorder
keeping up), the monitor's ``states_received`` and the damper's ``commands_sent`` rates from their
/diagnostics reports in the bag (each node's own count, so the peer's processes are measured the
same way), commands in the bag stamped with a state's stamp (answered states), and the loop latency
per answered state: **state stamp -> arrival of the damper's command at the recorder** (the bag's
log time of the command; the stamp is the simulated time the period was due, realtime-based at
real_time_factor 1, so this includes the sim's own lateness, the damper's callback and two transports;
the recorder subscribes to the command as the sim does). CPU: utime+stime of the graph processes
(/proc) over the window divided by the window's wall time, in cores; the CPU of every other process
on the machine over the window too (the load we compete with), and /proc/loadavg before and after.

"Keeps up": states >= 99 % of expected, the monitor and damper each >= 99 % of the states, and the
damper answering >= 99 % of the recorded states. Isolation: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST,
ROS_DOMAIN_ID (default 89), ROS_LOG_DIR (a temp dir). Run: ``python bench/bench_groups.py``.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "bench"))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", "89")
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="bench_groups_log_"))
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import yaml  # noqa: E402
from bench_node_graph import all_processes_cpu, cpu_seconds, stats_ms  # noqa: E402
from peer_compare import write_result  # noqa: E402

from shimmy_ros.bag import read_bag  # noqa: E402
from shimmy_ros.bag.reader import schema_decoders  # noqa: E402

RATE_HZ = 500.0
GROUP_COUNTS = (1, 2, 4)
WARMUP_S = 10.0
WINDOW_S = 15.0
DAMPING_NMS = 2e-6
KEEP_UP = 0.99


def group(k: int) -> dict:
    """Return the k-th trolley caster group (its own namespace and initial angle)."""
    return {
        "namespace": f"caster_{k}",
        "model": "rigid_caster",
        "parameter_set": "takacs2005_trolley",
        "params": {"caster_length": 0.05, "towing_speed": 5.0},
        "sim": {"initial_caster_angle": 0.01 * (k + 1)},
        "damper": {"mode": "passive", "passive_damping": DAMPING_NMS},
    }


def loadavg() -> str:
    """Return /proc/loadavg's first three fields."""
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def start_graphs(tmp: Path, layout: list[list[int]]) -> list[tuple[subprocess.Popen, Path, list[str]]]:
    """Start one graph process per entry of ``layout`` (the group indices it runs); return them."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), os.environ.get("PYTHONPATH")) if p)
    out = []
    for i, members in enumerate(layout):
        groups_file = tmp / f"groups_{i}.yaml"
        groups_file.write_text(yaml.safe_dump({"groups": [group(k) for k in members]}))
        bag = tmp / f"bag_{i}"
        cmd = [sys.executable, "-m", "shimmy_ros.nodes.graph", "--groups", str(groups_file), "--ros-args"]
        cmd += ["-p", f"output_dir:={bag}", "-p", f"publish_rate:={RATE_HZ}"]
        if i > 0:
            cmd += ["-p", "publish_clock:=false"]
        log = open(tmp / f"graph_{i}.log", "w")  # noqa: SIM115 - closed with the process
        proc = subprocess.Popen(cmd, cwd=tmp, env=env, stdout=log, stderr=subprocess.STDOUT)
        out.append((proc, bag, [f"/caster_{k}" for k in members]))
    return out


def stop(procs) -> list[int]:
    """SIGINT every graph process (the recorders finish their bags); return their exit statuses."""
    for proc, _, _ in procs:
        proc.send_signal(signal.SIGINT)
    codes = []
    for proc, _, _ in procs:
        try:
            codes.append(proc.wait(timeout=30))
        except subprocess.TimeoutExpired:
            proc.kill()
            codes.append(proc.wait())
    return codes


def _stamp(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _rate_from_reports(reports: list[tuple[int, int]], t0: int, t1: int) -> float | None:
    """Return the counter's rate [1/s] between the first and last report inside [t0, t1] (stamp ns)."""
    inside = [(t, n) for t, n in reports if t0 <= t <= t1]
    if len(inside) < 2 or inside[-1][0] == inside[0][0]:
        return None
    return (inside[-1][1] - inside[0][1]) / ((inside[-1][0] - inside[0][0]) * 1e-9)


def analyse_bag(bag_dir: Path, namespaces: list[str], t0: int, t1: int) -> dict:
    """Per group of ``bag_dir``: states, monitor and damper rates, answered states, loop latency."""
    bag = read_bag(bag_dir)
    decoders = schema_decoders(bag.mcap_path)
    state_stamps = {ns: [] for ns in namespaces}
    commands = {ns: [] for ns in namespaces}  # (stamp, log time)
    monitor_reports = {ns: [] for ns in namespaces}  # (stamp, states_received)
    damper_reports = {ns: [] for ns in namespaces}  # (stamp, commands_sent)
    wanted = {f"{ns}/{topic}" for ns in namespaces for topic in ("caster/state", "damper/torque_command")}
    for msg in bag.messages():
        if msg.topic not in wanted and msg.topic != "/diagnostics":
            continue
        m = decoders[msg.type_name](msg.data)
        if msg.topic == "/diagnostics":
            for status in m.status:
                ns, _, rest = status.name.rpartition("/")
                values = {kv.key: kv.value for kv in status.values}
                if ns not in monitor_reports:
                    continue
                if rest.startswith("shimmy_monitor") and "states_received" in values:
                    monitor_reports[ns].append((_stamp(m), int(values["states_received"])))
                if rest.startswith("shimmy_damper") and "commands_sent" in values:
                    damper_reports[ns].append((_stamp(m), int(values["commands_sent"])))
            continue
        ns = msg.topic.rsplit("/", 2)[0]
        if msg.topic.endswith("caster/state"):
            state_stamps[ns].append(_stamp(m))
        else:
            commands[ns].append((_stamp(m), msg.log_time_ns))
    out = {}
    for ns in namespaces:
        stamps = np.array(state_stamps[ns], dtype=np.int64)
        in_window = stamps[(stamps >= t0) & (stamps < t1)]
        cmd = np.array(commands[ns], dtype=np.int64).reshape(-1, 2)
        cmd = cmd[(cmd[:, 0] >= t0) & (cmd[:, 0] < t1)]
        answered = cmd[np.isin(cmd[:, 0], in_window)]
        answered = answered[np.unique(answered[:, 0], return_index=True)[1]]
        expected = (t1 - t0) * 1e-9 * RATE_HZ
        monitor_rate = _rate_from_reports(monitor_reports[ns], t0, t1)
        damper_rate = _rate_from_reports(damper_reports[ns], t0, t1)
        out[ns] = {
            "states_fraction_of_expected": round(in_window.size / expected, 4),
            "monitor_states_fraction": None if monitor_rate is None else round(monitor_rate / RATE_HZ, 4),
            "damper_commands_fraction": None if damper_rate is None else round(damper_rate / RATE_HZ, 4),
            "answered_fraction_of_recorded_states": round(answered.shape[0] / max(in_window.size, 1), 4),
            "stamp_to_command_at_recorder": stats_ms(answered[:, 1] - answered[:, 0]),
        }
    return out


def run(layout: list[list[int]]) -> dict:
    """Run the graph processes of ``layout`` over one window; return CPU, load and per-group results."""
    with tempfile.TemporaryDirectory(prefix="bench_groups_") as tmp:
        load_before = loadavg()
        procs = start_graphs(Path(tmp), layout)
        time.sleep(WARMUP_S)
        alive = [p.poll() is None for p, _, _ in procs]
        others0 = all_processes_cpu()
        cpu0 = [cpu_seconds(p.pid) for p, _, _ in procs]
        w0, t0 = time.monotonic(), time.time_ns()
        time.sleep(WINDOW_S)
        cpu1 = [cpu_seconds(p.pid) for p, _, _ in procs]
        w1, t1 = time.monotonic(), time.time_ns()
        others1 = all_processes_cpu()
        load_after = loadavg()
        codes = stop(procs)
        wall = w1 - w0
        mine = {p.pid for p, _, _ in procs} | {os.getpid()}
        other = sum(others1[p] - c for p, c in others0.items() if p in others1 and p not in mine)
        groups = {}
        for _, bag, namespaces in procs:
            groups.update(analyse_bag(bag, namespaces, t0, t1))
    per_process = [round((b - a) / wall, 4) for a, b in zip(cpu0, cpu1, strict=True)]
    return {
        "processes": len(layout),
        "groups": sum(len(m) for m in layout),
        "alive_at_window_start": alive,
        "exit_statuses": codes,
        "window_s": round(wall, 3),
        "cpu_cores": round(sum(per_process), 4),
        "cpu_cores_per_process": per_process,
        "other_processes_cores": round(other / wall, 3),
        "loadavg_before": load_before,
        "loadavg_after": load_after,
        "per_group": groups,
        "keeps_up": keeps_up(groups),
    }


def keeps_up(groups: dict) -> bool:
    """Return whether every node of every group kept up (see the module docstring)."""
    for g in groups.values():
        fractions = [
            g["states_fraction_of_expected"],
            g["monitor_states_fraction"],
            g["damper_commands_fraction"],
            g["answered_fraction_of_recorded_states"],
        ]
        if any(f is None or f < KEEP_UP for f in fractions):
            return False
    return True


def worst(result: dict, key: str) -> float | None:
    """Return the smallest ``key`` over the groups (for fractions)."""
    values = [g[key] for g in result["per_group"].values() if g[key] is not None]
    return min(values) if values else None


def p99(result: dict) -> float | None:
    """Return the largest per-group p99 latency [ms]."""
    values = [g["stamp_to_command_at_recorder"]["p99_ms"] for g in result["per_group"].values()]
    values = [v for v in values if v is not None]
    return max(values) if values else None


def main() -> None:
    """Run every configuration, print a table and write bench/results/groups.json."""
    results = {}
    for n in GROUP_COUNTS:
        one = run([list(range(n))])
        peer = run([[k] for k in range(n)])
        results[str(n)] = {
            "one_process": one,
            "process_per_group": peer,
            "cpu_ratio_one_over_peer": round(one["cpu_cores"] / peer["cpu_cores"], 3),
            "p99_ratio_one_over_peer": (round(p99(one) / p99(peer), 3) if p99(one) and p99(peer) else None),
        }
        print_row(n, "one process", one)
        print_row(n, "process/group", peer)
    largest = max((n for n in GROUP_COUNTS if results[str(n)]["one_process"]["keeps_up"]), default=0)
    path = write_result(
        "groups",
        {
            "rate_hz": RATE_HZ,
            "window_s": WINDOW_S,
            "machine_cores": os.cpu_count(),
            "results": results,
            "largest_groups_keeping_up_in_one_process": largest,
        },
    )
    print(f"largest number of groups keeping up in one process: {largest}; written {path.name}")


def print_row(n: int, kind: str, r: dict) -> None:
    """Print one configuration's summary line."""
    print(
        f"{n} groups, {kind:13s}: CPU {r['cpu_cores']:.3f} cores, "
        f"states {worst(r, 'states_fraction_of_expected')}, "
        f"monitor {worst(r, 'monitor_states_fraction')}, damper {worst(r, 'damper_commands_fraction')}, "
        f"answered {worst(r, 'answered_fraction_of_recorded_states')}, p99 {p99(r)} ms, keeps up "
        f"{r['keeps_up']}; others {r['other_processes_cores']} cores, load {r['loadavg_before']} -> "
        f"{r['loadavg_after']}",
        flush=True,
    )


if __name__ == "__main__":
    main()
