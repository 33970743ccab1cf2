"""The ROS pipeline in both bringup modes against a bare rclpy chain, in one run: lockstep
real-time factor, odometry-to-command latency and recorder drops.

Run: ``.venv/bin/python benchmarks/bench_ros.py [--duration S] [--repeat N] [--profile] [--executors]``
(or ``make bench``). ``--profile`` adds where the single process's time goes, from cProfile;
``--executors`` compares the single process with rclpy's EventsExecutor and SingleThreadedExecutor.

Modes: ``wmr_bringup paper_circle`` (five node processes, the recorder among them) and
``wmr_bringup paper_circle --single-process`` (the same nodes in one process and one executor).
Each runs twice: once as users run it, for the real-time factor, and once with a probe node that
subscribes to ``/odom`` and ``/wheel_cmd``: the time from an odometry message's arrival to the
arrival of the command stamped with it covers the observer, the hop to the tracker, the tracker
and the hop back to the probe. The baseline is the same shape in bare rclpy: the probe publishes
an Odometry on ``/ping``, an echo republishes it on ``/pong1``, a second echo on ``/pong2``, and
the time from the probe's own copy of ``/ping`` to ``/pong2`` is taken, one message per round
trip, like the lockstep loop: with the echoes as processes of their own, and with the echoes in
the probe's process and executor. A round trip of three hops with no computation bounds the
lockstep loop's step, hence the "ceiling" factor of 10 ms over the mean round trip. Everything
uses the executor the nodes use (rclpy's EventsExecutor).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from wmr_slip_control.params.scenario import scenario_path
from wmr_slip_control.tools.launch import (
    find_executable,
    ros_environment,
    session_domain_id,
)

ECHO = """
import rclpy, sys
from rclpy.experimental import EventsExecutor
from nav_msgs.msg import Odometry
from wmr_slip_control.nodes.qos import STREAM
rclpy.init()
node = rclpy.create_node(sys.argv[1])
pub = node.create_publisher(Odometry, sys.argv[3], STREAM)
node.create_subscription(Odometry, sys.argv[2], pub.publish, STREAM)
executor = EventsExecutor()
executor.add_node(node)
from rclpy.task import Future
try:
    while rclpy.ok():
        executor.spin_until_future_complete(Future(), timeout_sec=0.5)
except Exception:
    pass
"""


def spin(executor, seconds: float) -> None:
    """Process whatever arrives for ``seconds`` (EventsExecutor needs a timeout, as in the nodes)."""
    from rclpy.task import Future

    executor.spin_until_future_complete(Future(), timeout_sec=seconds)


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def tree_cpu(pid: int) -> float:
    """CPU seconds (user + system) used so far by process ``pid`` and its descendants."""
    total = 0.0
    pending = [pid]
    while pending:
        current = pending.pop()
        try:
            fields = Path(f"/proc/{current}/stat").read_text().rsplit(")", 1)[1].split()
            children = Path(f"/proc/{current}/task/{current}/children").read_text().split()
        except OSError:  # it has just ended
            continue
        total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        pending += map(int, children)
    return total


def _at(samples: list[tuple[float, float]], moment: float) -> float:
    """The sampled value at ``moment``, linearly between the samples either side."""
    for (t0, v0), (t1, v1) in zip(samples, samples[1:]):
        if t0 <= moment <= t1:
            return v0 + (v1 - v0) * (moment - t0) / max(t1 - t0, 1e-9)
    raise ValueError("moment outside the samples")


def pipeline(duration: float, domain: int, workdir: Path, single_process: bool, probe: bool) -> dict:
    """One lockstep run of paper_circle at 100 Hz, with the latency probe or without."""
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Empty

    from wmr_slip_control.messages import stamp_ns
    from wmr_slip_control.nodes.qos import LATCHED, STREAM

    name = f"{'single' if single_process else 'five'}{'_probe' if probe else ''}"
    workdir.mkdir(parents=True, exist_ok=True)
    extra = workdir / f"{name}.yaml"
    # With the probe, the plant also waits for its two subscriptions.
    wait_for = ("    startup:\n      wait_for: ['/odom:4', '/joint_states:2', '/reference:2', '/slip_estimate:2',"
                " '/wheel_cmd:3', '/tracker/error:1', '/tracker/cmd_twist:1', '/sim/slip_truth:1']\n") if probe else ""
    extra.write_text(f"skid_steer_sim:\n  ros__parameters:\n    duration: {duration}\n{wait_for}")
    bag = workdir / name
    node = rclpy.create_node("latency_probe")
    odom_at: dict[int, float] = {}
    cmd_at: dict[int, float] = {}
    done_at: list[float] = []
    # One latched message after the last step: it times the end of the stepping at no cost per step.
    node.create_subscription(Empty, "/sim/done", lambda _m: done_at.append(time.perf_counter()), LATCHED)
    if probe:
        node.create_subscription(Odometry, "/odom", lambda m: odom_at.setdefault(stamp_ns(m), time.perf_counter()),
                                 STREAM)
        node.create_subscription(JointState, "/wheel_cmd",
                                 lambda m: cmd_at.setdefault(stamp_ns(m), time.perf_counter()), STREAM)
    executor = EventsExecutor()
    executor.add_node(node)
    log = workdir / f"{name}.log"
    mode = ["--single-process"] if single_process else []
    with log.open("w") as sink:
        bringup = subprocess.Popen([str(find_executable("wmr_bringup")), "paper_circle", "--output", str(bag),
                                    "--params-file", str(extra), "--domain-id", str(domain), *mode],
                                   stdout=sink, stderr=subprocess.STDOUT, env=ros_environment(domain))
        cpu: list[tuple[float, float]] = []
        while bringup.poll() is None:
            cpu.append((time.perf_counter(), tree_cpu(bringup.pid)))
            spin(executor, 0.05)
    # The probe may lag behind the run; take what is still queued for it.
    quiet_since = time.monotonic()
    seen = len(cmd_at)
    while time.monotonic() - quiet_since < 1.0:
        spin(executor, 0.05)
        if len(cmd_at) != seen:
            seen, quiet_since = len(cmd_at), time.monotonic()
    output = log.read_text()
    executor.remove_node(node)
    node.destroy_node()
    if bringup.returncode != 0:
        raise SystemExit(f"wmr_bringup failed:\n{output[-3000:]}")
    summary = next(line for line in output.splitlines() if "real-time factor" in line)
    factor = float(summary.rsplit("real-time factor ", 1)[1].split(")")[0])
    stepping_wall = float(summary.split(" s simulated in ")[1].split(" s wall")[0])
    latencies = [(cmd_at[s] - odom_at[s]) * 1e3 for s in odom_at if s in cmd_at]
    recorded = {line.split("]: ")[-1].split(":")[0]: line.split("received ")[-1]
                for line in output.splitlines() if "received" in line and "written" in line}
    # The processes' CPU time while the plant stepped: the plant's wall-clock stepping time up to /sim/done.
    stepping_cpu = _at(cpu, done_at[0]) - _at(cpu, done_at[0] - stepping_wall)
    return {"factor": factor, "latencies": latencies, "recorded": recorded, "steps": int(round(duration * 100)),
            "cpu": stepping_cpu}


def bare_chain(count: int, domain: int, in_process: bool) -> list[float]:
    """Round trips (ms) probe -> echo -> echo -> probe; the echoes as processes, or in the
    probe's process and executor."""
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.experimental import EventsExecutor

    from wmr_slip_control.nodes.qos import STREAM

    hops = (("/ping", "/pong1"), ("/pong1", "/pong2"))
    echo_processes = [] if in_process else [
        subprocess.Popen([sys.executable, "-c", ECHO, f"echo{i}", src, dst], env=ros_environment(domain))
        for i, (src, dst) in enumerate(hops)]
    echo_nodes = []
    if in_process:
        for i, (src, dst) in enumerate(hops):
            echo = rclpy.create_node(f"echo{i}")
            echo.create_subscription(Odometry, src, echo.create_publisher(Odometry, dst, STREAM).publish, STREAM)
            echo_nodes.append(echo)
    node = rclpy.create_node("chain_probe")
    sent_at: dict[int, float] = {}
    latencies: list[float] = []
    pub = node.create_publisher(Odometry, "/ping", STREAM)
    state = {"k": 0}

    def send() -> None:
        msg = Odometry()
        msg.header.stamp.sec = state["k"]
        pub.publish(msg)

    def on_ping(msg: Odometry) -> None:
        sent_at[msg.header.stamp.sec] = time.perf_counter()

    def on_pong(msg: Odometry) -> None:
        k = msg.header.stamp.sec
        latencies.append((time.perf_counter() - sent_at[k]) * 1e3)
        state["k"] += 1
        if state["k"] < count:
            send()

    node.create_subscription(Odometry, "/ping", on_ping, STREAM)
    node.create_subscription(Odometry, "/pong2", on_pong, STREAM)
    executor = EventsExecutor()
    for each in (node, *echo_nodes):
        executor.add_node(each)
    deadline = time.monotonic() + 30.0
    while (pub.get_subscription_count() < 2 or node.count_publishers("/pong2") < 1) and time.monotonic() < deadline:
        spin(executor, 0.05)
    spin(executor, 1.0)
    send()
    deadline = time.monotonic() + 120.0
    while state["k"] < count and time.monotonic() < deadline:
        spin(executor, 0.05)
    for process in echo_processes:
        process.terminate()
        process.wait(timeout=10)
    for each in (node, *echo_nodes):
        executor.remove_node(each)
        each.destroy_node()
    return latencies[100:]


def _single_process_child(duration: float, domain: int, workdir: Path, name: str, executor: str = "events",
                          profile: Path | None = None) -> float:
    """The child of ``wmr_bringup --single-process``, started directly (to choose its executor or
    profile it); returns the plant's real-time factor."""
    extra = workdir / f"{name}.yaml"
    extra.write_text(f"skid_steer_sim:\n  ros__parameters:\n    duration: {duration}\n    lockstep_timeout: 60.0\n")
    profiler = ["-m", "cProfile", "-o", str(profile)] if profile is not None else []
    command = [sys.executable, *profiler, "-m", "wmr_slip_control.nodes.launcher", str(scenario_path("paper_circle")),
               str(workdir / name), "--params-file", str(extra), "--executor", executor]
    completed = subprocess.run(command, env=ros_environment(domain), capture_output=True, text=True)
    if completed.returncode != 0:
        raise SystemExit(f"single process ({name}) failed:\n{completed.stderr[-3000:]}")
    return next(float(line.rsplit("real-time factor ", 1)[1].split(")")[0])
                for line in completed.stderr.splitlines() if "real-time factor" in line)


def compare_executors(duration: float, repeat: int, domain: int, workdir: Path) -> dict[str, list[float]]:
    """The single process's real-time factor with each executor, alternating."""
    factors: dict[str, list[float]] = {"events": [], "single_threaded": []}
    for k in range(repeat):
        for executor, values in factors.items():
            values.append(_single_process_child(duration, domain, workdir, f"{executor}{k}", executor))
    return factors


def profile_single_process(duration: float, domain: int, workdir: Path) -> None:
    """Where the single process's time goes: its child under cProfile, the time of each kind of
    work the executor dispatches, as a share of the executor's time. cProfile slows Python code
    more than C++, so the Python shares come out high; the ranking is what counts."""
    import pstats

    stats_file = workdir / "single.prof"
    _single_process_child(duration, domain, workdir, "profiled", profile=stats_file)
    stats = pstats.Stats(str(stats_file)).stats  # type: ignore[attr-defined]
    spin = next(key for key in stats if "spin_until_future_complete" in key[2])
    shares: dict[str, float] = {}
    for (path, _line, _name), (*_counts, callers) in stats.items():
        if spin not in callers:
            continue
        # The time of this function when the executor called it (not when others did).
        cumulative = callers[spin][3]
        if "/wmr_slip_control/nodes/" in path:
            kind = f"callbacks of {Path(path).stem}"
        elif "/msg/_" in path:
            kind = "message conversion (rosidl __init__ called from C++)"
        else:
            kind = f"other Python ({Path(path).parent.name}/{Path(path).name})"
        shares[kind] = shares.get(kind, 0.0) + cumulative
    total = stats[spin][3]
    shares["executor and middleware (C++: take, deserialise, dispatch)"] = stats[spin][2]
    print(f"\nwhere the single process's time goes (cProfile, {duration:g} s simulated; "
          f"share of the executor's {total:.2f} s):")
    print("| work | share |")
    print("|---|---|")
    for kind, seconds in sorted(shares.items(), key=lambda item: -item[1]):
        if seconds / total >= 0.005:
            print(f"| {kind} | {seconds / total:.1%} |")


def _latency_row(label: str, values: list[float]) -> str:
    return f"| {label} | {len(values)} | {statistics.median(values):.3f} | {percentile(values, 0.99):.3f} |"


def _drops(run: dict) -> int:
    drops = 0
    for topic, counts in run["recorded"].items():
        received = int(counts.split(",")[0])
        # The reference generator publishes one tick ahead on simulated time.
        expected = {"/reference/path": 1, "/sim/done": 1, "/reference": run["steps"] + 1}.get(topic, run["steps"])
        drops += max(0, expected - received)
    return drops


def _spread(values: list[float]) -> str:
    return f"{statistics.median(values):.1f} ({min(values):.1f}-{max(values):.1f})" if len(values) > 1 \
        else f"{values[0]:.1f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=40.0, help="simulated seconds of the paper circle")
    parser.add_argument("--repeat", type=int, default=3,
                        help="runs of each mode for the real-time factor, alternating (median and range)")
    parser.add_argument("--profile", action="store_true", help="also profile the single process (cProfile)")
    parser.add_argument("--executors", action="store_true",
                        help="also compare the single process's executors (events, single_threaded)")
    args = parser.parse_args()
    domain = session_domain_id()
    os.environ.update(ros_environment(domain))
    import rclpy

    rclpy.init()
    factors: dict[bool, list[float]] = {False: [], True: []}
    cpu_factors: dict[bool, list[float]] = {False: [], True: []}
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for repeat in range(args.repeat):
                for single in (False, True):
                    run = pipeline(args.duration, domain, Path(tmp) / f"{repeat}", single, probe=False)
                    factors[single].append(run["factor"])
                    cpu_factors[single].append(args.duration / run["cpu"])
            probed = {single: pipeline(args.duration, domain, Path(tmp), single, probe=True)
                      for single in (False, True)}
            chains = {in_process: bare_chain(2000, domain, in_process) for in_process in (False, True)}
            executors = compare_executors(min(args.duration, 20.0), args.repeat, domain, Path(tmp)) \
                if args.executors else None
            if args.profile:
                profile_single_process(min(args.duration, 20.0), domain, Path(tmp))
    finally:
        rclpy.try_shutdown()
    five, single = statistics.median(factors[False]), statistics.median(factors[True])
    ceiling = {in_process: 10.0 / statistics.mean(chain) for in_process, chain in chains.items()}
    print(f"lockstep, paper_circle at 100 Hz, {args.duration:g} s simulated, recorder included; real-time factor, "
          f"median (range) of {args.repeat} run(s) per mode:")
    print("| run | real-time factor | with the latency probe |")
    print("|---|---|---|")
    print(f"| five processes (`wmr_bringup`) | {_spread(factors[False])} | {probed[False]['factor']:.1f} |")
    print(f"| one process (`wmr_bringup --single-process`) | {_spread(factors[True])} | {probed[True]['factor']:.1f} |")
    print(f"| ceiling: bare three-hop chain, echoes as processes | {ceiling[False]:.1f} | |")
    print(f"| ceiling: bare three-hop chain, echoes in one executor | {ceiling[True]:.1f} | |")
    print(f"| CPU-bound: simulated time over the CPU time of all the run's processes | "
          f"five processes {_spread(cpu_factors[False])}, one process {_spread(cpu_factors[True])} | "
          f"five {args.duration / probed[False]['cpu']:.1f}, one {args.duration / probed[True]['cpu']:.1f} |")
    print(f"  one process / five processes: {single / five:.2f}; one process / chain of processes: "
          f"{single / ceiling[False]:.2f}; one process / chain in one executor: {single / ceiling[True]:.2f} "
          f"(aim: one process >= 10)")
    print("\nodometry -> command latency at the probe (ms):")
    print("| path | samples | median | p99 |")
    print("|---|---|---|---|")
    print(_latency_row("five processes: /odom -> observer -> tracker -> /wheel_cmd", probed[False]["latencies"]))
    print(_latency_row("one process: /odom -> observer -> tracker -> /wheel_cmd", probed[True]["latencies"]))
    print(_latency_row("bare rclpy, echoes as processes: /ping -> echo -> echo -> /pong2", chains[False]))
    print(_latency_row("bare rclpy, echoes in one executor: /ping -> echo -> echo -> /pong2", chains[True]))
    lat, chain = probed[False]["latencies"], chains[False]
    print(f"  ratio five processes / bare chain of processes: median "
          f"{statistics.median(lat) / statistics.median(chain):.2f}, "
          f"p99 {percentile(lat, 0.99) / percentile(chain, 0.99):.2f} (aim: <= 2)")
    if executors is not None:
        print(f"\nthe single process's executor ({min(args.duration, 20.0):g} s simulated, alternating): "
              + "; ".join(f"{name} {_spread(values)}" for name, values in executors.items()))
    print(f"\nrecorder drops with the probe ({probed[False]['steps']} steps per stream topic, 11 topics): "
          f"five processes {_drops(probed[False])}, one process {_drops(probed[True])}")


if __name__ == "__main__":
    main()
