"""Planar poses and angles in REP-103 convention (x forward, y left, yaw counter-clockwise)."""

from __future__ import annotations

import math
from typing import NamedTuple

from .arraymath import SCALAR, Math, Real

TWO_PI = 2.0 * math.pi


class Pose2D(NamedTuple):
    """A planar pose in the ``odom`` frame: position in metres, yaw in radians."""

    x: float
    y: float
    yaw: float


def wrap_angle(angle: Real, xp: Math = SCALAR) -> Real:
    """Map an angle in radians to the interval (-pi, pi] (floats or arrays, see :mod:`.arraymath`)."""
    wrapped = xp.fmod(angle + math.pi, TWO_PI)
    # Adding TWO_PI times the condition (1 or 0) is the branch without a where() call, on floats
    # and arrays alike: wrapped + 0.0 is wrapped exactly for wrapped > 0 (and NaN stays NaN).
    return wrapped + TWO_PI * (wrapped <= 0.0) - math.pi


def yaw_to_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a rotation by ``yaw`` about +z."""
    half = 0.5 * yaw
    return 0.0, 0.0, math.sin(half), math.cos(half)


def quaternion_to_yaw(x: float, y: float, z: float, w: float) -> float:
    """Yaw in (-pi, pi] of a quaternion; roll and pitch are ignored (planar robot)."""
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    # atan2 gives -pi for a heading of pi whose sine rounds negative (or is -0.0).
    return math.pi if yaw == -math.pi else yaw


def advance_pose(pose: Pose2D, forward: float, lateral: float, yaw_rate: float, dt: float) -> Pose2D:
    """The pose after ``dt`` seconds at a constant body velocity (m/s forward and left, rad/s).

    Exact for a constant twist: the displacement is the chord of the arc, of length
    ``dt * sinc(yaw_rate * dt / 2)`` times the speed, along the mid-step heading.
    """
    half = 0.5 * yaw_rate * dt
    # sin(h)/h loses nothing to cancellation down to |h| ~ 1e-4, where the series' next term is 1e-17.
    chord = dt * (math.sin(half) / half if abs(half) > 1e-4 else 1.0 - half * half / 6.0)
    mid = pose.yaw + half
    c, s = math.cos(mid), math.sin(mid)
    return Pose2D(pose.x + chord * (forward * c - lateral * s), pose.y + chord * (forward * s + lateral * c),
                  wrap_angle(pose.yaw + 2.0 * half))


QUATERNION_NORM_TOLERANCE = 0.01
"""Largest ``| |q| - 1 |`` that is taken for rounding (float32 drivers, hand-written YAML) and
normalised away; beyond it the orientation is not trusted."""


def unit_quaternion(x: float, y: float, z: float, w: float,
                    tolerance: float = QUATERNION_NORM_TOLERANCE) -> tuple[float, float, float, float]:
    """The quaternion normalised to unit length.

    Raises:
        ValueError: for a non-finite quaternion, or one whose norm is further than
            ``tolerance`` from 1 (the zero quaternion among them): its yaw would be wrong.
    """
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not (math.isfinite(norm) and abs(norm - 1.0) <= tolerance):
        raise ValueError(f"orientation quaternion has norm {norm:.6g}, not 1 (tolerance {tolerance:g})")
    return x / norm, y / norm, z / norm, w / norm


def all_finite(*values: float) -> bool:
    """True when no value is NaN or infinite."""
    # A plain loop: all() over a generator costs twice as much in the control loop's hot path.
    for value in values:  # noqa: SIM110 (the faster plain loop, see above)
        if not math.isfinite(value):
            return False
    return True
