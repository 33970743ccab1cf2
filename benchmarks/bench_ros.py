"""The ROS pipeline with its nodes as separate processes: lockstep real-time factor, odometry-to-
command latency beside a bare rclpy chain with the same hops, and recorder drops.

Run: ``.venv/bin/python benchmarks/bench_ros.py [--duration S]`` (or ``make bench``).

Latency is measured by one probe node that subscribes to ``/odom`` and ``/wheel_cmd``: the time
from an odometry message's arrival to the arrival of the command stamped with it covers the
observer, the hop to the tracker, the tracker and the hop back to the probe. The baseline is
the same shape in bare rclpy, measured in the same run: the probe publishes an Odometry on
``/ping``, an echo process republishes it on ``/pong1``, a second echo on ``/pong2``, and the
time from the probe's own copy of ``/ping`` to ``/pong2`` is taken, one message per round trip,
like the lockstep loop. Both use the executor the nodes use (rclpy's EventsExecutor).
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

from wmr_slip_control.tools.launch import find_executable, ros_environment, session_domain_id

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


def pipeline(duration: float, domain: int, workdir: Path) -> dict:
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import JointState

    from wmr_slip_control.messages import stamp_ns
    from wmr_slip_control.nodes.qos import STREAM

    extra = workdir / "duration.yaml"
    extra.write_text(f"skid_steer_sim:\n  ros__parameters:\n    duration: {duration}\n"
                     "    startup:\n      wait_for: ['/odom:4', '/joint_states:2', '/reference:2', '/slip_estimate:2',"
                     " '/wheel_cmd:3', '/tracker/error:1', '/tracker/cmd_twist:1', '/sim/slip_truth:1']\n")
    bag = workdir / "bag"
    node = rclpy.create_node("latency_probe")
    odom_at: dict[int, float] = {}
    cmd_at: dict[int, float] = {}
    node.create_subscription(Odometry, "/odom", lambda m: odom_at.setdefault(stamp_ns(m), time.perf_counter()), STREAM)
    node.create_subscription(JointState, "/wheel_cmd", lambda m: cmd_at.setdefault(stamp_ns(m), time.perf_counter()),
                             STREAM)
    executor = EventsExecutor()
    executor.add_node(node)
    log = workdir / "bringup.log"
    with log.open("w") as sink:
        bringup = subprocess.Popen([str(find_executable("wmr_bringup")), "paper_circle", "--output", str(bag),
                                    "--params-file", str(extra), "--domain-id", str(domain)],
                                   stdout=sink, stderr=subprocess.STDOUT, env=ros_environment(domain))
        while bringup.poll() is None:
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
    factor = next(float(line.rsplit("real-time factor ", 1)[1].split(")")[0])
                  for line in output.splitlines() if "real-time factor" in line)
    latencies = [(cmd_at[s] - odom_at[s]) * 1e3 for s in odom_at if s in cmd_at]
    recorded = {line.split("]: ")[-1].split(":")[0]: line.split("received ")[-1]
                for line in output.splitlines() if "received" in line and "written" in line}
    return {"factor": factor, "latencies": latencies, "recorded": recorded, "steps": int(round(duration * 100))}


def bare_chain(count: int, domain: int) -> list[float]:
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.experimental import EventsExecutor

    from wmr_slip_control.nodes.qos import STREAM

    env = ros_environment(domain)
    echoes = [subprocess.Popen([sys.executable, "-c", ECHO, f"echo{i}", src, dst], env=env)
              for i, (src, dst) in enumerate((("/ping", "/pong1"), ("/pong1", "/pong2")))]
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
    executor.add_node(node)
    deadline = time.monotonic() + 30.0
    while (pub.get_subscription_count() < 2 or node.count_publishers("/pong2") < 1) and time.monotonic() < deadline:
        spin(executor, 0.05)
    spin(executor, 1.0)
    send()
    deadline = time.monotonic() + 120.0
    while state["k"] < count and time.monotonic() < deadline:
        spin(executor, 0.05)
    for echo in echoes:
        echo.terminate()
        echo.wait(timeout=10)
    executor.remove_node(node)
    node.destroy_node()
    return latencies[100:]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=40.0, help="simulated seconds of the paper circle")
    args = parser.parse_args()
    domain = session_domain_id()
    os.environ.update(ros_environment(domain))
    import rclpy

    rclpy.init()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            run = pipeline(args.duration, domain, Path(tmp))
        chain = bare_chain(2000, domain)
    finally:
        rclpy.try_shutdown()
    lat = run["latencies"]
    print(f"lockstep, paper_circle at 100 Hz, {args.duration:g} s simulated, 5 node processes + recorder:")
    print(f"  real-time factor {run['factor']:.1f} (aim: >= 10)")
    print("\nodometry -> command latency at the probe (ms):")
    print("| path | samples | median | p99 |")
    print("|---|---|---|---|")
    print(f"| pipeline: /odom -> observer -> tracker -> /wheel_cmd | {len(lat)} | "
          f"{statistics.median(lat):.3f} | {percentile(lat, 0.99):.3f} |")
    print(f"| bare rclpy: /ping -> echo -> echo -> /pong2 | {len(chain)} | "
          f"{statistics.median(chain):.3f} | {percentile(chain, 0.99):.3f} |")
    print(f"  ratio pipeline / bare: median {statistics.median(lat) / statistics.median(chain):.2f}, "
          f"p99 {percentile(lat, 0.99) / percentile(chain, 0.99):.2f} (aim: <= 2)")
    print(f"\nrecorder: {run['steps']} steps published per stream topic; received and written:")
    drops = 0
    for topic, counts in sorted(run["recorded"].items()):
        received = int(counts.split(",")[0])
        # The reference generator publishes one tick ahead on simulated time.
        expected = {"/reference/path": 1, "/sim/done": 1, "/reference": run["steps"] + 1}.get(topic, run["steps"])
        drops += max(0, expected - received)
        print(f"  {topic}: {counts} (expected {expected})")
    print(f"  drops: {drops}")


if __name__ == "__main__":
    main()
