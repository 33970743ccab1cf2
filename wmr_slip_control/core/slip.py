"""Slip fields: what the ground does to each wheel, in time and in space.

A wheel's slip is the time schedule's value for its side plus the contribution of every oil
patch under its contact point, clipped to [:data:`MIN_WHEEL_SLIP`, :data:`MAX_WHEEL_SLIP`].
A side's longitudinal slip (what the kinematics and the observer see) is the mean of its front
and rear wheels; the body's lateral slip sigma is the mean of the four wheels' lateral slip.

The perturbation waveform, which the paper does not give ("perturbations of amplitude 0.05
from the 32nd to the 35th second"), is one sine per side,
``A sin(2 pi f (t - t_start) + phi_side)`` for ``t_start <= t < t_end``, with the two phases
drawn uniformly from [0, 2 pi) by ``numpy.random.default_rng(seed)``: deterministic for a seed,
different on the two sides so that the observer has to separate them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .kinematics import SkidSteerGeometry, Slip

MIN_WHEEL_SLIP = -1.0
"""Braking slip floor: a wheel on the ground moves at most twice its rolling speed."""
MAX_WHEEL_SLIP = 0.99
"""A wheel keeps some traction: at slip 1 the robot could not move at all."""

WHEEL_JOINTS = ("front_left", "rear_left", "front_right", "rear_right")
"""Wheel order used for contact points and joint states."""


def contact_points(x: float, y: float, yaw: float, geometry: SkidSteerGeometry) -> tuple[tuple[float, float], ...]:
    """World positions of the four wheel contacts, in :data:`WHEEL_JOINTS` order."""
    c = math.cos(yaw)
    s = math.sin(yaw)
    half_l = 0.5 * geometry.wheelbase
    half_b = 0.5 * geometry.track_width
    points = []
    for forward, left in ((half_l, half_b), (-half_l, half_b), (half_l, -half_b), (-half_l, -half_b)):
        points.append((x + c * forward - s * left, y + s * forward + c * left))
    return tuple(points)


def _check_ratio(name: str, value: float, low: float, high: float) -> None:
    if not (math.isfinite(value) and low <= value <= high):
        raise ValueError(f"{name} must lie in [{low}, {high}], got {value!r}")


@dataclass(frozen=True)
class SlipStep:
    """From ``time`` (s) on, the sides slip by ``left``/``right`` and the body by ``sigma``."""

    time: float
    left: float
    right: float
    sigma: float = 0.0

    def __post_init__(self) -> None:
        _check_ratio("slip step time", self.time, 0.0, math.inf)
        _check_ratio("slip step left", self.left, MIN_WHEEL_SLIP, MAX_WHEEL_SLIP)
        _check_ratio("slip step right", self.right, MIN_WHEEL_SLIP, MAX_WHEEL_SLIP)
        _check_ratio("slip step sigma", self.sigma, -1.0, 1.0)


@dataclass(frozen=True)
class Perturbation:
    """A seeded sine added to both sides' slip between ``start`` and ``end`` (s)."""

    start: float
    end: float
    amplitude: float
    frequency: float = 1.0
    seed: int = 0
    phases: tuple[float, float] = field(init=False)

    def __post_init__(self) -> None:
        _check_ratio("perturbation start", self.start, 0.0, math.inf)
        if not (math.isfinite(self.end) and self.end > self.start):
            raise ValueError(f"perturbation end must be after its start, got {self.start!r}..{self.end!r}")
        _check_ratio("perturbation amplitude", self.amplitude, 0.0, 1.0)
        _check_ratio("perturbation frequency", self.frequency, 0.0, math.inf)
        left, right = np.random.default_rng(self.seed).uniform(0.0, 2.0 * math.pi, 2)
        object.__setattr__(self, "phases", (float(left), float(right)))

    def at(self, t: float, before: bool = False) -> tuple[float, float]:
        """Added (left, right) slip at time ``t`` (just before ``t`` with ``before``)."""
        inside = self.start < t <= self.end if before else self.start <= t < self.end
        if not inside:
            return 0.0, 0.0
        arg = 2.0 * math.pi * self.frequency * (t - self.start)
        return (self.amplitude * math.sin(arg + self.phases[0]),
                self.amplitude * math.sin(arg + self.phases[1]))


@dataclass(frozen=True)
class SlipSchedule:
    """Slip as a function of time alone: piecewise-constant steps plus an optional perturbation."""

    steps: tuple[SlipStep, ...] = ()
    perturbation: Perturbation | None = None

    def __post_init__(self) -> None:
        times = [step.time for step in self.steps]
        if times != sorted(times):
            raise ValueError(f"slip steps must be in time order, got times {times}")

    def event_times(self) -> tuple[float, ...]:
        """Times at which the slip jumps: where an integrator must end a sub-step."""
        times = [step.time for step in self.steps]
        if self.perturbation is not None:
            times += [self.perturbation.start, self.perturbation.end]
        return tuple(sorted(set(times)))

    def at(self, t: float, before: bool = False) -> Slip:
        """Per-side slip and sigma at time ``t`` (s), before clipping; with ``before`` the value
        just before ``t`` (the left limit at a jump), which the end of a sub-step needs."""
        left = right = sigma = 0.0
        for step in self.steps:
            if t < step.time or (before and t == step.time):
                break
            left, right, sigma = step.left, step.right, step.sigma
        if self.perturbation is not None:
            d_left, d_right = self.perturbation.at(t, before)
            left += d_left
            right += d_right
        return Slip(left, right, sigma)


@dataclass(frozen=True)
class OilPatch:
    """A round slippery patch with a smooth rim.

    Inside ``radius - edge_width / 2`` a wheel slips by ``longitudinal`` (and ``lateral``
    sideways); outside ``radius + edge_width / 2`` not at all; in between the effect falls off
    as a half cosine, so the slip a wheel feels is continuously differentiable along its path
    and the fixed-step integrator keeps its order when a wheel crosses the rim.
    """

    center_x: float
    center_y: float
    radius: float
    longitudinal: float
    lateral: float = 0.0
    edge_width: float = 0.05

    def __post_init__(self) -> None:
        for name in ("center_x", "center_y"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"oil patch {name} must be finite")
        _check_ratio("oil patch radius", self.radius, 1e-6, math.inf)
        _check_ratio("oil patch edge_width", self.edge_width, 0.0, 2.0 * self.radius)
        _check_ratio("oil patch longitudinal slip", self.longitudinal, MIN_WHEEL_SLIP, MAX_WHEEL_SLIP)
        _check_ratio("oil patch lateral slip", self.lateral, -1.0, 1.0)

    def coverage(self, px: float, py: float) -> float:
        """How much of the patch's slip acts on a contact at (px, py): 0 to 1."""
        distance = math.hypot(px - self.center_x, py - self.center_y)
        inner = self.radius - 0.5 * self.edge_width
        if distance <= inner:
            return 1.0
        if distance >= self.radius + 0.5 * self.edge_width:
            return 0.0
        return 0.5 * (1.0 + math.cos(math.pi * (distance - inner) / self.edge_width))


@dataclass(frozen=True)
class SlipField:
    """The slip the plant applies: a time schedule and oil patches on the floor."""

    schedule: SlipSchedule = SlipSchedule()
    patches: tuple[OilPatch, ...] = ()

    def constant_after(self, t: float) -> bool:
        """True when the slip does not change from ``t`` until the next event time: no oil patch
        (position-dependent) and no running perturbation."""
        if self.patches:
            return False
        perturbation = self.schedule.perturbation
        return perturbation is None or not (perturbation.start <= t < perturbation.end)

    def side_slip(self, t: float, x: float, y: float, yaw: float, geometry: SkidSteerGeometry,
                  before: bool = False) -> Slip:
        """Per-side longitudinal slip and body sigma for the robot at pose (x, y, yaw) at time t
        (just before t with ``before``; see :meth:`SlipSchedule.at`)."""
        base = self.schedule.at(t, before)
        if not self.patches:
            left, right = base.left, base.right
            if MIN_WHEEL_SLIP <= left <= MAX_WHEEL_SLIP and MIN_WHEEL_SLIP <= right <= MAX_WHEEL_SLIP:
                return base
            return Slip(_clip_wheel(left), _clip_wheel(right), base.sigma)
        wheel_long = []
        lateral_sum = 0.0
        for index, (px, py) in enumerate(contact_points(x, y, yaw, geometry)):
            side_value = base.left if index < 2 else base.right
            longitudinal = side_value
            for patch in self.patches:
                weight = patch.coverage(px, py)
                if weight > 0.0:
                    longitudinal += weight * patch.longitudinal
                    lateral_sum += weight * patch.lateral
            wheel_long.append(_clip_wheel(longitudinal))
        return Slip(
            0.5 * (wheel_long[0] + wheel_long[1]),
            0.5 * (wheel_long[2] + wheel_long[3]),
            base.sigma + 0.25 * lateral_sum,
        )


def _clip_wheel(value: float) -> float:
    return min(max(value, MIN_WHEEL_SLIP), MAX_WHEEL_SLIP)
