"""The real executables with the shipped YAMLs, started by wmr_bringup, and the bag they leave."""

from __future__ import annotations

import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosgraph_msgs.msg import Clock

from wmr_slip_control.core.simulator import simulate
from wmr_slip_control.core.timebase import NS_PER_S
from wmr_slip_control.nodes import convert
from wmr_slip_control.params.scenario import load_scenario
from wmr_slip_control.tools.launch import find_executable, session_domain_id

CONTRACT = {
    "/reference": "nav_msgs/msg/Odometry", "/reference/path": "nav_msgs/msg/Path", "/odom": "nav_msgs/msg/Odometry",
    "/joint_states": "sensor_msgs/msg/JointState", "/slip_estimate": "geometry_msgs/msg/Vector3Stamped",
    "/wheel_cmd": "sensor_msgs/msg/JointState", "/tracker/error": "geometry_msgs/msg/Vector3Stamped",
    "/tracker/cmd_twist": "geometry_msgs/msg/TwistStamped", "/sim/slip_truth": "geometry_msgs/msg/Vector3Stamped",
    "/clock": "rosgraph_msgs/msg/Clock", "/sim/done": "std_msgs/msg/Empty",
}
STEPS = 150


def _short(tmp_path: Path, seconds: float = STEPS / 100) -> Path:
    path = tmp_path / "short.yaml"
    # A loaded machine may take longer than the shipped 2 s (wall clock) for a step; the plant would
    # then hold the last command and the run would no longer be deterministic.
    path.write_text(f"skid_steer_sim:\n  ros__parameters:\n    duration: {seconds}\n    lockstep_timeout: 60.0\n")
    return path


def _bringup(scenario: str, output: Path, extra: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(find_executable("wmr_bringup")), scenario, "--output", str(output),
                           "--params-file", str(extra), "--quiet"], capture_output=True, text=True, timeout=300)


def _contents(bag: Path) -> dict[str, list]:
    topics: dict[str, list] = {}
    with AnyReader([bag]) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == CONTRACT
        for connection, _t, raw in reader.messages():
            topics.setdefault(connection.topic, []).append(reader.deserialize(raw, connection.msgtype))
    return topics


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("e2e")
    extra = _short(tmp)
    runs = []
    for name in ("first", "second"):
        completed = _bringup("paper_circle", tmp / name, extra)
        assert completed.returncode == 0, completed.stderr + completed.stdout
        runs.append((completed, tmp / name))
    return extra, runs


def test_bringup_runs_the_scenario_and_prints_the_bag_last(two_runs):
    _extra, runs = two_runs
    completed, bag = runs[0]
    assert completed.stdout.strip().splitlines()[-1] == f"bag: {bag}"
    topics = _contents(bag)
    for topic in ("/odom", "/joint_states", "/slip_estimate", "/wheel_cmd", "/tracker/error",
                  "/tracker/cmd_twist", "/sim/slip_truth", "/clock"):
        assert len(topics[topic]) == STEPS, topic
    # The reference generator runs one tick ahead on simulated time.
    assert len(topics["/reference"]) == STEPS + 1
    assert len(topics["/sim/done"]) == 1 and len(topics["/reference/path"]) == 1


def test_the_ros_trajectory_equals_the_offline_simulation(two_runs):
    extra, runs = two_runs
    topics = _contents(runs[0][1])
    expected = simulate(load_scenario("paper_circle", extra=[extra]))
    odom = sorted(topics["/odom"], key=lambda m: (m.header.stamp.sec, m.header.stamp.nanosec))
    x = np.array([m.pose.pose.position.x for m in odom])
    y = np.array([m.pose.pose.position.y for m in odom])
    assert np.max(np.abs(x - expected["x"])) < 1e-9
    assert np.max(np.abs(y - expected["y"])) < 1e-9


def test_the_physics_plant_through_the_nodes_equals_the_offline_simulation(tmp_path):
    # Three simulated seconds of the MuJoCo oil-patch run: the front wheels reach the oil at 2.4 s.
    extra = _short(tmp_path, seconds=3.0)
    completed = _bringup("oil_patch_physics", tmp_path / "physics", extra)
    assert completed.returncode == 0, completed.stderr + completed.stdout
    topics = _contents(tmp_path / "physics")
    expected = simulate(load_scenario("oil_patch_physics", extra=[extra]))

    def by_stamp(messages):
        return sorted(messages, key=lambda m: (m.header.stamp.sec, m.header.stamp.nanosec))

    odom = by_stamp(topics["/odom"])
    assert len(odom) == len(expected["t"]) == 300
    assert np.max(np.abs(np.array([m.pose.pose.position.x for m in odom]) - expected["x"])) < 1e-9
    assert np.max(np.abs(np.array([m.pose.pose.position.y for m in odom]) - expected["y"])) < 1e-9
    truth = by_stamp(topics["/sim/slip_truth"])
    assert np.max(np.abs(np.array([m.vector.x for m in truth]) - expected["true_left"])) < 1e-9
    assert np.max(np.abs(np.array([m.vector.y for m in truth]) - expected["true_right"])) < 1e-9
    assert np.max(np.abs(np.array([m.vector.z for m in truth]) - np.arctan(expected["true_sigma"]))) < 1e-9
    # The slip is the friction's: it moves when the wheels meet the oil.
    assert np.ptp(expected["true_left"][240:]) > 0.05


def test_two_runs_give_identical_messages_on_every_topic(two_runs):
    _extra, runs = two_runs
    first, second = (_contents(bag) for _completed, bag in runs)
    assert first.keys() == second.keys()
    for topic in first:
        assert len(first[topic]) == len(second[topic]), topic
        for a, b in zip(first[topic], second[topic]):
            assert repr(a) == repr(b), topic


@pytest.mark.parametrize("mode", [[], ["--single-process"]], ids=["five_processes", "single_process"])
def test_ctrl_c_stops_every_node_and_still_leaves_a_finished_bag(tmp_path, harness, mode):
    extra = _short(tmp_path, seconds=600.0)
    output = tmp_path / "interrupted"
    # In this session's domain, so that the test sees the run's /clock (which no node waits for).
    bringup = subprocess.Popen([str(find_executable("wmr_bringup")), "paper_circle", "--output", str(output),
                                "--params-file", str(extra), "--quiet", *mode, "--domain-id", str(session_domain_id())],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        clock = harness.listen("/clock", Clock)
        # One simulated second into the run: the recorder has been recording since the plant's
        # first step (the plant waits for its subscriptions).
        assert harness.spin_until(lambda: bool(clock) and convert.to_ns(clock[-1].clock) >= NS_PER_S
                                  or bringup.poll() is not None, timeout=120.0), "the run did not start"
        assert bringup.poll() is None, bringup.communicate()
        bringup.send_signal(signal.SIGINT)
        harness.spin_until(lambda: bringup.poll() is not None, timeout=60.0)
        out, err = bringup.communicate(timeout=10)
    finally:
        if bringup.poll() is None:
            bringup.kill()
    assert bringup.returncode != 0
    assert "interrupted; all nodes stopped" in err
    # Every node ended on the SIGINT that wmr_bringup forwarded, with exit code 0.
    assert "exited with code" not in err, err
    assert out.strip().splitlines()[-1] == f"bag: {output}"
    leftovers = subprocess.run(["pgrep", "-f", str(extra)], capture_output=True, text=True).stdout.split()
    assert leftovers == []
    assert (output / "metadata.yaml").is_file()
    with AnyReader([output]) as reader:
        assert sum(c.msgcount for c in reader.connections if c.topic == "/odom") > 0
