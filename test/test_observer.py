"""Sliding-mode slip observer (paper Eq. 15-19, 25-27) on measurements from the exact kinematics.

Most measurement sequences are built here in closed form from paper Eq. 5 and 12 (constant
wheel speeds and slip over each sample interval integrate exactly along a circular arc), so
they owe nothing to the plant or to the slip objects; a few use the simulated plant with ideal
actuators. Derivations of the expected values (docs/derivations.md §2.3, "Equivalent injections
and slip formulas", and docs/derivations.md §2.5, "Filtering consistency"):

* yaw channels in sliding (implicit form): the injection equals the equivalent control
  exactly, ``u_R = dyaw/dt + 2M/b = 2 v_R / b = (2r/b) w_R (1 - s_R)`` and
  ``u_L = dyaw/dt - 2M/b = -(2r/b) w_L (1 - s_L)``;
* the filter ``f += a (x - f)`` with ``a = dt / (tau + dt)``, started at zero slip, gives for a
  constant slip and constant wheel speeds ``s_hat_k = s (1 - q^k)`` with ``q = tau / (tau + dt)``;
* X/Y channels: the mean of ``cos(theta)`` over an arc of ``dtheta = omega dt`` is
  ``cos(theta_mid) sinc(dtheta / 2)``, so ``sigma_hat = sigma sin(x) / x`` with ``x = omega dt / 2``,
  for every heading.
"""

import dataclasses
import inspect
import math

import numpy as np
import pytest

from wmr_slip_control.core.geometry import Pose2D, wrap_angle
from wmr_slip_control.core.kinematics import SkidSteerGeometry, WheelSpeeds
from wmr_slip_control.core.observer import (
    INPUT_BOUND,
    STAMP_BOUND_NS,
    ObserverConfig,
    ObserverDivergedError,
    ObserverInput,
    ObserverStepError,
    SlidingModeSlipObserver,
)
from wmr_slip_control.core.plant import PlantConfig, SkidSteerPlant
from wmr_slip_control.core.simulator import measured_input
from wmr_slip_control.core.slip import SlipField, SlipSchedule, SlipStep

R = 0.05
B = 0.2
TAU = ObserverConfig().filter_time_constant  # 0.05 s
MS_100HZ = 10_000_000
MS_1KHZ = 1_000_000
WHEELS = (20.0, 24.0)  # rad/s: a left-turning circle, omega = 1.9 rad/s with the slip below
SLIP = (0.3, 0.1, 0.0)


def synthesize(steps, period_ns, wheels, slip, pose=(0.0, 0.0, 0.0), r=R, b=B):
    """Observer inputs from the exact kinematics.

    ``wheels(k)`` -> (w_L, w_R) and ``slip(k)`` -> (s_L, s_R, sigma) hold over the interval from
    sample k to sample k + 1. Sample 0 reports the speeds of interval 0, as if the robot had been
    moving like that before (so the observer starts from a moving robot).
    """
    dt = period_ns * 1e-9
    x, y, th = pose

    def speeds(k):
        wl, wr = wheels(k)
        sl, sr, sg = slip(k)
        vl, vr = r * wl * (1.0 - sl), r * wr * (1.0 - sr)
        return wl, wr, sg, 0.5 * (vl + vr), (vr - vl) / b

    wl, wr, _sg, m, _om = speeds(0)
    out = [ObserverInput(0, x, y, th, m, wl, wr)]
    for k in range(steps):
        wl, wr, sg, m, om = speeds(k)
        th1 = th + om * dt
        if om != 0.0:
            # X' = M (cos + sigma sin), Y' = M (sin - sigma cos) integrated along theta = th + om t.
            dx = m / om * ((math.sin(th1) - math.sin(th)) - sg * (math.cos(th1) - math.cos(th)))
            dy = m / om * ((math.cos(th) - math.cos(th1)) - sg * (math.sin(th1) - math.sin(th)))
        else:
            dx = m * dt * (math.cos(th) + sg * math.sin(th))
            dy = m * dt * (math.sin(th) - sg * math.cos(th))
        x, y, th = x + dx, y + dy, th1
        out.append(ObserverInput((k + 1) * period_ns, x, y, th, m, wl, wr))
    return out


def run(inputs, **config):
    observer = SlidingModeSlipObserver(ObserverConfig(**config))
    return [observer.update(m) for m in inputs]


def columns(estimates):
    t = np.array([e.stamp_ns for e in estimates]) * 1e-9
    return (t, np.array([e.left for e in estimates]), np.array([e.right for e in estimates]),
            np.array([e.sigma for e in estimates]))


def constant(value):
    return lambda _k: value


# ----------------------------------------------------------------------------- (a) convergence


@pytest.mark.parametrize("period_ns", [MS_100HZ, MS_1KHZ], ids=["100Hz", "1kHz"])
def test_implicit_estimates_follow_the_discrete_first_order_filter_to_the_constant_slip(period_ns):
    steps = 2_000_000_000 // period_ns
    t, left, right, sigma = columns(run(synthesize(steps, period_ns, constant(WHEELS), constant(SLIP))))
    dt = period_ns * 1e-9
    q = TAU / (TAU + dt)
    k = np.arange(t.size)
    # Exactly the discrete filter response s (1 - q^k), to rounding.
    np.testing.assert_allclose(left, 0.3 * (1.0 - q ** k), atol=1e-12)
    np.testing.assert_allclose(right, 0.1 * (1.0 - q ** k), atol=1e-12)
    np.testing.assert_allclose(sigma, 0.0, atol=1e-12)
    # After 5 tau: q^(5 tau / dt) = 0.0105 (100 Hz), 0.0071 (1 kHz), against e^-5 = 0.0067.
    five_tau = t >= 5 * TAU - 1e-12
    assert np.abs(left[five_tau] - 0.3).max() <= 0.011 * 0.3
    assert np.abs(right[five_tau] - 0.1).max() <= 0.011 * 0.1
    # After 10 tau: q^(10 tau / dt) <= 1.1e-4.
    ten_tau = t >= 10 * TAU - 1e-12
    assert np.abs(left[ten_tau] - 0.3).max() <= 1.2e-4 * 0.3
    assert np.abs(right[ten_tau] - 0.1).max() <= 1.2e-4 * 0.1


@pytest.mark.parametrize("period_ns", [MS_100HZ, MS_1KHZ], ids=["100Hz", "1kHz"])
def test_plant_measurements_give_the_same_convergence_as_the_closed_form(period_ns):
    # The simulated plant (ideal actuators, RK4 sub-steps, mean speeds) must be as good as the
    # closed form: same filter response within 1e-9 after the first step.
    plant = SkidSteerPlant(PlantConfig(), SlipField(SlipSchedule((SlipStep(0.0, 0.3, 0.1),))))
    observer = SlidingModeSlipObserver(ObserverConfig())
    command = WheelSpeeds(*WHEELS)
    measurement = plant.step(command, period_ns)  # start from a moving robot
    estimates = []
    for _ in range(500_000_000 // period_ns):
        estimates.append(observer.update(measured_input(measurement)))
        measurement = plant.step(command, period_ns)
    _t, left, right, _sigma = columns(estimates)
    q = TAU / (TAU + period_ns * 1e-9)
    k = np.arange(left.size)
    np.testing.assert_allclose(left, 0.3 * (1.0 - q ** k), atol=1e-9)
    np.testing.assert_allclose(right, 0.1 * (1.0 - q ** k), atol=1e-9)


def test_explicit_discretisation_converges_at_1khz_with_a_looser_tolerance():
    # The paper's literal Euler form chatters with amplitude ~ L dt: at 1 kHz the measured
    # error after 5 tau is at most 0.046 (s_L), 0.046 (s_R), 0.026 (sigma) with RMS 0.026,
    # against 1e-12 for the implicit form, and it is unbiased on average (|mean| < 1e-4).
    steps = 2_000_000_000 // MS_1KHZ
    t, left, right, sigma = columns(run(synthesize(steps, MS_1KHZ, constant(WHEELS), constant((0.3, 0.1, 0.2))),
                                        discretisation="explicit"))
    late = t >= 5 * TAU
    for estimate, truth in ((left, 0.3), (right, 0.1), (sigma, 0.2)):
        error = estimate[late] - truth
        assert np.abs(error).max() < 0.06
        assert np.sqrt(np.mean(error ** 2)) < 0.04
        assert abs(error.mean()) < 0.002


def test_explicit_discretisation_at_100hz_chatters_ten_times_more_and_is_right_only_on_average():
    # Known limitation of the explicit form (docs/derivations.md §2.4, "Discretising the sign"):
    # the switching term L sgn(e) chatters with amplitude L dt. At 100 Hz,
    # L_R = 1.5 (2r/b) 24 (1 + 0.5) + 0.5 = 27.5 rad/s, i.e.
    # 0.275 rad per step: the measured s_L error reaches 0.43 (RMS 0.245, ten times the 1 kHz
    # value); only its time average (|mean| <= 0.0084 measured) is usable.
    steps = 2_000_000_000 // MS_100HZ
    t, left, right, _sigma = columns(run(synthesize(steps, MS_100HZ, constant(WHEELS), constant(SLIP)),
                                         discretisation="explicit"))
    late = t >= 5 * TAU
    error = left[late] - 0.3
    assert np.sqrt(np.mean(error ** 2)) > 0.1
    assert abs(error.mean()) < 0.02
    assert abs((right[late] - 0.1).mean()) < 0.02
    implicit = columns(run(synthesize(steps, MS_100HZ, constant(WHEELS), constant(SLIP))))[1]
    assert np.abs(implicit[late] - 0.3).max() < 0.01 * np.abs(error).max()


def test_reversing_robot_gives_the_same_slip_estimates():
    # The slip formulas divide by the (filtered) wheel speed, so the sign of the motion cancels.
    steps = 100
    ahead = columns(run(synthesize(steps, MS_100HZ, constant(WHEELS), constant((0.3, 0.1, 0.2)))))
    back = columns(run(synthesize(steps, MS_100HZ, constant((-WHEELS[0], -WHEELS[1])), constant((0.3, 0.1, 0.2)))))
    for a, b in zip(ahead[1:], back[1:]):
        np.testing.assert_allclose(a, b, atol=1e-12)
    assert ahead[1][-1] == pytest.approx(0.3, abs=1e-6)


# ----------------------------------------------------------------------------- (b) slip step


@pytest.mark.parametrize("period_ns, continuous_tolerance", [(MS_100HZ, 0.035), (MS_1KHZ, 0.004)],
                         ids=["100Hz", "1kHz"])
def test_slip_step_is_tracked_with_the_settling_of_the_first_order_filter(period_ns, continuous_tolerance):
    # Zero slip until t0 = 0.5 s, then (0.3, 0.1). Expected s_hat(t) = s (1 - exp(-(t - t0) / tau)).
    # The discrete filter is q^k = (1 + dt/tau)^-k instead of exp(-k dt/tau): the largest
    # difference, measured and bounded here as a fraction of the step, is 0.034 at 100 Hz and
    # 0.0037 at 1 kHz; the discrete closed form itself holds to 1e-12.
    dt = period_ns * 1e-9
    onset = int(round(0.5 / dt))
    steps = 2 * onset
    estimates = run(synthesize(steps, period_ns, constant(WHEELS),
                               lambda k: (0.0, 0.0, 0.0) if k < onset else SLIP))
    t, left, right, _ = columns(estimates)
    before = t <= 0.5 + 1e-12
    assert np.abs(left[before]).max() < 1e-12 and np.abs(right[before]).max() < 1e-12
    after = ~before
    elapsed = t[after] - 0.5
    continuous = 1.0 - np.exp(-elapsed / TAU)
    discrete = 1.0 - (TAU / (TAU + dt)) ** np.rint(elapsed / dt)
    for estimate, step in ((left, 0.3), (right, 0.1)):
        np.testing.assert_allclose(estimate[after], step * discrete, atol=1e-12)
        assert np.abs(estimate[after] - step * continuous).max() <= continuous_tolerance * step
    # 5 % settling time: tau ln 20 = 0.150 s in continuous time; the discrete filter's effective
    # time constant dt / ln(1 + dt/tau) gives 0.164 s (100 Hz, i.e. sample 0.17 s) and 0.1513 s
    # (1 kHz, sample 0.152 s).
    outside = np.flatnonzero(np.abs(left[after] - 0.3) > 0.05 * 0.3)
    settling = elapsed[outside[-1] + 1]
    samples = math.ceil(math.log(20.0) / math.log(1.0 + dt / TAU))  # 17 (100 Hz), 152 (1 kHz)
    assert settling == pytest.approx(samples * dt, abs=1e-9)
    assert settling == pytest.approx(TAU * math.log(20.0), abs=0.15 * TAU * math.log(20.0))


def test_without_filter_the_step_is_tracked_at_the_next_sample():
    # filter_time_constant = 0: a = 1, the equivalent injection itself is used.
    estimates = run(synthesize(20, MS_100HZ, constant(WHEELS), lambda k: (0.0, 0.0, 0.0) if k < 10 else SLIP),
                    filter_time_constant=0.0)
    assert estimates[10].left == pytest.approx(0.0, abs=1e-12)
    assert estimates[11].left == pytest.approx(0.3, abs=1e-12)
    assert estimates[11].right == pytest.approx(0.1, abs=1e-12)


# ----------------------------------------------------------------------------- (c) lateral slip


def test_lateral_slip_on_a_circle_is_sigma_times_the_arc_sinc():
    # omega = (0.05*24*0.9 - 0.05*20*0.7) / 0.2 = 1.9 rad/s; x = omega dt / 2 = 0.0095;
    # sigma_hat = 0.2 sin(x)/x = 0.199996992 (bias 3.0e-6), alpha = atan(sigma_hat).
    estimates = run(synthesize(200, MS_100HZ, constant(WHEELS), constant((0.3, 0.1, 0.2))))
    x = 1.9 * 0.01 / 2.0
    expected = 0.2 * math.sin(x) / x
    final = estimates[-1]
    assert final.sigma == pytest.approx(expected, abs=1e-9)
    assert final.alpha == pytest.approx(math.atan(expected), abs=1e-9)
    assert final.sigma_observable
    assert final.slip.sigma == final.sigma


@pytest.mark.parametrize("heading", [0.0, 1e-3, -1e-3, math.pi / 2, math.pi / 2 + 1e-3, math.pi, -math.pi / 2])
def test_lateral_slip_estimate_does_not_depend_on_the_heading(heading):
    # A straight line (equal slip on both sides, omega = 0): the paper's u_X / (M sin theta) is
    # 0/0 at heading 0 and pi; the two-channel formula gives the same estimate everywhere:
    # sigma (1 - q^k), q = 0.05/0.06, k = 100 -> 0.2 - 2.4e-9.
    reference = run(synthesize(100, MS_100HZ, constant((20.0, 20.0)), constant((0.2, 0.2, 0.25))))[-1]
    estimate = run(synthesize(100, MS_100HZ, constant((20.0, 20.0)), constant((0.2, 0.2, 0.25)),
                              pose=(1.0, -2.0, heading)))[-1]
    assert math.isfinite(estimate.sigma)
    assert estimate.sigma == pytest.approx(reference.sigma, abs=1e-12)
    assert estimate.sigma == pytest.approx(0.25 * (1.0 - (5.0 / 6.0) ** 100), abs=1e-12)
    assert estimate.alpha == pytest.approx(math.atan(0.25), abs=1e-8)


@pytest.mark.parametrize("start_heading", [-0.05, math.pi / 2 - 0.05])
def test_lateral_slip_on_an_arc_through_a_singular_heading_matches_the_closed_form(start_heading):
    # Turning through sin(theta) = 0 (or cos(theta) = 0) changes nothing: sigma sinc(omega dt / 2).
    steps = 100
    estimates = run(synthesize(steps, MS_100HZ, constant(WHEELS), constant((0.3, 0.1, -0.3)),
                               pose=(0.0, 0.0, start_heading)))
    x = 1.9 * 0.01 / 2.0
    q = TAU / (TAU + 0.01)
    expected = -0.3 * math.sin(x) / x * (1.0 - q ** steps)
    assert estimates[-1].sigma == pytest.approx(expected, abs=1e-9)


# ----------------------------------------------------------------------------- (d) unobservable


def _plant_run(commands, slip=(0.3, 0.1, 0.2), period_ns=MS_100HZ):
    """Observer estimates on plant measurements for a list of (steps, WheelSpeeds)."""
    schedule = SlipSchedule((SlipStep(0.0, *slip),))
    plant = SkidSteerPlant(PlantConfig(initial_pose=Pose2D(0.0, 0.0, 0.3)), SlipField(schedule))
    observer = SlidingModeSlipObserver(ObserverConfig())
    measurement = plant.step(commands[0][1], period_ns)
    estimates = []
    for steps, command in commands:
        for _ in range(steps):
            estimates.append(observer.update(measured_input(measurement)))
            measurement = plant.step(command, period_ns)
    return estimates, observer, measurement


def test_stopped_wheels_and_standstill_hold_the_last_estimate():
    # Drive 1 s, then stop both wheels: M = 0 and w = 0. The filtered speeds decay with q per
    # step; once below min_wheel_speed (1 rad/s) and min_forward_speed (0.05 m/s) the flags drop
    # and every estimate equals, bit for bit, its value at the last observable step.
    estimates, _observer, _m = _plant_run([(100, WheelSpeeds(*WHEELS)), (100, WheelSpeeds(0.0, 0.0))])
    moving = estimates[99]
    assert moving.left == pytest.approx(0.3, abs=1e-6)
    assert moving.right == pytest.approx(0.1, abs=1e-6)
    assert moving.sigma == pytest.approx(0.2, abs=1e-5)
    for flag, field in (("left_observable", "left"), ("right_observable", "right"), ("sigma_observable", "sigma")):
        first_held = next(i for i, e in enumerate(estimates) if i > 0 and not getattr(e, flag))
        # 24 rad/s * q^k < 1 rad/s needs k = 18 steps after the stop (k = 17 for 20 rad/s).
        assert 100 < first_held < 130
        last_value = getattr(estimates[first_held - 1], field)
        assert all(not getattr(e, flag) for e in estimates[first_held:])
        assert all(getattr(e, field) == last_value for e in estimates[first_held:])
        assert last_value == pytest.approx(getattr(moving, field), abs=1e-6)


def test_standstill_with_sensor_jitter_still_holds_the_estimate():
    # Drive 1 s, stop cleanly for 0.5 s (the filtered speeds decay below the thresholds), then
    # stand still while the pose jitters and the encoders read a small noise: the naive formulas
    # would divide noise by noise; the held estimate must not move at all.
    inputs = synthesize(150, MS_100HZ, lambda k: WHEELS if k < 100 else (0.0, 0.0), constant((0.3, 0.1, 0.2)))
    last = inputs[-1]
    rng = np.random.default_rng(0)
    for k in range(1, 101):
        jitter = rng.normal(0.0, 1e-3, 3)
        inputs.append(ObserverInput(last.stamp_ns + k * MS_100HZ, last.x + jitter[0], last.y + jitter[1],
                                    last.yaw + jitter[2], 0.01 * rng.standard_normal(),
                                    0.05 * rng.standard_normal(), 0.05 * rng.standard_normal()))
    estimates = run(inputs)
    held = estimates[150:]
    assert all(not (e.left_observable or e.right_observable or e.sigma_observable) for e in held)
    assert len({(e.left, e.right, e.sigma) for e in held}) == 1
    assert held[0].left == pytest.approx(0.3, abs=1e-5)
    assert held[0].right == pytest.approx(0.1, abs=1e-5)
    assert held[0].sigma == pytest.approx(0.2, abs=1e-4)


def test_one_stopped_wheel_holds_only_that_side():
    # Pivoting about the stopped left side: w_L = 0 (unobservable), the right side and sigma
    # (M = v_R / 2 = 0.54 m/s) stay observable and correct.
    estimates, _observer, _m = _plant_run([(100, WheelSpeeds(*WHEELS)), (100, WheelSpeeds(0.0, 24.0))])
    final = estimates[-1]
    assert not final.left_observable
    assert final.right_observable and final.sigma_observable
    assert final.left == estimates[120].left
    assert final.right == pytest.approx(0.1, abs=1e-6)
    assert final.sigma == pytest.approx(0.2, abs=1e-3)


def test_turning_on_the_spot_holds_sigma_but_not_the_sides():
    # w_L = -w_R (1 - s_R) / (1 - s_L) gives M = 0 with both wheels turning: sigma is
    # unobservable and holds, the longitudinal slips stay observable and correct.
    wr = 24.0
    wl = -wr * 0.9 / 0.7
    estimates = run(synthesize(200, MS_100HZ, lambda k: WHEELS if k < 100 else (wl, wr), constant((0.3, 0.1, 0.2))))
    assert estimates[100].sigma_observable
    final = estimates[-1]
    assert not final.sigma_observable
    assert final.left_observable and final.right_observable
    assert final.sigma == estimates[150].sigma == pytest.approx(0.2, abs=1e-5)  # sinc bias 3e-6
    assert final.left == pytest.approx(0.3, abs=1e-9)
    assert final.right == pytest.approx(0.1, abs=1e-9)


# ----------------------------------------------------------------------------- (e) clamps


@pytest.mark.parametrize("slip, expected", [
    ((0.99, -0.9, 1.0), (0.9, -0.5, 0.5)),
    ((-0.9, 0.99, -1.0), (-0.5, 0.9, -0.5)),
])
def test_estimates_are_clamped_to_the_configured_range(slip, expected):
    # Measurements implying slip 0.99 (above slip_max = 0.9), -0.9 (below slip_min = -0.5) and
    # |sigma| = 1 (above sigma_max = 0.5). M = 0.5 * 0.05 * (20 * 0.01 + 24 * 1.9) = 1.15 m/s.
    estimates = run(synthesize(200, MS_100HZ, constant(WHEELS), constant(slip)))
    _t, left, right, sigma = columns(estimates)
    assert left.min() >= -0.5 and left.max() <= 0.9
    assert right.min() >= -0.5 and right.max() <= 0.9
    assert np.abs(sigma).max() <= 0.5
    assert (estimates[-1].left, estimates[-1].right, estimates[-1].sigma) == expected


def test_clamp_follows_custom_limits():
    estimates = run(synthesize(100, MS_100HZ, constant(WHEELS), constant((0.99, 0.99, 0.0))),
                    slip_min=-0.2, slip_max=0.6, sigma_max=0.1)
    assert estimates[-1].left == 0.6 and estimates[-1].right == 0.6


# ----------------------------------------------------------------------------- (f) yaw wrapping


def test_estimates_are_invariant_to_two_pi_shifts_of_the_measured_yaw():
    # 6 s at omega = 3.25 rad/s (wheels 20/30): the unwrapped yaw reaches 22.5 rad.
    inputs = synthesize(600, MS_100HZ, constant((20.0, 30.0)), constant((0.3, 0.1, 0.2)), pose=(0.0, 0.0, 3.0))
    assert inputs[-1].yaw > 6 * math.pi
    unwrapped = run(inputs)
    wrapped = run([m._replace(yaw=wrap_angle(m.yaw)) for m in inputs])
    rng = np.random.default_rng(1)
    shifted = run([m._replace(yaw=m.yaw + 2.0 * math.pi * int(rng.integers(-3, 4))) for m in inputs])
    for other in (wrapped, shifted):
        for a, b in zip(unwrapped, other):
            assert (a.left, a.right, a.sigma) == pytest.approx((b.left, b.right, b.sigma), abs=1e-9)
            assert (a.left_observable, a.right_observable, a.sigma_observable) == \
                (b.left_observable, b.right_observable, b.sigma_observable)
    assert unwrapped[-1].left == pytest.approx(0.3, abs=1e-9)


# ----------------------------------------------------------------------------- outlier


def test_a_yaw_outlier_stays_within_the_clamps_and_the_estimate_recovers():
    # One sample with +0.5 rad on the measured yaw at t = 1.5 s. The implicit form clips the
    # injection at L; measured peak deviations: s_L +0.15, s_R +0.04, sigma +0.07. After
    # 20 tau (1 s) the estimates are back to the clean run's within 1e-6.
    inputs = synthesize(300, MS_100HZ, constant(WHEELS), constant((0.3, 0.1, 0.2)))
    clean = run(inputs)
    corrupted = list(inputs)
    corrupted[150] = corrupted[150]._replace(yaw=corrupted[150].yaw + 0.5)
    estimates = run(corrupted)
    _t, left, right, sigma = columns(estimates)
    assert left.min() >= -0.5 and left.max() <= 0.9
    assert right.min() >= -0.5 and right.max() <= 0.9
    assert np.abs(sigma).max() <= 0.5
    assert abs(estimates[151].left - clean[151].left) > 0.05  # the outlier is seen ...
    for a, b in zip(estimates[250:], clean[250:]):  # ... and forgotten
        assert (a.left, a.right, a.sigma) == pytest.approx((b.left, b.right, b.sigma), abs=1e-6)


# ----------------------------------------------------------------------------- (g) interface


def test_first_update_returns_zeros_even_under_slip():
    inputs = synthesize(1, MS_100HZ, constant(WHEELS), constant((0.3, 0.1, 0.2)))
    first = SlidingModeSlipObserver(ObserverConfig()).update(inputs[0]._replace(stamp_ns=123))
    assert tuple(first) == (123, 0.0, 0.0, 0.0, False, False, False)
    assert first.alpha == 0.0


@pytest.mark.parametrize("field", ["x", "y", "yaw", "forward_speed", "wheel_left", "wheel_right"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_input_raises_observer_step_error(field, value):
    inputs = synthesize(2, MS_100HZ, constant(WHEELS), constant(SLIP))
    observer = SlidingModeSlipObserver(ObserverConfig())
    observer.update(inputs[0])
    with pytest.raises(ObserverStepError, match="non-finite observer input"):
        observer.update(inputs[1]._replace(**{field: value}))
    with pytest.raises(ObserverStepError, match="non-finite"):
        SlidingModeSlipObserver(ObserverConfig()).update(inputs[0]._replace(**{field: value}))


@pytest.mark.parametrize("stamp", [0, -MS_100HZ, MS_100HZ])
def test_a_stamp_that_does_not_increase_raises_observer_step_error(stamp):
    inputs = synthesize(2, MS_100HZ, constant(WHEELS), constant(SLIP))
    observer = SlidingModeSlipObserver(ObserverConfig())
    observer.update(inputs[0])
    observer.update(inputs[1])  # stamp 10 ms
    with pytest.raises(ObserverStepError, match="is not after the previous 10000000 ns"):
        observer.update(inputs[1]._replace(stamp_ns=stamp))
    assert issubclass(ObserverStepError, ValueError)


def test_reset_forgets_the_state_and_restarts_from_zero():
    inputs = synthesize(50, MS_100HZ, constant(WHEELS), constant(SLIP))
    observer = SlidingModeSlipObserver(ObserverConfig())
    for m in inputs:
        observer.update(m)
    assert observer.estimate.left == pytest.approx(0.3, abs=1e-3)
    observer.reset()
    assert tuple(observer.update(inputs[0])) == (0, 0.0, 0.0, 0.0, False, False, False)


@pytest.mark.parametrize("field, value", [
    ("gain_margin", 1.0), ("gain_margin", math.nan),
    ("yaw_gain_floor", 0.0), ("position_gain_floor", -1.0),
    ("min_wheel_speed", 0.0), ("min_forward_speed", math.inf),
    ("linear_gain", -0.1), ("filter_time_constant", -0.01), ("filter_time_constant", math.nan),
    ("slip_min", 0.1), ("slip_min", -1.5),
    ("slip_max", 1.0), ("slip_max", -0.6),
    ("sigma_max", 0.0), ("sigma_max", 1.5),
    ("discretisation", "rk4"),
])
def test_invalid_observer_config_raises_value_error_naming_the_field(field, value):
    with pytest.raises(ValueError, match=f"observer {field} must be"):
        ObserverConfig(**{field: value})


def test_slip_max_must_lie_above_slip_min():
    with pytest.raises(ValueError, match="slip_max must be above slip_min"):
        ObserverConfig(slip_min=-0.2, slip_max=-0.2)


# ----------------------------------------------------------------------------- hostile inputs


def state(observer):
    """Everything an update reads: equal states give equal futures."""
    return (observer._last_stamp_ns, observer._last_yaw, observer._slip_values, tuple(observer._filtered),
            observer._channels)


HOSTILE = [
    ("x", 1e308), ("y", -1e308), ("yaw", 1e308), ("forward_speed", 1e308), ("forward_speed", -1e308),
    ("wheel_left", 1e308), ("wheel_right", -1e308),
    ("x", math.nextafter(INPUT_BOUND, math.inf)), ("wheel_right", -math.nextafter(INPUT_BOUND, math.inf)),
    ("stamp_ns", STAMP_BOUND_NS), pytest.param("stamp_ns", 10 ** 400, id="stamp_ns-1e400"), ("stamp_ns", math.nan),
]


@pytest.mark.parametrize("field, value", HOSTILE)
def test_a_hostile_input_is_rejected_without_touching_the_state(field, value):
    # Before: x = 1e308 left sigma NaN for good, forward_speed = 1e308 raised "math domain
    # error", a wheel speed of 1e308 pinned that side's slip at the clamp, a NaN stamp made
    # every value NaN. Now the input is refused and the run goes on exactly as without it.
    inputs = synthesize(200, MS_100HZ, constant(WHEELS), constant((0.3, 0.1, 0.2)))
    clean = run(inputs)
    observer = SlidingModeSlipObserver(ObserverConfig())
    estimates = []
    for k, m in enumerate(inputs):
        if k in (0, 100):  # before the first measurement and in the middle of the run
            before = state(observer)
            with pytest.raises(ObserverStepError, match=f"observer input {field}"):
                observer.update(m._replace(**{field: value}))
            assert state(observer) == before
        estimates.append(observer.update(m))
    for a, b in zip(estimates, clean):
        assert all(math.isfinite(v) for v in (a.left, a.right, a.sigma))
        assert (a.left, a.right, a.sigma) == pytest.approx((b.left, b.right, b.sigma), abs=1e-12)
    assert estimates[-1].left == pytest.approx(0.3, abs=1e-6)


def test_inputs_at_the_bounds_are_accepted():
    inputs = synthesize(3, MS_100HZ, constant(WHEELS), constant(SLIP))
    observer = SlidingModeSlipObserver(ObserverConfig())
    observer.update(inputs[0]._replace(stamp_ns=-STAMP_BOUND_NS))
    estimate = observer.update(inputs[1]._replace(stamp_ns=STAMP_BOUND_NS - 1, x=INPUT_BOUND, y=-INPUT_BOUND,
                                                  yaw=INPUT_BOUND, forward_speed=-INPUT_BOUND,
                                                  wheel_left=INPUT_BOUND, wheel_right=-INPUT_BOUND))
    assert all(math.isfinite(v) for v in (estimate.left, estimate.right, estimate.sigma))


@pytest.mark.parametrize("config", [{}, {"linear_gain": 0.0}, {"discretisation": "explicit", "linear_gain": 0.0}],
                         ids=["implicit", "implicit-no-L2", "explicit-no-L2"])
def test_the_extremes_within_the_bounds_never_overflow(config):
    # The bounds are chosen so that no step can overflow: every value jumping between
    # +-INPUT_BOUND at the shortest interval (1 ns) and the longest (half the int64 range).
    rng = np.random.default_rng(2)
    observer = SlidingModeSlipObserver(ObserverConfig(**config))
    stamps = [-STAMP_BOUND_NS, *range(-STAMP_BOUND_NS + 1, -STAMP_BOUND_NS + 200), 0, 1, 2, STAMP_BOUND_NS - 1]
    for stamp in stamps:
        values = INPUT_BOUND * rng.choice([-1.0, 1.0], 6)
        estimate = observer.update(ObserverInput(stamp, *values))
        assert all(math.isfinite(v) for v in (estimate.left, estimate.right, estimate.sigma))
        assert all(math.isfinite(v) for v in state(observer)[3] + state(observer)[4])


def test_a_diverging_explicit_observer_raises_and_keeps_its_last_finite_state():
    # The explicit form is unstable for dt L2 > 2 (docs/observer.md §5): here dt L2 = 3, the
    # error doubles each step. Before: the state overflowed to inf and then NaN, and NaN
    # estimates were returned. Now the step that would overflow raises and changes nothing.
    inputs = synthesize(3000, MS_100HZ, constant(WHEELS), constant(SLIP))
    observer = SlidingModeSlipObserver(ObserverConfig(discretisation="explicit", linear_gain=300.0))
    for k, m in enumerate(inputs):  # noqa: B007 (k is checked after the loop)
        before = state(observer)
        try:
            estimate = observer.update(m)
        except ObserverDivergedError as exc:
            error = exc
            break
        assert all(math.isfinite(v) for v in (estimate.left, estimate.right, estimate.sigma))
    else:
        pytest.fail("the explicit observer with dt L2 = 3 should diverge")
    assert 100 < k < 2000
    assert state(observer) == before
    assert all(math.isfinite(v) for v in before[3] + before[4])
    assert isinstance(error, ObserverStepError) and "diverged" in str(error)
    observer.reset()
    assert tuple(observer.update(inputs[k])) == (inputs[k].stamp_ns, 0.0, 0.0, 0.0, False, False, False)


# ----------------------------------------------------------------------------- (h) no true slip


def test_observer_input_carries_only_measurements():
    # Pose, the pose source's forward speed and the encoders: nothing about the slip.
    assert ObserverInput._fields == ("stamp_ns", "x", "y", "yaw", "forward_speed", "wheel_left", "wheel_right")
    assert list(inspect.signature(SlidingModeSlipObserver.update).parameters) == ["self", "measurement"]
    assert "true_slip" not in inspect.getsource(SlidingModeSlipObserver)


def test_the_plants_true_slip_does_not_reach_the_observer():
    # measured_input (what the ROS node builds from /odom and /joint_states) drops true_slip:
    # a measurement with a different "truth" gives the same observer input and estimate.
    plant = SkidSteerPlant(PlantConfig(), SlipField(SlipSchedule((SlipStep(0.0, 0.3, 0.1),))))
    measurement = plant.step(WheelSpeeds(*WHEELS), MS_100HZ)
    lying = measurement._replace(true_slip=measurement.true_slip._replace(left=0.9, right=-0.4, sigma=0.5))
    assert measured_input(lying) == measured_input(measurement)
    assert measured_input(measurement) == (measurement.stamp_ns, *measurement.pose, measurement.forward_speed,
                                           measurement.encoder_left, measurement.encoder_right)


def test_geometry_used_by_the_formulas_is_the_configured_one():
    # A robot with r = 0.1, b = 0.5: the same motion reported with the wrong geometry gives a
    # wrong slip, the right one gives the right slip (the estimate comes from the measurements
    # and the geometry alone).
    inputs = synthesize(200, MS_100HZ, constant(WHEELS), constant(SLIP), r=0.1, b=0.5)
    right_geometry = run(inputs, geometry=SkidSteerGeometry(wheel_radius=0.1, track_width=0.5))[-1]
    wrong_geometry = run(inputs)[-1]
    assert right_geometry.left == pytest.approx(0.3, abs=1e-9)
    assert right_geometry.right == pytest.approx(0.1, abs=1e-9)
    assert abs(wrong_geometry.left - 0.3) > 0.1


def test_dataclass_replace_keeps_validation():
    with pytest.raises(ValueError, match="sigma_max"):
        dataclasses.replace(ObserverConfig(), sigma_max=2.0)
