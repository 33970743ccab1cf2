"""The reference's rates from the reference generator to the tracker (``reference/rates``,
``reference_feedforward``): in process, on simulated time stepped by the test."""

from __future__ import annotations

import math
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from faults import Lockstep
from geometry_msgs.msg import AccelStamped
from nav_msgs.msg import Odometry
from ros_harness import CONFIG, Harness, params_args
from rosbags.highlevel import AnyReader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from wmr_slip_control.core.geometry import Pose2D
from wmr_slip_control.core.simulator import simulate
from wmr_slip_control.core.timebase import NS_PER_S
from wmr_slip_control.core.trajectories import ReferenceRates
from wmr_slip_control.nodes import convert
from wmr_slip_control.nodes.reference_generator import ReferenceGenerator
from wmr_slip_control.nodes.tracker import TrackerNode
from wmr_slip_control.params.scenario import load_scenario, node_values
from wmr_slip_control.params.schemas import REFERENCE_GENERATOR, TRACKER, controller_spec, trajectory_spec
from wmr_slip_control.tools.launch import find_executable

SINE = trajectory_spec(node_values(REFERENCE_GENERATOR, None) | {"trajectory.kind": "sine"})
PERIOD_NS = 10_000_000  # publish_rate 100 Hz of config/reference_generator.yaml
START_NS = 2 * NS_PER_S


def test_generator_publishes_the_rates_of_each_reference(harness: Harness) -> None:
    node = harness.add(ReferenceGenerator(context=harness.context, cli_args=params_args(
        CONFIG / "reference_generator.yaml", use_sim_time=True, **{"trajectory.kind": "sine"})))
    lock = Lockstep(harness, [node], {"/clock": Clock}, {"/reference": Odometry, "/reference/rates": AccelStamped})
    for k in range(5):
        lock.send("/clock", Clock(clock=convert.to_time(START_NS + k * PERIOD_NS)))
        lock.settle()
    trajectory = SINE.build()
    references, rates = lock.received["/reference"], lock.received["/reference/rates"]
    assert len(rates) == len(references) >= 5
    origin = convert.to_ns(references[0].header.stamp)
    for reference, msg in zip(references, rates):
        assert msg.header.stamp == reference.header.stamp and msg.header.frame_id == reference.header.frame_id
        t = (convert.to_ns(msg.header.stamp) - origin) / NS_PER_S
        assert convert.checked_rates(msg) == trajectory.rates(t)
    assert any(abs(convert.checked_rates(msg).domega) > 1e-3 for msg in rates)  # omega_r varies


def _command(harness: Harness, feedforward: bool) -> tuple[float, ...]:
    """The second wheel command (the first after the start-up zero) of a tracker (sync: exact,
    no slip compensation) fed, per stamp, one reference where omega_r changes, its rates and a
    pose off it."""
    settings = {"use_sim_time": True, "sync": "exact", "slip_compensation": False, "reference_feedforward": feedforward}
    node = harness.add(TrackerNode(context=harness.context, cli_args=params_args(CONFIG / "tracker.yaml", **settings)))
    lock = Lockstep(harness, [node], {"/clock": Clock, "/odom": Odometry, "/reference": Odometry,
                                      "/reference/rates": AccelStamped}, {"/wheel_cmd": JointState})
    for k in range(2):
        stamp = START_NS + k * PERIOD_NS
        lock.send("/clock", Clock(clock=convert.to_time(stamp)))
        lock.settle()
        lock.send_all({"/reference": [convert.reference_odometry(REFERENCE, stamp, "odom")],
                       "/reference/rates": [convert.reference_rates(RATES, stamp, "odom")]})
        lock.settle()
        odom = Odometry()
        odom.header.stamp, odom.header.frame_id, odom.child_frame_id = convert.to_time(stamp), "odom", "base_link"
        odom.pose.pose.position.x, odom.pose.pose.position.y = POSE.x, POSE.y
        odom.pose.pose.orientation.z, odom.pose.pose.orientation.w = math.sin(POSE.yaw / 2), math.cos(POSE.yaw / 2)
        lock.send("/odom", odom)
        lock.settle()
    commands = lock.received["/wheel_cmd"]
    assert [convert.to_ns(c.header.stamp) for c in commands] == [START_NS, START_NS + PERIOD_NS]
    return tuple(commands[-1].velocity)


REFERENCE = SINE.build().sample(1.0)
RATES = ReferenceRates(0.3, 0.8)
POSE = Pose2D(REFERENCE.x - 0.05, REFERENCE.y + 0.1, REFERENCE.yaw + 0.05)


def _expected(rates: ReferenceRates | None) -> tuple[float, ...]:
    """The core tracker's second command (the node's first after its zero) for the same inputs."""
    tracker = controller_spec(node_values(TRACKER, None) | {"slip_compensation": False}).build()
    for dt in (0.0, PERIOD_NS / NS_PER_S):
        out = (tracker.update(POSE, REFERENCE, None, dt) if rates is None
               else tracker.update(POSE, REFERENCE, None, dt, rates))
    return (out.wheels.left,) * 2 + (out.wheels.right,) * 2


@pytest.mark.parametrize("feedforward", [True, False])
def test_tracker_applies_the_rates_only_with_the_feedforward(harness: Harness, feedforward: bool) -> None:
    # Without the feedforward the node must not wait for the rates nor use them.
    assert _command(harness, feedforward) == pytest.approx(_expected(RATES if feedforward else None), rel=1e-12)


def test_the_rates_change_the_command() -> None:
    assert _expected(RATES) != _expected(None)


def _odometry(stamp: int) -> Odometry:
    odom = Odometry()
    odom.header.stamp, odom.header.frame_id, odom.child_frame_id = convert.to_time(stamp), "odom", "base_link"
    odom.pose.pose.position.x, odom.pose.pose.position.y = POSE.x, POSE.y
    odom.pose.pose.orientation.z, odom.pose.pose.orientation.w = math.sin(POSE.yaw / 2), math.cos(POSE.yaw / 2)
    return odom


def test_on_a_robot_missing_or_corrupt_rates_give_zero_wheel_speed_until_good_ones_arrive(harness: Harness) -> None:
    settings = {"use_sim_time": True, "sync": "latest", "slip_compensation": False, "reference_feedforward": True}
    node = harness.add(TrackerNode(context=harness.context, cli_args=params_args(CONFIG / "tracker.yaml", **settings)))
    lock = Lockstep(harness, [node], {"/clock": Clock, "/odom": Odometry, "/reference": Odometry,
                                      "/reference/rates": AccelStamped}, {"/wheel_cmd": JointState})
    corrupt = convert.reference_rates(RATES, START_NS, "odom")
    corrupt.accel.angular.z = math.nan
    for k, rates in enumerate([None, corrupt, RATES, RATES, RATES]):
        stamp = START_NS + k * PERIOD_NS
        lock.send("/clock", Clock(clock=convert.to_time(stamp)))
        lock.settle()
        inputs = {"/reference": [convert.reference_odometry(REFERENCE, stamp, "odom")]}
        if rates is corrupt:
            corrupt.header.stamp = convert.to_time(stamp)
            inputs["/reference/rates"] = [corrupt]
        elif rates is not None:
            inputs["/reference/rates"] = [convert.reference_rates(rates, stamp, "odom")]
        lock.send_all(inputs)
        lock.settle()
        lock.send("/odom", _odometry(stamp))
        lock.settle()
    speeds = [max(map(abs, c.velocity)) for c in lock.received["/wheel_cmd"]]
    # No rates, then only a NaN one: zero. Good rates: the start-up zero, then tracking.
    assert speeds[:3] == [0.0, 0.0, 0.0] and min(speeds[3:]) > 0.0, speeds
    assert node._rates_guard is not None and node._rates_guard.dropped == 1


def test_the_five_nodes_with_the_feedforward_equal_the_offline_simulation(tmp_path: Path) -> None:
    """The rates cross ROS (/reference/rates, sync: exact) exactly as the offline simulator passes them."""
    extra = tmp_path / "feedforward.yaml"
    extra.write_text("skid_steer_sim:\n  ros__parameters:\n    duration: 1.5\n    lockstep_timeout: 60.0\n"
                     "tracker:\n  ros__parameters:\n    reference_feedforward: true\n")
    completed = subprocess.run([str(find_executable("wmr_bringup")), "paper_sine", "--output", str(tmp_path / "bag"),
                                "--params-file", str(extra), "--quiet"], capture_output=True, text=True, timeout=300)
    assert completed.returncode == 0, completed.stderr + completed.stdout
    with AnyReader([tmp_path / "bag"]) as reader:
        odom = [reader.deserialize(raw, c.msgtype) for c, _t, raw in reader.messages()
                if c.topic == "/odom"]
    odom.sort(key=lambda m: convert.to_ns(m.header.stamp))
    scenario = load_scenario("paper_sine", extra=[extra])
    assert scenario.controller.reference_feedforward
    expected = simulate(scenario)
    without = simulate(replace(scenario, controller=replace(scenario.controller, reference_feedforward=False)))
    y = np.array([m.pose.pose.position.y for m in odom])
    assert np.max(np.abs(y - expected["y"])) < 1e-9
    assert np.max(np.abs(y - without["y"])) > 1e-6  # the feedforward acted
