"""Batch simulator throughput, scalar simulator overhead and batch memory, as ratios measured in
this process.

Run: ``.venv/bin/python benchmarks/bench_batch.py [--quick]`` (or ``make bench``).

1. Batch against scalar: 1,000 runs of ``paper_circle`` (40 s, 100 Hz control, 1 kHz plant
   sub-steps) that differ in their gains, initial pose and slip, per run, against the scalar
   simulator's run of the same scenario; with and without the metrics of every run
   (``evaluate_run``, which the scalar figure then includes too).
2. Scalar simulator against a minimal plain-Python loop of the same equations (below, written
   apart: no objects, no checks, every state in a local), 40 s at 1 kHz as the issue measured
   it; the loop's trajectory is checked against the simulator's first.
3. Peak memory (tracemalloc) of 10,000 runs streamed through ``iterate_batch`` keeping only the
   metrics, against 1,000: bounded by the chunk, not by the number of runs.

Times are CPU seconds of this process (``time.process_time``), so that the other processes of
a shared machine do not enter the ratios; numpy runs single-threaded here. The two sides of a
ratio run alternately, and the ratio is the median of the pairs' (see :func:`paired`): the
machine's speed drifts by tens of percent over the minutes a benchmark takes. ``--quick``
shrinks every count by ten (a smoke run, not the figures).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import time
import tracemalloc

import numpy as np

from wmr_slip_control.core.batch import BatchRun, iterate_batch, simulate_batch
from wmr_slip_control.core.evaluation import evaluate_run, run_windows
from wmr_slip_control.core.geometry import Pose2D
from wmr_slip_control.core.simulator import Scenario, simulate
from wmr_slip_control.core.slip import SlipField, SlipSchedule, SlipStep
from wmr_slip_control.params.scenario import load_scenario

BATCH_RUNS = 1_000
MEMORY_RUNS = 10_000


def varied(base: Scenario, count: int, seed: int = 1) -> list[Scenario]:
    """``count`` variants of ``base``: sliding-mode gains, initial pose and slip step drawn at random."""
    rng = np.random.default_rng(seed)
    pose = base.plant.initial_pose
    perturbation = base.slip.schedule.perturbation
    runs = []
    for _ in range(count):
        gains = dataclasses.replace(base.controller.gains, mu21=float(rng.uniform(5.0, 9.0)),
                                    mu11=float(rng.uniform(4.0, 8.0)), n1=float(rng.uniform(12.0, 20.0)))
        slip = SlipField(SlipSchedule((SlipStep(20.0, *map(float, rng.uniform(0.2, 0.5, 2))),), perturbation))
        start = Pose2D(pose.x + float(rng.normal(0.0, 0.1)), pose.y + float(rng.normal(0.0, 0.1)),
                       pose.yaw + float(rng.normal(0.0, 0.1)))
        runs.append(dataclasses.replace(base, controller=dataclasses.replace(base.controller, gains=gains),
                                        plant=dataclasses.replace(base.plant, initial_pose=start), slip=slip))
    return runs


def cpu_time(action) -> float:
    start = time.process_time()
    action()
    return time.process_time() - start


def paired(numerator, denominator, repeats: int) -> tuple[float, float, list[float]]:
    """Times ``numerator`` and ``denominator`` alternately ``repeats`` times: the best time of
    each and the ratio numerator / denominator of every pair. A shared machine's speed drifts
    over minutes; the two halves of a pair see the same machine, so the pairs' ratios vary less
    than the ratio of two separate bests."""
    tops, bottoms = [], []
    for _ in range(repeats):
        tops.append(cpu_time(numerator))
        bottoms.append(cpu_time(denominator))
    return min(tops), min(bottoms), [top / bottom for top, bottom in zip(tops, bottoms, strict=True)]


def ratio_text(ratios: list[float], scale: float = 1.0) -> str:
    """The median of the pairs' ratios and their range."""
    values = sorted(r * scale for r in ratios)
    digits = 0 if values[0] >= 10.0 else 1
    return f"{statistics.median(values):.{digits}f} ({values[0]:.{digits}f}-{values[-1]:.{digits}f})"


def evaluated(scenario: Scenario) -> None:
    series = simulate(scenario).series()
    evaluate_run(series, run_windows(series, scenario.duration_ns / 1e9))


# ----------------------------------------------------------------------------- the minimal loop


def minimal_loop(scenario: Scenario) -> list[tuple[float, ...]]:
    """The closed loop of ``paper_circle`` (circle reference, implicit observer, variable-exponent
    sliding mode, acceleration-limited wheels without lag, one slip step and one perturbation,
    one plant sub-step per control step, the events on the control grid) in plain Python: the
    equations of core/, none of its structure. Returns rows (t, x, y, yaw, left and right
    command, s_L and s_R estimates) for the trajectory check."""
    ref, plant, obs, ctl = scenario.trajectory, scenario.plant, scenario.observer, scenario.controller
    g = ctl.gains
    r, b = plant.geometry.wheel_radius, plant.geometry.track_width
    max_speed, accel = plant.limits.max_wheel_speed, plant.limits.max_wheel_accel
    cmd_max_speed, cmd_accel = ctl.mapping.limits.max_wheel_speed, ctl.mapping.limits.max_wheel_accel
    min_traction = ctl.mapping.min_traction
    (step,) = scenario.slip.schedule.steps
    pert = scenario.slip.schedule.perturbation
    assert pert is not None
    # Reference circle.
    radius = ref.speed / abs(ref.yaw_rate)
    turn = math.copysign(1.0, ref.yaw_rate)
    cx = ref.start_x - turn * radius * math.sin(ref.start_yaw)
    cy = ref.start_y + turn * radius * math.cos(ref.start_yaw)
    phase = math.atan2(ref.start_y - cy, ref.start_x - cx)
    w_r = ref.yaw_rate
    heading = math.atan2(radius * w_r * math.cos(phase), -radius * w_r * math.sin(phase))
    two_pi = 2.0 * math.pi
    # Observer constants.
    k_yaw = obs.gain_margin * (2.0 * r / b) * (1.0 - obs.slip_min)
    margin_sigma = obs.gain_margin * obs.sigma_max
    l2, tc = obs.linear_gain, obs.filter_time_constant
    b_2r, two_r_b = b / (2.0 * r), 2.0 * r / b
    x, y, yaw = plant.initial_pose
    speed_l = speed_r = angle_l = angle_r = 0.0
    period_ns = scenario.control_period_ns
    dt = period_ns / 1e9
    n1, n2 = g.n1, g.n2
    rows = []
    # Initial measurement and observer start.
    m_x, m_y, m_yaw, m_fwd, m_enc_l, m_enc_r = x, y, yaw, 0.0, 0.0, 0.0
    e_r = e_l = yaw
    e_x, e_y = x, y
    f_ur, f_wr, f_ul, f_wl, f_lat, f_m = two_r_b * m_enc_r, m_enc_r, -two_r_b * m_enc_l, m_enc_l, 0.0, m_fwd
    s_l = s_r = sigma = 0.0
    last_yaw = yaw
    prev_l = prev_r = 0.0
    for k in range(scenario.steps):
        t = k * period_ns / 1e9
        # Reference.
        a = phase + w_r * t
        ca, sa = math.cos(a), math.sin(a)
        rx, ry = cx + radius * ca, cy + radius * sa
        dx, dy = -radius * w_r * sa, radius * w_r * ca
        ddx, ddy = -radius * w_r * w_r * ca, -radius * w_r * w_r * sa
        tangent = math.atan2(dy, dx)
        turned = math.fmod(tangent - heading + math.pi, two_pi)
        heading += (turned + two_pi if turned <= 0.0 else turned) - math.pi
        speed_sq = dx * dx + dy * dy
        v_r, omega_r = math.sqrt(speed_sq), (dx * ddy - dy * ddx) / speed_sq
        # Observer.
        if k > 0:
            step_dt = period_ns * 1e-9
            turn_yaw = math.fmod(m_yaw - last_yaw + math.pi, two_pi)
            mid = last_yaw + 0.5 * ((turn_yaw + two_pi if turn_yaw <= 0.0 else turn_yaw) - math.pi)
            c, s = math.cos(mid), math.sin(mid)
            gain_r = k_yaw * abs(m_enc_r) + obs.yaw_gain_floor
            gain_l = k_yaw * abs(m_enc_l) + obs.yaw_gain_floor
            gain_p = margin_sigma * abs(m_fwd) + obs.position_gain_floor
            rate = 2.0 * m_fwd / b
            injections = []
            estimates = []
            for estimate, measured, model, gain, angular in ((e_r, m_yaw, -rate, gain_r, True),
                                                             (e_l, m_yaw, rate, gain_l, True),
                                                             (e_x, m_x, m_fwd * c, gain_p, False),
                                                             (e_y, m_y, m_fwd * s, gain_p, False)):
                predicted = estimate + step_dt * model
                innovation = measured - predicted
                if angular:
                    wrapped = math.fmod(innovation + math.pi, two_pi)
                    innovation = (wrapped + two_pi if wrapped <= 0.0 else wrapped) - math.pi
                layer = step_dt * gain
                residual = 0.0 if abs(innovation) <= layer else (
                    (innovation - math.copysign(layer, innovation)) / (1.0 + step_dt * l2))
                injection = (innovation - residual) / step_dt
                injections.append(injection)
                estimates.append(predicted + step_dt * injection)
            e_r, e_l, e_x, e_y = estimates
            u_r, u_l, u_x, u_y = injections
            fa = step_dt / (tc + step_dt)
            f_ur += fa * (u_r - f_ur)
            f_wr += fa * (m_enc_r - f_wr)
            f_ul += fa * (u_l - f_ul)
            f_wl += fa * (m_enc_l - f_wl)
            f_lat += fa * (u_x * s - u_y * c - f_lat)
            f_m += fa * (m_fwd - f_m)
            if abs(f_wr) >= obs.min_wheel_speed:
                s_r = min(max(1.0 - b_2r * f_ur / f_wr, obs.slip_min), obs.slip_max)
            if abs(f_wl) >= obs.min_wheel_speed:
                s_l = min(max(1.0 + b_2r * f_ul / f_wl, obs.slip_min), obs.slip_max)
            if abs(f_m) >= obs.min_forward_speed:
                sigma = min(max(f_lat / f_m, -obs.sigma_max), obs.sigma_max)
        last_yaw = m_yaw
        # Tracker: sideslip reference, error (Eq. 29), surfaces, law (Eq. 38-39).
        yaw_ref, v_ref = heading + math.atan(sigma), v_r / math.sqrt(1.0 + sigma * sigma)
        ex_w, ey_w = rx - m_x, ry - m_y
        c, s = math.cos(m_yaw), math.sin(m_yaw)
        x_e = (c + sigma * s) * ex_w + (s - sigma * c) * ey_w
        y_e = (-s + sigma * c) * ex_w + (c + sigma * s) * ey_w
        wrapped = math.fmod(yaw_ref - m_yaw + math.pi, two_pi)
        theta_e = (wrapped + two_pi if wrapped <= 0.0 else wrapped) - math.pi
        s5 = n1 * x_e - n2 * omega_r * y_e
        reach = []
        for surface, mu1, mu2, mu3, exponent in ((theta_e, g.mu11, g.mu12, g.mu13, g.lambda1),
                                                 (s5, g.mu21, g.mu22, g.mu23, g.lambda2)):
            magnitude = abs(surface)
            variable = magnitude ** exponent if magnitude >= 1.0 else magnitude
            reach.append(mu1 * surface + math.copysign(mu2 * variable, surface)
                         + math.copysign(mu3 * magnitude ** g.B, surface))
        lateral = 1.0 + sigma * sigma
        omega = omega_r + reach[0]
        v = v_ref + y_e * omega_r / lateral + (n2 * omega_r * omega_r * x_e + reach[1]) / (n1 * lateral)
        if k == 0:
            cmd_l = cmd_r = 0.0
        else:
            # Eq. 35, then the speed and acceleration limits keeping the curvature.
            t_l, t_r = max(1.0 - s_l, min_traction), max(1.0 - s_r, min_traction)
            cmd_l = (v - 0.5 * b * omega) / (r * t_l)
            cmd_r = (v + 0.5 * b * omega) / (r * t_r)
            peak = max(abs(cmd_l), abs(cmd_r))
            if peak > cmd_max_speed:
                cmd_l, cmd_r = cmd_l * (cmd_max_speed / peak), cmd_r * (cmd_max_speed / peak)
            max_step = cmd_accel * dt
            if abs(cmd_l - prev_l) > max_step or abs(cmd_r - prev_r) > max_step:
                low, high = 0.0, 1.0
                for value, previous in ((cmd_l, prev_l), (cmd_r, prev_r)):
                    if value != 0.0:
                        lo, hi = (previous - max_step) / value, (previous + max_step) / value
                        low, high = max(low, min(lo, hi)), min(high, max(lo, hi))
                if low <= high:
                    cmd_l, cmd_r = cmd_l * high, cmd_r * high
                else:
                    mu = min(1.0, *(max_step / abs(c_ - p_) for c_, p_ in ((cmd_l, prev_l), (cmd_r, prev_r))
                                    if c_ != p_))
                    cmd_l, cmd_r = prev_l + mu * (cmd_l - prev_l), prev_r + mu * (cmd_r - prev_r)
        prev_l, prev_r = cmd_l, cmd_r
        rows.append((t, m_x, m_y, m_yaw, x, y, yaw, rx, ry, heading, v_r, omega_r, m_fwd, cmd_l, cmd_r, x_e, y_e,
                     theta_e, s5, v, omega, s_l, s_r, sigma))
        # Plant: one RK4 sub-step with the wheels' closed-form ramp and the Simpson mid-point speed.
        h = dt
        wheels = []
        for speed, command in ((speed_l, min(max(cmd_l, -max_speed), max_speed)),
                               (speed_r, min(max(cmd_r, -max_speed), max_speed))):
            gap = command - speed
            if gap == 0.0:
                end, travel = speed, speed * h
            else:
                ramp_end = min(abs(gap) / accel, h)
                rate = math.copysign(accel, gap)
                end = speed + rate * ramp_end
                travel = speed * ramp_end + 0.5 * rate * ramp_end * ramp_end + end * (h - ramp_end)
            wheels.append((speed, (6.0 * travel / h - speed - end) * 0.25, end, travel))
        (wl0, wlm, wl1, tl), (wr0, wrm, wr1, tr) = wheels
        stage_slips = []
        for time_at, before in ((t, False), (t + 0.5 * h, False), (t + h, True)):
            on = time_at > step.time if before else time_at >= step.time
            sl, sr = (step.left, step.right) if on else (0.0, 0.0)
            inside = pert.start < time_at <= pert.end if before else pert.start <= time_at < pert.end
            if inside:
                arg = 2.0 * math.pi * pert.frequency * (time_at - pert.start)
                sl += pert.amplitude * math.sin(arg + pert.phases[0])
                sr += pert.amplitude * math.sin(arg + pert.phases[1])
            stage_slips.append((sl, sr))
        ks = []
        stage_yaw = yaw
        # The slip depends on time alone here, so the stages' positions are not needed.
        for index, (wl, wr, (sl, sr)) in enumerate(((wl0, wr0, stage_slips[0]), (wlm, wrm, stage_slips[1]),
                                                    (wlm, wrm, stage_slips[1]), (wl1, wr1, stage_slips[2]))):
            if index:
                stage_yaw = yaw + (h if index == 3 else 0.5 * h) * ks[-1][2]
            v_left, v_right = r * wl * (1.0 - sl), r * wr * (1.0 - sr)
            forward = 0.5 * (v_left + v_right)
            ks.append((forward * math.cos(stage_yaw), forward * math.sin(stage_yaw), (v_right - v_left) / b, forward))
        k1, k2, k3, k4 = ks
        sixth = h / 6.0
        x += sixth * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0])
        y += sixth * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1])
        yaw_before = yaw
        yaw += sixth * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2])
        m_fwd = sixth * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3]) / dt
        speed_l, speed_r = wl1, wr1
        angle_l += tl
        angle_r += tr
        m_x, m_y, m_yaw, m_enc_l, m_enc_r = x, y, yaw, tl / dt, tr / dt
        _yaw_rate = (yaw - yaw_before) / dt
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="ten times fewer runs (a smoke run)")
    args = parser.parse_args()
    scale = 10 if args.quick else 1
    base = load_scenario("paper_circle")
    batch = varied(base, BATCH_RUNS // scale)

    # 1. Batch against scalar, per run; each batch in a pair follows a scalar run.
    n = len(batch)
    scalar, bare, bare_ratios = paired(lambda: simulate(base), lambda: simulate_batch(batch, evaluate=False), 3)
    runs: list[BatchRun] = []
    scalar_evaluated, with_metrics, metric_ratios = paired(
        lambda: evaluated(base), lambda: runs.__setitem__(slice(None), simulate_batch(batch)), 3)
    diverged = sum(run.diverged for run in runs)
    print(f"## Batch: {n} runs of {base.name}, {base.duration_ns / 1e9:g} s at "
          f"{1e9 / base.control_period_ns:g} Hz, {base.plant.max_substep * 1e3:g} ms plant sub-steps "
          f"({diverged} diverged)\n")
    print("| | best CPU s per run | scalar / batch per run: median of 3 pairs (range) |")
    print("|---|---|---|")
    print(f"| scalar simulate | {scalar:.3f} | |")
    print(f"| scalar simulate + evaluate_run | {scalar_evaluated:.3f} | |")
    print(f"| batch, simulation only (evaluate=False) | {bare / n:.4f} | {ratio_text(bare_ratios, n)} |")
    print(f"| batch, with every run's metrics | {with_metrics / n:.4f} | {ratio_text(metric_ratios, n)} |")

    # 2. Scalar against the minimal loop, 40 s at 1 kHz.
    fast = dataclasses.replace(base, control_period_ns=1_000_000)
    reference = simulate(fast)
    rows = np.array(minimal_loop(fast))
    deviation = max(float(np.max(np.abs(rows[:, i] - reference[name]))) for i, name in ((1, "x"), (2, "y"), (3, "yaw")))
    simulator, loop, loop_ratios = paired(lambda: simulate(fast), lambda: minimal_loop(fast), 5)
    print(f"\n## Scalar simulator against a minimal loop: {fast.name}, {fast.duration_ns / 1e9:g} s at 1 kHz "
          f"({fast.steps} steps; the loop's pose differs from the simulator's by at most {deviation:.1e})\n")
    print("| | best CPU s | x minimal loop: median of 5 pairs (range) |")
    print("|---|---|---|")
    print(f"| minimal loop | {loop:.3f} | 1 |")
    print(f"| scalar simulate | {simulator:.3f} | {ratio_text(loop_ratios)} |")

    # 3. Memory: streamed metrics only, the peak for many runs against that for fewer.
    few, many = varied(base, MEMORY_RUNS // 10 // scale, 2), varied(base, MEMORY_RUNS // scale, 3)
    peaks = []
    for scenarios in (few, many):
        tracemalloc.start()
        count = sum(1 for _ in iterate_batch(scenarios))
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
        assert count == len(scenarios)
    print("\n## Memory (tracemalloc peak, metrics only, default chunks)\n")
    print("| runs | peak MB |")
    print("|---|---|")
    for scenarios, peak in zip((few, many), peaks):
        print(f"| {len(scenarios)} | {peak / 1e6:.0f} |")
    print(f"\n{len(many)} runs need {peaks[1] / peaks[0]:.2f} x the peak of {len(few)}.")


if __name__ == "__main__":
    main()
