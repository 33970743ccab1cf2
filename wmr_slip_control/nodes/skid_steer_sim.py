"""``skid_steer_sim``: the simulated four-wheel skid-steer base (stands in for the robot).

``plant`` picks the simulation behind it: the kinematic slip model with slip injected by
``slip.*`` (the default), or the MuJoCo rigid body whose slip comes from the friction of
``physics.*`` (docs/physics.md); the topics and their meanings are the same.

Publishes ``odom``, ``joint_states``, ``/sim/slip_truth`` (evaluation only), ``/clock`` (when
it owns simulated time) and ``/sim/done`` at the end of the run. It takes the command the way a
real base does (``input.kind``): ``wheel_cmd`` (sensor_msgs/JointState, the default),
``cmd_vel`` (geometry_msgs/TwistStamped, or Twist with ``input.stamped: false``) turned into
wheel speeds by a diff_drive_controller's no-slip inverse kinematics with the ``base.*``
geometry, or ``<input.controller>/commands`` (std_msgs/Float64MultiArray, one speed per joint
of ``input.joints``); the wheel limits ``limits.*`` are the base's own either way. Commands
without a stamp (Twist, Float64MultiArray) count in lockstep for the step whose measurement
was published last.

Like a robot's pose source it can publish a late pose: with ``odometry.delay_steps`` n the
pose and twist of step k are published with step k + n's joint states and clock, stamped
with their own time. With ``localization_topic`` set, that pose goes there and ``odom``
carries what a diff_drive_controller would publish instead: odometry integrated from the
encoders, blind to slip.

The node waits until the graph is complete (``startup.*``) and publishes the measurement of
step 0 at simulated time 0. Lockstep (``lockstep: true``): it advances from step k to k+1 only
when the ``/wheel_cmd`` stamped with step k's time has arrived; if none arrives within
``lockstep_timeout`` (wall clock) it warns and holds the last command. Without lockstep it
steps on a wall-clock timer, ``realtime_factor`` simulated seconds per second, with the newest
command. Either way it ends after ``duration``, or, with ``end_on_goal_after`` > 0, that many
simulated seconds after ``goal_reached`` (std_msgs/Bool, latched; the reference generator's,
following a path) turned true, whichever comes first.

A ``/wheel_cmd`` the plant must not act on (a joint missing or named twice, fewer or more
velocities than names, a non-finite speed or one beyond
:data:`~wmr_slip_control.messages.MAX_WHEEL_SPEED`), and in lockstep one stamped ahead of the
simulation, is dropped with a throttled warning. The plant holds its last good command: in
lockstep it goes on waiting for a good command of the step and after ``lockstep_timeout``
steps with the held one, as if none had arrived.
"""

from __future__ import annotations

import time
from collections import deque
from typing import Any

from geometry_msgs.msg import Twist, TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.duration import Duration
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Empty, Float64MultiArray

from ..core.base_output import WheelOdometry, base_wheel_speeds
from ..core.kinematics import BodyTwist, WheelSpeeds
from ..core.physics_config import build_plant
from ..core.plant import PlantMeasurement
from ..core.timebase import seconds_to_ns
from ..messages import MAX_WHEEL_SPEED, MessageError, checked_side_speeds
from ..params.schemas import SKID_STEER_SIM, base_geometry, plant_config, slip_field
from ..params.spec import ParameterError
from . import convert
from .guards import InputGuard
from .params import RuntimeParameters, declare
from .qos import LATCHED, OVERRIDABLE, STREAM
from .runtime import WmrNode, main_for

WATCHDOG_PERIOD = 0.05
"""Wall-clock seconds between checks of the graph at start-up and of the lockstep timeout."""
ACK_TIMEOUT = 1.0
"""Wall-clock seconds to wait at the end for subscribers to acknowledge the last messages (a
reliable reader acknowledges on the writer's next heartbeat, so this costs up to a heartbeat
period even when everything has arrived)."""


class SkidSteerSim(WmrNode):
    def __init__(self, **node_options: Any) -> None:
        super().__init__("skid_steer_sim", **node_options)
        values = declare(self, SKID_STEER_SIM)
        if values["publish_clock"] and self.get_parameter("use_sim_time").value:
            raise ParameterError("skid_steer_sim: invalid use_sim_time: the node that publishes /clock "
                                 "must run on the wall clock (set use_sim_time: false)")
        self._runtime = RuntimeParameters(self, SKID_STEER_SIM, values, self._reconfigure)
        self._plant = build_plant(plant_config(values), slip_field(values))
        self._period_ns = seconds_to_ns(values["control_period"])
        self._steps = seconds_to_ns(values["duration"]) // self._period_ns
        joints = values["joints"]
        self._joints = joints
        self._left, self._right = joints[:2], joints[2:]
        self._odom_frame = values["odom_frame"]
        self._base_frame = values["base_frame"]
        self._lockstep = values["lockstep"]
        self._lockstep_timeout = values["lockstep_timeout"]

        self._base = base_geometry(values)
        self._delayed: deque[PlantMeasurement] = deque(maxlen=values["odometry.delay_steps"] + 1)
        self._wheel_odometry = (WheelOdometry(self._base, self._plant.measurement.pose)
                                if values["localization_topic"] else None)
        self._odom_pub = self.create_publisher(Odometry, "odom", STREAM, qos_overriding_options=OVERRIDABLE)
        self._pose_pub = (self.create_publisher(Odometry, values["localization_topic"], STREAM,
                                                qos_overriding_options=OVERRIDABLE)
                          if values["localization_topic"] else self._odom_pub)
        self._joint_pub = self.create_publisher(JointState, "joint_states", STREAM,
                                                qos_overriding_options=OVERRIDABLE)
        self._truth_pub = self.create_publisher(Vector3Stamped, "/sim/slip_truth", STREAM,
                                                qos_overriding_options=OVERRIDABLE)
        self._clock_pub = (self.create_publisher(Clock, "/clock", STREAM) if values["publish_clock"] else None)
        self._done_pub = self.create_publisher(Empty, "/sim/done", LATCHED)
        self._input = values["input.kind"]
        self._array_joints = values["input.joints"] or joints
        self._command_topic = self._subscribe_command(values)
        self._command_guard = InputGuard(self, self._command_topic)
        self._goal_after_ns = seconds_to_ns(values["end_on_goal_after"])
        self._end_ns: int | None = None
        if self._goal_after_ns > 0:
            self.create_subscription(Bool, "goal_reached", self._on_goal, LATCHED)

        self._command = WheelSpeeds(0.0, 0.0)
        self._pose_stamp: int | None = None
        self._step = 0
        self._waiting_since: float | None = None
        self._held = 0
        self._started_wall = 0.0
        self._startup = values["startup.wait_for"], values["startup.command_publishers"]
        self._startup_deadline = time.monotonic() + values["startup.timeout"]
        self._settle_time = values["startup.settle_time"]
        self._graph_ready_at: float | None = None
        self._step_period = values["control_period"] / values["realtime_factor"]
        self._timer = self.create_timer(WATCHDOG_PERIOD, self._wait_for_graph)
        self.get_logger().info(
            f"{self._steps} steps of {values['control_period'] * 1e3:g} ms, "
            f"{'lockstep' if self._lockstep else 'free-running'}; {values['plant']} plant; slip: "
            f"{len(self._plant.slip_field.schedule.steps)} step(s), "
            f"{len(self._plant.slip_field.patches)} oil patch(es)")

    def _subscribe_command(self, values: dict) -> str:
        if self._input == "diff_drive":
            kind = TwistStamped if values["input.stamped"] else Twist
            self.create_subscription(kind, "cmd_vel", self._on_twist, STREAM, qos_overriding_options=OVERRIDABLE)
            return "cmd_vel"
        if self._input == "wheel_array":
            topic = f"{values['input.controller']}/commands"
            self.create_subscription(Float64MultiArray, topic, self._on_array, STREAM,
                                     qos_overriding_options=OVERRIDABLE)
            return topic
        self.create_subscription(JointState, "wheel_cmd", self._on_command, STREAM, qos_overriding_options=OVERRIDABLE)
        return "wheel_cmd"

    def _reconfigure(self, values: dict) -> None:
        self._lockstep_timeout = values["lockstep_timeout"]

    # ----------------------------------------------------------------- start-up
    def _missing(self) -> list[str]:
        wanted, command_publishers = self._startup
        missing = []
        for item in wanted:
            topic, _, count = item.rpartition(":")
            have = self.count_subscribers(topic)
            if have < int(count):
                missing.append(f"{topic} has {have}/{count} subscribers")
        have = self.count_publishers(self._command_topic)
        if have < command_publishers:
            missing.append(f"{self._command_topic} has {have}/{command_publishers} publishers")
        return missing

    def _wait_for_graph(self) -> None:
        now = time.monotonic()
        missing = self._missing()
        if missing:
            self._graph_ready_at = None
            if now > self._startup_deadline:
                self.get_logger().error("graph incomplete after startup.timeout: " + "; ".join(missing))
                self._timer.cancel()
                self.finish(1)
            return
        if self._graph_ready_at is None:
            self._graph_ready_at = now
        if now - self._graph_ready_at >= self._settle_time:
            self._timer.cancel()
            if self._lockstep:
                self._timer = self.create_timer(WATCHDOG_PERIOD, self._check_timeout)
            else:
                self._timer = self.create_timer(self._step_period, self._free_step)
            self._start()

    def _start(self) -> None:
        self._started_wall = time.monotonic()
        self._publish(self._plant.measurement)

    # ----------------------------------------------------------------- stepping
    def _publish(self, m: PlantMeasurement) -> None:
        # The observer's inputs first: they start the loop's critical path.
        angles = (m.wheel_angle_left, m.wheel_angle_left, m.wheel_angle_right, m.wheel_angle_right)
        speeds = (m.encoder_left, m.encoder_left, m.encoder_right, m.encoder_right)
        self._joint_pub.publish(convert.joint_state(m.stamp_ns, self._joints, angles, speeds))
        self._delayed.append(m)
        pose = self._delayed[0]
        fresh_pose = pose.stamp_ns != self._pose_stamp
        if fresh_pose:
            self._pose_pub.publish(convert.odometry(pose, self._odom_frame, self._base_frame))
            self._pose_stamp = pose.stamp_ns
        if self._wheel_odometry is not None:
            if m.stamp_ns > 0:
                self._wheel_odometry.update(WheelSpeeds(m.encoder_left, m.encoder_right), self._period_ns / 1e9)
            self._odom_pub.publish(convert.wheel_odometry(m.stamp_ns, self._wheel_odometry.pose,
                                                          self._wheel_odometry.twist, self._odom_frame,
                                                          self._base_frame))
        if self._clock_pub is not None:
            self._clock_pub.publish(Clock(clock=convert.to_time(m.stamp_ns)))
        self._truth_pub.publish(convert.slip_vector(m.stamp_ns, self._base_frame, m.true_slip))
        self._waiting_since = time.monotonic()
        if not fresh_pose and self._lockstep:
            # While a delayed pose source has nothing new yet, nothing can command this step.
            self._advance()

    def _on_goal(self, msg: Bool) -> None:
        if msg.data and self._end_ns is None:
            self._end_ns = self._plant.time_ns + self._goal_after_ns
            self.get_logger().info(f"goal reached at t={self._plant.time_ns / 1e9:.3f} s: the run ends at "
                                   f"t={self._end_ns / 1e9:.3f} s")
        elif not msg.data:
            self._end_ns = None

    def _advance(self) -> None:
        measurement = self._plant.step(self._command, self._period_ns)
        self._step += 1
        if self._step >= self._steps or (self._end_ns is not None and self._plant.time_ns >= self._end_ns):
            self._end()
        else:
            self._publish(measurement)

    def _on_command(self, msg: JointState) -> None:
        try:
            wheels = checked_side_speeds(msg, self._left, self._right)
        except MessageError as exc:
            self._command_guard.drop(str(exc))
            return
        self._take(wheels, convert.to_ns(msg.header.stamp))

    def _on_twist(self, msg: TwistStamped | Twist) -> None:
        twist = msg.twist if isinstance(msg, TwistStamped) else msg
        wheels = base_wheel_speeds(BodyTwist(twist.linear.x, twist.angular.z), self._base)
        if not all(abs(w) <= MAX_WHEEL_SPEED for w in wheels):  # also refuses NaN
            self._command_guard.drop(f"twist ({twist.linear.x!r}, {twist.angular.z!r}) gives wheel speeds {wheels}")
            return
        self._take(wheels, convert.to_ns(msg.header.stamp) if isinstance(msg, TwistStamped) else None)

    def _on_array(self, msg: Float64MultiArray) -> None:
        data = list(msg.data)
        if len(data) != len(self._array_joints) or not all(abs(v) <= MAX_WHEEL_SPEED for v in data):
            self._command_guard.drop(f"{len(data)} values for {len(self._array_joints)} joints, or a speed beyond "
                                     f"+-{MAX_WHEEL_SPEED:g} rad/s: {data}")
            return
        speed = dict(zip(self._array_joints, data))
        self._take(WheelSpeeds(sum(speed[j] for j in self._left) / 2, sum(speed[j] for j in self._right) / 2), None)

    def _take(self, wheels: WheelSpeeds, stamp: int | None) -> None:
        """A good command; ``stamp`` None (an unstamped input) counts for the current step."""
        if not self._lockstep:
            self._command = wheels
            return
        if self._waiting_since is None:
            return
        if stamp is None:
            stamp = self._pose_stamp
        if stamp == self._pose_stamp:
            self._command = wheels
            self._advance()
        elif stamp > self._pose_stamp:
            self._command_guard.drop(f"stamp {stamp} ns is ahead of the pose published last ({self._pose_stamp} ns)")

    def _check_timeout(self) -> None:
        if self._waiting_since is None or time.monotonic() - self._waiting_since < self._lockstep_timeout:
            return
        self._held += 1
        self.get_logger().warn(
            f"no {self._command_topic} for t={self._plant.time_ns / 1e9:.3f} s within {self._lockstep_timeout:g} s "
            f"(wall clock); holding the last command", throttle_duration_sec=5.0)
        self._advance()

    def _free_step(self) -> None:
        if self._waiting_since is not None:
            self._advance()

    def _end(self) -> None:
        self._waiting_since = None
        self._timer.cancel()
        wall = time.monotonic() - self._started_wall
        self._done_pub.publish(Empty())
        for publisher in (self._odom_pub, self._joint_pub, self._truth_pub, self._done_pub, self._clock_pub):
            if publisher is not None:
                publisher.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT))
        simulated = self._plant.time_ns / 1e9
        self.get_logger().info(
            f"run complete: {self._step} steps, {simulated:g} s simulated in {wall:.2f} s wall "
            f"(real-time factor {simulated / max(wall, 1e-9):.1f}), {self._held} step(s) with a held command")
        self.finish(0)


main = main_for(SkidSteerSim)
