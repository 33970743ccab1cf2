"""Planar poses and angles in REP-103 convention (x forward, y left, yaw counter-clockwise)."""

from __future__ import annotations

import math
from typing import NamedTuple

TWO_PI = 2.0 * math.pi


class Pose2D(NamedTuple):
    """A planar pose in the ``odom`` frame: position in metres, yaw in radians."""

    x: float
    y: float
    yaw: float


def wrap_angle(angle: float) -> float:
    """Map an angle in radians to the interval (-pi, pi]."""
    wrapped = math.fmod(angle + math.pi, TWO_PI)
    if wrapped <= 0.0:
        wrapped += TWO_PI
    return wrapped - math.pi


def yaw_to_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a rotation by ``yaw`` about +z."""
    half = 0.5 * yaw
    return 0.0, 0.0, math.sin(half), math.cos(half)


def quaternion_to_yaw(x: float, y: float, z: float, w: float) -> float:
    """Yaw in (-pi, pi] of a quaternion; roll and pitch are ignored (planar robot)."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def all_finite(*values: float) -> bool:
    """True when no value is NaN or infinite."""
    # A plain loop: all() over a generator costs twice as much in the control loop's hot path.
    for value in values:
        if not math.isfinite(value):
            return False
    return True
