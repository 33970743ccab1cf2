"""Sliding-mode trajectory tracker under slip (paper Eq. 29, 35-39).

Tracking error in the paper's slip-aware frame (Eq. 29), with ``dx = x_r - x``, ``dy = y_r - y``:

.. math::

    x_e = (\\cos\\theta + \\sigma\\sin\\theta)\\,dx + (\\sin\\theta - \\sigma\\cos\\theta)\\,dy \\\\
    y_e = (-\\sin\\theta + \\sigma\\cos\\theta)\\,dx + (\\cos\\theta + \\sigma\\sin\\theta)\\,dy \\\\
    \\theta_e = \\operatorname{wrap}(\\theta_r - \\theta)

Sliding surfaces (Eq. 36): ``s4 = theta_e``, ``s5 = n1 x_e - n2 omega_r y_e``. Imposing
``ds4/dt = -R1(s4)`` and ``ds5/dt = -R2(s5)`` on the error dynamics (Eq. 30) with ``s4 = 0``
gives the control law (Eq. 38-39; derivation in docs/derivations.md):

.. math::

    \\omega = \\omega_r + R_1(s_4) \\\\
    v = v_r + \\frac{y_e \\omega_r}{1 + \\sigma^2}
          + \\frac{n_2 \\omega_r^2 x_e + R_2(s_5)}{n_1 (1 + \\sigma^2)}

The twist is mapped to wheel speeds by the slip-compensated inverse kinematics (Eq. 35) and
then limited by :mod:`.limits`, which keeps the curvature.

A path's reference moves along its tangent, while the paper's error model (Eq. 28) lets the
reference slip sideways like the robot; :func:`sideslip_reference` converts the first into the
second, which makes Eq. 30 exact for sigma != 0 (docs/derivations.md).

Extension (not in the paper, off by default): ``lateral_gain`` k_y adds ``k_y v_r y_e`` to omega,
Kanayama's lateral feedback. The paper's law acts on y_e only through ``omega_r`` (in s5 and
in v), so where the reference is straight (``omega_r = 0``) a lateral offset is never removed:
``dy_e/dt = -x_e omega + v_r sin(theta_e)`` and both terms are driven to zero independently of
y_e. The figure 8 starts at such a point (docs/reproduction.md measures both).

Extension (not in the paper, off by default): the reference feedforward. Eq. 39 assumes a
constant omega_r; where it varies, ``ds5/dt`` gains ``-n2 (domega_r/dt) y_e``. Given the rates
(:class:`~.trajectories.ReferenceRates`), the law subtracts ``n2 (domega_r/dt) y_e / (n1 q)``
from v, which makes ``ds5/dt = -R2(s5)`` exact on ``s4 = 0``; dv_r/dt enters nowhere
(docs/derivations.md §4.3, "Reference feedforward").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

from .arraymath import SCALAR, Math, Real
from .geometry import Pose2D, wrap_angle
from .kinematics import (
    DEFAULT_MIN_TRACTION,
    NO_SLIP,
    BodyTwist,
    SkidSteerGeometry,
    Slip,
    WheelSpeeds,
    believed_twist,
    traction,
    wheel_speeds_for,
)
from .limits import UNLIMITED, LimitReport, WheelCommandLimits, limit_wheel_values
from .reaching import ReachingLaw
from .trajectories import ReferenceRates, ReferenceSample


class ControlDivergenceError(ArithmeticError):
    """The control law's output is not a finite number (the loop has diverged)."""


class TrackingError(NamedTuple):
    """Pose error in the robot's slip-aware frame: x_e, y_e (m), theta_e (rad)."""

    x: float
    y: float
    yaw: float


def sideslip_reference(reference: ReferenceSample, sigma: float) -> ReferenceSample:
    """The reference in the form the paper's error model assumes (Eq. 28), for lateral slip sigma.

    Eq. 28 lets the reference itself slip: ``x_r' = v_r (cos theta_r + sigma sin theta_r)``. A
    path's reference moves along its tangent instead. Both describe the same motion when the
    reference heading is the body heading that makes a robot slipping by sigma move along the
    tangent, and its speed is the corresponding forward speed:
    ``theta_r' = theta_r + atan(sigma)``, ``v_r' = v_r / sqrt(1 + sigma^2)``, ``omega_r' = omega_r``
    (sigma held constant, as the derivation of Eq. 30 does). With that substitution Eq. 30, and
    with it the control law, are exact; without it a sideslip leaves a steady offset.
    """
    if sigma == 0.0:
        # The same sample, not a copy of it.
        return reference
    yaw, v = sideslip_heading_speed(reference.yaw, reference.v, sigma)
    return ReferenceSample(reference.x, reference.y, yaw, v, reference.omega)


def sideslip_heading_speed(yaw: Real, v: Real, sigma: Real, xp: Math = SCALAR) -> tuple[Real, Real]:
    """:func:`sideslip_reference`'s heading and speed on floats or arrays."""
    if not xp.any(sigma):
        # Without sideslip the same values (up to the sign of a zero heading), without atan and sqrt.
        return yaw, v
    return yaw + xp.atan(sigma), v / xp.sqrt(1.0 + sigma * sigma)


def tracking_error(pose: Pose2D, reference: ReferenceSample, sigma: float = 0.0) -> TrackingError:
    """Paper Eq. 29; with ``sigma = 0`` this is the usual Kanayama error."""
    return TrackingError(*tracking_error_of(pose.x, pose.y, pose.yaw, reference.x, reference.y, reference.yaw, sigma))


def tracking_error_of(x: Real, y: Real, yaw: Real, ref_x: Real, ref_y: Real, ref_yaw: Real, sigma: Real,
                      xp: Math = SCALAR) -> tuple[Real, Real, Real]:
    """:func:`tracking_error` on floats or arrays: ``(x_e, y_e, theta_e)``."""
    dx = ref_x - x
    dy = ref_y - y
    c = xp.cos(yaw)
    s = xp.sin(yaw)
    heading = ref_yaw - yaw
    finite = xp.isfinite(heading)
    if not xp.all(finite):
        # Two finite headings of opposite sign near the float range overflow; their angles do not.
        heading = xp.where(finite, heading, wrap_angle(ref_yaw, xp) - wrap_angle(yaw, xp))
    return (c + sigma * s) * dx + (s - sigma * c) * dy, (-s + sigma * c) * dx + (c + sigma * s) * dy, \
        wrap_angle(heading, xp)


@dataclass(frozen=True)
class SlidingModeGains:
    """Reaching laws for the two surfaces, the surface weights n1, n2 (> 0), the optional
    lateral feedback gain k_y (1/m^2, 0 for the paper's law) and the optional discrete-time cap
    ``reaching_step_limit`` kappa in [0, 1] on the reaching terms (0 for the paper's law; see
    :func:`sliding_mode_twist`)."""

    heading_law: ReachingLaw
    position_law: ReachingLaw
    n1: float
    n2: float
    lateral_gain: float = 0.0
    reaching_step_limit: float = 0.0

    def __post_init__(self) -> None:
        for name in ("n1", "n2"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"sliding surface {name} must be positive, got {value!r}")
        if not (math.isfinite(self.lateral_gain) and self.lateral_gain >= 0.0):
            raise ValueError(f"lateral_gain must be >= 0, got {self.lateral_gain!r}")
        if not (0.0 <= self.reaching_step_limit <= 1.0):
            raise ValueError(f"reaching_step_limit must lie in [0, 1], got {self.reaching_step_limit!r}")


def sliding_surfaces(error: TrackingError, omega_r: float, gains: SlidingModeGains) -> tuple[float, float]:
    """``(s4, s5) = (theta_e, n1 x_e - n2 omega_r y_e)`` (Eq. 36)."""
    return surfaces_of(error.x, error.y, error.yaw, omega_r, gains.n1, gains.n2)


def surfaces_of(x_e: Real, y_e: Real, theta_e: Real, omega_r: Real, n1: Real, n2: Real) -> tuple[Real, Real]:
    """:func:`sliding_surfaces` on floats or arrays."""
    return theta_e, n1 * x_e - n2 * omega_r * y_e


def capped_reaching(rate: Real, s: Real, kappa_per_dt: Real, xp: Math = SCALAR) -> Real:
    """The reaching term ``rate = R(s)`` with ``|R| <= kappa |s| / dt`` (``kappa_per_dt`` is
    ``kappa / dt``; 0 leaves it as it is)."""
    uncapped = kappa_per_dt == 0.0
    if xp.all(uncapped):
        return rate
    cap = kappa_per_dt * abs(s)
    return xp.where(uncapped, rate, xp.maximum(-cap, xp.minimum(cap, rate)))


def sliding_mode_twist(
    error: TrackingError, reference: ReferenceSample, sigma: float, gains: SlidingModeGains, dt: float = 0.0,
    rates: ReferenceRates | None = None,
) -> tuple[BodyTwist, float, float]:
    """The control law (Eq. 38-39, plus the optional extensions): the demanded body twist and
    the surfaces ``s4, s5``.

    The paper designs the law in continuous time. Held for a control period ``dt``, a reaching
    term ``R(s)`` moves the surface by about ``dt R(s)``, which overshoots to the other side
    when ``dt R(s) > |s|``; at 20 Hz the power terms do that for large initial errors, and the
    fractional term ``|s|^B`` does it near the surface at any rate (measured in
    docs/real_robot.md). With ``reaching_step_limit`` kappa > 0 and ``dt`` > 0 each reaching
    term is capped at ``kappa |s| / dt``, so one period closes at most the fraction kappa of
    the distance to the surface: the discrete reaching condition of Gao et al. (1995).

    ``rates`` (None: the paper's law, which takes omega_r constant) adds the reference
    feedforward ``-n2 (domega_r/dt) y_e / (n1 q)`` to v, the term that makes
    ``ds5/dt = -R2(s5)`` exact on ``s4 = 0`` when omega_r varies; ``rates.dv`` is not used,
    since dv_r/dt appears in neither surface's derivative.
    """
    v, omega, s4, s5 = sliding_mode_law(error.x, error.y, error.yaw, reference.v, reference.omega, sigma, gains, dt,
                                        None if rates is None else rates.domega)
    return BodyTwist(v, omega), s4, s5


def sliding_mode_law(x_e: Real, y_e: Real, theta_e: Real, v_r: Real, omega_r: Real, sigma: Real, gains: Any,
                     dt: float, domega_r: Real | None, xp: Math = SCALAR) -> tuple[Real, Real, Real, Real]:
    """:func:`sliding_mode_twist` on floats or arrays: ``(v, omega, s4, s5)`` from the error, the
    reference twist and sigma. ``gains`` has the fields of :class:`SlidingModeGains` (the batch's
    hold arrays, its reaching laws take arrays); ``domega_r`` is None without the feedforward."""
    n1, n2 = gains.n1, gains.n2
    # kappa / dt, 0 leaving the reaching terms uncapped (no cap, or no step to cap them over).
    kappa_per_dt = gains.reaching_step_limit / dt if dt > 0.0 else 0.0
    s4, s5 = surfaces_of(x_e, y_e, theta_e, omega_r, n1, n2)
    lateral = 1.0 + sigma * sigma
    omega = omega_r + capped_reaching(gains.heading_law(s4), s4, kappa_per_dt, xp) + gains.lateral_gain * v_r * y_e
    position = n2 * omega_r * omega_r * x_e
    if domega_r is not None:
        position -= n2 * domega_r * y_e
    v = v_r + y_e * omega_r / lateral + (position + capped_reaching(gains.position_law(s5), s5, kappa_per_dt, xp)) / (
        n1 * lateral)
    return v, omega, s4, s5


@dataclass(frozen=True)
class WheelMapping:
    """How a tracker turns a twist into wheel commands.

    Attributes:
        geometry: for the inverse kinematics.
        limits: command saturation.
        slip_compensation: use the slip estimate in Eq. 35 and in the law (False: the
            "without slip compensation" baseline, slip taken as zero).
        min_traction: lower bound of ``1 - s_hat`` in Eq. 35.
    """

    geometry: SkidSteerGeometry = SkidSteerGeometry()
    limits: WheelCommandLimits = WheelCommandLimits()
    slip_compensation: bool = True
    min_traction: float = DEFAULT_MIN_TRACTION

    def __post_init__(self) -> None:
        if not (0.0 < self.min_traction <= 1.0):
            raise ValueError(f"min_traction must lie in (0, 1], got {self.min_traction!r}")

    def slip_used(self, estimate: SlipValues | None) -> SlipValues:
        """The slip the controller acts on: the estimate, or none without compensation."""
        if estimate is None or not self.slip_compensation:
            return NO_SLIP
        return estimate


SlipValues = tuple[float, float, float]
"""A slip estimate's ``(left, right, sigma)``, a :class:`~.kinematics.Slip` or a plain tuple."""


class TrackerOutput(NamedTuple):
    """One control step's result.

    ``wheels`` (rad/s per side) is what to send; ``twist`` is the body twist those wheels give
    under the slip used; ``demanded`` is the law's twist before saturation; ``surfaces`` is
    ``(s4, s5)`` for sliding-mode trackers and ``(nan, nan)`` otherwise.
    """

    wheels: WheelSpeeds
    twist: BodyTwist
    demanded: BodyTwist
    error: TrackingError
    surfaces: tuple[float, float]
    slip_used: Slip
    limits: LimitReport


TrackerValues = tuple[float, float, float, float, float, float, float, float, float, float, float, float]
"""One control step's values as the trackers' ``advance`` returns them: the error ``x_e, y_e,
theta_e``, the surfaces ``s4, s5`` (NaN for trackers without), the wheels ``left, right``, their
twist ``v, omega``, the demanded twist ``v, omega`` and 1.0 where limited, else 0.0 (the
fields of :class:`TrackerOutput`, in the order of the simulator's columns)."""


def tracker_output(values: TrackerValues, slip: SlipValues, report: LimitReport) -> TrackerOutput:
    """The record of a step's :data:`TrackerValues`, with the slip used and the limit report."""
    x_e, y_e, theta_e, s4, s5, left, right, twist_v, twist_omega, v, omega, _saturated = values
    return TrackerOutput(WheelSpeeds(left, right), BodyTwist(twist_v, twist_omega), BodyTwist(v, omega),
                         TrackingError(x_e, y_e, theta_e), (s4, s5), Slip(*slip), report)


def slip_aware_error(x: float, y: float, yaw: float, reference: ReferenceSample, slip: SlipValues,
                     ) -> tuple[float, float, float, float]:
    """The reference speed under sideslip (:func:`sideslip_reference`) and the error of Eq. 29
    from there: ``(v_r', x_e, y_e, theta_e)``."""
    sigma = slip[2]
    ref_yaw, ref_v = sideslip_heading_speed(reference.yaw, reference.v, sigma)
    return (ref_v, *tracking_error_of(x, y, yaw, reference.x, reference.y, ref_yaw, sigma))


def wheel_command_values(v: float, omega: float, slip_left: float, slip_right: float, mapping: WheelMapping,
                         previous_left: float, previous_right: float,
                         dt: float) -> tuple[float, float, float, float, LimitReport]:
    """Eq. 35 for the demanded twist ``(v, omega)`` under the slip used, then curvature-keeping
    saturation from the previous command: the wheels, the twist they give under that slip and the
    limit report (:data:`~.limits.UNLIMITED`, and the demanded twist, when nothing was limited).

    Raises:
        ControlDivergenceError: when the wheel speeds that realise the twist, or the twist of
            the limited ones, overflow (a slip estimate far outside [-1, 1]).
    """
    geometry = mapping.geometry
    r, b = geometry.wheel_radius, geometry.track_width
    traction_left = traction(slip_left, mapping.min_traction)
    traction_right = traction(slip_right, mapping.min_traction)
    raw_left, raw_right = wheel_speeds_for(r, b, v, omega, traction_left, traction_right)
    if not (math.isfinite(raw_left) and math.isfinite(raw_right)):
        raise ControlDivergenceError(f"the demanded twist {BodyTwist(v, omega)} needs wheel speeds "
                                     f"{WheelSpeeds(raw_left, raw_right)}")
    left, right, report = limit_wheel_values(raw_left, raw_right, previous_left, previous_right, mapping.limits, dt)
    if report is UNLIMITED:
        return left, right, v, omega, report
    twist_v, twist_omega = believed_twist(r, b, left, right, traction_left, traction_right)
    if not (math.isfinite(twist_v) and math.isfinite(twist_omega)):
        raise ControlDivergenceError(f"the limited wheel speeds {WheelSpeeds(left, right)} give the twist "
                                     f"{BodyTwist(twist_v, twist_omega)} under slip s_L={slip_left!r}, "
                                     f"s_R={slip_right!r}")
    return left, right, twist_v, twist_omega, report


STOPPED = WheelSpeeds(0.0, 0.0)
STARTING = LimitReport(1.0, 0.0, True)
"""The limit report of a tracker's first step, whose command is held at zero."""


class CommandHistory:
    """The previous wheel command, which the acceleration limit starts from, and the rule for
    the first step.

    A tracker starts stopped, and the first update after construction or :meth:`restart`
    commands zero: there is no previous step yet to measure an acceleration over (its ``dt``
    is ignored), and zero is what a stop commands anyway. From the second update on every
    command lies within ``max_wheel_accel * dt`` of the one before, so a start, and a restart
    after a stop, ramp up from zero.
    """

    def __init__(self) -> None:
        self._previous_left = 0.0
        self._previous_right = 0.0
        self._started = False
        self._report = STARTING

    @property
    def previous(self) -> WheelSpeeds:
        return WheelSpeeds(self._previous_left, self._previous_right)

    @property
    def started(self) -> bool:
        """False until the first update after construction or :meth:`restart`."""
        return self._started

    def restart(self) -> None:
        """After a stop: the next update commands zero and the limit ramps up from there."""
        self._previous_left = self._previous_right = 0.0
        self._started = False

    def continue_from(self, previous: WheelSpeeds) -> None:
        """Continue as if ``previous`` had just been commanded (a tracker rebuilt with new
        parameters mid-run, or a test of one step of the law)."""
        self._previous_left, self._previous_right = previous
        self._started = True

    def step_values(self, x_e: float, y_e: float, theta_e: float, s4: float, s5: float, v: float, omega: float,
                    slip: SlipValues, mapping: WheelMapping, dt: float) -> TrackerValues:
        """A step's :data:`TrackerValues` from the law's error, surfaces and twist ``(v, omega)``:
        the limited wheel command for that twist (:func:`wheel_command_values`), remembered. The
        limit report is kept for the record that ``update`` builds."""
        if not self._started:
            self._started = True
            self._previous_left = self._previous_right = 0.0
            self._report = STARTING
            return x_e, y_e, theta_e, s4, s5, 0.0, 0.0, 0.0, 0.0, v, omega, 1.0
        left, right, twist_v, twist_omega, report = wheel_command_values(
            v, omega, slip[0], slip[1], mapping, self._previous_left, self._previous_right, dt)
        self._previous_left, self._previous_right = left, right
        self._report = report
        saturated = 0.0 if report is UNLIMITED else 1.0
        return x_e, y_e, theta_e, s4, s5, left, right, twist_v, twist_omega, v, omega, saturated

    def ramp_down(self, limits: WheelCommandLimits, dt: float) -> WheelSpeeds:
        """One step of ``dt`` seconds towards zero within the acceleration limit (a disable,
        which must not brake harder than the base may), remembered."""
        if self._started:
            self._previous_left, self._previous_right, _ = limit_wheel_values(
                0.0, 0.0, self._previous_left, self._previous_right, limits, dt)
        return self.previous


class SlidingModeTracker(CommandHistory):
    """The paper's tracker with any reaching law."""

    def __init__(self, gains: SlidingModeGains, mapping: WheelMapping) -> None:
        super().__init__()
        self.gains = gains
        self.mapping = mapping

    def update(self, pose: Pose2D, reference: ReferenceSample, estimate: Slip | None, dt: float,
               rates: ReferenceRates | None = None) -> TrackerOutput:
        """One control step of length ``dt`` (s) from the measured pose, the reference and the
        slip estimate (``None`` when there is none: no compensation); ``rates``, the reference's
        (dv_r/dt, domega_r/dt), switch on the reference feedforward (None: the paper's law; see
        :func:`sliding_mode_twist`).

        Raises:
            ControlDivergenceError: when the law's twist or its wheel speeds are not finite.
        """
        values = self.advance(pose.x, pose.y, pose.yaw, reference, estimate, dt,
                              None if rates is None else rates.domega)
        return tracker_output(values, self.mapping.slip_used(estimate), self._report)

    def advance(self, x: float, y: float, yaw: float, reference: ReferenceSample, estimate: SlipValues | None,
                dt: float, domega_r: float | None = None) -> TrackerValues:
        """:meth:`update` for a caller that reads values (the offline simulator), with the same
        checks: the :data:`TrackerValues`."""
        slip = self.mapping.slip_used(estimate)
        ref_v, x_e, y_e, theta_e = slip_aware_error(x, y, yaw, reference, slip)
        try:
            v, omega, s4, s5 = sliding_mode_law(x_e, y_e, theta_e, ref_v, reference.omega, slip[2], self.gains, dt,
                                                domega_r)
        except OverflowError as exc:
            raise ControlDivergenceError(
                f"control law overflowed at tracking error {TrackingError(x_e, y_e, theta_e)}") from exc
        if not (math.isfinite(v) and math.isfinite(omega)):
            raise ControlDivergenceError(
                f"control law gave {BodyTwist(v, omega)} at tracking error {TrackingError(x_e, y_e, theta_e)}")
        return self.step_values(x_e, y_e, theta_e, s4, s5, v, omega, slip, self.mapping, dt)
