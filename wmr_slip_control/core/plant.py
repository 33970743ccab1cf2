"""A simulated four-wheel skid-steer base that integrates the slip model (paper Eq. 12).

Each side's two wheels turn together. A wheel-speed command first saturates at
``max_wheel_speed``; the wheel then follows it through an optional first-order motor lag whose
rate is capped at ``max_wheel_accel``. Over one integration sub-step with a held command this
wheel motion has a closed form (a ramp at the acceleration cap, then an exponential or a
constant), which gives each side's speed at the start and end of the sub-step and its exact
angle increment. Fourth-order Runge-Kutta integrates the pose; its two mid-point stages use
the speed that makes Simpson's rule reproduce the exact angle increment,
``w_mid = (6 dphi / h - w_0 - w_h) / 4``. For a smooth speed profile this is the mid-point speed
to O(h^4); where a ramp ends inside the sub-step (a kink), it keeps the wheel travel, and with
it the heading change under constant slip, exact instead of losing an O(h^2) term. Slip is
evaluated at the four wheel contacts at every RK stage (once per stage time when it depends on
time alone).

Measurements mimic what a real base offers: the pose (optionally with seeded Gaussian noise),
the body twist averaged over the last step (what differentiating a pose source gives), and
encoder speeds as wheel-angle increments over the last step. The true slip is exposed for
evaluation only; nothing in the control path reads it.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .arraymath import SCALAR, Math, Real
from .geometry import Pose2D
from .kinematics import SkidSteerGeometry, Slip, WheelSpeeds, slip_velocity, wheel_twist
from .slip import SlipField, field_slip
from .timebase import NS_PER_S


@dataclass(frozen=True)
class ActuatorLimits:
    """Motor limits per side; ``inf`` and 0.0 give an ideal actuator.

    Attributes:
        max_wheel_speed: rad/s.
        max_wheel_accel: rad/s^2.
        motor_time_constant: first-order lag from command to wheel speed, s.
    """

    max_wheel_speed: float = math.inf
    max_wheel_accel: float = math.inf
    motor_time_constant: float = 0.0

    def __post_init__(self) -> None:
        for name in ("max_wheel_speed", "max_wheel_accel"):
            value = getattr(self, name)
            if math.isnan(value) or value <= 0.0:
                raise ValueError(f"{name} must be positive (inf for no limit), got {value!r}")
        if not (math.isfinite(self.motor_time_constant) and self.motor_time_constant >= 0.0):
            raise ValueError(f"motor_time_constant must be >= 0 s, got {self.motor_time_constant!r}")


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of zero-mean Gaussian measurement noise, drawn from ``seed``.

    Attributes:
        position_std: on measured x and y, m.
        yaw_std: on measured yaw, rad.
        speed_std: on the measured forward and lateral body speed, m/s.
        yaw_rate_std: on the measured yaw rate, rad/s.
        encoder_std: on each encoder speed, rad/s.
    """

    position_std: float = 0.0
    yaw_std: float = 0.0
    speed_std: float = 0.0
    yaw_rate_std: float = 0.0
    encoder_std: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("position_std", "yaw_std", "speed_std", "yaw_rate_std", "encoder_std"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"noise {name} must be >= 0, got {value!r}")

    @property
    def enabled(self) -> bool:
        return any((self.position_std, self.yaw_std, self.speed_std, self.yaw_rate_std, self.encoder_std))

    @property
    def stds(self) -> tuple[float, ...]:
        """The standard deviation of each value :func:`with_noise` perturbs, in its order."""
        return (self.position_std, self.position_std, self.yaw_std, self.speed_std, self.speed_std,
                self.yaw_rate_std, self.encoder_std, self.encoder_std)


NOISE_DRAWS = 8
"""Standard normal draws per measurement, in the order of :func:`with_noise`'s values."""


def with_noise(values: Sequence[Real], stds: Sequence[Real], draws: Real) -> tuple[Real, ...]:
    """The measured x, y, yaw, forward and lateral speed, yaw rate and the two encoder speeds
    with Gaussian noise: ``value + std * draw`` for each."""
    return tuple(value + std * draw for value, std, draw in zip(values, stds, draws, strict=True))


@dataclass(frozen=True)
class PlantConfig:
    """Everything the plant needs besides the slip field.

    Attributes:
        max_substep: longest integration sub-step, s; a control step is split into equal
            sub-steps no longer than this.
    """

    geometry: SkidSteerGeometry = SkidSteerGeometry()
    limits: ActuatorLimits = ActuatorLimits()
    noise: SensorNoise = SensorNoise()
    initial_pose: Pose2D = Pose2D(0.0, 0.0, 0.0)
    max_substep: float = 1e-3

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_substep) and self.max_substep > 0.0):
            raise ValueError(f"max_substep must be a positive duration in s, got {self.max_substep!r}")
        if not all(math.isfinite(v) for v in self.initial_pose):
            raise ValueError(f"initial_pose must be finite, got {self.initial_pose!r}")


class PlantMeasurement(NamedTuple):
    """What the plant reports after a step (all at ``stamp_ns``).

    ``forward_speed``/``lateral_speed`` (m/s, base_link axes) and ``yaw_rate`` (rad/s) are means
    over the last step; ``encoder_left``/``encoder_right`` (rad/s) are wheel-angle increments
    over the last step divided by its length; ``wheel_angle_*`` (rad) are exact.
    ``true_slip`` is for evaluation only.
    """

    stamp_ns: int
    pose: Pose2D
    forward_speed: float
    lateral_speed: float
    yaw_rate: float
    encoder_left: float
    encoder_right: float
    wheel_angle_left: float
    wheel_angle_right: float
    true_slip: Slip


MeasuredValues = tuple[float, float, float, float, float, float, float, float]
"""A measurement's values as :meth:`SkidSteerPlant.advance` returns them: ``(x, y, yaw,
forward_speed, lateral_speed, yaw_rate, encoder_left, encoder_right)``, the fields of
:class:`PlantMeasurement` that a controller reads, noise included."""


def wheel_motion(speed: Real, command: Real, lag: Real, accel: Real, h: Real,
                 xp: Math = SCALAR) -> tuple[Real, Real, Real, Real]:
    """One side's wheel over a sub-step of ``h`` s with a held ``command`` (rad/s), from
    ``speed``, under the motor ``lag`` (s) and acceleration cap ``accel`` (rad/s^2): a ramp at
    the cap until ``ramp_end``, then an exponential approach (lag > 0) or a constant (no lag).

    Returns the speeds at the start, at the Simpson mid-point (see the module docstring) and at
    the end, and the exact angle increment (rad).
    """
    ideal = (lag == 0.0) & xp.isinf(accel)
    if xp.all(ideal):
        # Without lag or acceleration cap the wheel holds its command over the whole sub-step.
        return command, command, command, command * h
    gap = command - speed
    magnitude = abs(gap)
    # The rate demanded is |gap| / lag (or unbounded without lag); the cap binds while it exceeds accel.
    capped_gap = accel * lag
    ramping = magnitude > capped_gap
    lagged = lag > 0.0
    if not (xp.any(ramping) or xp.any(lagged)):
        # Every wheel holds its speed: what the general form below gives without ramp and lag.
        end = speed
        travel = speed * h
    else:
        ramp_end = xp.minimum((magnitude - capped_gap) / accel, h)
        rate = xp.copysign(accel, gap)
        if not xp.all(ramping):
            ramp_end = xp.where(ramping, ramp_end, 0.0)
            rate = xp.where(ramping, rate, 0.0)
        at_ramp_end = speed + rate * ramp_end
        rest = h - ramp_end
        angle = speed * ramp_end + 0.5 * rate * ramp_end * ramp_end
        # After the ramp: constant without lag, an exponential approach with it.
        end = at_ramp_end
        travel = angle + at_ramp_end * rest
        if xp.any(lagged):
            safe_lag = xp.where(lagged, lag, 1.0)
            decay = xp.exp(-rest / safe_lag)
            end = xp.where(lagged, command - (command - at_ramp_end) * decay, end)
            travel = xp.where(lagged, angle + command * rest - (command - at_ramp_end) * safe_lag * (1.0 - decay),
                              travel)
        ramp_to_end = h <= ramp_end
        if xp.any(ramp_to_end):
            # The ramp lasts the whole sub-step (then rest = 0 and the travel is the ramp's).
            end = xp.where(ramp_to_end, speed + rate * h, end)
            travel = xp.where(rest <= 0.0, angle, travel)
    mid = (6.0 * travel / h - speed - end) * 0.25
    if not xp.any(ideal):
        return speed, mid, end, travel
    return (xp.where(ideal, command, speed), xp.where(ideal, command, mid), xp.where(ideal, command, end),
            xp.where(ideal, command * h, travel))


class WheelMotion(NamedTuple):
    """One side's wheel from ``start`` under a held ``command`` (see :func:`wheel_motion`), for a
    caller that needs its speed at several times of one step (the physics plant's servo targets)."""

    start: float
    command: float
    lag: float
    accel: float

    def speed(self, tau: float) -> float:
        """Speed (rad/s) ``tau`` s after the start: :func:`wheel_motion`'s end speed over ``tau``."""
        return self.start if tau <= 0.0 else float(wheel_motion(self.start, self.command, self.lag, self.accel, tau)[2])

    @classmethod
    def under(cls, start: float, command: float, limits: ActuatorLimits) -> WheelMotion:
        """The motion from ``start`` (rad/s) towards ``command`` with the motor's lag and
        acceleration cap."""
        return cls(start, command, limits.motor_time_constant, limits.max_wheel_accel)


def clamp_command(command: Real, max_wheel_speed: Real, xp: Math = SCALAR) -> Real:
    """A wheel-speed command (rad/s) saturated at the motor's ``max_wheel_speed``."""
    return xp.minimum(xp.maximum(command, -max_wheel_speed), max_wheel_speed)


def check_step(command: WheelSpeeds, dt_ns: int) -> None:
    """What a plant's ``step`` checks before it holds ``command`` for ``dt_ns``.

    Raises:
        ValueError: for a non-positive step or a non-finite command.
    """
    if dt_ns <= 0:
        raise ValueError(f"plant step must be positive, got {dt_ns} ns")
    if not (math.isfinite(command.left) and math.isfinite(command.right)):
        raise ValueError(f"wheel command must be finite, got {command!r}")


def rk4_increment(h: Real, k1: Real, k2: Real, k3: Real, k4: Real) -> Real:
    """The classical RK4 increment ``h (k1 + 2 (k2 + k3) + k4) / 6`` over a step of ``h`` s."""
    return h / 6.0 * (k1 + 2.0 * (k2 + k3) + k4)


SlipAt = Callable[[Real, Real, Real, Real, bool], tuple[Real, Real, Real]]
"""``(t, x, y, yaw, before) -> (left, right, sigma)``: the slip field at a pose and time."""


def rk4_substep(x: Real, y: Real, yaw: Real, t: Real, t_end: Real, left: tuple[Real, Real, Real],
                right: tuple[Real, Real, Real], r: Real, b: Real, slip_at: SlipAt, constant: bool,
                spatial: bool, xp: Math = SCALAR,
                start_slip: tuple[Real, Real, Real] | None = None) -> tuple[Real, Real, Real, Real, Real]:
    """One RK4 sub-step of the pose from ``t`` to ``t_end`` (s) with each side's wheel speeds at
    the start, the mid-point and the end (``left``, ``right``); returns the new pose and the
    integrals of the forward and lateral body speed. The slip is evaluated at each stage's pose
    (``spatial``) or once per stage time, and only once when ``constant`` over the sub-step; the
    last stage takes the slip just before ``t_end``, exactly at it. ``start_slip``, when given,
    is ``slip_at(t, x, y, yaw, False)``, already known to the caller.

    Each stage's rates are Eq. 5 (:func:`~.kinematics.wheel_twist`) and Eq. 12
    (:func:`~.kinematics.slip_velocity`); stages 2 and 3 see the same wheels, and without a
    spatial slip the same slip, hence the same body twist.
    """
    h = t_end - t
    half = 0.5 * h
    slip = slip_at(t, x, y, yaw, False) if start_slip is None else start_slip
    forward1, yaw_rate1 = wheel_twist(r, b, left[0], right[0], slip[0], slip[1])
    sigma1 = slip[2]
    dx1, dy1 = slip_velocity(forward1, sigma1, xp.cos(yaw), xp.sin(yaw), xp)
    yaw2 = yaw + half * yaw_rate1
    if not constant:
        slip = slip_at(t + half, x + half * dx1, y + half * dy1, yaw2, False)
    forward2, yaw_rate2 = wheel_twist(r, b, left[1], right[1], slip[0], slip[1])
    sigma2 = slip[2]
    dx2, dy2 = slip_velocity(forward2, sigma2, xp.cos(yaw2), xp.sin(yaw2), xp)
    yaw3 = yaw + half * yaw_rate2
    forward3, yaw_rate3, sigma3 = forward2, yaw_rate2, sigma2
    if spatial:
        slip = slip_at(t + half, x + half * dx2, y + half * dy2, yaw3, False)
        forward3, yaw_rate3 = wheel_twist(r, b, left[1], right[1], slip[0], slip[1])
        sigma3 = slip[2]
    dx3, dy3 = slip_velocity(forward3, sigma3, xp.cos(yaw3), xp.sin(yaw3), xp)
    yaw4 = yaw + h * yaw_rate3
    if not constant:
        slip = slip_at(t_end, x + h * dx3, y + h * dy3, yaw4, True)
    forward4, yaw_rate4 = wheel_twist(r, b, left[2], right[2], slip[0], slip[1])
    sigma4 = slip[2]
    dx4, dy4 = slip_velocity(forward4, sigma4, xp.cos(yaw4), xp.sin(yaw4), xp)
    return (x + rk4_increment(h, dx1, dx2, dx3, dx4), y + rk4_increment(h, dy1, dy2, dy3, dy4),
            yaw + rk4_increment(h, yaw_rate1, yaw_rate2, yaw_rate3, yaw_rate4),
            rk4_increment(h, forward1, forward2, forward3, forward4),
            rk4_increment(h, -sigma1 * forward1, -sigma2 * forward2, -sigma3 * forward3, -sigma4 * forward4))


class SkidSteerPlant:
    """The simulated robot. Time is kept in integer nanoseconds so that replays and the ROS
    node see exactly the stamps the offline simulator uses."""

    def __init__(self, config: PlantConfig, slip_field: SlipField) -> None:
        self.config = config
        self.slip_field = slip_field
        # A slip that depends on time alone is the same at the two mid-point RK stages.
        self._spatial_slip = bool(slip_field.patches)
        self._events = slip_field.schedule.event_times()
        geometry = config.geometry
        self._slip_rows = (*slip_field.rows, 0.5 * geometry.wheelbase, 0.5 * geometry.track_width)
        self._substep_ns = config.max_substep * NS_PER_S
        # The hot loop's constants, looked up once (the config is frozen).
        limits = config.limits
        self._max_wheel_speed = limits.max_wheel_speed
        self._lag = limits.motor_time_constant
        self._accel = limits.max_wheel_accel
        self._wheel_radius = geometry.wheel_radius
        self._track_width = geometry.track_width
        self._noise = config.noise if config.noise.enabled else None
        self._rng = np.random.default_rng(config.noise.seed)
        self.time_ns = 0
        self._x, self._y, self._yaw = config.initial_pose
        self._speed_left = 0.0
        self._speed_right = 0.0
        self._angle_left = 0.0
        self._angle_right = 0.0
        self._known_slip: tuple[int, tuple[float, float, float]] | None = None
        self._measured = self._measure(0.0, 0.0, 0.0, 0.0, 0.0)
        self._last: PlantMeasurement | None = None

    @property
    def measurement(self) -> PlantMeasurement:
        """The latest measurement (the initial one before the first step)."""
        if self._last is None:
            x, y, yaw, forward, lateral, yaw_rate, encoder_left, encoder_right = self._measured
            self._last = PlantMeasurement(self.time_ns, Pose2D(x, y, yaw), forward, lateral, yaw_rate, encoder_left,
                                          encoder_right, self._angle_left, self._angle_right,
                                          Slip(*self.true_values()[3:]))
        return self._last

    @property
    def measured(self) -> MeasuredValues:
        """The latest measurement's values (see :data:`MeasuredValues`)."""
        return self._measured

    @property
    def true_pose(self) -> Pose2D:
        """Noise-free pose, for evaluation."""
        return Pose2D(self._x, self._y, self._yaw)

    def true_values(self) -> tuple[float, float, float, float, float, float]:
        """The noise-free pose and the true slip now, ``(x, y, yaw, left, right, sigma)``, for evaluation."""
        return (self._x, self._y, self._yaw, *self._slip_now())

    def _slip_now(self) -> tuple[float, float, float]:
        """The slip at the current time and pose, computed once per time: the first sub-step of
        the next step starts from it."""
        known = self._known_slip
        if known is None or known[0] != self.time_ns:
            known = self._known_slip = (self.time_ns, field_slip(self.time_ns / NS_PER_S, self._x, self._y, self._yaw,
                                                                 False, *self._slip_rows))
        return known[1]

    def step(self, command: WheelSpeeds, dt_ns: int) -> PlantMeasurement:
        """Hold ``command`` (rad/s per side) for ``dt_ns`` nanoseconds and measure.

        Raises:
            ValueError: for a non-positive step or a non-finite command.
        """
        check_step(command, dt_ns)
        self.advance(command.left, command.right, dt_ns)
        return self.measurement

    def advance(self, cmd_left: float, cmd_right: float, dt_ns: int) -> MeasuredValues:
        """:meth:`step` for a caller that has checked its finite command and positive step (the
        offline simulator), without building the measurement's records: the measured values."""
        cmd_left = clamp_command(cmd_left, self._max_wheel_speed)
        cmd_right = clamp_command(cmd_right, self._max_wheel_speed)
        dt = dt_ns / NS_PER_S
        yaw_start = self._yaw
        forward_integral = 0.0
        lateral_integral = 0.0
        angle_left_start = self._angle_left
        angle_right_start = self._angle_right
        boundaries = self._substep_boundaries(dt_ns)
        start = boundaries[0]
        start_slip: tuple[float, float, float] | None = self._slip_now()
        for end in boundaries[1:]:
            forward, lateral = self._substep(start, end, cmd_left, cmd_right, start_slip)
            forward_integral += forward
            lateral_integral += lateral
            start = end
            start_slip = None
        self.time_ns += dt_ns
        self._last = None
        self._measured = self._measure(forward_integral / dt, lateral_integral / dt, (self._yaw - yaw_start) / dt,
                                       (self._angle_left - angle_left_start) / dt,
                                       (self._angle_right - angle_right_start) / dt)
        return self._measured

    def _substep_boundaries(self, dt_ns: int) -> list[float]:
        """Times (s) of equal sub-steps no longer than ``max_substep``, on whole nanoseconds so
        that the step's ends are exact, plus every slip jump inside the step, so that each RK
        step integrates a smooth slip."""
        count = max(1, math.ceil(dt_ns / self._substep_ns - 1e-9))
        start_ns = self.time_ns
        if count == 1:
            # The common case (a control period within one sub-step), without the list comprehension.
            boundaries = [start_ns / NS_PER_S, (start_ns + dt_ns) / NS_PER_S]
        else:
            boundaries = [(start_ns + dt_ns * k // count) / NS_PER_S for k in range(count + 1)]
        events = self._events
        if not events:
            return boundaries
        first, last = boundaries[0], boundaries[-1]
        k = bisect.bisect_right(events, first)
        if k == len(events) or events[k] >= last:
            return boundaries
        inside = [e for e in events[k:bisect.bisect_left(events, last)] if e not in boundaries]
        return sorted(boundaries + inside)

    def _substep(self, t: float, t_end: float, cmd_left: float, cmd_right: float,
                 start_slip: tuple[float, float, float] | None) -> tuple[float, float]:
        """Advance from ``t`` to ``t_end`` (s), from the slip at ``t`` when known; returns the
        integrals of the forward and lateral body speed."""
        h = t_end - t
        lag, accel = self._lag, self._accel
        start_left, mid_left, self._speed_left, travel_left = wheel_motion(self._speed_left, cmd_left, lag, accel, h)
        start_right, mid_right, self._speed_right, travel_right = wheel_motion(self._speed_right, cmd_right, lag,
                                                                              accel, h)
        # Sub-steps end at every slip jump, so a slip that is constant after t is constant up to t_end.
        self._x, self._y, self._yaw, forward, lateral = rk4_substep(
            self._x, self._y, self._yaw, t, t_end, (start_left, mid_left, self._speed_left),
            (start_right, mid_right, self._speed_right), self._wheel_radius, self._track_width, self._slip_at,
            self.slip_field.constant_after(t), self._spatial_slip, start_slip=start_slip)
        self._angle_left += travel_left
        self._angle_right += travel_right
        return forward, lateral

    def _slip_at(self, t: float, x: float, y: float, yaw: float, before: bool) -> tuple[float, float, float]:
        return field_slip(t, x, y, yaw, before, *self._slip_rows)

    def _measure(self, forward: float, lateral: float, yaw_rate: float, encoder_left: float,
                 encoder_right: float) -> MeasuredValues:
        values = (self._x, self._y, self._yaw, forward, lateral, yaw_rate, encoder_left, encoder_right)
        if self._noise is None:
            return values
        noisy = with_noise(values, self._noise.stds, self._rng.standard_normal(NOISE_DRAWS))
        return tuple(float(value) for value in noisy)  # type: ignore[return-value]
