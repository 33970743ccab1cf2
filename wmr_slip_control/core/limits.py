"""Wheel-command saturation that keeps the commanded curvature.

Scaling both sides' wheel speeds by one factor scales the body's v and omega by that factor
(the slip-compensated kinematics are linear in the wheel speeds for a given slip estimate), so
the path curvature ``omega / v`` is unchanged. Both limits below use that:

* speed: if a side exceeds ``max_wheel_speed``, both sides are scaled down until the faster
  one sits at the limit;
* acceleration: the largest factor ``lambda <= 1`` for which ``lambda * command`` lies within
  ``max_wheel_accel * dt`` of the previous command on both sides is used. When no such factor
  exists (the demanded curvature differs too much from the previous one) the change from the
  previous command is scaled instead, moving towards the new curvature as fast as the limit
  allows; the report says so.

The acceleration limit always has a previous command to start from: a tracker starts from
zero, as ros2_controllers' diff_drive_controller does, and so does it after every stop.

The acceleration limit is one piece of interval arithmetic, shared with the twist limiter of
:mod:`.base_output`: for per-component bounds ``lo_i <= s x_i <= hi_i`` each component admits an
interval of ``s`` (``[lo_i / x_i, hi_i / x_i]``, flipped for ``x_i < 0``, everything or nothing
for ``x_i = 0``), and the answer is the largest ``s`` in ``[0, 1]`` in all of them
(:func:`largest_scale`). A common factor of the target is ``s`` with ``x = target`` and absolute
bounds; the blend is ``previous + mu (target - previous)`` with ``x = target - previous`` and
bounds on the change, which contain zero, so that ``mu = 0`` is always feasible
(:func:`largest_scale_from_zero`, :func:`blend`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

from .arraymath import SCALAR, Math, Real
from .kinematics import WheelSpeeds


@dataclass(frozen=True)
class WheelCommandLimits:
    """Limits on the commanded wheel speeds (rad/s) and their rate of change (rad/s^2)."""

    max_wheel_speed: float = math.inf
    max_wheel_accel: float = math.inf

    def __post_init__(self) -> None:
        for name in ("max_wheel_speed", "max_wheel_accel"):
            value = getattr(self, name)
            if math.isnan(value) or value <= 0.0:
                raise ValueError(f"{name} must be positive (inf for no limit), got {value!r}")


class LimitReport(NamedTuple):
    """How much a command was limited: 1.0 means untouched.

    ``curvature_kept`` is False only when the acceleration limit had to blend towards a new
    curvature (see the module docstring).
    """

    speed_scale: float
    accel_scale: float
    curvature_kept: bool

    @property
    def saturated(self) -> bool:
        return self.speed_scale < 1.0 or self.accel_scale < 1.0



def limit_speed(command: WheelSpeeds, max_wheel_speed: float) -> tuple[WheelSpeeds, float]:
    """Scale both sides so that neither exceeds ``max_wheel_speed``; returns the factor."""
    left, right, scale = speed_limited(command.left, command.right, max_wheel_speed)
    return (command, 1.0) if scale == 1.0 else (WheelSpeeds(left, right), scale)


def speed_limited(left: Real, right: Real, max_wheel_speed: Real, xp: Math = SCALAR) -> tuple[Real, Real, Real]:
    """:func:`limit_speed` on floats or arrays (see :mod:`.arraymath`): the sides and the factor."""
    peak = xp.maximum(abs(left), abs(right))
    within = peak <= max_wheel_speed
    if xp.all(within):
        return left, right, 1.0
    scale = xp.where(within, 1.0, max_wheel_speed / xp.where(within, 1.0, peak))
    return xp.where(within, left, left * scale), xp.where(within, right, right * scale), scale


def scale_interval(value: Real, lower: Real, upper: Real, xp: Math = SCALAR) -> tuple[Real, Real]:
    """Interval of ``s`` with ``lower <= s * value <= upper`` (empty when its low end exceeds its
    high end)."""
    zero = value == 0.0
    contains = (lower <= 0.0) & (upper >= 0.0)
    safe = xp.where(zero, 1.0, value)
    low = lower / safe
    high = upper / safe
    positive = value > 0.0
    return (xp.where(zero, xp.where(contains, -math.inf, math.inf), xp.where(positive, low, high)),
            xp.where(zero, xp.where(contains, math.inf, -math.inf), xp.where(positive, high, low)))


def feasible_scale(values: Sequence[Real], lowers: Sequence[Real], uppers: Sequence[Real],
                   xp: Math = SCALAR) -> tuple[Real, Real]:
    """:func:`largest_scale` on floats or arrays: the high end of the feasible interval and whether
    it is feasible."""
    low: Real = 0.0
    high: Real = 1.0
    for x, lo, hi in zip(values, lowers, uppers, strict=True):
        interval = scale_interval(x, lo, hi, xp)
        low = xp.maximum(low, interval[0])
        high = xp.minimum(high, interval[1])
    return high, low <= high


def largest_scale(values: Sequence[float], lowers: Sequence[float], uppers: Sequence[float]) -> float | None:
    """Largest ``s`` in ``[0, 1]`` with ``lowers[i] <= s * values[i] <= uppers[i]`` for every ``i``,
    or None when there is none."""
    high, feasible = feasible_scale(values, lowers, uppers)
    return high if feasible else None


def largest_scale_from_zero(values: Sequence[Real], lowers: Sequence[Real], uppers: Sequence[Real],
                            xp: Math = SCALAR) -> Real:
    """:func:`largest_scale` for bounds that hold at zero (``lowers[i] <= 0 <= uppers[i]``): ``s = 0``
    is then feasible, every interval contains it, and the answer is the smallest high end (or 1)."""
    high: Real = 1.0
    for x, lo, hi in zip(values, lowers, uppers, strict=True):
        high = xp.minimum(high, scale_interval(x, lo, hi, xp)[1])
    return high


def blend(previous: Sequence[Real], target: Sequence[Real], lowers: Sequence[Real],
          uppers: Sequence[Real], xp: Math = SCALAR) -> tuple[tuple[Real, ...], Real]:
    """``previous + mu (target - previous)`` with the largest ``mu`` in ``[0, 1]`` that keeps each
    component's change within ``[lowers[i], uppers[i]]`` (bounds containing zero); returns the point
    and ``mu``."""
    changes = [t - p for t, p in zip(target, previous, strict=True)]
    mu = largest_scale_from_zero(changes, lowers, uppers, xp)
    # A change that overflowed to inf allows mu = 0 exactly; 0 * inf would be NaN.
    stopped = mu == 0.0
    return tuple(xp.where(stopped, p, p + mu * change) for p, change in zip(previous, changes)), mu


def parallel(a: Sequence[Real], b: Sequence[Real], xp: Math = SCALAR) -> Any:
    """Whether two plane vectors lie on one line through the origin, i.e. give the same curvature:
    ``|a0 b1 - a1 b0| <= 1e-12 max(1, |a0 b1| + |a1 b0|)``.

    The tolerance is relative for products above 1 and absolute below: the direction of a
    near-zero vector (a blend that stops, up to rounding) is rounding noise, and such a vector
    counts as parallel to any other."""
    cross = a[0] * b[1] - a[1] * b[0]
    size = abs(a[0]) * abs(b[1]) + abs(a[1]) * abs(b[0])
    direct = abs(cross) <= 1e-12 * xp.maximum(1.0, size)
    overflowed = xp.logical_not(xp.isfinite(size))
    if not xp.any(overflowed):
        return direct
    # The products overflowed (|a| |b| > 1e308): the same relative test on unit-sized vectors.
    size_a = xp.maximum(abs(a[0]), abs(a[1]))
    size_b = xp.maximum(abs(b[0]), abs(b[1]))
    finite = xp.isfinite(size_a) & xp.isfinite(size_b)
    unit_a = xp.where(finite & (size_a > 0.0), size_a, 1.0)
    unit_b = xp.where(finite & (size_b > 0.0), size_b, 1.0)
    scaled = parallel((a[0] / unit_a, a[1] / unit_a), (b[0] / unit_b, b[1] / unit_b), xp)
    return xp.where(overflowed, finite & scaled, direct)


def limit_accel(command: WheelSpeeds, previous: WheelSpeeds, max_step: float) -> tuple[WheelSpeeds, float, bool]:
    """Keep each side within ``max_step`` (rad/s) of ``previous``; returns the command, the
    factor applied and whether the curvature was kept."""
    left, right, scale, kept = accel_limited(command.left, command.right, previous.left, previous.right, max_step)
    return (command if scale == 1.0 else WheelSpeeds(left, right)), scale, bool(kept)


def accel_limited(left: Real, right: Real, previous_left: Real, previous_right: Real, max_step: Real,
                  xp: Math = SCALAR) -> tuple[Real, Real, Real, Any]:
    """:func:`limit_accel` on floats or arrays: the sides, the factor and whether the curvature
    was kept."""
    within = (abs(left - previous_left) <= max_step) & (abs(right - previous_right) <= max_step)
    if xp.all(within):
        return left, right, 1.0, True
    scale, feasible = feasible_scale((left, right), (previous_left - max_step, previous_right - max_step),
                                     (previous_left + max_step, previous_right + max_step), xp)
    common = within | feasible
    if xp.all(common):
        return (xp.where(within, left, left * scale), xp.where(within, right, right * scale),
                xp.where(within, 1.0, scale), True)
    point, mu = blend((previous_left, previous_right), (left, right), (-max_step, -max_step),
                      (max_step, max_step), xp)
    # A blend between parallel commands (a pure slow-down or a reversal) keeps the curvature.
    # The command's direction is compared at unit size: parallel()'s absolute tolerance near zero
    # is for a blend that stops, not for a command a tiny speed limit has made small.
    size = xp.maximum(abs(left), abs(right))
    unit = xp.where(size > 0.0, size, 1.0)
    kept = parallel(point, (left / unit, right / unit), xp)
    return (xp.where(within, left, xp.where(feasible, left * scale, point[0])),
            xp.where(within, right, xp.where(feasible, right * scale, point[1])),
            xp.where(within, 1.0, xp.where(feasible, scale, mu)), common | kept)


UNLIMITED = LimitReport(1.0, 1.0, True)
"""The report of a command that no limit touched."""


def limit_wheel_command(
    command: WheelSpeeds, previous: WheelSpeeds, limits: WheelCommandLimits, dt: float
) -> tuple[WheelSpeeds, LimitReport]:
    """Apply the speed limit, then the acceleration limit relative to ``previous`` over ``dt``
    seconds (skipped when that limit is infinite).

    Raises:
        ValueError: for a non-finite command, or a non-positive or non-finite ``dt`` when the
            acceleration limit applies.
    """
    left, right, report = limit_wheel_values(command.left, command.right, previous.left, previous.right, limits, dt)
    return (command if report is UNLIMITED else WheelSpeeds(left, right)), report


def limit_wheel_values(left: float, right: float, previous_left: float, previous_right: float,
                       limits: WheelCommandLimits, dt: float) -> tuple[float, float, LimitReport]:
    """:func:`limit_wheel_command` on the sides' values, with the same checks: the limited sides
    and the report (:data:`UNLIMITED` when nothing was limited)."""
    if not (math.isfinite(left) and math.isfinite(right)):
        raise ValueError(f"wheel command must be finite, got {WheelSpeeds(left, right)!r}")
    if not math.isinf(limits.max_wheel_accel) and not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"acceleration limiting needs a positive time step, got dt={dt!r}")
    left, right, speed_scale, accel_scale, kept = wheel_command_limited(
        left, right, previous_left, previous_right, limits.max_wheel_speed, limits.max_wheel_accel, dt)
    if speed_scale == 1.0 and accel_scale == 1.0:
        return left, right, UNLIMITED
    return left, right, LimitReport(speed_scale, accel_scale, bool(kept))


def wheel_command_limited(left: Real, right: Real, previous_left: Real, previous_right: Real, max_wheel_speed: Real,
                          max_wheel_accel: Real, dt: Real,
                          xp: Math = SCALAR) -> tuple[Real, Real, Real, Real, Any]:
    """:func:`limit_wheel_command` on floats or arrays, unchecked: the sides, the speed and
    acceleration factors and whether the curvature was kept. An infinite acceleration limit
    lets every change through."""
    left, right, speed_scale = speed_limited(left, right, max_wheel_speed, xp)
    if xp.all(xp.isinf(max_wheel_accel)):
        return left, right, speed_scale, 1.0, True
    left, right, accel_scale, kept = accel_limited(left, right, previous_left, previous_right,
                                                   max_wheel_accel * dt, xp)
    return left, right, speed_scale, accel_scale, kept
