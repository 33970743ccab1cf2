"""Reference trajectories: pose, forward speed v_r and yaw rate omega_r at time t.

Every trajectory is a planar parametric curve p(t) = (x(t), y(t)) with analytic first and
second derivatives. The reference follows the tangent:

.. math::

    \\theta_r = \\operatorname{atan2}(\\dot y, \\dot x), \\quad
    v_r = \\sqrt{\\dot x^2 + \\dot y^2}, \\quad
    \\omega_r = \\frac{\\dot x \\ddot y - \\dot y \\ddot x}{\\dot x^2 + \\dot y^2}

The heading is continuous in t (no jump at +-pi): it is unwrapped along a fixed time grid,
so ``sample(t)`` depends on t alone, not on the order of calls.

:meth:`ParametricTrajectory.rates` gives the rates of the reference twist; the yaw rate's
needs the third derivative (jerk) ``p^(3)``, analytic for every curve here
(docs/derivations.md §4.3, "Reference feedforward"):

.. math::

    \\dot v_r = \\frac{\\dot x \\ddot x + \\dot y \\ddot y}{v_r}, \\quad
    \\dot\\omega_r = \\frac{\\dot x\\, y^{(3)} - \\dot y\\, x^{(3)}}{v_r^2}
        - 2 \\omega_r \\frac{\\dot v_r}{v_r}
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

from .geometry import wrap_angle

Vector2Fn = Callable[[float], tuple[float, float]]

HEADING_GRID_STEP = 0.01
"""Seconds between the points along which the heading is unwrapped; the tangent must turn
by less than a quarter turn within one step (checked)."""
HEADING_CHECKPOINT_EVERY = 100
"""Grid points between stored headings: memory grows by one float per simulated second, and
a look-up before the newest point re-walks at most this many points."""

MIN_REFERENCE_SPEED = 1e-9
"""Below this speed (m/s) the tangent, hence the reference heading, is undefined."""


class ReferenceSample(NamedTuple):
    """Reference state at one instant: pose in ``odom`` (m, m, rad), v_r (m/s), omega_r (rad/s)."""

    x: float
    y: float
    yaw: float
    v: float
    omega: float


class ReferenceRates(NamedTuple):
    """Time derivatives of the reference twist at one instant: dv_r/dt (m/s^2), domega_r/dt (rad/s^2)."""

    dv: float
    domega: float


JERK_STEP = 1e-4
"""Seconds: the step of the central difference of the acceleration that stands in for a jerk
function a :class:`ParametricTrajectory` was not given."""


class TrajectoryError(ValueError):
    """A trajectory that cannot be followed as a reference (bad parameters, stops, cusps)."""


class ParametricTrajectory:
    """A reference from a curve with analytic derivatives.

    Args:
        position: t -> (x, y) in metres.
        velocity: t -> (dx/dt, dy/dt) in m/s.
        acceleration: t -> (d2x/dt2, d2y/dt2) in m/s^2.
        name: label for logs.
        jerk: t -> (d3x/dt3, d3y/dt3) in m/s^3, used only by :meth:`rates`; None: a central
            difference of ``acceleration`` with step :data:`JERK_STEP` (error about
            ``JERK_STEP^2 |p^(5)| / 6``).
    """

    def __init__(
        self,
        position: Vector2Fn,
        velocity: Vector2Fn,
        acceleration: Vector2Fn,
        name: str = "parametric",
        jerk: Vector2Fn | None = None,
    ) -> None:
        self.position = position
        self.velocity = velocity
        self.acceleration = acceleration
        self.jerk = jerk if jerk is not None else self._differenced_jerk
        self.name = name
        start = self._tangent_angle(0.0)
        self._checkpoints: list[float] = [start]
        self._newest = (0, start)
        self._cursor = (0, start)

    def _tangent_angle(self, t: float) -> float:
        dx, dy = self.velocity(t)
        if math.hypot(dx, dy) < MIN_REFERENCE_SPEED:
            raise TrajectoryError(f"{self.name}: reference speed is zero at t={t:.6g} s, heading undefined")
        return math.atan2(dy, dx)

    def _heading_at_grid(self, index: int) -> float:
        """Continuous heading at grid point ``index``: the sum of the tangent's turns from 0,
        walked from the nearest known point at or below ``index`` (the newest point, the last
        one looked up, or the checkpoint below)."""
        at, heading = self._cursor
        newest = self._newest
        if index >= newest[0]:
            at, heading = newest
        elif index < at:
            at = index - index % HEADING_CHECKPOINT_EVERY
            heading = self._checkpoints[at // HEADING_CHECKPOINT_EVERY]
        while at < index:
            at += 1
            t = at * HEADING_GRID_STEP
            turn = wrap_angle(self._tangent_angle(t) - heading)
            if abs(turn) > 0.5 * math.pi:
                raise TrajectoryError(
                    f"{self.name}: tangent turns {turn:.3f} rad within {HEADING_GRID_STEP} s "
                    f"near t={t:.3f} s (cusp or reversal)"
                )
            heading += turn
            if at % HEADING_CHECKPOINT_EVERY == 0 and at // HEADING_CHECKPOINT_EVERY == len(self._checkpoints):
                self._checkpoints.append(heading)
        self._cursor = (at, heading)
        if at > newest[0]:
            self._newest = self._cursor
        return heading

    def heading(self, t: float) -> float:
        """Continuous reference heading in radians."""
        return self._continuous(t, self._tangent_angle(t))

    def _continuous(self, t: float, tangent: float) -> float:
        anchor = self._heading_at_grid(int(t // HEADING_GRID_STEP))
        return anchor + wrap_angle(tangent - anchor)

    def _motion(self, t: float) -> tuple[float, float, float, float, float]:
        """``(x', y', x'', y'', v_r^2)`` at ``t``, checked: the reference needs a finite t >= 0
        and a speed to give a heading."""
        if not (math.isfinite(t) and t >= 0.0):
            raise TrajectoryError(f"{self.name}: reference time must be finite and >= 0, got {t!r}")
        dx, dy = self.velocity(t)
        ddx, ddy = self.acceleration(t)
        speed_sq = dx * dx + dy * dy
        if speed_sq < MIN_REFERENCE_SPEED * MIN_REFERENCE_SPEED:
            raise TrajectoryError(f"{self.name}: reference speed is zero at t={t:.6g} s, heading undefined")
        return dx, dy, ddx, ddy, speed_sq

    def sample(self, t: float) -> ReferenceSample:
        """The reference at time ``t`` (seconds since the trajectory start, t >= 0)."""
        return self._sample(t, *self._motion(t))

    def _sample(self, t: float, dx: float, dy: float, ddx: float, ddy: float, speed_sq: float) -> ReferenceSample:
        x, y = self.position(t)
        return ReferenceSample(x, y, self._continuous(t, math.atan2(dy, dx)), math.sqrt(speed_sq),
                               (dx * ddy - dy * ddx) / speed_sq)

    def sample_with_rates(self, t: float) -> tuple[ReferenceSample, ReferenceRates]:
        """:meth:`sample` and :meth:`rates` at ``t`` from one evaluation of the derivatives."""
        motion = self._motion(t)
        return self._sample(t, *motion), self._rates(t, *motion)

    def _differenced_jerk(self, t: float) -> tuple[float, float]:
        ahead = self.acceleration(t + JERK_STEP)
        behind = self.acceleration(t - JERK_STEP)
        return ((ahead[0] - behind[0]) / (2.0 * JERK_STEP), (ahead[1] - behind[1]) / (2.0 * JERK_STEP))

    def rates(self, t: float) -> ReferenceRates:
        """``(dv_r/dt, domega_r/dt)`` at time ``t`` from the analytic velocity, acceleration and jerk.

        With ``N = x' y'' - y' x''`` (so ``omega_r = N / v_r^2``), ``dN/dt = x' y^(3) - y' x^(3)``
        (the ``x'' y''`` terms cancel) and ``d(v_r^2)/dt = 2 (x' x'' + y' y'')``, hence
        ``domega_r/dt = (dN/dt - 2 omega_r (x' x'' + y' y'')) / v_r^2``.
        """
        return self._rates(t, *self._motion(t))

    def _rates(self, t: float, dx: float, dy: float, ddx: float, ddy: float, speed_sq: float) -> ReferenceRates:
        jx, jy = self.jerk(t)
        along = dx * ddx + dy * ddy
        omega = (dx * ddy - dy * ddx) / speed_sq
        return ReferenceRates(along / math.sqrt(speed_sq), (dx * jy - dy * jx - 2.0 * omega * along) / speed_sq)


def _positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise TrajectoryError(f"{name} must be positive and finite, got {value!r}")


def _finite(name: str, value: float) -> None:
    if not math.isfinite(value):
        raise TrajectoryError(f"{name} must be finite, got {value!r}")


def circle(
    speed: float, yaw_rate: float, start_x: float = 0.0, start_y: float = 0.0, start_yaw: float = 0.0
) -> ParametricTrajectory:
    """A circle of radius ``speed / |yaw_rate|`` that starts at the given pose, tangent to it.

    The paper prints ``x_r = cos(w t), y_r = sin(w t), theta_r = w t`` with v_r = 1.8 m/s and
    w_r = 1.2 rad/s; radius 1 and that heading contradict v_r / w_r = 1.5 m and the tangent, so
    the consistent reading (docs/derivations.md §6.2, "Reference trajectories") is used: radius
    v_r / w_r, tangent heading.
    ``yaw_rate > 0`` turns left (counter-clockwise).
    """
    _positive("circle speed", speed)
    _finite("circle yaw_rate", yaw_rate)
    if yaw_rate == 0.0:
        raise TrajectoryError("circle yaw_rate must be non-zero (use a line)")
    for name, value in (("start_x", start_x), ("start_y", start_y), ("start_yaw", start_yaw)):
        _finite(f"circle {name}", value)
    radius = speed / abs(yaw_rate)
    turn = math.copysign(1.0, yaw_rate)
    cx = start_x - turn * radius * math.sin(start_yaw)
    cy = start_y + turn * radius * math.cos(start_yaw)
    phase = math.atan2(start_y - cy, start_x - cx)
    w = yaw_rate

    def position(t: float) -> tuple[float, float]:
        a = phase + w * t
        return cx + radius * math.cos(a), cy + radius * math.sin(a)

    def velocity(t: float) -> tuple[float, float]:
        a = phase + w * t
        return -radius * w * math.sin(a), radius * w * math.cos(a)

    def acceleration(t: float) -> tuple[float, float]:
        a = phase + w * t
        return -radius * w * w * math.cos(a), -radius * w * w * math.sin(a)

    def jerk(t: float) -> tuple[float, float]:
        a = phase + w * t
        return radius * w ** 3 * math.sin(a), -radius * w ** 3 * math.cos(a)

    return ParametricTrajectory(position, velocity, acceleration, name="circle", jerk=jerk)


def lissajous(
    amplitude_x: float,
    amplitude_y: float,
    frequency_x: float,
    frequency_y: float,
    phase_x: float = 0.0,
    phase_y: float = 0.0,
    origin_x: float = 0.0,
    origin_y: float = 0.0,
    name: str = "lissajous",
) -> ParametricTrajectory:
    """``x = x0 + A_x sin(f_x t + phi_x)``, ``y = y0 + A_y sin(f_y t + phi_y)`` (f in rad/s)."""
    for label, value in (("amplitude_x", amplitude_x), ("amplitude_y", amplitude_y),
                         ("frequency_x", frequency_x), ("frequency_y", frequency_y)):
        _positive(f"{name} {label}", value)
    for label, value in (("phase_x", phase_x), ("phase_y", phase_y),
                         ("origin_x", origin_x), ("origin_y", origin_y)):
        _finite(f"{name} {label}", value)
    ax, ay, fx, fy = amplitude_x, amplitude_y, frequency_x, frequency_y

    def position(t: float) -> tuple[float, float]:
        return origin_x + ax * math.sin(fx * t + phase_x), origin_y + ay * math.sin(fy * t + phase_y)

    def velocity(t: float) -> tuple[float, float]:
        return ax * fx * math.cos(fx * t + phase_x), ay * fy * math.cos(fy * t + phase_y)

    def acceleration(t: float) -> tuple[float, float]:
        return (-ax * fx * fx * math.sin(fx * t + phase_x),
                -ay * fy * fy * math.sin(fy * t + phase_y))

    def jerk(t: float) -> tuple[float, float]:
        return (-ax * fx ** 3 * math.cos(fx * t + phase_x), -ay * fy ** 3 * math.cos(fy * t + phase_y))

    return ParametricTrajectory(position, velocity, acceleration, name=name, jerk=jerk)


def sine(
    speed_x: float = 1.0,
    amplitude: float = 1.0,
    wavelength: float = 2.0 * math.pi,
    origin_x: float = 0.0,
    origin_y: float = 0.0,
) -> ParametricTrajectory:
    """The paper's sine: ``x = t``, ``y = sin t`` generalised to ``x = x0 + c t``,
    ``y = y0 + A sin(2 pi c t / wavelength)``.

    The paper's ``theta_r = w_r t`` for this curve is not its tangent; the tangent is used.
    """
    for label, value in (("speed_x", speed_x), ("amplitude", amplitude), ("wavelength", wavelength)):
        _positive(f"sine {label}", value)
    for label, value in (("origin_x", origin_x), ("origin_y", origin_y)):
        _finite(f"sine {label}", value)
    k = 2.0 * math.pi * speed_x / wavelength

    def position(t: float) -> tuple[float, float]:
        return origin_x + speed_x * t, origin_y + amplitude * math.sin(k * t)

    def velocity(t: float) -> tuple[float, float]:
        return speed_x, amplitude * k * math.cos(k * t)

    def acceleration(t: float) -> tuple[float, float]:
        return 0.0, -amplitude * k * k * math.sin(k * t)

    def jerk(t: float) -> tuple[float, float]:
        return 0.0, -amplitude * k ** 3 * math.cos(k * t)

    return ParametricTrajectory(position, velocity, acceleration, name="sine", jerk=jerk)


def line(speed: float, start_x: float = 0.0, start_y: float = 0.0, start_yaw: float = 0.0) -> ParametricTrajectory:
    """A straight line at constant speed from the start pose (omega_r = 0 throughout)."""
    _positive("line speed", speed)
    for name, value in (("start_x", start_x), ("start_y", start_y), ("start_yaw", start_yaw)):
        _finite(f"line {name}", value)
    vx = speed * math.cos(start_yaw)
    vy = speed * math.sin(start_yaw)

    def position(t: float) -> tuple[float, float]:
        return start_x + vx * t, start_y + vy * t

    def velocity(t: float) -> tuple[float, float]:
        return vx, vy

    def acceleration(t: float) -> tuple[float, float]:
        return 0.0, 0.0

    return ParametricTrajectory(position, velocity, acceleration, name="line", jerk=acceleration)


@dataclass(frozen=True)
class TrajectorySpec:
    """A trajectory by name and parameters, as it appears in a params file.

    ``kind`` is one of :data:`TRAJECTORY_KINDS`; unused fields are ignored for a kind.
    ``figure8`` is the paper's ``x = 30 sin(t/10)``, ``y = 30 sin(t/20)``: a Lissajous curve whose
    y frequency is half of ``frequency_x`` (``frequency_y`` is ignored); ``sine`` moves along x at
    ``speed``; ``start_x``/``start_y`` are the circle's and line's start and the other curves' origin.
    """

    kind: str = "circle"
    speed: float = 1.8
    yaw_rate: float = 1.2
    start_x: float = 0.0
    start_y: float = 0.0
    start_yaw: float = 0.0
    amplitude_x: float = 30.0
    amplitude_y: float = 30.0
    frequency_x: float = 0.1
    frequency_y: float = 0.05
    phase_x: float = 0.0
    phase_y: float = 0.0
    amplitude: float = 1.0
    wavelength: float = 2.0 * math.pi

    def build(self) -> ParametricTrajectory:
        """The trajectory this spec describes; :class:`TrajectoryError` names a bad field."""
        if self.kind == "circle":
            return circle(self.speed, self.yaw_rate, self.start_x, self.start_y, self.start_yaw)
        if self.kind == "figure8":
            return lissajous(self.amplitude_x, self.amplitude_y, self.frequency_x, 0.5 * self.frequency_x,
                             self.phase_x, self.phase_y, self.start_x, self.start_y, name="figure8")
        if self.kind == "lissajous":
            return lissajous(self.amplitude_x, self.amplitude_y, self.frequency_x, self.frequency_y,
                             self.phase_x, self.phase_y, self.start_x, self.start_y)
        if self.kind == "sine":
            return sine(self.speed, self.amplitude, self.wavelength, self.start_x, self.start_y)
        if self.kind == "line":
            return line(self.speed, self.start_x, self.start_y, self.start_yaw)
        raise TrajectoryError(f"unknown trajectory kind {self.kind!r}; expected one of {TRAJECTORY_KINDS}")


TRAJECTORY_KINDS = ("circle", "figure8", "sine", "line", "lissajous")
