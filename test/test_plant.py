"""The simulated skid-steer base against closed-form motion, actuator responses and its own
refinement (sub-step convergence)."""

import math

import pytest

from wmr_slip_control.core.geometry import Pose2D
from wmr_slip_control.core.kinematics import SkidSteerGeometry, Slip, WheelSpeeds
from wmr_slip_control.core.plant import (
    ActuatorLimits,
    PlantConfig,
    SensorNoise,
    SkidSteerPlant,
)
from wmr_slip_control.core.slip import (
    OilPatch,
    Perturbation,
    SlipField,
    SlipSchedule,
    SlipStep,
)

R = 0.05  # wheel radius, m
B = 0.2  # track width, m
GEOMETRY = SkidSteerGeometry(wheel_radius=R, track_width=B, wheelbase=0.2)
DT_NS = 10_000_000  # 10 ms control step
DT = DT_NS / 1e9


def _plant(limits=ActuatorLimits(), field=SlipField(), pose=Pose2D(0.0, 0.0, 0.0), noise=SensorNoise(),
           max_substep=1e-3):
    config = PlantConfig(geometry=GEOMETRY, limits=limits, noise=noise, initial_pose=pose,
                         max_substep=max_substep)
    return SkidSteerPlant(config, field)


def _constant_slip(left, right, sigma=0.0):
    return SlipField(SlipSchedule(steps=(SlipStep(0.0, left, right, sigma),)))


def _arc(pose, v, omega, t, sigma=0.0):
    """Closed-form pose under constant forward speed v, yaw rate omega and lateral slip sigma:
    X' = v (cos th + sigma sin th), Y' = v (sin th - sigma cos th), th = th0 + omega t."""
    x0, y0, th0 = pose
    th = th0 + omega * t
    if omega == 0.0:
        c, s = math.cos(th0), math.sin(th0)
        return x0 + v * t * (c + sigma * s), y0 + v * t * (s - sigma * c), th0
    k = v / omega
    d_sin = math.sin(th) - math.sin(th0)
    d_cos = math.cos(th0) - math.cos(th)
    return x0 + k * (d_sin + sigma * d_cos), y0 + k * (d_cos - sigma * d_sin), th


def _run(plant, command, steps, dt_ns=DT_NS):
    measurements = [plant.measurement]
    for k in range(steps):
        cmd = command(k) if callable(command) else command
        measurements.append(plant.step(cmd, dt_ns))
    return measurements


# --- (a) ideal actuators, no slip --------------------------------------------------------------

@pytest.mark.parametrize("wheels", [(10.0, 20.0), (24.0, -6.0), (-10.0, -20.0)])
def test_constant_wheel_speeds_give_the_closed_form_circular_arc(wheels):
    left, right = wheels
    # v = r (w_L + w_R) / 2, omega = r (w_R - w_L) / b; e.g. (10, 20): 0.75 m/s, 2.5 rad/s, radius 0.3 m.
    v = R * (left + right) / 2
    omega = R * (right - left) / B
    start = Pose2D(1.0, -2.0, 0.7)
    plant = _plant(pose=start)
    assert plant.measurement.pose == start and plant.measurement.stamp_ns == 0
    measurements = _run(plant, WheelSpeeds(left, right), 400)  # 4 s
    for k in (1, 57, 200, 400):
        expected = _arc(start, v, omega, k * DT)
        assert measurements[k].pose == pytest.approx(expected, abs=1e-9)
        assert measurements[k].stamp_ns == k * DT_NS
    last = measurements[-1]
    assert last.forward_speed == pytest.approx(v, abs=1e-12)
    assert last.yaw_rate == pytest.approx(omega, abs=1e-12)
    assert last.lateral_speed == 0.0


def test_equal_wheel_speeds_drive_a_straight_line():
    start = Pose2D(0.5, 0.25, -2.0)
    plant = _plant(pose=start)
    _run(plant, WheelSpeeds(12.0, 12.0), 500)  # v = 0.6 m/s for 5 s
    x, y, yaw = plant.true_pose
    assert yaw == -2.0
    assert x == pytest.approx(0.5 + 3.0 * math.cos(-2.0), abs=1e-9)
    assert y == pytest.approx(0.25 + 3.0 * math.sin(-2.0), abs=1e-9)
    assert plant.measurement.forward_speed == pytest.approx(0.6, abs=1e-12)
    assert plant.measurement.yaw_rate == 0.0


# --- (b) longitudinal slip -----------------------------------------------------------------------

def test_equal_slip_of_04_moves_the_body_at_06_of_the_no_slip_speed():
    start = Pose2D(0.0, 1.0, 0.3)
    command = WheelSpeeds(10.0, 20.0)
    slipping = _plant(pose=start, field=_constant_slip(0.4, 0.4))
    _run(slipping, command, 500)  # 5 s
    # v = 0.6 * 0.75 = 0.45 m/s, omega = 0.6 * 2.5 = 1.5 rad/s: the same circle, 0.6 times as fast.
    assert slipping.true_pose == pytest.approx(_arc(start, 0.45, 1.5, 5.0), abs=1e-9)
    m = slipping.measurement
    assert m.forward_speed == pytest.approx(0.45, abs=1e-12)
    assert m.yaw_rate == pytest.approx(1.5, abs=1e-12)
    assert tuple(m.true_slip) == (0.4, 0.4, 0.0)
    # The wheels themselves are not slowed: the encoders read the commanded speeds.
    assert (m.encoder_left, m.encoder_right) == pytest.approx((10.0, 20.0), rel=1e-11)
    # So after 5 s with slip the robot is where it was after 3 s without.
    no_slip = _plant(pose=start)
    _run(no_slip, command, 300)
    assert slipping.true_pose == pytest.approx(no_slip.true_pose, abs=1e-9)


def test_unequal_slip_changes_speed_and_yaw_rate_per_side():
    # v_L = 0.05 * 10 * 0.7 = 0.35, v_R = 0.05 * 20 * 0.9 = 0.9 -> v = 0.625, omega = 0.55 / 0.2 = 2.75.
    start = Pose2D(0.0, 0.0, 0.0)
    plant = _plant(field=_constant_slip(0.3, 0.1))
    _run(plant, WheelSpeeds(10.0, 20.0), 300)
    assert plant.true_pose == pytest.approx(_arc(start, 0.625, 2.75, 3.0), abs=1e-9)


# --- (c) lateral slip ----------------------------------------------------------------------------

@pytest.mark.parametrize("wheels", [(10.0, 20.0), (16.0, 16.0)])
@pytest.mark.parametrize("sigma", [0.2, -0.35])
def test_lateral_slip_gives_the_analytic_sideslipping_path(wheels, sigma):
    left, right = wheels
    v = R * (left + right) / 2
    omega = R * (right - left) / B
    start = Pose2D(-1.0, 0.5, 2.0)
    plant = _plant(pose=start, field=_constant_slip(0.0, 0.0, sigma))
    measurements = _run(plant, WheelSpeeds(left, right), 300)
    for k in (1, 150, 300):
        assert measurements[k].pose == pytest.approx(_arc(start, v, omega, k * DT, sigma), abs=1e-9)
        # The body moves sideways at w = -sigma M (base_link y axis).
        assert measurements[k].lateral_speed == pytest.approx(-sigma * measurements[k].forward_speed, rel=1e-12)
        assert measurements[k].forward_speed == pytest.approx(v, rel=1e-12)


# --- (d) measurements are means over the last step ------------------------------------------------

def test_measurements_are_means_over_the_last_step():
    # An acceleration-limited start (speed changing within every step) under constant slip.
    limits = ActuatorLimits(max_wheel_accel=150.0)
    plant = _plant(limits=limits, field=_constant_slip(0.3, 0.1), max_substep=2.5e-3)
    measurements = _run(plant, lambda k: WheelSpeeds(20.0 + 5.0 * math.sin(0.3 * k), -15.0), 60)
    for prev, cur in zip(measurements, measurements[1:]):
        # Encoder speed = wheel-angle increment / dt, bit for bit.
        assert cur.encoder_left == (cur.wheel_angle_left - prev.wheel_angle_left) / DT
        assert cur.encoder_right == (cur.wheel_angle_right - prev.wheel_angle_right) / DT
        # Yaw rate = yaw increment / dt.
        assert cur.yaw_rate == (cur.pose.yaw - prev.pose.yaw) / DT
        # The mean of M = r (w_L (1 - s_L) + w_R (1 - s_R)) / 2 is linear in the mean wheel speeds,
        # and so is the mean yaw rate.
        v_left = R * 0.7 * cur.encoder_left
        v_right = R * 0.9 * cur.encoder_right
        assert cur.forward_speed == pytest.approx(0.5 * (v_left + v_right), abs=1e-12)
        assert cur.yaw_rate == pytest.approx((v_right - v_left) / B, abs=1e-11)
    # The ramp really was active: the first step's mean is 150 * 0.01 / 2 = 0.75 rad/s on both sides.
    assert measurements[1].encoder_left == pytest.approx(0.75, abs=1e-12)
    assert measurements[1].encoder_right == pytest.approx(-0.75, abs=1e-12)


def test_forward_speed_is_the_mean_displacement_rate_on_a_straight_line():
    limits = ActuatorLimits(max_wheel_accel=100.0)
    plant = _plant(limits=limits)
    measurements = _run(plant, WheelSpeeds(40.0, 40.0), 30)
    for prev, cur in zip(measurements, measurements[1:]):
        assert cur.forward_speed == pytest.approx((cur.pose.x - prev.pose.x) / DT, abs=1e-12)


# --- (e) actuator limits and lag -------------------------------------------------------------------

@pytest.mark.parametrize("max_substep", [1e-3, 0.03])
def test_acceleration_limit_ramps_the_wheels_from_rest(max_substep):
    # From rest towards 100 rad/s at 200 rad/s^2: w(t) = 200 t until t = 0.5 s, then 100.
    # Right side towards -50: w(t) = -200 t until 0.25 s. 30 ms steps put both ramp ends inside a step
    # (and with max_substep = 0.03 inside a sub-step).
    dt_ns = 30_000_000
    dt = 0.03
    plant = _plant(limits=ActuatorLimits(max_wheel_accel=200.0), max_substep=max_substep)
    measurements = _run(plant, WheelSpeeds(100.0, -50.0), 30, dt_ns=dt_ns)

    def angle(t, target):
        t_end = abs(target) / 200.0
        if t <= t_end:
            return math.copysign(100.0 * t * t, target)
        return math.copysign(100.0 * t_end * t_end, target) + target * (t - t_end)

    for k in range(1, 31):
        t0, t1 = (k - 1) * dt, k * dt
        m = measurements[k]
        assert m.wheel_angle_left == pytest.approx(angle(t1, 100.0), abs=1e-9)
        assert m.encoder_left == pytest.approx((angle(t1, 100.0) - angle(t0, 100.0)) / dt, abs=1e-9)
        assert m.encoder_right == pytest.approx((angle(t1, -50.0) - angle(t0, -50.0)) / dt, abs=1e-9)
    # Spot values: a full-ramp step is the mean of the line, 200 (t0 + t1) / 2; the step 0.48..0.51 s
    # holds the kink: (100 (0.5^2 - 0.48^2) + 100 * 0.01) / 0.03 = 98.667.
    assert measurements[1].encoder_left == pytest.approx(3.0, abs=1e-9)
    assert measurements[10].encoder_left == pytest.approx(57.0, abs=1e-9)
    assert measurements[17].encoder_left == pytest.approx(2.96 / 0.03, abs=1e-9)
    assert measurements[18].encoder_left == pytest.approx(100.0, abs=1e-9)
    # No slip: the yaw is r (phi_R - phi_L) / b exactly, even with the kink inside a sub-step.
    last = measurements[-1]
    assert last.pose.yaw == pytest.approx(R * (last.wheel_angle_right - last.wheel_angle_left) / B, abs=1e-10)


def test_speed_limit_clamps_the_command_per_side():
    plant = _plant(limits=ActuatorLimits(max_wheel_speed=40.0))
    m = plant.step(WheelSpeeds(100.0, -70.0), DT_NS)
    assert (m.encoder_left, m.encoder_right) == pytest.approx((40.0, -40.0), abs=1e-12)
    m = plant.step(WheelSpeeds(25.0, -70.0), DT_NS)
    assert (m.encoder_left, m.encoder_right) == pytest.approx((25.0, -40.0), abs=1e-12)
    # With an acceleration limit too the ramp ends at the clamped speed: 40 / 400 = 0.1 s.
    plant = _plant(limits=ActuatorLimits(max_wheel_speed=40.0, max_wheel_accel=400.0))
    measurements = _run(plant, WheelSpeeds(100.0, 0.0), 20)
    assert measurements[10].wheel_angle_left == pytest.approx(200.0 * 0.1**2, abs=1e-9)
    assert measurements[20].encoder_left == pytest.approx(40.0, abs=1e-12)


def test_motor_lag_is_the_first_order_exponential_response():
    # w(t) = 10 (1 - exp(-t / tau)), angle(t) = 10 (t - tau (1 - exp(-t / tau))), tau = 0.1 s.
    tau = 0.1
    plant = _plant(limits=ActuatorLimits(motor_time_constant=tau))
    measurements = _run(plant, WheelSpeeds(10.0, -4.0), 100)

    def angle(t, target):
        return target * (t - tau * (1.0 - math.exp(-t / tau)))

    for k in range(1, 101):
        t0, t1 = (k - 1) * DT, k * DT
        m = measurements[k]
        assert m.wheel_angle_left == pytest.approx(angle(t1, 10.0), abs=1e-12)
        assert m.encoder_left == pytest.approx((angle(t1, 10.0) - angle(t0, 10.0)) / DT, abs=1e-10)
        assert m.encoder_right == pytest.approx((angle(t1, -4.0) - angle(t0, -4.0)) / DT, abs=1e-10)
    # One microsecond step at t = tau reads the instantaneous speed 10 (1 - 1/e) = 6.32 rad/s.
    plant = _plant(limits=ActuatorLimits(motor_time_constant=tau))
    _run(plant, WheelSpeeds(10.0, -4.0), 10)
    m = plant.step(WheelSpeeds(10.0, -4.0), 1_000)
    assert m.encoder_left == pytest.approx(10.0 * (1.0 - math.exp(-1.0)), rel=1e-4)


def test_motor_lag_with_acceleration_cap_ramps_then_decays():
    # tau = 0.1 s, cap 200 rad/s^2, target 100: the lag asks (100 - w) / tau, above the cap until
    # w = 100 - 200 * 0.1 = 80 at t = 0.4 s; then w = 100 - 20 exp(-(t - 0.4) / tau).
    tau = 0.1
    plant = _plant(limits=ActuatorLimits(max_wheel_accel=200.0, motor_time_constant=tau))
    measurements = _run(plant, WheelSpeeds(100.0, 0.0), 30, dt_ns=30_000_000)

    def angle(t):
        if t <= 0.4:
            return 100.0 * t * t
        rest = t - 0.4
        return 16.0 + 100.0 * rest - 20.0 * tau * (1.0 - math.exp(-rest / tau))

    for k in range(1, 31):
        assert measurements[k].wheel_angle_left == pytest.approx(angle(k * 0.03), abs=1e-9)
        assert measurements[k].encoder_right == 0.0


# --- (f) convergence in the sub-step ------------------------------------------------------------------

def _final_pose(max_substep, limits, field, steps=1000):
    plant = _plant(limits=limits, field=field, max_substep=max_substep)
    touched = 0
    for k in range(steps):
        t = k * DT
        m = plant.step(WheelSpeeds(30.0 + 10.0 * math.sin(0.7 * t), 36.0 + 12.0 * math.cos(0.45 * t)), DT_NS)
        touched += m.true_slip.left > 0.0 or m.true_slip.right > 0.0
    return plant.true_pose, touched


def _pose_change(a, b):
    return max(abs(a.x - b.x), abs(a.y - b.y), abs(a.yaw - b.yaw))


def test_halving_the_substep_barely_moves_an_accelerating_slipping_run():
    # 10 s, a changing command, a 40 rad/s^2 cap (the wheels ramp for 0.9 s from rest and for a
    # fraction of every 10 ms step afterwards) and an oil patch with a 0.2 m rim that the robot
    # drives across. Measured: max |pose(1 ms) - pose(0.5 ms)| = 4.2e-7 (m or rad); tolerance 4e-6.
    # (The rate is ~2nd order here: the rim is only C1 and each ramp end is a kink.)
    limits = ActuatorLimits(max_wheel_speed=60.0, max_wheel_accel=40.0)
    patch = OilPatch(1.0, 0.6, 0.5, longitudinal=0.5, lateral=0.1, edge_width=0.2)
    field = SlipField(patches=(patch,))
    coarse, touched = _final_pose(1e-3, limits, field)
    fine, _ = _final_pose(5e-4, limits, field)
    assert 50 < touched < 900  # the run really crossed the patch, and left it again
    assert _pose_change(coarse, fine) < 4e-6


def _smooth_time_slip():
    # Motor lag 50 ms, time-only slip 0.2/0.1 +- 0.1 sine at 0.5 Hz and sigma 0.05; discontinuities
    # only at control-step boundaries, which are sub-step boundaries.
    field = SlipField(SlipSchedule(steps=(SlipStep(0.0, 0.2, 0.1, 0.05),),
                                   perturbation=Perturbation(0.0, 100.0, 0.1, 0.5, seed=3)))
    return ActuatorLimits(motor_time_constant=0.05), field


def _smooth_spatial_slip():
    # A patch whose rim is the whole patch (edge_width = 2 radius): coverage 0.5 (1 + cos(pi d / 3))
    # is smooth in the position for d < 3 m, and the run stays within 2.1 m of the centre (checked).
    patch = OilPatch(0.3, 0.6, 1.5, longitudinal=0.3, lateral=0.1, edge_width=3.0)
    return ActuatorLimits(motor_time_constant=0.05), SlipField(patches=(patch,))


def _slow_command(k):
    t = k * DT
    return WheelSpeeds(20.0 + 5.0 * math.sin(0.7 * t), 26.0 + 6.0 * math.cos(0.45 * t))


# Measured changes of the final pose for h = 10, 5, 2.5, 1.25 ms:
#   time-only slip: 4.4e-8, 2.7e-9, 1.7e-10 -> ratios 16.2, 16.1;
#   smooth spatial slip: 1.4e-8, 8.3e-10, 5.1e-11 -> ratios 16.5, 16.2 (4th order; a stage that
#   reused the mid-point slip at the third RK stage would show ratios of 4).
@pytest.mark.parametrize("case, command, finest", [
    (_smooth_time_slip, None, 1e-9),
    (_smooth_spatial_slip, _slow_command, 5e-10),
], ids=["time_slip", "spatial_slip"])
def test_substep_refinement_converges_at_high_order_for_a_smooth_case(case, command, finest):
    limits, field = case()
    poses = []
    for h in (1e-2, 5e-3, 2.5e-3, 1.25e-3):
        plant = _plant(limits=limits, field=field, max_substep=h)
        farthest = 0.0
        for k in range(1000):
            cmd = command(k) if command else WheelSpeeds(30.0 + 10.0 * math.sin(0.7 * k * DT),
                                                         36.0 + 12.0 * math.cos(0.45 * k * DT))
            plant.step(cmd, DT_NS)
            farthest = max(farthest, math.hypot(plant.true_pose.x - 0.3, plant.true_pose.y - 0.6))
        poses.append(plant.true_pose)
    if field.patches:
        assert farthest < 2.5  # never reaches the patch's outer edge at 3 m, where it is only C1
    changes = [_pose_change(a, b) for a, b in zip(poses, poses[1:])]
    assert changes[-1] < finest
    for bigger, smaller in zip(changes, changes[1:]):
        assert bigger / smaller > 8.0  # >= 3rd order


# --- (g) noise ------------------------------------------------------------------------------------------

NOISE = SensorNoise(position_std=0.01, yaw_std=0.02, speed_std=0.03, yaw_rate_std=0.04, encoder_std=0.5, seed=42)


def _noisy_run(noise, steps=50):
    plant = _plant(noise=noise, field=_constant_slip(0.1, 0.2, 0.05))
    return plant, _run(plant, lambda k: WheelSpeeds(10.0 + 0.1 * k, 20.0), steps)


def test_seeded_noise_is_reproducible_and_changes_with_the_seed():
    _, first = _noisy_run(NOISE)
    _, second = _noisy_run(NOISE)
    assert first == second
    _, other = _noisy_run(SensorNoise(position_std=0.01, yaw_std=0.02, speed_std=0.03, yaw_rate_std=0.04,
                                      encoder_std=0.5, seed=43))
    assert all(a.pose.x != b.pose.x for a, b in zip(first[1:], other[1:]))


def test_noise_perturbs_the_measurement_not_the_motion():
    noisy, noisy_measurements = _noisy_run(NOISE)
    clean, clean_measurements = _noisy_run(SensorNoise())
    assert noisy.true_pose == clean.true_pose
    assert noisy_measurements[-1].true_slip == clean_measurements[-1].true_slip
    assert noisy_measurements[-1].wheel_angle_left == clean_measurements[-1].wheel_angle_left
    assert noisy_measurements[-1].pose != clean_measurements[-1].pose


def test_zero_noise_gives_exact_measurements():
    plant, measurements = _noisy_run(SensorNoise(seed=99))
    assert measurements[-1].pose == plant.true_pose
    # Last command (14.9, 20): encoders exact; v = 0.05 (14.9 * 0.9 + 20 * 0.8) / 2 = 0.735250.
    assert measurements[-1].encoder_left == pytest.approx(14.9, abs=1e-12)
    assert measurements[-1].encoder_right == pytest.approx(20.0, abs=1e-12)
    assert measurements[-1].forward_speed == pytest.approx(0.73525, abs=1e-12)
    assert measurements[-1].lateral_speed == pytest.approx(-0.05 * 0.73525, abs=1e-12)


def test_noise_has_the_configured_standard_deviations():
    noise = SensorNoise(position_std=0.01, yaw_std=0.02, speed_std=0.03, yaw_rate_std=0.04, encoder_std=0.5, seed=7)
    plant = _plant(noise=noise, max_substep=DT)
    n = 2000
    errors = {"x": [], "yaw": [], "v": [], "omega": [], "enc": []}
    for _ in range(n):
        m = plant.step(WheelSpeeds(10.0, 12.0), DT_NS)
        truth = plant.true_pose
        errors["x"].append(m.pose.x - truth.x)
        errors["yaw"].append(m.pose.yaw - truth.yaw)
        errors["v"].append(m.forward_speed - 0.55)  # 0.05 * 22 / 2
        errors["omega"].append(m.yaw_rate - 0.5)  # 0.05 * 2 / 0.2
        errors["enc"].append(m.encoder_left - 10.0)
    # Sample std has relative spread 1/sqrt(2n) = 1.6 %: allow 10 %. Means within 5 sigma/sqrt(n).
    for key, std in (("x", 0.01), ("yaw", 0.02), ("v", 0.03), ("omega", 0.04), ("enc", 0.5)):
        values = errors[key]
        mean = sum(values) / n
        sample_std = math.sqrt(sum((e - mean) ** 2 for e in values) / (n - 1))
        assert sample_std == pytest.approx(std, rel=0.1), key
        assert abs(mean) < 5 * std / math.sqrt(n), key


# --- (h) bad input ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("command", [WheelSpeeds(math.nan, 0.0), WheelSpeeds(0.0, math.inf),
                                     WheelSpeeds(-math.inf, 1.0)])
def test_non_finite_command_is_rejected(command):
    plant = _plant()
    with pytest.raises(ValueError, match="wheel command must be finite"):
        plant.step(command, DT_NS)
    assert plant.time_ns == 0


@pytest.mark.parametrize("dt_ns", [0, -10_000_000])
def test_non_positive_step_is_rejected(dt_ns):
    with pytest.raises(ValueError, match="plant step must be positive"):
        _plant().step(WheelSpeeds(1.0, 1.0), dt_ns)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(max_wheel_speed=-1.0), "max_wheel_speed"),
        (dict(max_wheel_speed=0.0), "max_wheel_speed"),
        (dict(max_wheel_speed=math.nan), "max_wheel_speed"),
        (dict(max_wheel_speed=-math.inf), "max_wheel_speed"),
        (dict(max_wheel_accel=-5.0), "max_wheel_accel"),
        (dict(max_wheel_accel=math.nan), "max_wheel_accel"),
        (dict(motor_time_constant=-0.1), "motor_time_constant"),
        (dict(motor_time_constant=math.nan), "motor_time_constant"),
        (dict(motor_time_constant=math.inf), "motor_time_constant"),
    ],
)
def test_invalid_actuator_limits_are_rejected(kwargs, field):
    with pytest.raises(ValueError, match=field):
        ActuatorLimits(**kwargs)


@pytest.mark.parametrize("field", ["position_std", "yaw_std", "speed_std", "yaw_rate_std", "encoder_std"])
@pytest.mark.parametrize("value", [-0.1, math.nan, math.inf])
def test_invalid_noise_is_rejected(field, value):
    with pytest.raises(ValueError, match=f"noise {field}"):
        SensorNoise(**{field: value})


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(max_substep=0.0), "max_substep"),
        (dict(max_substep=-1e-3), "max_substep"),
        (dict(max_substep=math.nan), "max_substep"),
        (dict(initial_pose=Pose2D(math.nan, 0.0, 0.0)), "initial_pose"),
        (dict(initial_pose=Pose2D(0.0, 0.0, math.inf)), "initial_pose"),
    ],
)
def test_invalid_plant_config_is_rejected(kwargs, field):
    with pytest.raises(ValueError, match=field):
        PlantConfig(**kwargs)


# --- slip steps between and on sub-step boundaries ---------------------------------------------------

def test_a_slip_step_at_a_control_step_boundary_is_integrated_exactly():
    # Constant (30, 36) rad/s: omega = 0.05 * 6 / 0.2 = 1.5 rad/s, then 0.6 * 1.5 = 0.9 from t = 3 s
    # (a control-step and sub-step boundary). After 3.1 s: yaw = 1.5 * 3 + 0.9 * 0.1 = 4.59 rad exactly.
    # Observed with max_substep 1 ms: 4.5899 (error -1.0e-4 = -1e-3 * 0.6 / 6).
    plant = _plant(field=SlipField(SlipSchedule(steps=(SlipStep(3.0, 0.4, 0.4),))))
    _run(plant, WheelSpeeds(30.0, 36.0), 310)
    assert plant.true_pose.yaw == pytest.approx(4.59, abs=1e-9)


@pytest.mark.parametrize("step_time", [3.0037, 3.0055])
def test_a_slip_step_inside_a_sub_step_ends_that_sub_step(step_time):
    # The plant splits the sub-step at the jump, so yaw = 1.5 t_s + 0.9 (3.1 - t_s) exactly.
    plant = _plant(field=SlipField(SlipSchedule(steps=(SlipStep(step_time, 0.4, 0.4),))))
    _run(plant, WheelSpeeds(30.0, 36.0), 310)
    assert plant.true_pose.yaw == pytest.approx(1.5 * step_time + 0.9 * (3.1 - step_time), abs=1e-9)


@pytest.mark.parametrize("wl, wr, slip, yaw", [(30.0, 36.0, Slip(0.4, 0.1, 0.2), 0.7),
                                               (-5.0, 12.0, Slip(-0.3, 0.6, -0.1), -2.9)])
def test_an_rk4_substep_follows_the_kinematic_models_arc(wl, wr, slip, yaw):
    # Constant wheels and slip give a constant twist (Eq. 5) and, by Eq. 12, an exact arc:
    # x' = M (cos + sigma sin), y' = M (sin - sigma cos) with yaw = yaw0 + omega t. RK4's local
    # error over 1 ms is O(h^5), far below the tolerance; a wrong stage or sign is not.
    from wmr_slip_control.core.kinematics import forward_kinematics
    from wmr_slip_control.core.plant import rk4_substep

    geometry = SkidSteerGeometry()
    twist = forward_kinematics(WheelSpeeds(wl, wr), slip, geometry)
    h, x0, y0 = 1e-3, 1.5, -2.0
    x, y, end_yaw, forward, lateral = rk4_substep(
        x0, y0, yaw, 0.0, h, (wl, wl, wl), (wr, wr, wr), geometry.wheel_radius, geometry.track_width,
        lambda *_: slip, True, False)
    m, omega, sigma = twist.v, twist.omega, slip.sigma
    turned = yaw + omega * h
    d_sin, d_cos = math.sin(turned) - math.sin(yaw), math.cos(turned) - math.cos(yaw)
    assert end_yaw == pytest.approx(turned, abs=1e-15)
    assert x == pytest.approx(x0 + m / omega * (d_sin - sigma * d_cos), abs=1e-13)
    assert y == pytest.approx(y0 + m / omega * (-d_cos - sigma * d_sin), abs=1e-13)
    assert (forward, lateral) == pytest.approx((m * h, -sigma * m * h), rel=1e-14)
