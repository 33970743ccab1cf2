"""reference_generator ``trajectory.kind: path`` (nodes/reference_generator.py, core/path_follower.py)
and skid_steer_sim ``end_on_goal_after``: in process, on simulated time stepped by the test and
counted by faults.Lockstep, so every assertion is about messages handled, not about waiting."""

from __future__ import annotations

import math

import numpy as np
import pytest
from faults import Lockstep
from geometry_msgs.msg import AccelStamped, PoseStamped
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import Log
from rclpy.parameter import Parameter
from ros_harness import CONFIG, params_args
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Empty

from wmr_slip_control.core.geometry import Pose2D
from wmr_slip_control.core.kinematics import WheelSpeeds
from wmr_slip_control.core.path_files import read_path_file
from wmr_slip_control.core.paths import SpeedLimits, build_path, clean_points
from wmr_slip_control.core.plant import PlantMeasurement
from wmr_slip_control.nodes import convert
from wmr_slip_control.nodes.qos import LATCHED
from wmr_slip_control.nodes.reference_generator import ReferenceGenerator
from wmr_slip_control.nodes.skid_steer_sim import SkidSteerSim
from wmr_slip_control.params.spec import ParameterError

PERIOD_NS = 10_000_000
LIMITS = SpeedLimits(v_max=0.6, a_max=0.5, d_max=0.5, a_lat_max=0.5)
S_CURVE = read_path_file(CONFIG / "paths" / "s_curve.csv")
JOINTS = ["front_left_wheel_joint", "rear_left_wheel_joint", "front_right_wheel_joint", "rear_right_wheel_joint"]
PATH_PARAMS = {"path__v_max": 0.6, "path__a_max": 0.5, "path__d_max": 0.5, "path__a_lat_max": 0.5,
               "path__max_lead": 0.3, "path__goal_tolerance": 0.05}


def _odom(stamp_ns: int, x: float, y: float, yaw: float = 0.0, frame: str = "odom") -> Odometry:
    m = PlantMeasurement(stamp_ns=stamp_ns, pose=Pose2D(x, y, yaw), forward_speed=0.0, lateral_speed=0.0,
                         yaw_rate=0.0, encoder_left=0.0, encoder_right=0.0, wheel_angle_left=0.0,
                         wheel_angle_right=0.0, true_slip=None)
    return convert.odometry(m, frame, "base_link")


def _path_msg(points, frame: str = "odom") -> PathMsg:
    msg = PathMsg()
    msg.header.frame_id = frame
    for x, y in points:
        pose = PoseStamped()
        pose.header.frame_id = frame
        pose.pose.position.x, pose.pose.position.y = float(x), float(y)
        pose.pose.orientation.w = 1.0
        msg.poses.append(pose)
    return msg


class PathGenerator:
    """A path-following reference generator on simulated time, its inputs and outputs."""

    def __init__(self, harness, **params) -> None:
        self.harness = harness
        values = {"use_sim_time": True, "time_origin": "clock_zero", "trajectory__kind": "path", **PATH_PARAMS,
                  **params}
        self.node = harness.add(ReferenceGenerator(context=harness.context, cli_args=params_args(
            CONFIG / "reference_generator.yaml", **values)))
        self.logs = harness.listen("/rosout", Log)
        self.lock = Lockstep(harness, [self.node], {"/clock": Clock, "/odom": Odometry, "/path": PathMsg},
                             {"/reference": Odometry, "/reference/rates": AccelStamped, "/reference/path": PathMsg,
                              "/goal_reached": Bool},
                             latched=["/reference/path", "/goal_reached"])
        self.references = self.lock.received["/reference"]
        self.rates = self.lock.received["/reference/rates"]
        self.paths = self.lock.received["/reference/path"]
        self.goals = self.lock.received["/goal_reached"]
        self.k = -1

    def step(self, robot: tuple[float, float] | None = None, odom_first: bool = True) -> None:
        """One tick; the robot where it is told, or where the last reference put it."""
        self.k += 1
        stamp = self.k * PERIOD_NS
        if robot is None:
            last = convert.reference_of(self.references[-1]) if self.references else None
            robot = (0.0, 0.0) if last is None else (last.x, last.y)
        messages = [("/odom", _odom(stamp, *robot)), ("/clock", Clock(clock=convert.to_time(stamp)))]
        for topic, msg in messages if odom_first else reversed(messages):
            self.lock.send(topic, msg)
        self.lock.settle()

    def send_path(self, msg: PathMsg) -> None:
        self.lock.send("/path", msg)
        self.lock.settle()

    def samples(self):
        return [convert.reference_of(m) for m in self.references]

    def warnings(self) -> list[str]:
        return [log.msg for log in self.logs if log.name == "reference_generator" and log.level == Log.WARN]


def test_a_robot_that_keeps_up_gets_the_path_in_time_whatever_the_order_of_odometry_and_clock(harness):
    gen = PathGenerator(harness, trajectory__file="paths/s_curve.csv", path__anchor="path")
    trajectory = build_path(S_CURVE, LIMITS)
    for k in range(300):
        gen.step(odom_first=k % 2 == 0)
    stamps = [convert.to_ns(m.header.stamp) for m in gen.references]
    assert stamps == [k * PERIOD_NS for k in range(301)]
    assert [convert.to_ns(m.header.stamp) for m in gen.rates] == stamps
    for stamp, got, rates in zip(stamps, gen.samples(), gen.rates):
        want, dv, domega = trajectory.sample_with_derivatives(stamp / 1e9)
        assert (got.x, got.y, got.v, got.omega) == pytest.approx((want.x, want.y, want.v, want.omega), abs=1e-9)
        assert convert.checked_rates(rates) == pytest.approx((dv, domega), abs=1e-9)
    assert max(abs(convert.checked_rates(m).domega) for m in gen.rates) > 0.1  # the S-curve's turns
    assert [g.data for g in gen.goals] == [False]
    (path,) = gen.paths
    ends = path.poses[0].pose.position, path.poses[-1].pose.position
    assert (ends[0].x, ends[0].y, ends[1].x, ends[1].y) == pytest.approx((0.0, 0.0, 4.0, 1.5), abs=1e-9)
    assert len(path.poses) == int(trajectory.length / 0.05) + 1


def test_without_the_odometry_of_a_tick_its_look_ahead_waits(harness):
    gen = PathGenerator(harness, trajectory__file="paths/s_curve.csv", path__anchor="path")
    gen.step()
    count = len(gen.references)
    gen.lock.send("/clock", Clock(clock=convert.to_time(PERIOD_NS)))
    gen.lock.settle()
    assert len(gen.references) == count, "published without the odometry of its tick"
    gen.lock.send("/odom", _odom(PERIOD_NS, 0.0, 0.0))
    gen.lock.settle()
    assert convert.to_ns(gen.references[-1].header.stamp) == 2 * PERIOD_NS


def test_a_robot_held_back_makes_the_reference_wait_within_max_lead(harness):
    gen = PathGenerator(harness, trajectory__file="paths/s_curve.csv", path__anchor="path")
    for _ in range(500):
        gen.step(robot=(0.0, 0.0))
    last = gen.samples()[-1]
    # The S starts with 0.5 m of straight line along x: the reference's lead is its x.
    assert last.x == pytest.approx(0.3, abs=1e-6) and last.y == pytest.approx(0.0, abs=1e-9)
    assert gen.samples()[-2] == last, "the reference moved while it waited"
    assert last.v > 0.0, "a waiting reference keeps the path's speed as feed-forward"
    # Released, it resumes from where it waited, without a jump.
    for _ in range(20):
        gen.step()
    xs = [s.x for s in gen.samples()[-21:]]
    assert all(0.0 <= b - a <= 0.6 * 0.01 + 1e-9 for a, b in zip(xs, xs[1:]))


def test_goal_reached_turns_true_at_rest_at_the_end_with_the_robot_within_the_tolerance(harness):
    gen = PathGenerator(harness, trajectory__file="paths/s_curve.csv", path__anchor="path")
    trajectory = build_path(S_CURVE, LIMITS)
    steps = int(trajectory.duration / 0.01) + 3
    for _ in range(steps):
        gen.step()
    assert [g.data for g in gen.goals] == [False, True]
    final = gen.samples()[-1]
    assert (final.x, final.y, final.v, final.omega) == pytest.approx((4.0, 1.5, 0.0, 0.0), abs=1e-9)


def test_goal_reached_stays_false_while_the_robot_is_beyond_the_tolerance(harness):
    gen = PathGenerator(harness, trajectory__file="paths/s_curve.csv", path__anchor="path",
                        path__max_lead=10.0)
    for _ in range(int(build_path(S_CURVE, LIMITS).duration / 0.01) + 50):
        gen.step(robot=(3.9, 1.5))  # 10 cm short of the goal
    assert gen.samples()[-1].v == 0.0
    assert [g.data for g in gen.goals] == [False]


def test_anchor_robot_starts_the_path_where_the_robot_stands_along_its_heading(harness):
    gen = PathGenerator(harness, trajectory__file="paths/s_curve.csv", path__anchor="robot")
    gen.k += 1
    gen.lock.send("/odom", _odom(0, 1.0, 2.0, 0.5))
    gen.lock.send("/clock", Clock(clock=convert.to_time(0)))
    gen.lock.settle()
    first = gen.samples()[0]
    assert (first.x, first.y, first.yaw, first.v) == pytest.approx((1.0, 2.0, 0.5, 0.0), abs=1e-9)


def _running(harness, **params) -> PathGenerator:
    gen = PathGenerator(harness, path__anchor="path", **params)
    gen.step()
    assert gen.references == [], "a reference before any path"
    # Taken on the next tick: its look-ahead, 2 periods, is the path's time 0.
    gen.send_path(_path_msg([(x, 0.0) for x in np.arange(0.0, 5.01, 0.1)]))
    for _ in range(100):
        gen.step()
    return gen


BAD_PATHS = {
    "nan": (_path_msg([(0.0, 0.0), (math.nan, 1.0), (2.0, 0.0)]), "pose 1 is not finite"),
    "one pose": (_path_msg([(1.0, 1.0)]), "a path needs at least two poses, got 1"),
    "empty": (_path_msg([]), "a path needs at least two poses, got 0"),
    "duplicates only": (_path_msg([(1.0, 1.0)] * 4), "the path has no length"),
    "cusp": (_path_msg([(0.0, 0.0), (1.0, 0.0), (2.0, 0.0), (1.0, 0.0)]), "cusp at pose 2"),
    "frame": (_path_msg([(0.0, 0.0), (3.0, 0.0)], frame="map"), "path in frame 'map', not the reference frame"),
    "reverses at the join": (_path_msg([(5.0, 0.0), (0.0, 0.0)]), "cusp at the join point"),
}


@pytest.mark.parametrize("case", sorted(BAD_PATHS))
def test_a_bad_path_on_the_topic_is_warned_about_and_the_reference_goes_on(harness, case):
    gen = _running(harness)
    msg, problem = BAD_PATHS[case]
    gen.send_path(msg)
    for _ in range(50):
        gen.step()
    warnings = gen.warnings()
    assert len(warnings) == 1 and problem in warnings[0], warnings
    assert "the reference goes on unchanged" in warnings[0] and "\n" not in warnings[0]
    # Exactly the straight path it followed: y = 0 along x, on at its pace.
    reference = build_path(clean_points([(x, 0.0) for x in np.arange(0.0, 5.01, 0.1)]), LIMITS)
    for msg_ in gen.references:
        got = convert.reference_of(msg_)
        want = reference.sample((convert.to_ns(msg_.header.stamp) - 2 * PERIOD_NS) / 1e9)
        assert (got.x, got.y, got.v) == pytest.approx((want.x, want.y, want.v), abs=1e-9)
    assert [g.data for g in gen.goals] == [False]


def test_a_new_path_replaces_the_old_one_smoothly_and_is_followed_to_its_end(harness):
    gen = _running(harness)
    before = len(gen.references)
    # Ahead and to the left: the join turns from the straight line onto it.
    gen.send_path(_path_msg([(x, 0.5 * (x - 1.0)) for x in np.arange(1.5, 4.01, 0.1)]))
    for _ in range(1200):
        gen.step()
    samples = gen.samples()
    for a, b in zip(samples[before - 2:], samples[before - 1:]):
        assert math.hypot(b.x - a.x, b.y - a.y) <= 0.6 * 0.01 + 1e-9
        assert abs(b.v - a.v) <= 0.5 * 0.01 + 1e-9
        assert abs(math.remainder(b.yaw - a.yaw, 2 * math.pi)) < 0.01
    assert (samples[-1].x, samples[-1].y, samples[-1].v) == pytest.approx((4.0, 1.5, 0.0), abs=1e-9)
    assert [g.data for g in gen.goals] == [False, False, True]
    assert len(gen.paths) == 2 and gen.warnings() == []


def test_a_path_file_that_does_not_parse_stops_the_node_with_one_line(harness, tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y\n0,0\n1,zero\n")
    with pytest.raises(ParameterError) as info:
        ReferenceGenerator(context=harness.context, cli_args=params_args(
            CONFIG / "reference_generator.yaml", trajectory__kind="path", trajectory__file=str(bad)))
    message = str(info.value)
    assert message == f"reference_generator: invalid trajectory.file: {bad} line 3: y is 'zero', not a number"


def test_switching_to_or_from_path_at_runtime_is_refused(harness):
    gen = PathGenerator(harness, trajectory__file="paths/s_curve.csv")
    (result,) = gen.node.set_parameters([Parameter("trajectory.kind", value="circle")])
    assert not result.successful and "cannot switch to or from 'path'" in result.reason


def test_the_plant_ends_the_run_end_on_goal_after_goal_reached_turned_true(harness, tmp_path):
    overrides = tmp_path / "goal.yaml"
    overrides.write_text("skid_steer_sim:\n  ros__parameters:\n    duration: 5.0\n    end_on_goal_after: 0.1\n"
                         "    startup: {wait_for: ['/odom:1'], settle_time: 0.0}\n")
    node = harness.add(SkidSteerSim(context=harness.context,
                                    cli_args=params_args(CONFIG / "skid_steer_sim.yaml", overrides)))
    odoms = harness.listen("/odom", Odometry)
    done = harness.listen("/sim/done", Empty, latched=True)
    goal = harness.probe.create_publisher(Bool, "/goal_reached", LATCHED)
    harness.publisher("/wheel_cmd", JointState)
    answered = 0
    while not done and harness.spin_until(lambda: len(odoms) > answered or bool(done), timeout=10.0):
        if len(odoms) > answered:
            if answered == 20:
                # While the plant waits for the command of step 20 (0.2 s), so the end is 0.3 s.
                goal.publish(Bool(data=True))
                assert harness.spin_until(lambda: node._end_ns is not None)
            stamp = convert.to_ns(odoms[answered].header.stamp)
            harness.publish("/wheel_cmd", convert.wheel_command(stamp, WheelSpeeds(1.0, 1.0), JOINTS[:2], JOINTS[2:]))
            answered += 1
    assert done
    # goal_reached arrived at step 20 (0.2 s): the run ends 0.1 s later, after 30 steps, not 500.
    assert len(odoms) == 30 and node.done.result() == 0
