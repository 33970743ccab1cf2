"""References by stamp, looked up at an odometry stamp.

The law compares the measured pose with the reference *at the time of the measurement*. On a
robot the odometry lags (20-50 ms through drivers and filters) and arrives at a rate other than
the reference's, so the newest reference is not the one that belongs to a pose: it is ahead of
it by the odometry's age, which the law would read as a tracking error of about v_r times that
age. :meth:`ReferenceBuffer.at` interpolates between the two references around the stamp:
linearly in x, y, v_r, omega_r and along the shorter arc in yaw (the error of that is of order
``v_r omega_r dt^2`` for references ``dt`` apart: 0.2 mm at 1.8 m/s, 1.2 rad/s and 10 ms).
The reference's rates (dv_r/dt, domega_r/dt) are kept and looked up the same way
(:class:`RatesBuffer`), linearly.
"""

from __future__ import annotations

import bisect
from collections.abc import Callable
from typing import Generic, TypeVar

from .geometry import wrap_angle
from .trajectories import ReferenceRates, ReferenceSample

T = TypeVar("T")


def interpolate(a: ReferenceSample, b: ReferenceSample, fraction: float) -> ReferenceSample:
    """The reference ``fraction`` (0..1) of the way from ``a`` to ``b``."""
    def mix(p: float, q: float) -> float:
        return p + fraction * (q - p)
    return ReferenceSample(mix(a.x, b.x), mix(a.y, b.y), wrap_angle(a.yaw + fraction * wrap_angle(b.yaw - a.yaw)),
                           mix(a.v, b.v), mix(a.omega, b.omega))


def interpolate_rates(a: ReferenceRates, b: ReferenceRates, fraction: float) -> ReferenceRates:
    """The rates ``fraction`` (0..1) of the way from ``a`` to ``b``."""
    return ReferenceRates(a.dv + fraction * (b.dv - a.dv), a.domega + fraction * (b.domega - a.domega))


class StampedBuffer(Generic[T]):
    """The newest ``capacity`` samples, by stamp (integer nanoseconds).

    Args:
        capacity: samples kept; older ones are forgotten.
        max_hold_ns: a stamp up to this much after the newest sample gets the newest one
            (the reference stream is late by less than a period or two); beyond, nothing.
        interpolate: the sample a fraction of the way between two.
    """

    def __init__(self, capacity: int, max_hold_ns: int, interpolate: Callable[[T, T, float], T]) -> None:
        if capacity < 2:
            raise ValueError(f"capacity must be at least 2, got {capacity}")
        self.capacity = capacity
        self.max_hold_ns = max_hold_ns
        self._interpolate = interpolate
        self._stamps: list[int] = []
        self._samples: list[T] = []

    def __len__(self) -> int:
        return len(self._stamps)

    def clear(self) -> None:
        self._stamps.clear()
        self._samples.clear()

    def put(self, stamp_ns: int, sample: T) -> None:
        """Store ``sample`` (replacing one of the same stamp)."""
        i = bisect.bisect_left(self._stamps, stamp_ns)
        if i < len(self._stamps) and self._stamps[i] == stamp_ns:
            self._samples[i] = sample
            return
        self._stamps.insert(i, stamp_ns)
        self._samples.insert(i, sample)
        if len(self._stamps) > self.capacity:
            del self._stamps[0], self._samples[0]

    def exact(self, stamp_ns: int) -> T | None:
        """The sample of exactly this stamp (lockstep simulation), if held."""
        i = bisect.bisect_left(self._stamps, stamp_ns)
        return self._samples[i] if i < len(self._stamps) and self._stamps[i] == stamp_ns else None

    def at(self, stamp_ns: int) -> T | None:
        """The sample at ``stamp_ns``: the held one of that stamp, interpolated between the
        two around it, the newest within ``max_hold_ns`` after it, or None (before the oldest,
        or too long after the newest)."""
        stamps = self._stamps
        i = bisect.bisect_left(stamps, stamp_ns)
        if i < len(stamps) and stamps[i] == stamp_ns:
            return self._samples[i]
        if i == len(stamps):
            if stamps and stamp_ns - stamps[-1] <= self.max_hold_ns:
                return self._samples[-1]
            return None
        if i == 0:
            return None
        before, after = stamps[i - 1], stamps[i]
        return self._interpolate(self._samples[i - 1], self._samples[i], (stamp_ns - before) / (after - before))


class ReferenceBuffer(StampedBuffer[ReferenceSample]):
    """References by stamp, interpolated by :func:`interpolate`."""

    def __init__(self, capacity: int, max_hold_ns: int) -> None:
        super().__init__(capacity, max_hold_ns, interpolate)


class RatesBuffer(StampedBuffer[ReferenceRates]):
    """The reference's rates by stamp, interpolated linearly (:func:`interpolate_rates`)."""

    def __init__(self, capacity: int, max_hold_ns: int) -> None:
        super().__init__(capacity, max_hold_ns, interpolate_rates)
