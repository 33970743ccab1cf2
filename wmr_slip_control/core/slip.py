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

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .arraymath import SCALAR, Math, Real
from .kinematics import SkidSteerGeometry, Slip

MIN_WHEEL_SLIP = -1.0
"""Braking slip floor: a wheel on the ground moves at most twice its rolling speed."""
MAX_WHEEL_SLIP = 0.99
"""A wheel keeps some traction: at slip 1 the robot could not move at all."""

WHEEL_JOINTS = ("front_left", "rear_left", "front_right", "rear_right")
"""Wheel order used for contact points and joint states."""


def contact_points(x: float, y: float, yaw: float, geometry: SkidSteerGeometry) -> tuple[tuple[float, float], ...]:
    """World positions of the four wheel contacts, in :data:`WHEEL_JOINTS` order."""
    return contact_points_of(x, y, yaw, 0.5 * geometry.wheelbase, 0.5 * geometry.track_width)


def contact_points_of(x: Real, y: Real, yaw: Real, half_l: Real, half_b: Real,
                      xp: Math = SCALAR) -> tuple[tuple[Real, Real], ...]:
    """:func:`contact_points` on floats or arrays, for half the wheelbase and track width (m)."""
    c = xp.cos(yaw)
    s = xp.sin(yaw)
    return tuple((x + c * forward - s * left, y + s * forward + c * left)
                 for forward, left in ((half_l, half_b), (-half_l, half_b), (half_l, -half_b), (-half_l, -half_b)))


StepRow = tuple[Real, Real, Real, Real]
"""A slip step as ``(time, left, right, sigma)``."""
PerturbationRow = tuple[Real, Real, Real, Real, Real, Real]
"""A perturbation as ``(start, end, amplitude, frequency, left phase, right phase)``."""
PatchRow = tuple[Real, Real, Real, Real, Real, Real]
"""An oil patch as ``(center_x, center_y, radius, longitudinal, lateral, edge_width)``."""


def step_slip(t: Real, before: bool, steps: Sequence[StepRow], xp: Math = SCALAR) -> tuple[Real, Real, Real]:
    """The piecewise-constant (left, right, sigma) at ``t`` of time-ordered steps: the last step
    at or before ``t`` (strictly before with ``before``), zero before the first."""
    left: Real = 0.0
    right: Real = 0.0
    sigma: Real = 0.0
    for time, step_left, step_right, step_sigma in steps:
        on = t > time if before else t >= time
        if xp.all(on):
            left, right, sigma = step_left, step_right, step_sigma
        elif xp.any(on):
            left = xp.where(on, step_left, left)
            right = xp.where(on, step_right, right)
            sigma = xp.where(on, step_sigma, sigma)
    return left, right, sigma


def perturbation_slip(t: Real, before: bool, row: PerturbationRow, xp: Math = SCALAR) -> tuple[Real, Real]:
    """The (left, right) slip a perturbation adds at ``t`` (just before ``t`` with ``before``)."""
    start, end, amplitude, frequency, phase_left, phase_right = row
    inside = (start < t) & (t <= end) if before else (start <= t) & (t < end)
    if not xp.any(inside):
        return 0.0, 0.0
    arg = 2.0 * math.pi * frequency * (t - start)
    return (xp.where(inside, amplitude * xp.sin(arg + phase_left), 0.0),
            xp.where(inside, amplitude * xp.sin(arg + phase_right), 0.0))


def patch_coverage(px: Real, py: Real, row: PatchRow, xp: Math = SCALAR) -> Real:
    """How much of a patch's slip acts on a contact at (px, py): 0 to 1 (see :class:`OilPatch`)."""
    center_x, center_y, radius, _longitudinal, _lateral, edge_width = row
    distance = xp.hypot(px - center_x, py - center_y)
    inner = radius - 0.5 * edge_width
    inside = distance <= inner
    covered = xp.where(inside, 1.0, 0.0)
    on_rim = xp.logical_not(inside | (distance >= radius + 0.5 * edge_width))
    if not xp.any(on_rim):
        return covered
    # Only on the rim is the ratio at most 1 (off it, a narrow rim would make it overflow).
    rim = 0.5 * (1.0 + xp.cos(math.pi * (distance - inner) / xp.where(on_rim, edge_width, 1.0)))
    return xp.where(on_rim, rim, covered)


def clip_wheel(value: Real, xp: Math = SCALAR) -> Real:
    """A wheel's slip within [:data:`MIN_WHEEL_SLIP`, :data:`MAX_WHEEL_SLIP`]."""
    return xp.minimum(xp.maximum(value, MIN_WHEEL_SLIP), MAX_WHEEL_SLIP)


def field_slip(t: Real, x: Real, y: Real, yaw: Real, before: bool, steps: Sequence[StepRow],
               perturbation: PerturbationRow | None, patches: Sequence[PatchRow], half_l: Real, half_b: Real,
               xp: Math = SCALAR) -> tuple[Real, Real, Real]:
    """:meth:`SlipField.side_slip` on floats or arrays: per-side longitudinal slip and body sigma
    for the robot at (x, y, yaw) at time t, from the field's rows (the pose is not read
    without patches)."""
    left, right, sigma = step_slip(t, before, steps, xp)
    if perturbation is not None:
        d_left, d_right = perturbation_slip(t, before, perturbation, xp)
        left = left + d_left
        right = right + d_right
    if not patches:
        return clip_wheel(left, xp), clip_wheel(right, xp), sigma
    wheel_long = []
    lateral_sum: Real = 0.0
    for index, (px, py) in enumerate(contact_points_of(x, y, yaw, half_l, half_b, xp)):
        longitudinal = left if index < 2 else right
        for row in patches:
            weight = patch_coverage(px, py, row, xp)
            longitudinal = longitudinal + weight * row[3]
            lateral_sum = lateral_sum + weight * row[4]
        wheel_long.append(clip_wheel(longitudinal, xp))
    return (0.5 * (wheel_long[0] + wheel_long[1]), 0.5 * (wheel_long[2] + wheel_long[3]),
            sigma + 0.25 * lateral_sum)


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

    @property
    def row(self) -> PerturbationRow:
        """The perturbation as :func:`perturbation_slip` takes it."""
        return (self.start, self.end, self.amplitude, self.frequency, *self.phases)

    def at(self, t: float, before: bool = False) -> tuple[float, float]:
        """Added (left, right) slip at time ``t`` (just before ``t`` with ``before``)."""
        return perturbation_slip(t, before, self.row)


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

    @functools.cached_property
    def step_rows(self) -> tuple[StepRow, ...]:
        """The steps as :func:`step_slip` takes them."""
        return tuple((step.time, step.left, step.right, step.sigma) for step in self.steps)

    def at(self, t: float, before: bool = False) -> Slip:
        """Per-side slip and sigma at time ``t`` (s), before clipping; with ``before`` the value
        just before ``t`` (the left limit at a jump), which the end of a sub-step needs."""
        left, right, sigma = step_slip(t, before, self.step_rows)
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

    @property
    def row(self) -> PatchRow:
        """The patch as :func:`patch_coverage` takes it."""
        return (self.center_x, self.center_y, self.radius, self.longitudinal, self.lateral, self.edge_width)

    def coverage(self, px: float, py: float) -> float:
        """How much of the patch's slip acts on a contact at (px, py): 0 to 1."""
        return float(patch_coverage(px, py, self.row))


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

    @functools.cached_property
    def rows(self) -> tuple[tuple[StepRow, ...], PerturbationRow | None, tuple[PatchRow, ...]]:
        """The steps, perturbation and patches as :func:`field_slip` takes them."""
        perturbation = self.schedule.perturbation
        return (self.schedule.step_rows, None if perturbation is None else perturbation.row,
                tuple(patch.row for patch in self.patches))

    def side_slip(self, t: float, x: float, y: float, yaw: float, geometry: SkidSteerGeometry,
                  before: bool = False) -> Slip:
        """Per-side longitudinal slip and body sigma for the robot at pose (x, y, yaw) at time t
        (just before t with ``before``; see :meth:`SlipSchedule.at`)."""
        steps, perturbation, patches = self.rows
        return Slip(*field_slip(t, x, y, yaw, before, steps, perturbation, patches, 0.5 * geometry.wheelbase,
                                0.5 * geometry.track_width))
