"""Reaching laws ``ds/dt = -R(s)`` as pure functions, with their reaching-time bounds.

* :class:`VariableExponentLaw`, the paper's improved rapid variable-exponent law (Eq. 31-32, 37):
  ``R(s) = mu1 s + mu2 |s|^lambda sgn(s) + mu3 |s|^B sgn(s)`` with ``lambda = a`` for
  ``|s| >= 1`` and ``lambda = 1`` below; the paper requires ``a > 1`` and ``0 < B < 1``.
* :class:`DoublePowerLaw`, the rapid double power law of the first baseline:
  ``R(s) = k1 |s|^a sgn(s) + k2 |s|^b sgn(s)`` with ``a > 1``, ``0 < b < 1``.
* :class:`ExponentialLaw`, the classical exponential law ``R(s) = k s + eps sgn(s)``.

``R`` is what the controller adds to the feedforward; the reaching time from ``s0`` to 0 is
bounded by :meth:`reaching_time_bound` (paper Eq. 47-53, re-derived in docs/derivations.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from .arraymath import SCALAR, Math, Real


def _signed_power(s: Real, exponent: Real, xp: Math) -> Real:
    return xp.copysign(abs(s) ** exponent, s)


def _positive(owner: str, name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{owner} {name} must be positive and finite, got {value!r}")


class ReachingLaw(Protocol):
    """A law is a frozen dataclass whose fields, in order, are the parameters of its static
    ``rate_of(s, *parameters, xp)``, the one implementation of ``R(s)`` for floats and arrays
    (:mod:`.batch` stacks the fields of many laws of one kind)."""

    def __call__(self, s: float) -> float: ...

    def reaching_time_bound(self, s0: float) -> float: ...

    def satisfies_constraints(self) -> bool: ...


@dataclass(frozen=True)
class VariableExponentLaw:
    """The improved rapid variable-exponent reaching law.

    Attributes:
        linear: mu1 (1/s).
        power: mu2, weight of ``|s|^lambda``.
        fractional: mu3, weight of ``|s|^B``.
        exponent: a, the exponent used where ``|s| >= 1``.
        fractional_exponent: B.
    """

    linear: float
    power: float
    fractional: float
    exponent: float
    fractional_exponent: float

    def __post_init__(self) -> None:
        for name in ("linear", "power", "fractional", "exponent", "fractional_exponent"):
            _positive("variable-exponent law", name, getattr(self, name))

    def satisfies_constraints(self) -> bool:
        """The paper's own conditions ``a > 1`` and ``0 < B < 1`` (its printed gains break them)."""
        return self.exponent > 1.0 and self.fractional_exponent < 1.0

    @staticmethod
    def rate_of(s: Real, linear: Real, power: Real, fractional: Real, exponent: Real, fractional_exponent: Real,
             xp: Math = SCALAR) -> Real:
        magnitude = abs(s)
        outer = magnitude >= 1.0
        variable = xp.where(outer, magnitude ** exponent, magnitude) if xp.any(outer) else magnitude
        return (linear * s + xp.copysign(power * variable, s)
                + xp.copysign(fractional * magnitude ** fractional_exponent, s))

    def __call__(self, s: float) -> float:
        return self.rate_of(s, self.linear, self.power, self.fractional, self.exponent, self.fractional_exponent)

    def reaching_time_bound(self, s0: float) -> float:
        """``T1 + T2 + T3`` of the paper's proof, in seconds; ``inf`` when ``B >= 1`` (then the
        origin is reached only asymptotically).

        T1: from ``|s0|`` to 1 under ``mu1 s + mu2 s^a`` alone; T2: from 1 to ``B`` under
        ``mu1 s + mu3 s^B``; T3: from ``B`` to 0 under the exact small-``s`` law
        ``(mu1 + mu2) s + mu3 s^B``. Dropping positive terms only slows the motion, so each
        stage time bounds the true one.
        """
        mu1, mu2, mu3 = self.linear, self.power, self.fractional
        a, b = self.exponent, self.fractional_exponent
        level = abs(s0)
        if level == 0.0:
            return 0.0
        if b >= 1.0:
            return math.inf
        total = 0.0
        if level > 1.0:
            if a == 1.0:
                total += math.log(level) / (mu1 + mu2)
            else:
                c = mu2 / mu1
                total += math.log((1.0 + c) / (level ** (1.0 - a) + c)) / ((a - 1.0) * mu1)
            level = 1.0
        if level > b:
            c = mu3 / mu1
            total += math.log((level ** (1.0 - b) + c) / (b ** (1.0 - b) + c)) / ((1.0 - b) * mu1)
            level = b
        combined = mu1 + mu2
        # log1p: near the surface log(1 + x) rounds x away and the bound would fall below the time.
        total += math.log1p(combined * level ** (1.0 - b) / mu3) / ((1.0 - b) * combined)
        return total


@dataclass(frozen=True)
class DoublePowerLaw:
    """The rapid double power reaching law ``k1 |s|^a sgn(s) + k2 |s|^b sgn(s)``."""

    high: float
    low: float
    high_exponent: float
    low_exponent: float

    def __post_init__(self) -> None:
        for name in ("high", "low", "high_exponent", "low_exponent"):
            _positive("double-power law", name, getattr(self, name))

    def satisfies_constraints(self) -> bool:
        return self.high_exponent > 1.0 and self.low_exponent < 1.0

    @staticmethod
    def rate_of(s: Real, high: Real, low: Real, high_exponent: Real, low_exponent: Real, xp: Math = SCALAR) -> Real:
        return high * _signed_power(s, high_exponent, xp) + low * _signed_power(s, low_exponent, xp)

    def __call__(self, s: float) -> float:
        return self.rate_of(s, self.high, self.low, self.high_exponent, self.low_exponent)

    def reaching_time_bound(self, s0: float) -> float:
        """Seconds to reach 0: above 1 under ``k1 s^a`` alone, below under ``k2 s^b`` alone;
        ``inf`` if the exponents do not give finite time."""
        level = abs(s0)
        if level == 0.0:
            return 0.0
        a, b = self.high_exponent, self.low_exponent
        if b >= 1.0:
            return math.inf
        total = 0.0
        if level > 1.0:
            if a == 1.0:
                total += math.log(level) / self.high
            else:
                total += (1.0 - level ** (1.0 - a)) / (self.high * (a - 1.0))
            level = 1.0
        return total + level ** (1.0 - b) / (self.low * (1.0 - b))


@dataclass(frozen=True)
class ExponentialLaw:
    """The classical exponential reaching law ``k s + eps sgn(s)``."""

    rate: float
    switching: float

    def __post_init__(self) -> None:
        _positive("exponential law", "rate", self.rate)
        _positive("exponential law", "switching", self.switching)

    def satisfies_constraints(self) -> bool:
        return True

    @staticmethod
    def rate_of(s: Real, rate: Real, switching: Real, xp: Math = SCALAR) -> Real:
        return xp.where(s == 0.0, 0.0, rate * s + xp.copysign(switching, s))

    def __call__(self, s: float) -> float:
        return self.rate_of(s, self.rate, self.switching)

    def reaching_time_bound(self, s0: float) -> float:
        """The exact reaching time ``ln(1 + k |s0| / eps) / k``."""
        ratio = self.rate * abs(s0) / self.switching
        if math.isinf(ratio):
            # Only where k |s0| / eps passes the float range, and there the 1 is far below rounding.
            return (math.log(self.rate / self.switching) + math.log(abs(s0))) / self.rate
        return math.log1p(ratio) / self.rate

