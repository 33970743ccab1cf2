"""``tracker``: odom + reference + slip_estimate -> the base's command, tracker/error, tracker/cmd_twist.

Every output carries the stamp of the odometry it was computed from. Topic names are relative,
so ``--ros-args -r __ns:=/j100_0001`` moves them all into a robot's namespace.

Command output (``output.kind``):

* ``joint_state``: sensor_msgs/JointState on ``wheel_cmd``, both joints of a side at that side's
  slip-compensated speed (the simulator's input);
* ``diff_drive``: geometry_msgs/TwistStamped (``output.stamped: false``: Twist) on ``cmd_vel``
  whose twist makes the base's own no-slip inverse kinematics, with its effective geometry
  ``base.*``, turn the compensated wheel speeds (core.base_output), limited in twist space
  inside the base's limits so that the base never rescales the two sides differently;
* ``wheel_array``: std_msgs/Float64MultiArray on ``<output.controller>/commands``, one speed per
  joint of ``output.joints``, for a JointGroupVelocityController. That controller has no
  timeout: the tracker publishes zero on every stop, on a disable and when it shuts down, and a
  process that dies is caught only downstream.

The base commands use Nav2's controller-server QoS (reliable, depth 1), overridable with the
standard ``qos_overrides.*`` parameters.

``sync: exact`` (lockstep simulation): an odometry message is acted on once the reference and
(with slip compensation) the estimate of the same stamp have arrived; a newer odometry message
replaces a pending one; with ``reference_feedforward`` it waits for the reference's rates
(``reference/rates``) of its stamp too. ``sync: latest`` (a robot): each odometry message is acted on at once,
with the reference interpolated at its stamp plus the latency compensation (the odometry's age
up to ``latency.max_compensation``, by which its pose is predicted forward, core.latency) and
the newest estimate; with ``reference_feedforward`` the rates at that same instant,
interpolated or held like the reference. Without the option ``reference/rates`` is not
subscribed to.

Commands (the acceleration limit is never bypassed):

* the first odometry message after start-up, and the first after any stop, commands zero; from
  the next one on every command lies within ``limits.max_wheel_accel`` times the odometry
  interval of the one before, so the wheels ramp up from zero (core.tracker.CommandHistory);
* a repeated odometry stamp, or one slightly older than the last, is skipped with a throttled
  warning; an interval longer than ``odom_timeout`` (1 s when disabled) or a clock that jumps
  back further than that stops the robot and starts again (core.stamps);
* stops go straight to zero; a disable (``enable`` false) ramps down within the acceleration
  limits instead (core.gate); an e-stop (``estop`` true) is a stop and locks until a rising
  edge of ``enable`` after its release;
* at the goal, where the reference has come to rest (v_r = omega_r = 0) and the robot is within
  ``goal_tolerance`` of it, the wheels ramp down within the acceleration limits and hold zero
  rather than the law chasing the last millimetres; tracking resumes from zero when the
  reference moves again (a new path). The rule reads only stamped inputs, so a lockstep run
  stays deterministic.

Stops (zero command, reason in the log once and in ``diagnostics``):

* odometry older than ``odom_timeout`` (checked at ``watchdog_rate`` even when none arrives) or
  no reference at the odometry's time within ``reference_timeout``;
* odometry whose ``header.frame_id`` is not ``odom_frame``, whose ``child_frame_id`` is not
  ``frame_id``, or a reference not in ``odom_frame``;
* a diverged control law.

An estimate older than ``slip_estimate_timeout`` turns slip compensation off until a fresh one
arrives; both transitions are logged once. An input that is non-finite, beyond the physical
bounds of wmr_slip_control.messages, has a non-unit orientation quaternion or a stamp more
than 1 s ahead of the node clock is dropped with a throttled warning per topic (nodes.guards).
"""

from __future__ import annotations

import math
from collections import OrderedDict, deque
from collections.abc import Callable
from typing import Any, TypeVar

from geometry_msgs.msg import AccelStamped, Twist, TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray

from ..core.base_output import BaseCommand
from ..core.controllers import Tracker
from ..core.gate import EnableGate, GateState
from ..core.geometry import Pose2D
from ..core.kinematics import BodyTwist, Slip, WheelSpeeds
from ..core.latency import compensation_horizon, predicted_pose
from ..core.reference_buffer import RatesBuffer, ReferenceBuffer
from ..core.stamps import StampKind, StampSequence
from ..core.timebase import NS_PER_S, seconds_to_ns
from ..core.tracker import STOPPED, ControlDivergenceError
from ..core.trajectories import ReferenceRates, ReferenceSample
from ..messages import MessageError, checked_pose, checked_rates, checked_reference, checked_slip, checked_twist
from ..params.schemas import TRACKER, base_geometry, controller_spec, twist_limits
from ..params.spec import ParameterError
from . import convert
from .diagnostics import ERROR, OK, WARN, Diagnostics, Report, input_values
from .guards import InputGuard
from .lifecycle import ManagedNode
from .params import RuntimeParameters, declare
from .qos import COMMAND, LATCHED, OVERRIDABLE, STREAM
from .runtime import main_for

INPUT_BUFFER = 100
"""References and estimates kept (by stamp)."""
UNTIMED_MAX_INTERVAL_NS = NS_PER_S
"""With ``odom_timeout`` 0, an odometry interval longer than this is a gap, and with
``reference_timeout`` 0 the newest reference is held at most this long."""
SATURATION_WINDOW = 100
"""Commands over which diagnostics report the share that the limits changed."""
IMPLAUSIBLE_SLIP = 0.9
"""An estimated slip ratio beyond this is reported implausible in diagnostics (the observer's
clamps sit at about this level: a saturated estimate, not a measurement)."""


T = TypeVar("T")


class _Stamped(OrderedDict):
    """Newest-last values by stamp, bounded."""

    def put(self, stamp: int, value: object) -> None:
        self[stamp] = value
        while len(self) > INPUT_BUFFER:
            self.popitem(last=False)


class TrackerNode(ManagedNode):
    def __init__(self, **node_options: Any) -> None:
        super().__init__("tracker", **node_options)
        values = declare(self, TRACKER)
        self._runtime = RuntimeParameters(self, TRACKER, values, self._reconfigure)
        self._left = values["left_joints"]
        self._right = values["right_joints"]
        self._frame = values["frame_id"]
        self._odom_frame = values["odom_frame"]
        self._exact = values["sync"] == "exact"
        self._kind = values["output.kind"]
        self._stamped = values["output.stamped"]
        # Whether each joint of the array is on the left: the order is fixed, so it is worked out once.
        self._array_left = [name in self._left for name in values["output.joints"] or [*self._left, *self._right]]
        self._active = False
        self._at_goal = False
        self._stopped_reason: str | None = None
        self._saturated: deque[bool] = deque(maxlen=SATURATION_WINDOW)

        self._odom_guard = InputGuard(self, "odom")
        self._reference_guard = InputGuard(self, "reference")
        self._estimate_guard = InputGuard(self, "slip_estimate")
        self._rates_guard: InputGuard | None = None
        self._command_pub = self._command_publisher()
        self._error_pub = self.create_lifecycle_publisher(Vector3Stamped, "~/error", STREAM,
                                                          qos_overriding_options=OVERRIDABLE)
        self._twist_pub = self.create_lifecycle_publisher(TwistStamped, "~/cmd_twist", STREAM,
                                                          qos_overriding_options=OVERRIDABLE)
        self.create_subscription(Odometry, values["pose_topic"], self._on_odom, STREAM,
                                 qos_overriding_options=OVERRIDABLE)
        self.create_subscription(Odometry, "reference", self._on_reference, STREAM,
                                 qos_overriding_options=OVERRIDABLE)
        self.create_subscription(Vector3Stamped, "slip_estimate", self._on_estimate, STREAM,
                                 qos_overriding_options=OVERRIDABLE)
        self.create_subscription(Bool, "enable", self._on_enable, LATCHED)
        self.create_subscription(Bool, "estop", self._on_estop, LATCHED)
        self.create_timer(1.0 / values["watchdog_rate"], self._watchdog)
        self._diagnostics = Diagnostics(self, self._report)
        if values["autostart"]:
            self.autostart()

    # ----------------------------------------------------------------- lifecycle
    def configure(self) -> None:
        values = self._runtime.values
        problems = TRACKER.problems(values)
        if problems:
            raise ParameterError(f"tracker: invalid {problems[0]}")
        self._base = BaseCommand(base_geometry(values), twist_limits(values))
        self._gate = EnableGate(values["require_enable"])
        self._sequence = StampSequence(UNTIMED_MAX_INTERVAL_NS)
        self._references = ReferenceBuffer(INPUT_BUFFER, UNTIMED_MAX_INTERVAL_NS)
        self._rates = RatesBuffer(INPUT_BUFFER, UNTIMED_MAX_INTERVAL_NS)
        self._configure(values)
        self._tracker: Tracker = self._build(values)
        self._forget_inputs()

    def _forget_inputs(self) -> None:
        self._references.clear()
        self._rates.clear()
        self._estimates = _Stamped()
        self._pending: tuple[int, Pose2D, BodyTwist, float] | None = None
        self._odom_seen_at: int | None = None
        self._reference_seen_at: int | None = None
        self._rates_seen_at: int | None = None
        self._estimate_seen_at: int | None = None
        self._reference_frame_problem: str | None = None
        self._compensating = True
        self._last_estimate: Slip | None = None

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._restart()
        self._sequence.restart()
        self._active = True
        if self._gate.state is GateState.WAITING:
            self.get_logger().info("require_enable: commanding zero until enable is true")
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._halt(self._now())
        self._active = False
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._forget_inputs()
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self._active:
            self._halt(self._now())
            self._active = False
        return super().on_shutdown(state)

    def _command_publisher(self) -> Any:
        if self._kind == "diff_drive":
            kind = TwistStamped if self._stamped else Twist
            return self.create_lifecycle_publisher(kind, "cmd_vel", COMMAND, qos_overriding_options=OVERRIDABLE)
        if self._kind == "wheel_array":
            topic = f"{self.get_parameter('output.controller').value}/commands"
            return self.create_lifecycle_publisher(Float64MultiArray, topic, COMMAND,
                                                   qos_overriding_options=OVERRIDABLE)
        return self.create_lifecycle_publisher(JointState, "wheel_cmd", STREAM, qos_overriding_options=OVERRIDABLE)

    def _configure(self, values: dict) -> None:
        self._compensation = values["slip_compensation"]
        self._odom_timeout = seconds_to_ns(values["odom_timeout"])
        self._reference_timeout = seconds_to_ns(values["reference_timeout"])
        self._estimate_timeout = seconds_to_ns(values["slip_estimate_timeout"])
        self._max_compensation = values["latency.max_compensation"]
        self._goal_tolerance = values["goal_tolerance"]
        # Only the sliding-mode law takes the rates (core.controllers.ControllerSpec).
        self._feedforward = values["reference_feedforward"] and values["controller"] == "sliding_mode"
        if self._feedforward and self._rates_guard is None:
            self._rates_guard = InputGuard(self, "reference/rates")
            self.create_subscription(AccelStamped, "reference/rates", self._on_rates, STREAM,
                                     qos_overriding_options=OVERRIDABLE)
        self._sequence.max_interval_ns = self._odom_timeout if self._odom_timeout > 0 else UNTIMED_MAX_INTERVAL_NS
        self._references.max_hold_ns = (self._reference_timeout if self._reference_timeout > 0
                                        else UNTIMED_MAX_INTERVAL_NS)
        self._rates.max_hold_ns = self._references.max_hold_ns

    def _reconfigure(self, values: dict) -> None:
        if self.lifecycle_state == "unconfigured":
            return  # configure will build from the values
        old = self._tracker
        self._configure(values)
        self._tracker = self._build(values)
        if old.started:
            self._tracker.continue_from(old.previous)

    def _build(self, values: dict) -> Tracker:
        spec = controller_spec(values)
        gains = spec.sliding_mode_gains
        if gains is not None:
            for surface, law in (("heading", gains.heading_law), ("position", gains.position_law)):
                if not law.satisfies_constraints():
                    self.get_logger().warn(
                        f"the {surface} {spec.reaching_law} law {law} breaks the paper's constraints "
                        "(exponent > 1, 0 < fractional exponent < 1): finite-time reaching is not guaranteed")
        return spec.build()

    def _now(self) -> int:
        return self.get_clock().now().nanoseconds

    # ----------------------------------------------------------------- inputs
    def _admit(self, guard: InputGuard, msg: Any, read: Callable[[Any], T]) -> tuple[int, T] | None:
        """The stamp and the value ``read`` takes from ``msg``, or None when the node must not act
        on it (dropped with the guard's warning: out of range, or stamped far ahead)."""
        if not self._active:
            return None
        stamp = convert.to_ns(msg.header.stamp)
        try:
            value = read(msg)
        except MessageError as exc:
            guard.drop(str(exc))
            return None
        if not guard.stamp_ok(stamp):
            return None
        guard.accepted(stamp)
        return stamp, value

    def _on_reference(self, msg: Odometry) -> None:
        admitted = self._admit(self._reference_guard, msg, checked_reference)
        if admitted is None:
            return
        stamp, sample = admitted
        frame = msg.header.frame_id
        self._reference_frame_problem = (f"reference is in '{frame}', not in odom_frame '{self._odom_frame}'"
                                         if frame and frame != self._odom_frame else None)
        self._references.put(stamp, sample)
        self._reference_seen_at = self._now()
        self._try_pending()

    def _on_rates(self, msg: AccelStamped) -> None:
        assert self._rates_guard is not None
        admitted = self._admit(self._rates_guard, msg, checked_rates)
        if admitted is None:
            return
        stamp, rates = admitted
        self._rates.put(stamp, rates)
        self._rates_seen_at = self._now()
        self._try_pending()

    def _on_estimate(self, msg: Vector3Stamped) -> None:
        admitted = self._admit(self._estimate_guard, msg, checked_slip)
        if admitted is None:
            return
        stamp, slip = admitted
        self._estimates.put(stamp, slip)
        self._estimate_seen_at = self._now()
        self._try_pending()

    def _on_odom(self, msg: Odometry) -> None:
        admitted = self._admit(self._odom_guard, msg, lambda m: (checked_pose(m), *checked_twist(m)))
        if admitted is None:
            return
        stamp, (pose, twist, lateral) = admitted
        self._odom_seen_at = self._now()
        problem = self._frame_problem(msg)
        if problem is not None:
            self._stop(stamp, problem)
            return
        if self._exact:
            self._pending = (stamp, pose, twist, lateral)
            self._try_pending()
        else:
            self._act_latest(stamp, pose, twist, lateral)

    def _frame_problem(self, msg: Odometry) -> str | None:
        frame, child = msg.header.frame_id, msg.child_frame_id
        if frame and frame != self._odom_frame:
            return f"frame mismatch: odometry is in '{frame}', not in odom_frame '{self._odom_frame}'"
        if child and child != self._frame:
            return f"frame mismatch: odometry is of '{child}', not of frame_id '{self._frame}'"
        if self._reference_frame_problem is not None:
            return f"frame mismatch: {self._reference_frame_problem}"
        return None

    def _on_enable(self, msg: Bool) -> None:
        if self.lifecycle_state == "unconfigured":
            return
        before = self._gate.state
        after = self._gate.set_enable(bool(msg.data))
        if after is not before:
            self.get_logger().info(f"enable {bool(msg.data)}: {after.value}")

    def _on_estop(self, msg: Bool) -> None:
        if self.lifecycle_state == "unconfigured":
            return
        before = self._gate.state
        after = self._gate.set_estop(bool(msg.data))
        if after is GateState.ESTOPPED and before is not GateState.ESTOPPED:
            self.get_logger().error("e-stop engaged: commanding zero until it is released and enable rises")
            if self._active:
                self._halt(self._now())
        elif msg.data is False and after is GateState.ESTOPPED:
            self.get_logger().info("e-stop released: tracking resumes on a rising edge of enable")

    # ----------------------------------------------------------------- synchronisation
    def _try_pending(self) -> None:
        if self._pending is None:
            return
        stamp, pose, _twist, _lateral = self._pending
        reference = self._references.exact(stamp)
        estimate = self._estimates.get(stamp) if self._compensation else None
        rates = self._rates.exact(stamp) if self._feedforward else None
        if reference is None or (self._compensation and estimate is None) or (self._feedforward and rates is None):
            return
        self._pending = None
        self._act(stamp, pose, reference, estimate, rates)

    def _act_latest(self, stamp: int, pose: Pose2D, twist: BodyTwist, lateral: float) -> None:
        now = self._now()
        horizon = compensation_horizon((now - stamp) / NS_PER_S, self._max_compensation)
        at = stamp + round(horizon * NS_PER_S)
        reference = self._references.at(at)
        if reference is None or _stale(now, self._reference_seen_at, self._reference_timeout):
            self._stop(stamp, "no fresh reference")
            return
        rates = None
        if self._feedforward:
            rates = self._rates.at(at)
            if rates is None or _stale(now, self._rates_seen_at, self._reference_timeout):
                self._stop(stamp, "no fresh reference/rates")
                return
        estimate = None
        if self._compensation:
            fresh = bool(self._estimates) and not _stale(now, self._estimate_seen_at, self._estimate_timeout)
            if fresh != self._compensating:
                self._compensating = fresh
                if fresh:
                    self.get_logger().info("slip estimate fresh again: slip compensation on")
                else:
                    self.get_logger().warn("no fresh slip_estimate: slip compensation off until one arrives")
            if fresh:
                estimate = next(reversed(self._estimates.values()))
        self._act(stamp, predicted_pose(pose, twist.v, lateral, twist.omega, horizon), reference, estimate, rates)

    # ----------------------------------------------------------------- control
    def _act(self, stamp: int, pose: Pose2D, reference: ReferenceSample, estimate: Slip | None,
             rates: ReferenceRates | None) -> None:
        step = self._sequence.next(stamp)
        if not step.kind.acted_on:
            self._odom_guard.drop(f"stamp {stamp / NS_PER_S:.9f} s is {step.kind.value} "
                                  f"(last acted on: {self._sequence.last / NS_PER_S:.9f} s)")
            return
        if step.kind in (StampKind.GAP, StampKind.CLOCK_RESET):
            self.get_logger().warn(f"odometry {step.kind.value} at {stamp / NS_PER_S:.3f} s: "
                                   "commanding zero and ramping up again")
            self._restart()
        if self._stopped_reason is not None:
            self.get_logger().info(f"inputs fresh again after '{self._stopped_reason}': tracking resumes from zero")
            self._stopped_reason = None
        self._last_estimate = estimate
        state = self._gate.state
        at_goal = (reference.v == 0.0 and reference.omega == 0.0
                   and math.hypot(reference.x - pose.x, reference.y - pose.y) <= self._goal_tolerance)
        if at_goal != self._at_goal:
            self.get_logger().info("at the goal: holding position" if at_goal else "the reference moves: tracking")
            self._at_goal = at_goal
        if state is GateState.DISABLING or (at_goal and state.drives):
            self._ramp_down(stamp, step.dt)
            return
        if not state.drives:
            self._publish_command(stamp, STOPPED, BodyTwist(0.0, 0.0))
            self._restart()
            return
        try:
            # Rates come only with the feedforward, which only the sliding-mode tracker has.
            out = (self._tracker.update(pose, reference, estimate, step.dt) if rates is None
                   else self._tracker.update(pose, reference, estimate, step.dt, rates))
        except ControlDivergenceError as exc:
            self.get_logger().error(f"{exc}: commanding zero wheel speed", throttle_duration_sec=1.0)
            self._stopped_reason = "control law diverged"
            self._halt(stamp)
            return
        wheels, base_twist, base_limited = self._through_base(out.wheels, step.dt)
        self._saturated.append(out.limits.saturated or base_limited)
        self._publish_command(stamp, wheels, base_twist)
        self._error_pub.publish(convert.error_vector(stamp, self._frame, out.error))
        self._twist_pub.publish(convert.twist_stamped(stamp, self._frame, out.twist))

    def _through_base(self, wheels: WheelSpeeds, dt: float) -> tuple[WheelSpeeds, BodyTwist | None, bool]:
        """For a diff_drive base: the twist to send, the wheel speeds the base will turn for it
        (the tracker's previous command from now on) and whether its twist limits acted."""
        if self._kind != "diff_drive":
            return wheels, None, False
        base_twist, turned, report = self._base.command(wheels, dt)
        if report.saturated:
            self._tracker.continue_from(turned)
        return turned, base_twist, report.saturated

    def _ramp_down(self, stamp: int, dt: float) -> None:
        wheels = self._tracker.ramp_down(self._tracker.mapping.limits, dt) if dt > 0.0 else STOPPED
        wheels, base_twist, _ = self._through_base(wheels, dt)
        self._publish_command(stamp, wheels, base_twist)
        if wheels == STOPPED:
            if self._gate.state is GateState.DISABLING:
                self.get_logger().info(f"{self._gate.ramp_done().value}: stopped")
            self._restart()

    def _publish_command(self, stamp: int, wheels: WheelSpeeds, base_twist: BodyTwist | None) -> None:
        if self._kind == "diff_drive":
            twist = base_twist if base_twist is not None else BodyTwist(0.0, 0.0)
            msg = convert.twist_stamped(stamp, self._frame, twist)
            self._command_pub.publish(msg if self._stamped else msg.twist)
        elif self._kind == "wheel_array":
            self._command_pub.publish(Float64MultiArray(
                data=[wheels.left if left else wheels.right for left in self._array_left]))
        else:
            self._command_pub.publish(convert.wheel_command(stamp, wheels, self._left, self._right))

    def _restart(self) -> None:
        self._tracker.restart()
        self._base.restart()

    def _halt(self, stamp: int) -> None:
        """Zero command at once; the next odometry message starts again from zero."""
        self._publish_command(stamp, STOPPED, None)
        self._twist_pub.publish(convert.twist_stamped(stamp, self._frame, BodyTwist(0.0, 0.0)))
        self._restart()
        self._sequence.restart()

    def _stop(self, stamp: int, reason: str) -> None:
        if self._stopped_reason != reason:
            self.get_logger().warn(f"{reason}: commanding zero wheel speed")
            self._stopped_reason = reason
        self._halt(stamp)

    def _watchdog(self) -> None:
        if not self._active or self._odom_seen_at is None:
            return
        if _stale(self._now(), self._odom_seen_at, self._odom_timeout):
            self._stop(self._now(), "no fresh odom")

    def close(self) -> None:
        # A JointGroupVelocityController holds its last command for ever: leave it at zero.
        if self._active:
            self._halt(self._now())

    # ----------------------------------------------------------------- diagnostics
    def _report(self) -> Report:
        if not self._active:
            return WARN, f"{self.lifecycle_state}: not commanding", [("lifecycle", self.lifecycle_state)]
        state = self._gate.state
        if self._stopped_reason is not None:
            level, message = ERROR, f"stopped: {self._stopped_reason}"
        elif state is GateState.ESTOPPED:
            level, message = ERROR, "stopped: e-stop"
        elif not state.drives:
            level, message = WARN, f"stopped: {state.value}"
        elif self._odom_seen_at is None:
            level, message = WARN, "waiting for odom"
        elif self._compensation and not self._compensating:
            level, message = WARN, "tracking without slip compensation: no fresh slip_estimate"
        else:
            level, message = OK, "tracking"
        estimate = self._last_estimate
        values = [("state", state.value), ("stop reason", self._stopped_reason or "none"),
                  ("output", self._kind),
                  ("slip compensation", "on" if self._compensation and self._compensating else "off"),
                  *input_values([self._odom_guard, self._reference_guard, self._estimate_guard,
                                 *([self._rates_guard] if self._rates_guard is not None else [])])]
        if estimate is not None:
            plausible = max(abs(estimate.left), abs(estimate.right)) < IMPLAUSIBLE_SLIP
            values += [("estimate s_L", f"{estimate.left:.3f}"), ("estimate s_R", f"{estimate.right:.3f}"),
                       ("estimate alpha (rad)", f"{estimate.alpha:.3f}"),
                       ("estimate plausible", "yes" if plausible else "no: at the observer's clamp")]
        if self._saturated:
            values.append(("saturated share", f"{sum(self._saturated) / len(self._saturated):.2f}"))
        return level, message, values


def _stale(now: int, seen_at: int | None, timeout_ns: int) -> bool:
    if seen_at is None:
        return True
    return timeout_ns > 0 and now - seen_at > timeout_ns


main = main_for(TrackerNode)
