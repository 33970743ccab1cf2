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
import types
from typing import Any

import numpy as np


def _where(condition: Any, a: Any, b: Any) -> Any:
    return a if condition else b


def _any(condition: Any) -> bool:
    # np.count_nonzero is a C loop without the Python layer of ndarray.any and np.any: 0.5
    # against 1.3 us on a thousand runs' booleans. Both count NaN as true.
    return bool(np.count_nonzero(condition)) if isinstance(condition, np.ndarray) else bool(condition)


def _all(condition: Any) -> bool:
    return bool(np.count_nonzero(condition) == condition.size) if isinstance(condition, np.ndarray) else bool(condition)


def _namespace(name: str, doc: str, **members: Any) -> types.ModuleType:
    # A module, not a class: Python 3.11 specialises attribute loads on modules but not on
    # classes, and a module's member is the function itself, with no staticmethod to unwrap.
    # Every scalar equation makes several such loads per call: 4 % of the scalar simulator's
    # run time (benchmarks/bench_batch.py).
    namespace = types.ModuleType(name, doc)
    for member, function in members.items():
        setattr(namespace, member, function)
    return namespace


_SCALAR_MEMBERS = dict(
    sin=math.sin, cos=math.cos, atan=math.atan, sqrt=math.sqrt, exp=math.exp, fmod=math.fmod, hypot=math.hypot,
    copysign=math.copysign, isfinite=math.isfinite, isinf=math.isinf, minimum=min, maximum=max, where=_where,
    any=bool, all=bool, logical_not=operator.not_)
_ARRAY_MEMBERS = dict(
    sin=np.sin, cos=np.cos, atan=np.arctan, sqrt=np.sqrt, exp=np.exp, fmod=np.fmod, hypot=np.hypot,
    copysign=np.copysign, isfinite=np.isfinite, isinf=np.isinf, minimum=np.minimum, maximum=np.maximum,
    where=np.where, any=_any, all=_all, logical_not=np.logical_not)
assert _SCALAR_MEMBERS.keys() == _ARRAY_MEMBERS.keys()


Real = Any
"""A float, or a numpy array of floats with one element per run."""
Math = Any
""":data:`SCALAR` or :data:`ARRAY` (typed loosely: their members mirror each other but numpy's
overloads and math's signatures have no common static type)."""
SCALAR: Math = _namespace("scalar_math", "The math namespace for floats: math, min/max and conditionals.",
                          **_SCALAR_MEMBERS)
ARRAY: Math = _namespace("array_math", "The same namespace for numpy arrays (one element per run).",
                         **_ARRAY_MEMBERS)
