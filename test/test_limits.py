"""Curvature-keeping wheel-command saturation (speed and acceleration limits)."""

import math

import pytest

from wmr_slip_control.core.kinematics import (
    SkidSteerGeometry,
    Slip,
    WheelSpeeds,
    forward_kinematics,
)
from wmr_slip_control.core.limits import (
    LimitReport,
    WheelCommandLimits,
    limit_accel,
    limit_speed,
    limit_wheel_command,
    parallel,
)

GEOMETRY = SkidSteerGeometry(wheel_radius=0.05, track_width=0.2, wheelbase=0.2)
SLIP_ESTIMATES = [Slip(0.0, 0.0, 0.0), Slip(0.4, 0.4, 0.0), Slip(0.3, 0.1, 0.05)]


def _curvature(wheels, slip):
    twist = forward_kinematics(wheels, slip, GEOMETRY)
    return twist.omega / twist.v


# --- speed limit ----------------------------------------------------------------------------------

@pytest.mark.parametrize("command, limit, scale", [
    (WheelSpeeds(60.0, 90.0), 40.0, 40.0 / 90.0),
    (WheelSpeeds(-50.0, 30.0), 20.0, 0.4),
    (WheelSpeeds(33.0, -70.0), 7.0, 0.1),
])
def test_speed_limit_scales_both_sides_by_one_factor(command, limit, scale):
    limited, factor = limit_speed(command, limit)
    assert factor == pytest.approx(scale, rel=1e-15)
    # The faster side sits at the limit, the other keeps its share.
    assert max(abs(limited.left), abs(limited.right)) == pytest.approx(limit, rel=1e-15)
    assert limited.left / limited.right == pytest.approx(command.left / command.right, rel=1e-15)
    # Same ratio -> same body curvature omega / v, whatever (common) slip estimate the kinematics use.
    for slip in SLIP_ESTIMATES:
        assert _curvature(limited, slip) == pytest.approx(_curvature(command, slip), rel=1e-12)


@pytest.mark.parametrize("command", [WheelSpeeds(10.0, -20.0), WheelSpeeds(40.0, 40.0), WheelSpeeds(0.0, 0.0)])
def test_speed_limit_leaves_commands_at_or_below_the_limit_untouched(command):
    assert limit_speed(command, 40.0) == (command, 1.0)
    assert limit_speed(command, math.inf) == (command, 1.0)


# --- acceleration limit ---------------------------------------------------------------------------

def test_from_rest_both_sides_move_at_most_one_step_and_keep_their_ratio():
    # Step = 100 rad/s^2 * 0.01 s = 1 rad/s; the faster side (12) gets exactly 1, the other 10/12.
    limited, scale, kept = limit_accel(WheelSpeeds(10.0, 12.0), WheelSpeeds(0.0, 0.0), 1.0)
    assert limited == pytest.approx((10.0 / 12.0, 1.0), rel=1e-15)
    assert scale == pytest.approx(1.0 / 12.0, rel=1e-15)
    assert kept is True
    for slip in SLIP_ESTIMATES:
        assert _curvature(limited, slip) == pytest.approx(_curvature(WheelSpeeds(10.0, 12.0), slip), rel=1e-12)


def test_repeated_acceleration_limiting_reaches_the_command_along_the_same_curvature():
    command = WheelSpeeds(10.0, 12.0)
    limits = WheelCommandLimits(max_wheel_accel=100.0)
    previous = WheelSpeeds(0.0, 0.0)
    outputs = []
    for _ in range(13):
        previous, report = limit_wheel_command(command, previous, limits, 0.01)
        outputs.append(previous)
        assert report.curvature_kept
    # The right side climbs 1 rad/s per step: 12 steps to reach 12; ratio 10/12 throughout.
    for k, out in enumerate(outputs[:12], start=1):
        assert out.right == pytest.approx(float(k), rel=1e-12)
        assert out.left / out.right == pytest.approx(10.0 / 12.0, rel=1e-12)
    assert outputs[11] == pytest.approx(command, rel=1e-12)
    assert outputs[12] == outputs[11]


def test_acceleration_limit_uses_the_largest_feasible_scale_from_a_moving_start():
    # previous (10, 12), command (20, 24), step 1: lambda in [9/20, 11/20] and [11/24, 13/24] ->
    # lambda = 13/24, i.e. (10.833, 13): the right side moves by exactly 1, the ratio stays 20/24.
    limited, scale, kept = limit_accel(WheelSpeeds(20.0, 24.0), WheelSpeeds(10.0, 12.0), 1.0)
    assert scale == pytest.approx(13.0 / 24.0, rel=1e-15)
    assert limited == pytest.approx((20.0 * 13.0 / 24.0, 13.0), rel=1e-15)
    assert kept is True


def test_commands_within_one_step_are_untouched():
    command = WheelSpeeds(10.5, 11.2)
    assert limit_accel(command, WheelSpeeds(10.0, 12.0), 1.0) == (command, 1.0, True)


def test_when_the_curvature_cannot_be_kept_the_command_is_approached_by_one_step():
    # previous (10, 12) -> command (12, 10) with step 0.01: no lambda puts lambda * 12 near 10 and
    # lambda * 10 near 12 at once, so the change (2, -2) is scaled by 0.01 / 2.
    limited, scale, kept = limit_accel(WheelSpeeds(12.0, 10.0), WheelSpeeds(10.0, 12.0), 0.01)
    assert kept is False
    assert scale == pytest.approx(0.005, rel=1e-12)
    assert limited == pytest.approx((10.01, 11.99), rel=1e-12)


def test_blending_moves_each_side_towards_the_command_by_at_most_one_step():
    # Changes (+3, -1.5), step 0.3 -> blend 0.1: left +0.3 (the full step), right -0.15.
    previous = WheelSpeeds(10.0, 12.0)
    command = WheelSpeeds(13.0, 10.5)
    limited, scale, kept = limit_accel(command, previous, 0.3)
    assert kept is False
    assert scale == pytest.approx(0.1, rel=1e-12)
    assert limited == pytest.approx((10.3, 11.85), rel=1e-12)
    for side in (0, 1):
        moved = limited[side] - previous[side]
        assert abs(moved) <= 0.3 + 1e-12
        assert math.copysign(1.0, moved) == math.copysign(1.0, command[side] - previous[side])


# --- combined ---------------------------------------------------------------------------------------

def test_limit_wheel_command_applies_speed_then_acceleration():
    limits = WheelCommandLimits(max_wheel_speed=50.0, max_wheel_accel=100.0)
    # Speed: (100, 60) -> (50, 30), scale 0.5. Acceleration from rest, step 1: lambda = 1/50 -> (1, 0.6).
    limited, report = limit_wheel_command(WheelSpeeds(100.0, 60.0), WheelSpeeds(0.0, 0.0), limits, 0.01)
    assert limited == pytest.approx((1.0, 0.6), rel=1e-12)
    assert report == pytest.approx((0.5, 0.02, True))
    assert report.curvature_kept is True and report.saturated


def test_an_infinite_acceleration_limit_is_skipped():
    limited, report = limit_wheel_command(WheelSpeeds(30.0, 20.0), WheelSpeeds(0.0, 0.0), WheelCommandLimits(), 0.01)
    assert limited == WheelSpeeds(30.0, 20.0)
    assert report == LimitReport(1.0, 1.0, True)


def test_limit_report_is_saturated_when_either_scale_is_below_one():
    assert not LimitReport(1.0, 1.0, True).saturated
    assert LimitReport(0.99, 1.0, True).saturated
    assert LimitReport(1.0, 0.5, False).saturated
    assert not LimitReport(1.0, 1.0, True).saturated


@pytest.mark.parametrize("field", ["max_wheel_speed", "max_wheel_accel"])
@pytest.mark.parametrize("value", [0.0, -1.0, math.nan, -math.inf])
def test_invalid_limits_are_rejected(field, value):
    with pytest.raises(ValueError, match=field):
        WheelCommandLimits(**{field: value})


def test_negative_time_step_is_rejected():
    limits = WheelCommandLimits(max_wheel_accel=100.0)
    # Observed: returns (-1, -1) with accel_scale -0.2 for a command of (5, 5) from rest.
    with pytest.raises(ValueError, match="dt"):
        limit_wheel_command(WheelSpeeds(5.0, 5.0), WheelSpeeds(0.0, 0.0), limits, -0.01)


def test_a_reversal_blends_along_the_same_ratio_and_reports_the_curvature_kept():
    # From (10, 10) to (-10, -10) with a 1 rad/s step: (9, 9), still a straight line.
    limited, scale, kept = limit_accel(WheelSpeeds(-10.0, -10.0), WheelSpeeds(10.0, 10.0), 1.0)
    assert limited == pytest.approx((9.0, 9.0))
    assert scale == pytest.approx(0.05)
    assert kept


def test_a_non_finite_command_is_rejected():
    with pytest.raises(ValueError, match="finite"):
        limit_wheel_command(WheelSpeeds(60.0, math.nan), WheelSpeeds(0.0, 0.0),
                            WheelCommandLimits(max_wheel_speed=50.0), 0.01)


@pytest.mark.parametrize("a, b, expected", [
    ((1e200, 2e200), (3e200, 6e200), True),     # same ratio 2; the products (1e400) overflow
    ((1e200, 2e200), (6e200, 3e200), False),    # ratios 2 and 1/2
    ((1e200, 2e200), (-3e200, -6e200), True),   # a reversal is the same line
    ((3.0, 4.0), (6.0, 8.0 + 1e-6), False),     # 1e-6 off at unit size is not rounding
])
def test_parallel_is_relative_for_large_vectors_even_when_the_products_overflow(a, b, expected):
    assert parallel(a, b) is expected


def test_a_blend_to_a_new_curvature_from_near_overflow_is_not_reported_as_kept():
    # previous (2^1023, 0), command (0, 2), step 1: the blend moves by 1 / 2^1023 of the change, leaving the
    # left side at 2^1023: still along the left axis, perpendicular to the command.
    limited, scale, kept = limit_accel(WheelSpeeds(0.0, 2.0), WheelSpeeds(2.0 ** 1023, 0.0), 1.0)
    assert scale == 2.0 ** -1023
    assert limited.left == 2.0 ** 1023
    assert not kept


def test_a_blend_towards_a_command_made_tiny_by_the_speed_limit_is_not_reported_as_kept():
    # Speed limit 1e-200 shrinks the command (0, 1) to (0, 1e-200); from (1, 0) with a step of 0.5
    # the blend gives (0.5, ~0): perpendicular to the command, however small the command is.
    limited, report = limit_wheel_command(WheelSpeeds(0.0, 1.0), WheelSpeeds(1.0, 0.0),
                                          WheelCommandLimits(max_wheel_speed=1e-200, max_wheel_accel=0.5), 1.0)
    assert limited.left == 0.5
    assert not report.curvature_kept
