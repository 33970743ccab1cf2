"""Skid-steer kinematics (paper Eq. 5, 12, 35) against hand-derived values."""

import math

import pytest

from wmr_slip_control.core.kinematics import (
    BodyTwist,
    SkidSteerGeometry,
    Slip,
    WheelSpeeds,
    compensated_forward_kinematics,
    forward_kinematics,
    inverse_kinematics,
    pose_rate,
    traction,
)

GEOMETRY = SkidSteerGeometry(wheel_radius=0.05, track_width=0.2, wheelbase=0.2)


def test_forward_kinematics_follows_rep103_yaw_sign():
    # Right side faster -> counter-clockwise: omega = r (w_R - w_L) / b = 0.05 * 10 / 0.2 = 2.5.
    twist = forward_kinematics(WheelSpeeds(10.0, 20.0), Slip(0.0, 0.0, 0.0), GEOMETRY)
    assert twist.v == pytest.approx(0.75)
    assert twist.omega == pytest.approx(2.5)


def test_slip_reduces_each_side_by_its_traction():
    # v_L = 0.05 * 10 * 0.6 = 0.3, v_R = 0.05 * 20 * 0.8 = 0.8 -> v = 0.55, omega = 0.5 / 0.2.
    twist = forward_kinematics(WheelSpeeds(10.0, 20.0), Slip(0.4, 0.2, 0.0), GEOMETRY)
    assert twist.v == pytest.approx(0.55)
    assert twist.omega == pytest.approx(2.5)


@pytest.mark.parametrize("v, omega", [(1.8, 1.2), (-0.5, 0.3), (0.0, -2.0), (2.0, 0.0)])
@pytest.mark.parametrize("slip", [Slip(0.0, 0.0, 0.0), Slip(0.4, 0.4, 0.0), Slip(0.45, 0.1, 0.2), Slip(-0.3, 0.6, 0.0)])
def test_inverse_then_forward_is_the_identity(v, omega, slip):
    wheels = inverse_kinematics(BodyTwist(v, omega), slip, GEOMETRY)
    twist = forward_kinematics(wheels, slip, GEOMETRY)
    assert twist.v == pytest.approx(v, abs=1e-12)
    assert twist.omega == pytest.approx(omega, abs=1e-12)


def test_traction_is_bounded_away_from_zero():
    assert traction(0.4) == pytest.approx(0.6)
    assert traction(0.95) == pytest.approx(0.1)
    assert traction(1.0, min_traction=0.2) == pytest.approx(0.2)
    wheels = inverse_kinematics(BodyTwist(1.0, 0.0), Slip(1.0, 1.0, 0.0), GEOMETRY)
    assert math.isfinite(wheels.left) and wheels.left == pytest.approx(1.0 / (0.05 * 0.1))


def test_compensated_forward_inverts_the_bounded_inverse():
    estimate = Slip(0.97, 0.2, 0.0)
    wheels = inverse_kinematics(BodyTwist(1.0, 0.5), estimate, GEOMETRY)
    twist = compensated_forward_kinematics(wheels, estimate, GEOMETRY)
    assert twist == pytest.approx((1.0, 0.5))


def test_pose_rate_projects_the_lateral_slip():
    # Notes: X' cos + Y' sin = M and X' sin - Y' cos = sigma M, for any yaw.
    for yaw in (0.0, 0.7, -2.5, math.pi):
        dx, dy, dyaw = pose_rate(yaw, BodyTwist(1.5, 0.3), 0.2)
        assert dx * math.cos(yaw) + dy * math.sin(yaw) == pytest.approx(1.5)
        assert dx * math.sin(yaw) - dy * math.cos(yaw) == pytest.approx(0.3)
        assert dyaw == 0.3


@pytest.mark.parametrize("field", ["wheel_radius", "track_width", "wheelbase"])
@pytest.mark.parametrize("value", [0.0, -0.1, math.nan, math.inf])
def test_geometry_rejects_non_positive_lengths(field, value):
    with pytest.raises(ValueError, match=field):
        SkidSteerGeometry(**{field: value})
