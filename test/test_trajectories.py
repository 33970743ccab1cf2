"""Reference trajectories: derivatives, tangent heading, continuity and validation."""

import math
import random

import pytest

from wmr_slip_control.core.geometry import wrap_angle
from wmr_slip_control.core.trajectories import (
    ParametricTrajectory,
    TrajectoryError,
    TrajectorySpec,
    circle,
    line,
    lissajous,
    sine,
)

# One instance of every kind; figure8 goes through the spec as the params files do.
SPECS = {
    "circle_left": TrajectorySpec(kind="circle", speed=1.8, yaw_rate=1.2, start_x=3.0, start_y=1.0, start_yaw=1.0),
    "circle_right": TrajectorySpec(kind="circle", speed=0.9, yaw_rate=-0.7, start_x=-1.0, start_y=2.0, start_yaw=-2.8),
    "figure8": TrajectorySpec(kind="figure8"),
    "lissajous": TrajectorySpec(kind="lissajous", amplitude_x=2.0, amplitude_y=1.5, frequency_x=0.8,
                                frequency_y=1.3, phase_x=0.3, phase_y=-0.4, start_x=1.0, start_y=-2.0),
    "sine": TrajectorySpec(kind="sine", speed=1.0, amplitude=1.0),
    "line": TrajectorySpec(kind="line", speed=1.2, start_x=0.5, start_y=-0.5, start_yaw=2.5),
}
TIMES = (0.05, 0.37, 1.0, 7.3, 18.9, 42.0)


def _built(name):
    return SPECS[name].build()


@pytest.mark.parametrize("name", sorted(SPECS))
def test_analytic_velocity_and_acceleration_match_central_differences_of_position(name):
    traj = _built(name)
    # Central differences: velocity error h^2/6 |p'''| ~ 1e-8 * 3 for h = 1e-4, plus rounding
    # eps |p| / h ~ 1e-10 (|p| <= 30 m); the second difference with h = 1e-3 has truncation
    # h^2/12 |p''''| ~ 3e-7 and rounding 4 eps |p| / h^2 ~ 3e-8. Tolerances: 1e-6 and 1e-5.
    hv, ha = 1e-4, 1e-3
    for t in TIMES:
        x_p, y_p = traj.position(t + hv)
        x_m, y_m = traj.position(t - hv)
        vx, vy = traj.velocity(t)
        assert vx == pytest.approx((x_p - x_m) / (2 * hv), abs=1e-6)
        assert vy == pytest.approx((y_p - y_m) / (2 * hv), abs=1e-6)
        x_p, y_p = traj.position(t + ha)
        x_0, y_0 = traj.position(t)
        x_m, y_m = traj.position(t - ha)
        ax, ay = traj.acceleration(t)
        assert ax == pytest.approx((x_p - 2 * x_0 + x_m) / ha**2, abs=1e-5)
        assert ay == pytest.approx((y_p - 2 * y_0 + y_m) / ha**2, abs=1e-5)


@pytest.mark.parametrize("name", sorted(SPECS))
def test_reported_yaw_speed_and_yaw_rate_follow_the_tangent(name):
    traj = _built(name)
    h = 1e-5
    for t in TIMES:
        ref = traj.sample(t)
        vx, vy = traj.velocity(t)
        x, y = traj.position(t)
        assert (ref.x, ref.y) == (x, y)
        # theta_r = atan2(y', x') modulo 2 pi (the reported yaw is unwrapped).
        assert wrap_angle(ref.yaw - math.atan2(vy, vx)) == pytest.approx(0.0, abs=1e-12)
        assert ref.v == pytest.approx(math.hypot(vx, vy), rel=1e-12)
        # omega_r is the derivative of the continuous yaw: central difference, error ~ h^2 |theta'''|.
        rate = (traj.sample(t + h).yaw - traj.sample(t - h).yaw) / (2 * h)
        assert ref.omega == pytest.approx(rate, abs=1e-6)


@pytest.mark.parametrize("name", sorted(SPECS))
def test_reference_rates_match_central_differences_of_the_sampled_speed_and_yaw_rate(name):
    traj = _built(name)
    # Central difference with h = 1e-4: truncation h^2/6 |d3 omega_r/dt3| (< 1e-8 here) plus
    # rounding eps |omega_r| / h ~ 1e-12.
    h = 1e-4
    for t in TIMES:
        rates = traj.rates(t)
        assert rates.dv == pytest.approx((traj.sample(t + h).v - traj.sample(t - h).v) / (2 * h), abs=1e-7)
        assert rates.domega == pytest.approx(
            (traj.sample(t + h).omega - traj.sample(t - h).omega) / (2 * h), abs=1e-7)


@pytest.mark.parametrize("name", sorted(SPECS))
def test_sample_with_rates_is_sample_and_rates_from_one_evaluation(name):
    traj = _built(name)
    for t in TIMES:
        assert traj.sample_with_rates(t) == (traj.sample(t), traj.rates(t))


@pytest.mark.parametrize("name", sorted(SPECS))
def test_without_a_jerk_function_the_rates_come_from_a_difference_of_the_acceleration(name):
    traj = _built(name)
    differenced = ParametricTrajectory(traj.position, traj.velocity, traj.acceleration)
    for t in TIMES:
        assert differenced.rates(t).dv == traj.rates(t).dv
        assert differenced.rates(t).domega == pytest.approx(traj.rates(t).domega, abs=1e-8)


def test_paper_sine_rates_have_the_closed_form():
    # x = t, y = sin t: v^2 = 1 + cos^2 t, so v' = -sin t cos t / v; omega = -sin t / v^2, so
    # omega' = -cos t / v^2 + 2 sin t v' / v^3 = -cos t / v^2 - 2 sin^2 t cos t / v^4.
    traj = sine()
    for t in TIMES:
        v = math.sqrt(1.0 + math.cos(t) ** 2)
        rates = traj.rates(t)
        assert rates.dv == pytest.approx(-math.sin(t) * math.cos(t) / v, abs=1e-12)
        assert rates.domega == pytest.approx(-math.cos(t) / v**2 - 2 * math.sin(t) ** 2 * math.cos(t) / v**4,
                                             abs=1e-12)


def test_circle_and_line_rates_are_zero():
    for traj in (circle(1.8, 1.2, 3.0, 1.0, 1.0), line(1.2, 0.5, -0.5, 2.5)):
        for t in TIMES:
            dv, domega = traj.rates(t)
            assert dv == pytest.approx(0.0, abs=1e-12) and domega == pytest.approx(0.0, abs=1e-12)


def test_rates_reject_a_negative_time():
    with pytest.raises(TrajectoryError, match="finite and >= 0"):
        sine().rates(-1.0)


def test_paper_sine_has_the_closed_form_curvature():
    # x = t, y = sin t: v = sqrt(1 + cos^2 t), omega = (x' y'' - y' x'') / v^2 = -sin t / (1 + cos^2 t).
    for traj in (sine(), TrajectorySpec(kind="sine", speed=1.0).build()):
        for t in TIMES:
            _check_paper_sine(traj.sample(t), t)


def _check_paper_sine(ref, t):
    assert ref.x == pytest.approx(t, abs=1e-12)
    assert ref.y == pytest.approx(math.sin(t), abs=1e-12)
    assert ref.v == pytest.approx(math.sqrt(1.0 + math.cos(t) ** 2), rel=1e-12)
    assert ref.omega == pytest.approx(-math.sin(t) / (1.0 + math.cos(t) ** 2), abs=1e-12)


def test_figure8_spec_is_the_papers_curve():
    # Paper: x = 30 sin(t/10), y = 30 sin(t/20); frequency_y of the spec is ignored.
    traj = TrajectorySpec(kind="figure8", frequency_y=7.0).build()
    for t in TIMES:
        ref = traj.sample(t)
        assert ref.x == pytest.approx(30.0 * math.sin(t / 10.0), abs=1e-12)
        assert ref.y == pytest.approx(30.0 * math.sin(t / 20.0), abs=1e-12)
        assert ref.v == pytest.approx(math.hypot(3.0 * math.cos(t / 10.0), 1.5 * math.cos(t / 20.0)), rel=1e-12)


def test_line_has_constant_heading_and_zero_yaw_rate():
    traj = line(1.2, start_x=0.5, start_y=-0.5, start_yaw=2.5)
    for t in TIMES:
        ref = traj.sample(t)
        assert ref.x == pytest.approx(0.5 + 1.2 * t * math.cos(2.5), abs=1e-12)
        assert ref.y == pytest.approx(-0.5 + 1.2 * t * math.sin(2.5), abs=1e-12)
        assert ref.yaw == pytest.approx(2.5, abs=1e-12)
        assert ref.v == pytest.approx(1.2)
        assert ref.omega == 0.0


def test_circle_heading_is_continuous_over_a_long_run_that_crosses_pi_many_times():
    traj = circle(1.8, 1.2)
    dt = 1e-3
    yaws = [traj.sample(k * dt).yaw for k in range(60001)]
    # omega_r = 1.2 rad/s -> consecutive samples differ by 1.2e-3 rad; a 2 pi jump would be 6.28.
    assert max(abs(b - a) for a, b in zip(yaws, yaws[1:])) < 1.2 * dt * (1 + 1e-6)
    # 72 rad = 11.5 turns, so the wrapped heading crossed +-pi 11 times; the unwrapped one is omega t.
    assert yaws[-1] == pytest.approx(72.0, abs=1e-9)
    assert sum(1 for a, b in zip(yaws, yaws[1:]) if abs(wrap_angle(b) - wrap_angle(a)) > math.pi) == 11


def test_figure8_heading_is_continuous_over_a_full_period():
    # The period of x = 30 sin(t/10), y = 30 sin(t/20) is 40 pi ~ 126 s; every direction is visited.
    traj = TrajectorySpec(kind="figure8").build()
    dt = 0.01
    samples = [traj.sample(k * dt) for k in range(12600)]
    max_rate = max(abs(s.omega) for s in samples)
    assert max(abs(b.yaw - a.yaw) for a, b in zip(samples, samples[1:])) < 1.01 * max_rate * dt
    assert any(abs(wrap_angle(b.yaw) - wrap_angle(a.yaw)) > math.pi for a, b in zip(samples, samples[1:]))


def test_sampling_out_of_order_gives_the_same_values_as_in_order():
    times = [k * 0.137 for k in range(400)]  # up to 54.7 s, many turns of the circle
    in_order = circle(1.8, 1.2, start_yaw=3.0)
    expected = {t: in_order.sample(t) for t in times}
    shuffled = list(times)
    random.Random(7).shuffle(shuffled)
    # A fresh trajectory whose first call is late in time, then the rest in random order.
    out_of_order = circle(1.8, 1.2, start_yaw=3.0)
    assert out_of_order.sample(times[-1]) == expected[times[-1]]
    for t in shuffled:
        assert out_of_order.sample(t) == expected[t]


@pytest.mark.parametrize("yaw_rate", [1.2, 0.4, -1.2, -0.4])
@pytest.mark.parametrize("start", [(3.0, 1.0, 1.0), (-2.0, 0.5, -2.5), (0.0, 0.0, 4.0)])
def test_circle_from_a_start_pose_is_the_unicycle_arc_through_it(yaw_rate, start):
    x0, y0, yaw0 = start
    speed = 1.8
    traj = circle(speed, yaw_rate, x0, y0, yaw0)
    first = traj.sample(0.0)
    assert (first.x, first.y) == pytest.approx((x0, y0), abs=1e-12)
    assert wrap_angle(first.yaw - yaw0) == pytest.approx(0.0, abs=1e-12)
    # Unicycle arc at constant (v, w): p(t) = p0 + (v/w) (sin(th0 + w t) - sin th0, cos th0 - cos(th0 + w t)),
    # centre p0 + (v/w)(-sin th0, cos th0): on the left for w > 0, on the right for w < 0.
    radius = speed / abs(yaw_rate)
    k = speed / yaw_rate
    cx, cy = x0 - k * math.sin(yaw0), y0 + k * math.cos(yaw0)
    for t in TIMES:
        ref = traj.sample(t)
        assert ref.x == pytest.approx(x0 + k * (math.sin(yaw0 + yaw_rate * t) - math.sin(yaw0)), abs=1e-9)
        assert ref.y == pytest.approx(y0 + k * (math.cos(yaw0) - math.cos(yaw0 + yaw_rate * t)), abs=1e-9)
        assert math.hypot(ref.x - cx, ref.y - cy) == pytest.approx(radius, rel=1e-12)
        # Heading unwrapped from its start: wrap(th0) + w t.
        assert ref.yaw == pytest.approx(wrap_angle(yaw0) + yaw_rate * t, abs=1e-9)
        # The centre lies to the left (cross product > 0) exactly when turning left.
        cross = math.cos(ref.yaw) * (cy - ref.y) - math.sin(ref.yaw) * (cx - ref.x)
        assert cross == pytest.approx(math.copysign(radius, yaw_rate), rel=1e-9)


def test_papers_circle_values_give_constant_speed_and_yaw_rate():
    # v_r = 1.8, omega_r = 1.2 -> radius 1.5 m (docs/derivations.md §6.2, "Reference trajectories").
    for traj in (circle(1.8, 1.2), TrajectorySpec().build()):
        for k in range(200):
            ref = traj.sample(0.31 * k)
            assert ref.v == pytest.approx(1.8, rel=1e-12)
            assert ref.omega == pytest.approx(1.2, rel=1e-12)
            assert math.hypot(ref.x, ref.y - 1.5) == pytest.approx(1.5, rel=1e-12)


@pytest.mark.parametrize(
    "spec, field",
    [
        (TrajectorySpec(kind="circle", speed=0.0), "speed"),
        (TrajectorySpec(kind="circle", speed=-1.0), "speed"),
        (TrajectorySpec(kind="circle", speed=math.nan), "speed"),
        (TrajectorySpec(kind="circle", yaw_rate=0.0), "yaw_rate"),
        (TrajectorySpec(kind="circle", yaw_rate=math.nan), "yaw_rate"),
        (TrajectorySpec(kind="circle", start_yaw=math.inf), "start_yaw"),
        (TrajectorySpec(kind="line", speed=0.0), "speed"),
        (TrajectorySpec(kind="line", speed=math.nan), "speed"),
        (TrajectorySpec(kind="sine", speed=-2.0), "speed"),
        (TrajectorySpec(kind="sine", wavelength=0.0), "wavelength"),
        (TrajectorySpec(kind="figure8", amplitude_x=0.0), "amplitude_x"),
        (TrajectorySpec(kind="figure8", frequency_x=math.nan), "frequency_x"),
        (TrajectorySpec(kind="lissajous", frequency_y=-0.1), "frequency_y"),
        (TrajectorySpec(kind="lissajous", phase_x=math.nan), "phase_x"),
        (TrajectorySpec(kind="spiral"), "unknown trajectory kind 'spiral'"),
    ],
)
def test_bad_parameters_raise_trajectory_error_naming_the_field(spec, field):
    with pytest.raises(TrajectoryError, match=field):
        spec.build()


@pytest.mark.parametrize("t", [-1e-9, -1.0, math.nan, math.inf])
def test_negative_or_non_finite_time_raises(t):
    with pytest.raises(TrajectoryError, match="time must be finite and >= 0"):
        circle(1.8, 1.2).sample(t)


def test_a_curve_that_stops_raises_when_sampled_at_the_stop():
    # x = y = sin t: velocity (cos t, cos t) vanishes at t = pi/2 (and the path reverses there).
    traj = lissajous(1.0, 1.0, 1.0, 1.0)
    assert traj.sample(1.0).v == pytest.approx(math.sqrt(2.0) * math.cos(1.0))
    with pytest.raises(TrajectoryError, match="speed is zero"):
        traj.sample(0.5 * math.pi)
    # Past the stop the tangent has turned by pi within one unwrapping step.
    with pytest.raises(TrajectoryError, match="cusp or reversal"):
        traj.sample(2.0)


def test_a_curve_that_starts_at_rest_is_rejected_when_built():
    # With phases pi/2 the velocity (cos(t + pi/2), cos(t + pi/2)) is zero at t = 0.
    with pytest.raises(TrajectoryError, match="speed is zero at t=0"):
        lissajous(1.0, 1.0, 1.0, 1.0, phase_x=0.5 * math.pi, phase_y=0.5 * math.pi)


def test_parametric_trajectory_with_a_momentary_stop_raises_there():
    # p(t) = ((t - 0.333)^3, 0): speed 3 (t - 0.333)^2 is zero only at t = 0.333.
    def position(t):
        return (t - 0.333) ** 3, 0.0

    def velocity(t):
        return 3.0 * (t - 0.333) ** 2, 0.0

    def acceleration(t):
        return 6.0 * (t - 0.333), 0.0

    traj = ParametricTrajectory(position, velocity, acceleration, name="stopper")
    assert traj.sample(0.1).yaw == 0.0
    with pytest.raises(TrajectoryError, match="stopper: reference speed is zero"):
        traj.sample(0.333)


@pytest.mark.parametrize("spec, field", [
    (TrajectorySpec(kind="line", start_yaw=math.nan), "start_yaw"),
    (TrajectorySpec(kind="line", start_x=math.inf), "start_x"),
    (TrajectorySpec(kind="sine", start_y=math.nan), "origin_y"),
])
def test_non_finite_start_of_a_line_or_sine_raises_naming_the_field(spec, field):
    with pytest.raises(TrajectoryError, match=field):
        spec.build()
