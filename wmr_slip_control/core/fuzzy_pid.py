"""Fuzzy self-tuning PID tracker, the paper's fourth baseline (Section 5.2).

The paper gives no rules, so this is a conventional design, documented in docs/fuzzy_pid.md.

Structure (Kanayama error; the wheel mapping follows the tracker's ``slip_compensation`` like the
sliding-mode tracker does, and the paper's baseline runs it off, ``baseline_fuzzy_pid.yaml``: the
paper's point is that fuzzy rules alone cannot identify slip):

* longitudinal channel on ``e_x = x_e``:  ``v = v_r cos(theta_e) + PID_x(e_x)``
* heading channel on ``e_h = theta_e + c_y y_e``:  ``omega = omega_r + PID_h(e_h)``

Each PID's gains are scheduled every step by a zero-order Sugeno fuzzy system whose inputs are
the normalised error ``E = e / e_scale`` and error rate ``EC = e' / rate_scale`` (clipped to
[-1, 1]), each with three triangular sets N, Z, P (peaks at -1, 0, 1, which sum to one). The nine
rules give increments dKp, dKi, dKd in {-1, 0, +1} (N, Z, P) and
``K = K0 (1 + tuning_range * dK)``:

=========  ==============  ==============  ==============
E \\ EC     N               Z               P
=========  ==============  ==============  ==============
N          P / N / N       P / N / Z       N / N / P
Z          Z / Z / P       N / P / Z       Z / Z / P
P          N / N / P       P / N / Z       P / N / N
=========  ==============  ==============  ==============

(each cell dKp / dKi / dKd). Rationale: when the error is large and growing (E and EC of the
same sign) raise Kp and lower Kd so the proportional action dominates; when it is large but
already shrinking (opposite signs) lower Kp and raise Kd to brake before overshoot; near zero
lower Kp and raise Ki to remove the offset; whenever the error is large lower Ki (anti-windup).
The integrals are clamped to ``+-integral_limit``; the error rate is a first-order filtered
difference.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from .arraymath import SCALAR, Math, Real
from .geometry import Pose2D
from .kinematics import Slip
from .tracker import (
    CommandHistory,
    SlipValues,
    TrackerOutput,
    TrackerValues,
    WheelMapping,
    slip_aware_error,
    tracker_output,
)
from .trajectories import ReferenceSample

_N, _Z, _P = -1.0, 0.0, 1.0
RULES: tuple[tuple[tuple[float, float, float], ...], ...] = (
    ((_P, _N, _N), (_P, _N, _Z), (_N, _N, _P)),
    ((_Z, _Z, _P), (_N, _P, _Z), (_Z, _Z, _P)),
    ((_N, _N, _P), (_P, _N, _Z), (_P, _N, _N)),
)
"""RULES[E][EC] = (dKp, dKi, dKd) with sets indexed N = 0, Z = 1, P = 2."""


def memberships(value: Real, xp: Math = SCALAR) -> tuple[Real, Real, Real]:
    """Degrees of N, Z, P for a normalised input (clipped to [-1, 1]); they sum to 1."""
    x = xp.minimum(xp.maximum(value, -1.0), 1.0)
    negative = x < 0.0
    return xp.where(negative, -x, 0.0), xp.where(negative, 1.0 + x, 1.0 - x), xp.where(negative, 0.0, x)


def gain_increments(error: Real, rate: Real, xp: Math = SCALAR) -> tuple[Real, Real, Real]:
    """Weighted-average (dKp, dKi, dKd) of the nine rules for normalised inputs."""
    e_sets = memberships(error, xp)
    r_sets = memberships(rate, xp)
    totals: list[Real] = [0.0, 0.0, 0.0]
    for i, e_degree in enumerate(e_sets):
        for j, r_degree in enumerate(r_sets):
            weight = e_degree * r_degree
            # A rule of weight zero adds nothing (at most a signed zero).
            if not xp.any(weight != 0.0):
                continue
            for k, increment in enumerate(RULES[i][j]):
                totals[k] = totals[k] + weight * increment
    return totals[0], totals[1], totals[2]


def pid_step(error: Real, integral: Real, rate: Real, last_error: Real, has_last: Any, dt: Real, kp: Real,
             ki: Real, kd: Real, error_scale: Real, rate_scale: Real, rate_filter: Real, integral_limit: Real,
             tuning_range: Real, xp: Math = SCALAR) -> tuple[Real, Real, Real]:
    """One step of a fuzzy-scheduled PID channel on floats or arrays: the output, the new
    integral and the new filtered error rate (updated only with a previous error and dt > 0)."""
    moving = has_last & (dt > 0.0)
    safe_dt = xp.where(moving, dt, 1.0)
    a = safe_dt / (rate_filter + safe_dt)
    rate = xp.where(moving, rate + a * ((error - last_error) / safe_dt - rate), rate)
    integral = xp.minimum(xp.maximum(integral + error * dt, -integral_limit), integral_limit)
    d_kp, d_ki, d_kd = gain_increments(error / error_scale, rate / rate_scale, xp)
    return (kp * (1.0 + tuning_range * d_kp) * error + ki * (1.0 + tuning_range * d_ki) * integral
            + kd * (1.0 + tuning_range * d_kd) * rate), integral, rate


def fuzzy_pid_law(x_e: Real, y_e: Real, theta_e: Real, v_r: Real, omega_r: Real, lateral_weight: Real,
                  longitudinal: Callable[[Real], Real], heading: Callable[[Real], Real],
                  xp: Math = SCALAR) -> tuple[Real, Real]:
    """The demanded twist ``(v_r cos(theta_e) + PID_x(x_e), omega_r + PID_h(theta_e + c_y y_e))``
    with the two channels' steps as callables."""
    return v_r * xp.cos(theta_e) + longitudinal(x_e), omega_r + heading(theta_e + lateral_weight * y_e)


@dataclass(frozen=True)
class PidGains:
    """Base gains of one channel and the scales that normalise its fuzzy inputs."""

    kp: float
    ki: float
    kd: float
    error_scale: float
    rate_scale: float

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"fuzzy PID {name} must be >= 0, got {value!r}")
        for name in ("error_scale", "rate_scale"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"fuzzy PID {name} must be > 0, got {value!r}")


@dataclass(frozen=True)
class FuzzyPidConfig:
    """Gains of the two channels; ``lateral_weight`` is c_y (rad/m); ``tuning_range`` is the
    largest relative gain change the rules may make; ``rate_filter`` is the time constant (s)
    of the error-rate filter."""

    longitudinal: PidGains = PidGains(kp=2.0, ki=0.5, kd=0.1, error_scale=1.0, rate_scale=2.0)
    heading: PidGains = PidGains(kp=3.0, ki=0.5, kd=0.1, error_scale=1.0, rate_scale=2.0)
    lateral_weight: float = 2.0
    tuning_range: float = 0.5
    integral_limit: float = 1.0
    rate_filter: float = 0.02

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lateral_weight) and self.lateral_weight >= 0.0):
            raise ValueError(f"lateral_weight must be >= 0, got {self.lateral_weight!r}")
        if not (0.0 <= self.tuning_range < 1.0):
            raise ValueError(f"tuning_range must lie in [0, 1), got {self.tuning_range!r}")
        for name in ("integral_limit", "rate_filter"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be > 0, got {value!r}")


class _FuzzyPidChannel:
    __slots__ = ("gains", "config", "integral", "rate", "last_error")

    def __init__(self, gains: PidGains, config: FuzzyPidConfig) -> None:
        self.gains = gains
        self.config = config
        self.integral = 0.0
        self.rate = 0.0
        self.last_error: float | None = None

    def update(self, error: float, dt: float) -> float:
        g = self.gains
        cfg = self.config
        last = self.last_error
        output, self.integral, self.rate = pid_step(
            error, self.integral, self.rate, 0.0 if last is None else last, last is not None, dt, g.kp, g.ki, g.kd,
            g.error_scale, g.rate_scale, cfg.rate_filter, cfg.integral_limit, cfg.tuning_range)
        self.last_error = error
        return output


class FuzzyPidTracker(CommandHistory):
    """Tracker with the same interface as :class:`~.tracker.SlidingModeTracker`."""

    def __init__(self, config: FuzzyPidConfig, mapping: WheelMapping) -> None:
        super().__init__()
        self.config = config
        self.mapping = mapping
        self._clear_channels()

    def _clear_channels(self) -> None:
        self._longitudinal = _FuzzyPidChannel(self.config.longitudinal, self.config)
        self._heading = _FuzzyPidChannel(self.config.heading, self.config)

    def restart(self) -> None:
        """Also clear the integrators and filters: a stop ends the run they integrated."""
        super().restart()
        self._clear_channels()

    def update(self, pose: Pose2D, reference: ReferenceSample, estimate: Slip | None, dt: float) -> TrackerOutput:
        values = self.advance(pose.x, pose.y, pose.yaw, reference, estimate, dt)
        return tracker_output(values, self.mapping.slip_used(estimate), self._report)

    def advance(self, x: float, y: float, yaw: float, reference: ReferenceSample, estimate: SlipValues | None,
                dt: float) -> TrackerValues:
        """:meth:`update` on values (see :meth:`~.tracker.SlidingModeTracker.advance`)."""
        slip = self.mapping.slip_used(estimate)
        ref_v, x_e, y_e, theta_e = slip_aware_error(x, y, yaw, reference, slip)
        # The first step's dt is not a measured interval (CommandHistory): integrate nothing over it.
        step = dt if self.started else 0.0
        v, omega = fuzzy_pid_law(x_e, y_e, theta_e, ref_v, reference.omega, self.config.lateral_weight,
                                 lambda e: self._longitudinal.update(e, step), lambda e: self._heading.update(e, step))
        return self.step_values(x_e, y_e, theta_e, math.nan, math.nan, v, omega, slip, self.mapping, dt)
