"""``reference_generator``: publishes the reference trajectory.

``/reference`` (nav_msgs/Odometry, frame ``odom``): the reference pose, ``twist.linear.x`` v_r
and ``twist.angular.z`` omega_r, stamped with the time it is the reference for.
``/reference/rates`` (geometry_msgs/AccelStamped, same stamp and frame, published beside each
/reference): ``accel.linear.x`` dv_r/dt and ``accel.angular.z``
domega_r/dt, for the tracker's ``reference_feedforward``.
``/reference/path`` (nav_msgs/Path, transient-local): ``path.duration`` seconds of the
reference, for RViz or Foxglove. A path that cannot be built (the trajectory breaks within
``path.duration``) is logged once and left out; ``/reference`` goes on regardless.

On simulated time (``use_sim_time: true``) it publishes, on every ``/clock`` tick that reaches
the next publication time, the reference for that tick and for the next tick of its rate (one
period ahead, on the grid of ``publish_rate`` from the reference's time 0), each stamped with
the time it is the reference for: a lockstep tracker then finds the reference of its
odometry's stamp already waiting, which takes this node off the loop's critical path. On the
wall clock it publishes the current reference on a timer.

Hostile clocks: a tick before the previous one (a restarted simulation, a looping bag) restarts
the reference there, as if the node had just started (with ``time_origin: first_tick`` the
reference begins again from its start). A tick more than :data:`MAX_CLOCK_JUMP` after the
previous one, or whose look-ahead stamp no ``builtin_interfaces/Time`` can hold, is dropped
with a throttled warning; the reference resumes when the clock returns within reach (with
``time_origin: clock_zero`` a clock that starts further than that from 0, such as a robot's
epoch time, is never followed: use ``first_tick``). Each tick publishes at most two references,
however far the clock moved.

Start (``start_on``), so that the reference does not run away before the robot is ready:

* ``first_tick``: the reference's time 0 is its first publication (``time_origin``);
* ``trigger``: a call of ``~/start`` (std_srvs/Trigger); ``enable``: the first rising edge of
  ``enable`` (std_msgs/Bool, latched, as the tracker reads it; a ``true`` already latched when
  the node starts is one). Time 0 is that moment: on simulated time the newest /clock tick
  taken (or the first one, if none has come yet), on the wall clock the node clock's now. The
  reference of time 0 and the next one are published at once, then the rate's grid from there.

Until the start nothing is published, not even ``/reference/path`` (its stamps count from time
0). A reference held at the start pose with v_r = omega_r = 0 was the alternative, and the worse
one: the tracker would servo the robot onto the start pose, moving it before anyone said go, on
an error that with omega_r = 0 the paper's law cannot remove sideways. With no reference the
tracker's watchdog commands zero ("no fresh reference", logged once) and the robot stays where
it is; the first reference resumes tracking from zero within the acceleration limits.

Once started the reference runs on: a second call of ``~/start`` answers ``success: false``
("already started at t=... s"), since restarting would step the reference back to the start
pose under a moving robot; a later ``enable`` false does not stop the clock (the tracker
ramps the robot down and holds it), and true again does not restart it. A /clock that goes back
re-arms the start as if the node had just started: ``trigger`` waits for a new call, ``enable``
starts at once if its newest value is true. ``start_on`` other than ``first_tick`` needs
``time_origin: first_tick``: ``clock_zero`` (lockstep simulation) fixes time 0 at ROS time 0.

``trajectory.kind: path`` follows a path (docs/paths.md; core/path_follower.py): the poses of
``trajectory.file`` (read at start-up; a file that does not parse stops the node with one line,
exit 2) or, with no file, of the newest nav_msgs/Path on ``path`` (reliable and volatile, so
that both a planner's volatile and a latched publisher match). The reference advances along it
with the robot's projection (``odom``) and waits while it leads that by more than
``path.max_lead``; it comes to rest at the final pose, and ``goal_reached`` (std_msgs/Bool,
latched) turns true once the robot is within ``path.goal_tolerance`` of it, false when a path
starts. A new path continues the last reference published (core/paths.py ``join_path``). A
path on the topic that cannot be followed (a non-finite pose, fewer than two distinct poses, a
cusp, another frame than ``frame_id`` with ``path.anchor: path``, a join that reverses) is
warned about in one line and ignored: the reference goes on along the path it follows.
``reference/path`` is the path itself, one pose every :data:`PATH_PREVIEW_STEP` of arc,
stamped with the time the reference reaches it if the robot keeps up.

On simulated time the path's reference is a function of the messages alone, so that a lockstep
run repeats exactly: the reference for the tick after tick ``t_k`` (and for ``t_k`` itself when
it is published on that tick) is computed from the newest odometry stamped at or before
``t_k``, once the tick and an odometry stamped at or after ``t_k`` have both arrived, in either
order (one topic's messages arrive in order, so no later one can be stamped before ``t_k``).
Without odometry the path's reference is not published; a pose that lags the clock (a delayed
pose source) delays it by as much, up to :data:`MAX_PENDING_TICKS` ticks. On the wall clock
each reference uses the newest odometry.
"""

from __future__ import annotations

from collections import deque
from pathlib import Path as FilePath
from typing import Any

from geometry_msgs.msg import AccelStamped
from nav_msgs.msg import Odometry, Path
from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from ..core.geometry import Pose2D
from ..core.path_files import read_path_file
from ..core.path_follower import PathFollower, PathSettings
from ..core.paths import PathError, PathPoints, build_path, clean_points
from ..core.timebase import NS_PER_S, seconds_to_ns
from ..core.trajectories import ReferenceSample, TrajectoryError
from ..messages import MessageError, checked_pose
from ..params.scenario import config_dir
from ..params.schemas import MAX_PATH_POSES, REFERENCE_GENERATOR, path_limits, trajectory_spec
from ..params.spec import ParameterError
from . import convert
from .guards import InputGuard
from .params import RuntimeParameters, declare
from .qos import COMMAND, LATCHED, OVERRIDABLE, STREAM
from .runtime import WmrNode, main_for

MAX_CLOCK_JUMP = 60.0
"""s. The furthest one /clock tick may lead the previous one. The reference's heading is
unwrapped along a grid from the last time sampled (core/trajectories.py), about 1 ms of CPU per
10 s of reference time, so a clock that leaps 1e6 s ahead would stall the node for minutes;
60 s is far beyond any gap of a replayed or simulated clock and costs under 10 ms."""
MAX_STAMP_NS = (2**31 - 1) * NS_PER_S + NS_PER_S - 1
"""The latest time a ``builtin_interfaces/Time`` (int32 seconds) holds."""
MAX_PENDING_TICKS = 200
"""Ticks a path's reference may wait for their odometry: twice the simulator's largest
``odometry.delay_steps``; beyond that the oldest are skipped (the next reference published
still advances by the whole time)."""
PATH_PREVIEW_STEP = 0.05
"""m of arc between the poses of reference/path for a path (widened to keep at most
MAX_PATH_POSES)."""
PATH_INPUT = COMMAND
"""A path on ``path``: reliable, volatile (matches a volatile planner and a latched publisher
alike; a transient-local subscription would refuse the volatile one), and only the newest
counts."""


def resolve_path_file(name: str) -> FilePath:
    """``trajectory.file``: absolute, or relative to the package's config directory."""
    path = FilePath(name).expanduser()
    return path if path.is_absolute() else config_dir() / path


class ReferenceGenerator(WmrNode):
    def __init__(self, **node_options: Any) -> None:
        super().__init__("reference_generator", **node_options)
        values = declare(self, REFERENCE_GENERATOR)
        self._runtime = RuntimeParameters(self, REFERENCE_GENERATOR, values, self._reconfigure)
        self._frame = values["frame_id"]
        self._fixed_origin = values["time_origin"] == "clock_zero"
        self._origin_ns: int | None = 0 if self._fixed_origin else None
        self._ahead_ns: int | None = None
        self._last_tick_ns: int | None = self._origin_ns
        self._ticked = False
        self._start_on = values["start_on"]
        self._started = self._start_on == "first_tick"
        self._enabled = False
        self._follower: PathFollower | None = None
        self._configure(values)
        self._publisher = self.create_publisher(Odometry, "reference", STREAM, qos_overriding_options=OVERRIDABLE)
        self._path_publisher = self.create_publisher(Path, "reference/path", LATCHED)
        self._rates_publisher = self.create_publisher(AccelStamped, "reference/rates", STREAM,
                                                      qos_overriding_options=OVERRIDABLE)
        self._sim_time = self.get_parameter("use_sim_time").value
        if values["trajectory.kind"] == "path":
            self._init_path(values)
        if self._sim_time:
            self._clock_guard = InputGuard(self, "/clock")
            self.create_subscription(Clock, "/clock", self._on_clock, STREAM)
        else:
            self._timer = self.create_timer(1.0 / values["publish_rate"], self._on_timer, autostart=self._started)
        if self._start_on == "trigger":
            self.create_service(Trigger, "~/start", self._on_start)
            self.get_logger().info(f"publishing no reference until {self.resolve_service_name('~/start')} is called")
        elif self._start_on == "enable":
            subscription = self.create_subscription(Bool, "enable", self._on_enable, LATCHED)
            self.get_logger().info(f"publishing no reference until {subscription.topic_name} is true")

    def _init_path(self, values: dict) -> None:
        self.add_on_set_parameters_callback(self._keep_path_kind)
        self._follower = PathFollower(PathSettings(
            path_limits(values), values["path.max_lead"], values["path.window"], values["path.anchor"],
            values["path.join_length"], values["path.goal_tolerance"]))
        self._min_spacing = values["path.min_spacing"]
        self._anchor_to_frame = values["path.anchor"] == "path"
        self._pending: PathPoints | None = None
        self._file_points: PathPoints | None = None
        self._source: PathPoints | None = None
        self._goal: bool | None = None
        self._poses: deque[tuple[int, Pose2D]] = deque(maxlen=MAX_PENDING_TICKS)
        self._due: deque[int] = deque(maxlen=MAX_PENDING_TICKS)
        self._robot: Pose2D | None = None
        self._odom_guard = InputGuard(self, "odom")
        self.create_subscription(Odometry, "odom", self._on_odom, STREAM, qos_overriding_options=OVERRIDABLE)
        self._goal_publisher = self.create_publisher(Bool, "goal_reached", LATCHED)
        self._path_guard = InputGuard(self, "path")
        if values["trajectory.file"]:
            filename = resolve_path_file(values["trajectory.file"])
            try:
                self._file_points = read_path_file(filename, self._min_spacing)
                # Anchoring moves the path rigidly, so what builds here builds where it is placed.
                build_path(self._file_points, self._follower.settings.limits, name=str(filename))
            except PathError as exc:
                raise ParameterError(f"reference_generator: invalid trajectory.file: {exc}") from None
            self._pending = self._file_points
            self.get_logger().info(f"following {filename}: {len(self._file_points.x)} poses")
        else:
            subscription = self.create_subscription(Path, "path", self._on_path, PATH_INPUT,
                                                    qos_overriding_options=OVERRIDABLE)
            self.get_logger().info(f"publishing no reference until a path arrives on {subscription.topic_name}")

    def _keep_path_kind(self, parameters: list[Parameter]) -> SetParametersResult:
        # The path's inputs and outputs exist only when the node starts with kind 'path'.
        for parameter in parameters:
            if parameter.name == "trajectory.kind" and (parameter.value == "path") != (self._follower is not None):
                return SetParametersResult(successful=False, reason="trajectory.kind: cannot switch to or from "
                                           "'path' while running; restart the node")
        return SetParametersResult(successful=True)

    def _configure(self, values: dict) -> None:
        if values["trajectory.kind"] != "path":
            self._trajectory = trajectory_spec(values).build()
        self._period_ns = seconds_to_ns(1.0 / values["publish_rate"])
        self._path_duration = values["path.duration"]
        self._path_step = values["path.resolution"]
        self._path_due = True

    def _reconfigure(self, values: dict) -> None:
        self._configure(values)
        if hasattr(self, "_timer"):
            self._timer.timer_period_ns = self._period_ns

    def _on_clock(self, msg: Clock) -> None:
        stamp = convert.to_ns(msg.clock)
        last = self._last_tick_ns
        if last is not None and stamp < last:
            self._restart(last, stamp)
        elif last is not None and stamp - last > MAX_CLOCK_JUMP * NS_PER_S:
            since = "the last tick" if self._ticked else "time 0 (time_origin: clock_zero)"
            self._clock_guard.drop(f"tick {stamp / NS_PER_S:.9g} s lies {(stamp - last) / NS_PER_S:.6g} s past "
                                   f"{since}, more than {MAX_CLOCK_JUMP:g} s")
            return
        if stamp + self._period_ns > MAX_STAMP_NS:
            self._clock_guard.drop(f"tick {stamp / NS_PER_S:.9g} s leaves no room for the next reference's stamp")
            return
        self._last_tick_ns = stamp
        self._ticked = True
        if self._started:
            self._follow_tick(stamp)

    def _follow_tick(self, stamp: int) -> None:
        if self._follower is None:
            self._follow(stamp)
        else:
            self._due.append(stamp)
            self._drain()

    def _follow(self, stamp: int) -> None:
        if self._ahead_ns is not None and stamp < self._ahead_ns:
            return
        if self._ahead_ns != stamp:
            self._publish(stamp)
        # The look-ahead lies on the rate's grid from the reference's time origin, so that a tick
        # off the grid (jitter) leaves the next tick on it its reference.
        origin = self._origin_ns
        self._ahead_ns = origin + ((stamp - origin) // self._period_ns + 1) * self._period_ns
        self._publish(self._ahead_ns)

    def _restart(self, last_ns: int, stamp_ns: int) -> None:
        if self._start_on == "trigger":
            self._started = False
        elif self._start_on == "enable":
            self._started = self._enabled
        waiting = "" if self._started else f", waiting for start_on: {self._start_on}"
        self.get_logger().warn(f"/clock went back from {last_ns / NS_PER_S:.9g} s to {stamp_ns / NS_PER_S:.9g} s: "
                               f"reference restarted{waiting}", throttle_duration_sec=5.0)
        self._ahead_ns = None
        if self._follower is not None:
            self._follower.reset()
            self._pending = self._source
            self._due.clear()
            self._poses.clear()
        if not self._fixed_origin:
            # The reference's stamps move with its origin, so the path is published again.
            self._origin_ns = None
            self._path_due = True

    def _on_start(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success = self._start("~/start called")
        response.message = f"{'started' if response.success else 'already started'} {self._origin_text()}"
        return response

    def _on_enable(self, msg: Bool) -> None:
        rising = msg.data and not self._enabled
        self._enabled = bool(msg.data)
        if rising and not self._start("enable rose"):
            self.get_logger().info(f"enable rose again: the reference runs on, started {self._origin_text()}",
                                   throttle_duration_sec=5.0)

    def _start(self, cause: str) -> bool:
        """Start the reference's clock now; False if it already runs."""
        if self._started:
            return False
        self._started = True
        if not self._sim_time:
            now = self.get_clock().now().nanoseconds
            self._origin_ns = now
            self._publish(now)
            # From the start, so that the stamps lie on the rate's grid from time 0.
            self._timer.reset()
        elif self._ticked:
            self._origin_ns = self._last_tick_ns
            self._follow_tick(self._last_tick_ns)
        self.get_logger().info(f"{cause}: reference started {self._origin_text()}")
        return True

    def _origin_text(self) -> str:
        if self._origin_ns is None:
            return "on the next /clock tick"
        # Integer digits: a float holds an epoch stamp only to about 200 ns.
        seconds, nanoseconds = divmod(self._origin_ns, NS_PER_S)
        return f"at t={seconds}.{nanoseconds:09d} s"

    def _on_timer(self) -> None:
        self._publish(self.get_clock().now().nanoseconds)

    def _publish(self, stamp_ns: int) -> None:
        if self._origin_ns is None:
            self._origin_ns = stamp_ns
        t = (stamp_ns - self._origin_ns) * 1e-9
        if t < 0.0:
            return
        if self._follower is not None:
            sample = self._path_reference(stamp_ns)
            if sample is None:
                return
            rates = self._follower.rates
        else:
            if self._path_due:
                self._publish_path()
            try:
                sample, rates = self._trajectory.sample_with_rates(t)
            except TrajectoryError as exc:
                self.get_logger().error(f"{exc}; no reference published", throttle_duration_sec=5.0)
                return
        self._publisher.publish(convert.reference_odometry(sample, stamp_ns, self._frame))
        self._rates_publisher.publish(convert.reference_rates(rates, stamp_ns, self._frame))

    def _publish_path(self) -> None:
        # One attempt per trajectory and origin: a path that breaks once breaks every time.
        self._path_due = False
        samples = []
        try:
            for i in range(int(self._path_duration / self._path_step) + 1):
                stamp = self._origin_ns + seconds_to_ns(i * self._path_step)
                if stamp > MAX_STAMP_NS:
                    break  # the rest lies beyond what a ROS stamp holds
                samples.append((stamp, self._trajectory.sample(i * self._path_step)))
        except TrajectoryError as exc:
            self.get_logger().error(f"{exc}; no /reference/path published")
            return
        self._path_publisher.publish(convert.reference_path(samples, self._frame))

    # ----------------------------------------------------------------- trajectory.kind: path
    def _on_odom(self, msg: Odometry) -> None:
        stamp = convert.to_ns(msg.header.stamp)
        if msg.header.frame_id != self._frame:
            self._odom_guard.drop(f"pose in frame {msg.header.frame_id!r}, not the reference frame {self._frame!r}")
            return
        try:
            pose = checked_pose(msg)
        except MessageError as exc:
            self._odom_guard.drop(str(exc))
            return
        if not self._odom_guard.stamp_ok(stamp):
            return
        if self._poses and stamp < self._poses[-1][0]:
            self._poses.clear()  # a restarted simulation; /clock going back resets the rest
        self._odom_guard.accepted(stamp)
        self._poses.append((stamp, pose))
        if self._sim_time:
            self._drain()
        else:
            self._robot = pose

    def _drain(self) -> None:
        """Publish the references of every tick whose odometry is complete (module docstring)."""
        while self._due and self._poses and self._poses[-1][0] >= self._due[0]:
            tick = self._due.popleft()
            while len(self._poses) > 1 and self._poses[1][0] <= tick:
                self._poses.popleft()
            stamp, pose = self._poses[0]
            self._robot = pose if stamp <= tick else None
            self._follow(tick)

    def _on_path(self, msg: Path) -> None:
        if self._anchor_to_frame and msg.header.frame_id != self._frame:
            self._path_guard.drop(f"path in frame {msg.header.frame_id!r}, not the reference frame {self._frame!r} "
                                  "(path.anchor: path takes the poses as given); the reference goes on unchanged")
            return
        poses = [(p.pose.position.x, p.pose.position.y) for p in msg.poses]
        try:
            points = clean_points(poses, min_spacing=self._min_spacing)
        except PathError as exc:
            self._path_guard.drop(f"{exc}; the reference goes on unchanged")
            return
        self._path_guard.accepted(convert.to_ns(msg.header.stamp))
        self._pending = points

    def _path_reference(self, stamp_ns: int) -> ReferenceSample | None:
        follower = self._follower
        assert follower is not None
        if self._pending is not None:
            self._take(follower, self._pending, stamp_ns)
        robot = None if self._robot is None else (self._robot.x, self._robot.y)
        sample = follower.reference(stamp_ns, robot)
        goal = follower.at_goal(robot)
        if sample is not None and goal != self._goal:
            self._set_goal(goal)
        return sample

    def _take(self, follower: PathFollower, points: PathPoints, stamp_ns: int) -> None:
        if follower.settings.anchor == "robot" and self._robot is None:
            return  # it waits for the first pose
        self._pending = None
        try:
            trajectory = follower.take(points, self._robot)
        except PathError as exc:
            if points is self._file_points:
                self.get_logger().error(f"{exc}; no reference published")
            else:
                self._path_guard.drop(f"{exc}; the reference goes on unchanged")
            return
        # A clock that goes back starts the path followed last again from its start.
        self._source = points
        self.get_logger().info(f"following a path of {trajectory.length:.3f} m, {trajectory.duration:.3f} s if the "
                               f"robot keeps up, from t={stamp_ns / NS_PER_S:.9g} s")
        self._set_goal(False)
        count = max(1, min(MAX_PATH_POSES - 1, int(trajectory.length / PATH_PREVIEW_STEP)))
        samples = []
        for i in range(count + 1):
            t = trajectory.time_at_arc_length(trajectory.length * i / count)
            stamp = stamp_ns + seconds_to_ns(t)
            if stamp > MAX_STAMP_NS:
                break  # the rest lies beyond what a ROS stamp holds
            samples.append((stamp, trajectory.sample(t)))
        self._path_publisher.publish(convert.reference_path(samples, self._frame))

    def _set_goal(self, reached: bool) -> None:
        self._goal = reached
        self._goal_publisher.publish(Bool(data=reached))
        if reached:
            self.get_logger().info("goal reached")


main = main_for(ReferenceGenerator)
