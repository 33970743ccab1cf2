"""Closed-loop offline simulation of the shipped scenarios (core/simulator.py).

Runs are shortened with ``dataclasses.replace(scenario, duration_ns=...)`` and cached per
(scenario, duration), so the whole module costs about 3 s. The tolerances below were measured
on these runs (values in the comments) and leave a margin of 3-10x.
"""

import dataclasses
import functools

import numpy as np
import pytest

from wmr_slip_control.core.kinematics import Slip
from wmr_slip_control.core.limits import LimitReport
from wmr_slip_control.core.simulator import COLUMNS, SimulationResult, simulate, simulation_row
from wmr_slip_control.core.tracker import ControlDivergenceError, tracker_output
from wmr_slip_control.core.trajectories import ReferenceSample
from wmr_slip_control.params.scenario import load_scenario
from wmr_slip_control.tools.paper import variant_of

S = 1_000_000_000


@functools.cache
def run(name, seconds):
    return simulate(dataclasses.replace(load_scenario(name), duration_ns=int(seconds * S)))


def window(result, start, end):
    t = result["t"]
    return (t >= start) & (t < end)


def mean_abs(result, column, start, end):
    return float(np.abs(result[column][window(result, start, end)]).mean())


def rmse(result, column, start, end):
    values = result[column][window(result, start, end)]
    return float(np.sqrt(np.mean(values * values)))


# ----------------------------------------------------------------------------- (a) convergence


@pytest.mark.parametrize("name, position_tolerance, heading_tolerance", [
    # measured mean |x_e|, |y_e|, |theta_e| over 15-20 s:
    ("paper_circle", 1e-4, 1e-4),           # 6.7e-6 m, 4.2e-9 m, 2.6e-5 rad
    ("paper_sine", 6e-3, 1e-4),             # 8.4e-4 m, 2.0e-3 m, 1.2e-5 rad
    ("paper_figure8_lateral", 2e-2, 3e-4),  # 1.8e-3 m, 7.0e-3 m, 5.7e-5 rad
])
def test_closed_loop_converges_from_the_papers_initial_error(name, position_tolerance, heading_tolerance):
    result = run(name, 20)
    # The paper's initial error: the robot is 1 rad ahead of the reference heading
    # (theta_e = theta_r - theta = -1) and about 1 m away.
    assert result["err_yaw"][0] == pytest.approx(-1.0, abs=1e-9)
    assert np.hypot(result["err_x"][0], result["err_y"][0]) == pytest.approx(1.0, abs=0.01)
    assert mean_abs(result, "err_x", 15, 20) < position_tolerance
    assert mean_abs(result, "err_y", 15, 20) < position_tolerance
    assert mean_abs(result, "err_yaw", 15, 20) < heading_tolerance


# ----------------------------------------------------------------------------- (b) known limitation


def test_known_limitation_papers_law_leaves_the_figure8_lateral_offset_uncorrected():
    # The figure 8 starts where omega_r = 0; the paper's law acts on y_e only through omega_r, so
    # the initial lateral offset (y_e(0) = -0.99 m) is never removed (measured: |y_e| >= 0.97 m
    # over 15-20 s, mean 1.11 m), while the lateral extension removes it (mean 7e-3 m).
    plain = run("paper_figure8", 20)
    assert plain["ref_omega"][0] == pytest.approx(0.0, abs=1e-12)
    assert abs(plain["err_y"][0]) > 0.9
    assert np.abs(plain["err_y"][window(plain, 15, 20)]).min() > 0.5
    # The heading itself converges: the offset is structural, not a divergence.
    assert mean_abs(plain, "err_yaw", 15, 20) < 1e-3
    assert mean_abs(run("paper_figure8_lateral", 20), "err_y", 15, 20) < 0.02


# ----------------------------------------------------------------------------- (c) compensation


@pytest.mark.parametrize("column", ["err_x", "err_y", "err_theta"])
def test_slip_compensation_cuts_the_post_onset_rmse_by_more_than_twenty_times(column):
    # Slip 0.4 on both sides from 20 s. Measured RMSE over 20-32 s with / without compensation:
    # x_e 2.2e-3 / 9.9e-2 m (44x), y_e 5.6e-5 / 1.7e-2 m (310x), theta_e 1.5e-3 / 6.7e-2 rad (45x).
    column = column.replace("theta", "yaw")
    compensated = rmse(run("paper_circle", 32), column, 20, 32)
    uncompensated = rmse(run("baseline_no_compensation", 32), column, 20, 32)
    assert uncompensated > 20.0 * compensated
    assert compensated < 5e-3


def test_both_runs_see_the_same_slip_and_differ_only_after_it():
    compensated = run("paper_circle", 32)
    uncompensated = run("baseline_no_compensation", 32)
    np.testing.assert_array_equal(compensated["true_left"], uncompensated["true_left"])
    assert compensated["true_left"][window(compensated, 20, 32)].min() == 0.4
    # Before the onset there is no slip to compensate. The longitudinal estimates stay at zero
    # (measured <= 1e-12); sigma_hat is not exactly zero while the wheel speeds change fast in the
    # saturated transient (measured max 2.5e-3 over 1-5 s, at 1.3 s, while the wheels ramp up from
    # rest at the acceleration limit; below 1e-6 over 5-20 s: the X/Y channels model the mean heading
    # by the mid-step heading), so the two runs differ by up to 0.032 m (measured, at 1.6 s).
    before = window(compensated, 0, 20)
    assert np.abs(compensated["est_left"][before]).max() < 1e-10
    assert np.abs(compensated["est_right"][before]).max() < 1e-10
    assert np.abs(compensated["est_sigma"][before]).max() < 5e-3
    assert np.abs(compensated["est_sigma"][window(compensated, 5, 20)]).max() < 1e-6
    assert np.abs(compensated["x"][before] - uncompensated["x"][before]).max() < 0.05
    assert np.abs(compensated["x"][window(compensated, 10, 20)] - uncompensated["x"][window(compensated, 10, 20)]
                  ).max() < 1e-3


# ----------------------------------------------------------------------------- (d) determinism


@pytest.mark.parametrize("name, seconds", [("oil_patch", 10), ("paper_circle", 5)])
def test_two_runs_of_the_same_scenario_are_identical(name, seconds):
    # oil_patch has seeded sensor noise, an oil patch and motor limits.
    scenario = dataclasses.replace(load_scenario(name), duration_ns=int(seconds * S))
    first, second = simulate(scenario), simulate(scenario)
    assert list(first.data) == list(COLUMNS)
    for column in COLUMNS:
        assert np.array_equal(first[column], second[column]), column


def test_a_shorter_run_is_a_prefix_of_a_longer_one():
    short, long = run("paper_circle", 20), run("paper_circle", 32)
    assert short["t"].size == 2000 and long["t"].size == 3200
    for column in COLUMNS:
        assert np.array_equal(short[column], long[column][:2000]), column


# ----------------------------------------------------------------------------- (e) observer


def test_observer_tracks_the_true_slip_after_onset_on_the_circle():
    # Measured RMSE of estimate - truth over 21-32 s: s_L 1.6e-10, s_R 1.6e-10, sigma 8.0e-8.
    result = run("paper_circle", 32)
    span = window(result, 21, 32)
    for estimate, truth, tolerance in (("est_left", "true_left", 1e-6), ("est_right", "true_right", 1e-6),
                                       ("est_sigma", "true_sigma", 1e-5)):
        error = result[estimate][span] - result[truth][span]
        assert np.sqrt(np.mean(error * error)) < tolerance, estimate
    assert result["true_left"][span].min() == 0.4
    # Before the onset the estimate is zero to the same accuracy.
    assert np.abs(result["est_left"][window(result, 1, 20)]).max() < 1e-6


# ----------------------------------------------------------------------------- (f) ideal variant


def ideal(period_ns):
    base = variant_of(load_scenario("paper_circle"), "consistent", "ideal")
    return dataclasses.replace(base, control_period_ns=period_ns, duration_ns=5 * S)


def test_ideal_variant_at_1khz_diverges_with_a_clear_message():
    scenario = ideal(1_000_000)
    assert np.isinf(scenario.plant.limits.max_wheel_speed)
    with pytest.raises(ControlDivergenceError,
                       match=r"paper_circle: the closed loop diverged at t=0\.0\d\d s .*"
                             r"at this control rate these gains need saturated actuators"):
        simulate(scenario)


def test_ideal_variant_at_2khz_converges():
    # Measured max over 4-5 s: |x_e| 8.4e-3 m, |y_e| 6.4e-3 m, |theta_e| 6.3e-8 rad.
    result = simulate(ideal(500_000))
    assert result["t"].size == 10_000
    # Step 0 holds zero (a tracker's first command, core.tracker.CommandHistory); nothing after it saturates.
    assert result["saturated"][0] == 1.0 and result["saturated"][1:].max() == 0.0
    late = window(result, 4, 5)
    assert np.abs(result["err_x"][late]).max() < 0.02
    assert np.abs(result["err_y"][late]).max() < 0.02
    assert np.abs(result["err_yaw"][late]).max() < 1e-4


# ----------------------------------------------------------------------------- (g) series


def test_series_gives_the_documented_keys_and_values():
    result = run("paper_circle", 20)
    assert isinstance(result, SimulationResult)
    series = result.series()
    assert series.t is result["t"]
    assert set(series.tracking) == {"x_e", "y_e", "theta_e", "v", "omega"}
    assert set(series.estimate) == set(series.truth) == {"s_L", "s_R", "alpha"}
    assert set(series.commands) == {"left", "right"}
    np.testing.assert_array_equal(series.tracking["x_e"], result["err_x"])
    np.testing.assert_array_equal(series.tracking["theta_e"], result["err_yaw"])
    np.testing.assert_array_equal(series.tracking["v"], result["v"] - result["ref_v"])
    np.testing.assert_array_equal(series.tracking["omega"], result["omega"] - result["ref_omega"])
    np.testing.assert_array_equal(series.estimate["alpha"], np.arctan(result["est_sigma"]))
    np.testing.assert_array_equal(series.truth["s_R"], result["true_right"])
    np.testing.assert_array_equal(series.commands["left"], result["cmd_left"])
    np.testing.assert_array_equal(series.saturated, result["saturated"])


def test_time_column_is_the_control_grid():
    result = run("paper_circle", 20)
    np.testing.assert_allclose(result["t"], np.arange(2000) * 0.01, atol=1e-12)
    assert set(np.unique(result["saturated"])) <= {0.0, 1.0}


# ----------------------------------------------------------------------------- (h) row layout


def test_columns_are_the_documented_ones_in_order():
    # Readers (plots, the paper tool, saved tables) depend on these names and this order.
    assert COLUMNS == (
        "t", "x", "y", "yaw", "true_x", "true_y", "true_yaw",
        "ref_x", "ref_y", "ref_yaw", "ref_v", "ref_omega",
        "v", "omega",
        "err_x", "err_y", "err_yaw", "s4", "s5",
        "cmd_left", "cmd_right", "cmd_v", "cmd_omega", "demanded_v", "demanded_omega", "saturated",
        "est_left", "est_right", "est_sigma", "true_left", "true_right", "true_sigma",
    )


@pytest.mark.parametrize("saturated", [1.0, 0.0])
def test_simulation_row_puts_every_value_under_its_column(saturated):
    # Every input value is distinct, so a swapped group or field shows as a wrong column. The
    # tracker's values are placed by their record's fields (tracker_output), which the nodes read.
    measured = (1.0, 2.0, 3.0, 4.0, -1.0, 5.0, -2.0, -3.0)
    truth = (20.0, 21.0, 22.0, 6.0, 7.0, 8.0)
    tracked = (15.0, 16.0, 17.0, 18.0, 19.0, 9.0, 10.0, 11.0, 12.0, 13.0, 14.0, saturated)
    out = tracker_output(tracked, Slip(-6.0, -7.0, -8.0), LimitReport(0.5 if saturated else 1.0, 1.0, True))
    assert out.wheels == (9.0, 10.0) and out.twist == (11.0, 12.0) and out.demanded == (13.0, 14.0)
    assert out.error == (15.0, 16.0, 17.0) and out.surfaces == (18.0, 19.0)
    row = simulation_row(0.25, measured, truth, ReferenceSample(23.0, 24.0, 25.0, 26.0, 27.0), tracked,
                         (28.0, 29.0, 30.0))
    assert all(type(value) is float for value in row)
    assert dict(zip(COLUMNS, row, strict=True)) == {
        "t": 0.25, "x": 1.0, "y": 2.0, "yaw": 3.0, "true_x": 20.0, "true_y": 21.0, "true_yaw": 22.0,
        "ref_x": 23.0, "ref_y": 24.0, "ref_yaw": 25.0, "ref_v": 26.0, "ref_omega": 27.0,
        "v": 4.0, "omega": 5.0,
        "err_x": out.error.x, "err_y": out.error.y, "err_yaw": out.error.yaw, "s4": 18.0, "s5": 19.0,
        "cmd_left": out.wheels.left, "cmd_right": out.wheels.right, "cmd_v": out.twist.v, "cmd_omega": out.twist.omega,
        "demanded_v": out.demanded.v, "demanded_omega": out.demanded.omega, "saturated": float(out.limits.saturated),
        "est_left": 28.0, "est_right": 29.0, "est_sigma": 30.0,
        "true_left": 6.0, "true_right": 7.0, "true_sigma": 8.0,
    }
