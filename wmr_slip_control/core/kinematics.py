"""Skid-steer kinematics with longitudinal and lateral slip (paper Eq. 5, 12 and 35).

REP-103 convention: yaw rate ``omega = (v_R - v_L) / b``. The paper writes the mirror
image ``(v_L - v_R) / b``; every formula here is already converted (docs/derivations.md §0.1,
"Kinematics in REP-103").

Slip definitions (per side, dimensionless):

.. math::

    s = \\frac{r\\omega_{wheel} - v_{wheel}}{r\\omega_{wheel}}, \\qquad
    v_L = r\\omega_L(1 - s_L), \\quad v_R = r\\omega_R(1 - s_R)

and the lateral slip ``sigma = tan(alpha)`` makes the body move sideways at ``-sigma * M``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from .arraymath import SCALAR, Math, Real

DEFAULT_MIN_TRACTION = 0.1
"""Smallest ``1 - s`` the inverse kinematics divides by: a slip estimate of 0.95 would
otherwise ask for twenty times the wheel speed, and 1.0 for an infinite one."""


@dataclass(frozen=True)
class SkidSteerGeometry:
    """Wheel and body dimensions of a four-wheel skid-steer base.

    Attributes:
        wheel_radius: r, metres.
        track_width: b, distance between the left and right contact lines, metres.
        wheelbase: l, distance between the front and rear axles, metres.
    """

    wheel_radius: float = 0.05
    track_width: float = 0.2
    wheelbase: float = 0.2

    def __post_init__(self) -> None:
        for name in ("wheel_radius", "track_width", "wheelbase"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a positive finite length in metres, got {value!r}")


class WheelSpeeds(NamedTuple):
    """Per-side wheel angular speeds in rad/s (both wheels of a side turn together)."""

    left: float
    right: float


class BodyTwist(NamedTuple):
    """Body velocity: forward speed ``v`` (the paper's M) in m/s, yaw rate ``omega`` in rad/s."""

    v: float
    omega: float


class Slip(NamedTuple):
    """Longitudinal slip ratios per side and lateral slip ``sigma = tan(alpha)``."""

    left: float
    right: float
    sigma: float

    @property
    def alpha(self) -> float:
        """Sideslip angle in radians."""
        return math.atan(self.sigma)


NO_SLIP = Slip(0.0, 0.0, 0.0)


def wheel_twist(r: Real, b: Real, wheel_left: Real, wheel_right: Real, slip_left: Real,
                slip_right: Real) -> tuple[Real, Real]:
    """Paper Eq. 5 on floats or arrays: ``(M, omega)`` for wheel speeds (rad/s) under slip."""
    v_left = r * wheel_left * (1.0 - slip_left)
    v_right = r * wheel_right * (1.0 - slip_right)
    return 0.5 * (v_left + v_right), (v_right - v_left) / b


def slip_velocity(forward: Real, sigma: Real, c: Real, s: Real, xp: Math = SCALAR) -> tuple[Real, Real]:
    """Paper Eq. 12 on floats or arrays: ``(dX/dt, dY/dt)`` for forward speed M, lateral slip
    sigma and ``c, s = cos(yaw), sin(yaw)``."""
    if not xp.any(sigma):
        # Without lateral slip the same values (up to the sign of a zero) in a third of the operations.
        return forward * c, forward * s
    return forward * (c + sigma * s), forward * (s - sigma * c)


def forward_kinematics(wheels: WheelSpeeds, slip: Slip, geometry: SkidSteerGeometry) -> BodyTwist:
    """Body twist produced by the wheel speeds under slip (paper Eq. 5)."""
    return BodyTwist(*wheel_twist(geometry.wheel_radius, geometry.track_width, wheels.left, wheels.right,
                                  slip.left, slip.right))


def pose_rate(yaw: float, twist: BodyTwist, sigma: float) -> tuple[float, float, float]:
    """World-frame rates (dX/dt, dY/dt, dyaw/dt) of paper Eq. 12.

    ``X' = M (cos yaw + sigma sin yaw)``, ``Y' = M (sin yaw - sigma cos yaw)``.
    """
    dx, dy = slip_velocity(twist.v, sigma, math.cos(yaw), math.sin(yaw))
    return dx, dy, twist.omega


def traction(slip: Real, min_traction: Real = DEFAULT_MIN_TRACTION, xp: Math = SCALAR) -> Real:
    """``1 - slip`` kept at or above ``min_traction`` so that dividing by it stays finite."""
    return xp.maximum(1.0 - slip, min_traction)


def wheel_speeds_for(r: Real, b: Real, v: Real, omega: Real, traction_left: Real,
                     traction_right: Real) -> tuple[Real, Real]:
    """Paper Eq. 35 on floats or arrays: the wheel speeds (rad/s) for twist ``(v, omega)`` with
    the given ``1 - s`` per side."""
    half_turn = 0.5 * b * omega
    return (v - half_turn) / (r * traction_left), (v + half_turn) / (r * traction_right)


def inverse_kinematics(
    twist: BodyTwist,
    slip_estimate: Slip,
    geometry: SkidSteerGeometry,
    min_traction: float = DEFAULT_MIN_TRACTION,
) -> WheelSpeeds:
    """Wheel speeds that realise ``twist`` if the slip equals ``slip_estimate`` (paper Eq. 35).

    ``omega_L = (v - b omega / 2) / (r (1 - s_L))``, ``omega_R = (v + b omega / 2) / (r (1 - s_R))``,
    with each ``1 - s`` bounded below by ``min_traction``.
    """
    return WheelSpeeds(*wheel_speeds_for(geometry.wheel_radius, geometry.track_width, twist.v, twist.omega,
                                         traction(slip_estimate.left, min_traction),
                                         traction(slip_estimate.right, min_traction)))


def compensated_forward_kinematics(
    wheels: WheelSpeeds,
    slip_estimate: Slip,
    geometry: SkidSteerGeometry,
    min_traction: float = DEFAULT_MIN_TRACTION,
) -> BodyTwist:
    """The twist the controller believes ``wheels`` produce: the exact inverse of
    :func:`inverse_kinematics`, with the same traction bound."""
    return BodyTwist(*believed_twist(geometry.wheel_radius, geometry.track_width, wheels.left, wheels.right,
                                     traction(slip_estimate.left, min_traction),
                                     traction(slip_estimate.right, min_traction)))


def believed_twist(r: Real, b: Real, wheel_left: Real, wheel_right: Real, traction_left: Real,
                   traction_right: Real) -> tuple[Real, Real]:
    """:func:`compensated_forward_kinematics` on floats or arrays, from the bounded ``1 - s``."""
    return wheel_twist(r, b, wheel_left, wheel_right, 1.0 - traction_left, 1.0 - traction_right)
