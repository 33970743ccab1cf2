"""Element-wise maths for equations written once, for one run (floats) and for a batch (arrays).

The rule: an equation the simulator, the observer or the trackers use is one function over
"array-like" values, whose arithmetic is Python's operators (which floats and numpy arrays
share) and whose other operations come from a math namespace argument ``xp``:

* :data:`SCALAR` (the default) is :mod:`math` and conditional expressions, for the scalar
  classes that the ROS nodes and the offline simulator call: cheap on floats;
* :data:`ARRAY` is numpy, for :mod:`.batch`, where each element is one run.

A branch is ``xp.where(cond, a, b)`` with both sides computed (so both must be safe to compute:
divisors are replaced by 1.0 where they are not used). A costly branch that is rarely taken is
also guarded by ``if xp.any(cond):``, which for one run is the plain condition (the branch is
computed only when taken) and for a batch computes it when any run takes it. Python floats raise
on a division by zero or an overflowing power, numpy returns inf or NaN: callers treat both as
divergence.
"""

from __future__ import annotations

import math
import operator
from typing import Any

import numpy as np


def _where(condition: Any, a: Any, b: Any) -> Any:
    return a if condition else b


def _any(condition: Any) -> bool:
    # The array method, without np.any's dispatch (a third of the cost on a thousand runs).
    return bool(condition.any()) if isinstance(condition, np.ndarray) else bool(condition)


def _all(condition: Any) -> bool:
    return bool(condition.all()) if isinstance(condition, np.ndarray) else bool(condition)


class ScalarMath:
    """The :mod:`math` namespace for floats."""

    sin = staticmethod(math.sin)
    cos = staticmethod(math.cos)
    atan = staticmethod(math.atan)
    sqrt = staticmethod(math.sqrt)
    exp = staticmethod(math.exp)
    fmod = staticmethod(math.fmod)
    hypot = staticmethod(math.hypot)
    copysign = staticmethod(math.copysign)
    isfinite = staticmethod(math.isfinite)
    isinf = staticmethod(math.isinf)
    minimum = staticmethod(min)
    maximum = staticmethod(max)
    where = staticmethod(_where)
    any = staticmethod(bool)
    all = staticmethod(bool)
    logical_not = staticmethod(operator.not_)


class ArrayMath:
    """The same namespace for numpy arrays (one element per run)."""

    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)
    atan = staticmethod(np.arctan)
    sqrt = staticmethod(np.sqrt)
    exp = staticmethod(np.exp)
    fmod = staticmethod(np.fmod)
    hypot = staticmethod(np.hypot)
    copysign = staticmethod(np.copysign)
    isfinite = staticmethod(np.isfinite)
    isinf = staticmethod(np.isinf)
    minimum = staticmethod(np.minimum)
    maximum = staticmethod(np.maximum)
    where = staticmethod(np.where)
    any = staticmethod(_any)
    all = staticmethod(_all)
    logical_not = staticmethod(np.logical_not)


Real = Any
"""A float, or a numpy array of floats with one element per run."""
Math = Any
""":class:`ScalarMath` or :class:`ArrayMath` (typed loosely: their members mirror each other but
numpy's overloads and math's signatures have no common static type)."""
SCALAR: Math = ScalarMath
ARRAY: Math = ArrayMath
