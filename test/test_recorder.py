"""bag_recorder: rosbag2 MCAP output readable by rosbags and mcap, and clean shutdowns."""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message
from ros_harness import CONFIG, Harness, new_context, params_args
from rosbags.highlevel import AnyReader
from std_msgs.msg import Empty

from wmr_slip_control.nodes import convert
from wmr_slip_control.nodes.bag_recorder import BagRecorder
from wmr_slip_control.nodes.qos import LATCHED
from wmr_slip_control.tools.launch import (
    find_executable,
    ros_environment,
    session_domain_id,
)


def _odom(k: int) -> Odometry:
    msg = Odometry()
    msg.header.stamp = convert.to_time(k * 10_000_000)
    msg.header.frame_id = "odom"
    msg.pose.pose.position.x = 0.1 * k
    msg.pose.pose.orientation.w = 1.0
    return msg


def _bag_messages(path: Path) -> dict[str, list[bytes]]:
    found: dict[str, list[bytes]] = {}
    with AnyReader([path]) as reader:
        for connection, _t, raw in reader.messages():
            found.setdefault(connection.topic, []).append(bytes(raw))
    return found


def test_recorder_writes_payloads_as_received_and_stops_on_the_stop_topic(tmp_path):
    context = new_context()
    harness = Harness(context)
    try:
        output = tmp_path / "bag"
        recorder = harness.add(BagRecorder(context=context, cli_args=params_args(
            CONFIG / "bag_recorder.yaml", output=str(output), drain_time=0.2)))
        odom_pub = harness.publisher("/odom", Odometry)
        done_pub = harness.probe.create_publisher(Empty, "/sim/done", LATCHED)
        assert harness.spin_until(lambda: odom_pub.get_subscription_count() == 1, timeout=15.0)
        sent = []
        for k in range(200):
            msg = _odom(k)
            odom_pub.publish(msg)
            sent.append(msg)
            harness.spin_for(0.001)
        done_pub.publish(Empty())
        assert harness.spin_until(lambda: recorder.done.done(), timeout=15.0)
        recorder.close()
    finally:
        harness.close()
        context.try_shutdown()
    assert (output / "metadata.yaml").is_file()
    recorded = _bag_messages(output)
    # CDR padding bytes are not defined, so payloads are compared by content.
    assert [deserialize_message(raw, Odometry) for raw in recorded["/odom"]] == sent
    assert len(recorded["/sim/done"]) == 1
    with open(next(output.glob("*.mcap")), "rb") as stream:
        summary = make_reader(stream).get_summary()
    schemas = {s.name: s for s in summary.schemas.values()}
    assert schemas["nav_msgs/msg/Odometry"].encoding == "ros2msg"
    assert b"geometry_msgs/PoseWithCovariance" in schemas["nav_msgs/msg/Odometry"].data
    assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}


def _publish_from(domain: int, count: int) -> subprocess.Popen:
    script = (
        "import time, rclpy\n"
        "from nav_msgs.msg import Odometry\n"
        "from wmr_slip_control.nodes.qos import STREAM\n"
        "rclpy.init(); node = rclpy.create_node('talker')\n"
        "pub = node.create_publisher(Odometry, '/odom', STREAM)\n"
        "deadline = time.monotonic() + 20\n"
        "while pub.get_subscription_count() == 0 and time.monotonic() < deadline: time.sleep(0.05)\n"
        "time.sleep(0.3)\n"
        f"for k in range({count}):\n"
        "    m = Odometry(); m.pose.pose.position.x = float(k); pub.publish(m); time.sleep(0.002)\n"
        "from rclpy.duration import Duration\n"
        "pub.wait_for_all_acked(Duration(seconds=5)); print('sent', flush=True)\n"
        "rclpy.shutdown()\n"
    )
    import sys

    return subprocess.Popen([sys.executable, "-c", script], env=ros_environment(domain), stdout=subprocess.PIPE,
                            text=True)


@pytest.mark.parametrize("stop_signal", [signal.SIGINT, signal.SIGTERM])
def test_recorder_finishes_the_bag_on_a_signal_and_loses_nothing_it_received(tmp_path, stop_signal):
    domain = session_domain_id()
    output = tmp_path / "bag"
    recorder = subprocess.Popen(
        [str(find_executable("bag_recorder")), "--ros-args", "--params-file", str(CONFIG / "bag_recorder.yaml"),
         "-p", f"output:={output}", "-p", "topics:=['/odom']", "-p", "stop_topic:=''"],
        env=ros_environment(domain), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        talker = _publish_from(domain, 300)
        assert talker.communicate(timeout=60)[0].strip() == "sent"
        time.sleep(0.3)
        recorder.send_signal(stop_signal)
        out, _ = recorder.communicate(timeout=30)
    finally:
        if recorder.poll() is None:
            recorder.kill()
    assert recorder.returncode == 0, out
    assert "/odom: received 300, written 300" in out
    assert (output / "metadata.yaml").is_file()
    assert len(_bag_messages(output)["/odom"]) == 300
