"""Response metrics (core/metrics.py) and run evaluation (core/evaluation.py) on synthetic
signals with known answers."""

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wmr_slip_control.core.evaluation import TRACKING_VARIABLES, RunSeries, evaluate_run
from wmr_slip_control.core.metrics import (
    Window,
    change_episodes,
    chattering_index,
    join_episodes,
    response_metrics,
    rms,
    settling_after,
)

DT = 1e-3
T = np.arange(10_000) * DT  # [0, 10) s, exact multiples of dt
WHOLE = Window("whole", 0.0, 10.0)
TAU = 0.5


# ----------------------------------------------------------------------------- exponential decay


def test_exponential_decay_settles_at_tau_ln_20_without_oscillation_or_overshoot():
    # band = max(0.05 * 1, 0.01) = 0.05; |e| = exp(-t/tau) <= 0.05 from t = tau ln 20 = 0.7489 s on.
    e = np.exp(-T / TAU)
    m = response_metrics(T, e, WHOLE, band_floor=0.01)
    assert m.band == pytest.approx(0.05)
    assert m.adjust_time == pytest.approx(TAU * math.log(20.0), abs=DT)
    assert m.oscillations == 0
    assert m.overshoot == 0.0
    assert m.max_after_settling <= 0.05
    assert m.max_after_settling == pytest.approx(0.05, abs=0.05 * DT / TAU)


def test_exponential_decay_rmse_equals_the_analytic_integral():
    # (1/T) int_0^T e0^2 exp(-2t/tau) dt = e0^2 tau (1 - exp(-2T/tau)) / (2T); the samples are a
    # left Riemann sum, which is the geometric series below (exact) and the integral to dt/(2 tau).
    e0 = 2.0
    e = e0 * np.exp(-T / TAU)
    m = response_metrics(T, e, WHOLE, band_floor=0.01)
    integral = e0 * math.sqrt(TAU * (1.0 - math.exp(-2.0 * 10.0 / TAU)) / (2.0 * 10.0))
    assert integral == pytest.approx(0.316227766, abs=1e-9)
    assert m.rmse == pytest.approx(integral, rel=2e-3)
    q = math.exp(-2.0 * DT / TAU)
    geometric = e0 * math.sqrt((1.0 - q ** T.size) / (1.0 - q) / T.size)
    assert m.rmse == pytest.approx(geometric, rel=1e-12)


def test_negative_decay_gives_the_same_adjust_time():
    m = response_metrics(T, -3.0 * np.exp(-T / TAU), WHOLE, band_floor=0.01)
    assert m.adjust_time == pytest.approx(TAU * math.log(20.0), abs=DT)
    assert m.oscillations == 0 and m.overshoot == 0.0
    assert m.band == pytest.approx(0.15)


def test_band_floor_dominates_for_a_small_initial_error():
    # e0 = 0.1: 5 % is 0.005 < floor 0.01, so band = 0.01 = e0 / 10 and adjust time = tau ln 10.
    m = response_metrics(T, 0.1 * np.exp(-T / TAU), WHOLE, band_floor=0.01)
    assert m.band == 0.01
    assert m.adjust_time == pytest.approx(TAU * math.log(10.0), abs=DT)


def test_band_fraction_is_a_parameter():
    # 2 % band: tau ln 50.
    m = response_metrics(T, np.exp(-T / TAU), WHOLE, band_floor=0.001, band_fraction=0.02)
    assert m.adjust_time == pytest.approx(TAU * math.log(50.0), abs=DT)


# ----------------------------------------------------------------------------- damped oscillation


def test_damped_oscillation_counts_band_crossing_sign_changes_and_the_first_negative_peak():
    # e = exp(-t) cos(5t). Extrema where tan(5t) = -1/5: t_k = (k pi - atan(0.2)) / 5, with
    # |e(t_k)| = exp(-t_k) * 5 / sqrt(26): 0.5442, 0.2903, 0.1549, 0.0826 (k = 1..4) are outside the
    # band 0.05, 0.0441 (k = 5) is inside: lobes 0..4 alternate in sign -> 4 sign changes.
    # Overshoot = the first negative peak, 0.5441938.
    w, tau = 5.0, 1.0
    e = np.exp(-T / tau) * np.cos(w * T)
    m = response_metrics(T, e, WHOLE, band_floor=0.01)
    assert m.oscillations == 4
    t1 = (math.pi - math.atan(1.0 / (w * tau))) / w
    first_negative_peak = math.exp(-t1 / tau) * w * tau / math.sqrt(1.0 + (w * tau) ** 2)
    assert first_negative_peak == pytest.approx(0.5441938382, abs=1e-9)
    assert m.overshoot == pytest.approx(first_negative_peak, rel=1e-5)
    # It settles within lobe 4 (peak at t_4 = 2.474 s) before lobe 5 (t_5 = 3.102 s).
    t4 = (4 * math.pi - math.atan(0.2)) / w
    assert t4 < m.adjust_time < (4.5 * math.pi) / w


def test_overshoot_of_a_signal_starting_negative_is_its_largest_positive_value():
    e = -np.exp(-T) * np.cos(5.0 * T)
    m = response_metrics(T, e, WHOLE, band_floor=0.01)
    assert m.oscillations == 4
    assert m.overshoot == pytest.approx(0.5441938382, rel=1e-5)


# ----------------------------------------------------------------------------- edge cases


def test_a_signal_that_never_settles_has_nan_adjust_time():
    e = 1.0 + 0.5 * np.sin(T)
    m = response_metrics(T, e, WHOLE, band_floor=0.01)
    assert math.isnan(m.adjust_time)
    assert math.isnan(m.max_after_settling)
    assert m.rmse > 0.5


def test_a_signal_that_leaves_the_band_at_the_last_sample_did_not_settle():
    e = np.exp(-T / TAU)
    e[-1] = 1.0
    assert math.isnan(response_metrics(T, e, WHOLE, band_floor=0.01).adjust_time)


def test_a_signal_inside_the_band_has_zero_adjust_time():
    # |e| <= 0.004 < floor 0.01 everywhere.
    e = 0.004 * np.cos(3.0 * T)
    m = response_metrics(T, e, WHOLE, band_floor=0.01)
    assert m.adjust_time == 0.0
    assert m.oscillations == 0
    assert m.overshoot == 0.0
    assert m.max_after_settling == pytest.approx(0.004)
    # mean of cos^2(w t) over [0, T] = 1/2 + sin(2 w T) / (4 w T), w T = 30 (not whole periods).
    assert m.rmse == pytest.approx(0.004 * math.sqrt(0.5 + math.sin(60.0) / 120.0), rel=1e-3)


def test_window_selects_samples_in_start_inclusive_end_exclusive():
    # Garbage before 5 s, a decay from 5 s on, a spike exactly at 9 s (the window's end).
    e = np.where(T < 5.0, 3.0 * np.sin(5.0 * T), np.exp(-(T - 5.0) / TAU))
    spike = int(round(9.0 / DT))
    e[spike] = 10.0
    window = Window("after", T[5000], T[spike])
    m = response_metrics(T, e, window, band_floor=0.01)
    assert m.band == pytest.approx(0.05)
    assert m.adjust_time == pytest.approx(TAU * math.log(20.0), abs=DT)
    assert m.oscillations == 0 and m.overshoot == 0.0
    # One sample later the spike is inside: the signal ends outside its band.
    later = Window("after", T[5000], T[spike + 1])
    assert math.isnan(response_metrics(T, e, later, band_floor=0.01).adjust_time)


# ----------------------------------------------------------------------------- chattering


def test_chattering_index_of_a_constant_and_of_a_ramp_is_zero():
    assert chattering_index(np.full(500, 7.3)) == 0.0
    assert chattering_index(3.0 + 2.5 * T) == pytest.approx(0.0, abs=1e-12)


def test_chattering_index_of_an_alternating_command_is_four_times_its_amplitude():
    # second difference of +-A: A - 2(-A) + A = 4A in magnitude at every sample.
    amplitude = 1.7
    command = amplitude * (-1.0) ** np.arange(1000)
    assert chattering_index(command) == pytest.approx(4.0 * amplitude, rel=1e-12)
    assert chattering_index(command + 20.0 + 0.3 * T[:1000]) == pytest.approx(4.0 * amplitude, rel=1e-9)


def test_chattering_index_of_a_smooth_command_is_its_curvature_times_dt_squared():
    # u = sin(t): second difference ~ -sin(t) dt^2, RMS ~ dt^2 / sqrt(2) over whole periods.
    t = np.arange(int(2 * math.pi * 100 / 0.01)) * 0.01
    assert chattering_index(np.sin(t)) == pytest.approx(1e-4 / math.sqrt(2.0), rel=1e-3)


def test_chattering_index_needs_three_samples():
    assert chattering_index(np.array([1.0, -1.0])) == 0.0


def test_rms_of_an_empty_array_is_nan():
    assert math.isnan(rms(np.array([])))
    assert rms(np.array([3.0, -4.0])) == pytest.approx(math.sqrt(12.5))


# ----------------------------------------------------------------------------- slip settling


def first_order_estimate(t, truth, tau):
    """Exact first-order response of an estimate to a piecewise-constant truth."""
    estimate = np.zeros_like(truth)
    for k in range(1, t.size):
        a = 1.0 - math.exp(-(t[k] - t[k - 1]) / tau)
        estimate[k] = estimate[k - 1] + a * (truth[k] - estimate[k - 1])
    return estimate


def test_change_episodes_and_settling_of_a_first_order_estimate():
    # Truth 0 -> 0.4 at 1 s -> 0.1 at 3 s; estimate first order with tau = 0.05 s, band 0.02:
    # settling tau ln(0.4 / 0.02) = tau ln 20 after the first step, and
    # tau ln(|e(3) - 0.1| / 0.02) with e(3) = 0.4 (1 - exp(-2 / tau)) ~ 0.4 after the second.
    tau = 0.05
    truth = np.where(T < 1.0, 0.0, np.where(T < 3.0, 0.4, 0.1))
    estimate = first_order_estimate(T, truth, tau)
    episodes = change_episodes(T, [truth])
    assert episodes == [(1.0, 1.0), (3.0, 3.0)]
    settling = settling_after(T, estimate, truth, [(1.0, 3.0), (3.0, math.inf)], 0.02)
    assert settling[0] == pytest.approx(tau * math.log(20.0), abs=DT)
    gap = estimate[int(round(3.0 / DT)) - 1] - 0.1
    assert settling[1] == pytest.approx(tau * math.log(gap / 0.02), abs=DT)
    assert settling[1] == pytest.approx(tau * math.log(15.0), abs=DT)


def test_change_episodes_ignore_changes_below_the_tolerance():
    truth = np.where(T < 1.0, 0.0, 0.015)
    assert change_episodes(T, [truth], tolerance=0.02) == []


def test_a_continuous_perturbation_is_one_episode_and_separate_steps_are_separate():
    # A step at 1 s, then a sine from 2 s to 3 s: samples change continuously inside it.
    sine = np.where((T >= 2.0) & (T < 3.0), 0.05 * np.sin(2 * np.pi * (T - 2.0) + 0.3), 0.0)
    truth = np.where(T < 1.0, 0.0, 0.4) + sine
    episodes = change_episodes(T, [truth])
    assert episodes[0] == (1.0, 1.0)
    assert episodes[1][0] == pytest.approx(2.0) and episodes[1][1] == pytest.approx(3.0)
    assert len(episodes) == 2


@settings(max_examples=200, deadline=None, derandomize=True, database=None)
@given(steps=st.lists(st.integers(1, 40), min_size=1, max_size=60),
       changes=st.lists(st.booleans(), min_size=60, max_size=60))
def test_change_episodes_join_the_changed_samples_as_join_episodes_does(steps, changes):
    # Uneven sample spacing (1 to 40 ms, so gaps on both sides of EPISODE_GAP) and any pattern
    # of changes: the vectorised grouping is join_episodes' of the changed samples' times.
    t = np.cumsum(np.array(steps, dtype=float) * 0.005)
    signal = np.cumsum(np.where(changes[:t.size], 1.0, 0.0))
    changed = np.abs(np.diff(signal)) > 1e-6
    expected = join_episodes([(float(time), float(time)) for time in t[1:][changed]])
    assert change_episodes(t, [signal]) == expected


def test_evaluate_run_names_a_series_whose_length_differs_from_the_times():
    series = RunSeries(t=T, tracking={"x_e": np.zeros(T.size - 1)}, estimate={}, truth={}, commands={})
    with pytest.raises(ValueError, match="time and x_e shapes differ"):
        evaluate_run(series, (WHOLE,))


def test_settling_is_nan_when_the_estimate_never_gets_there():
    truth = np.where(T < 1.0, 0.0, 0.4)
    estimate = np.zeros_like(truth)
    assert all(math.isnan(s) for s in settling_after(T, estimate, truth, [(1.0, math.inf)], 0.02))
    # ... and 0 when it is already there.
    assert settling_after(T, truth, truth, [(1.0, math.inf)], 0.02) == [0.0]


# ----------------------------------------------------------------------------- evaluate_run


def synthetic_series():
    t = np.arange(1000) * 0.01  # [0, 10) s at 100 Hz
    decay = np.exp(-t / TAU)
    truth = np.where(t < 1.0, 0.0, 0.4)
    burst = (t >= 3.0) & (t < 4.0)
    truth_right = np.where(burst, 0.2 + 0.05 * (-1.0) ** np.arange(t.size), truth)
    saturated = np.zeros(t.size)
    saturated[:250] = 1.0
    return RunSeries(
        t=t,
        tracking={"x_e": decay, "y_e": np.ones_like(t), "theta_e": -0.5 * decay, "v": 0.1 * decay,
                  "omega": np.zeros_like(t)},
        estimate={"s_L": first_order_estimate(t, truth, 0.05), "s_R": truth_right.copy(),
                  "alpha": np.zeros_like(t)},
        truth={"s_L": truth, "s_R": truth_right, "alpha": np.zeros_like(t)},
        commands={"left": np.full(t.size, 3.0), "right": 2.0 * (-1.0) ** np.arange(t.size)},
        saturated=saturated,
    )


def test_evaluate_run_returns_the_documented_layout():
    windows = (Window("transient", 0.0, 5.0), Window("rest", 5.0, 10.0), Window("empty", 20.0, 30.0))
    result = evaluate_run(synthetic_series(), windows)
    assert set(result) == {"windows", "slip_settling", "chattering_index", "saturated_share"}
    assert list(result["windows"]) == ["transient", "rest"]  # a window without samples is left out
    entry = result["windows"]["transient"]
    assert set(entry) == {"start", "end", "tracking", "slip"}
    assert (entry["start"], entry["end"]) == (0.0, 5.0)
    assert list(entry["tracking"]) == [name for name, _unit, _floor in TRACKING_VARIABLES]
    for metrics in entry["tracking"].values():
        assert set(metrics) == {"adjust_time", "oscillations", "overshoot", "rmse", "max_after_settling", "band"}
    x_e = entry["tracking"]["x_e"]
    assert x_e["adjust_time"] == pytest.approx(TAU * math.log(20.0), abs=0.01)
    assert x_e["oscillations"] == 0 and x_e["band"] == pytest.approx(0.05)
    # v starts at 0.1: 5 % is 0.005 < its floor 0.02 -> band 0.02, adjust tau ln 5.
    assert entry["tracking"]["v"]["band"] == 0.02
    assert entry["tracking"]["v"]["adjust_time"] == pytest.approx(TAU * math.log(5.0), abs=0.01)
    assert entry["tracking"]["omega"]["adjust_time"] == 0.0
    assert set(entry["slip"]) == {"s_L", "s_R", "alpha"}
    assert set(entry["slip"]["s_L"]) == {"rmse", "max"}
    assert entry["slip"]["s_R"] == {"rmse": 0.0, "max": 0.0}
    # Largest error at the step's first sample: 0.4 - 0.4 (1 - exp(-0.01 / 0.05)) = 0.4 exp(-0.2).
    assert entry["slip"]["s_L"]["max"] == pytest.approx(0.4 * math.exp(-0.01 / 0.05), rel=1e-9)
    assert result["chattering_index"] == {"left": 0.0, "right": pytest.approx(8.0)}
    assert result["saturated_share"] == 0.25
    json.dumps(result, allow_nan=False)  # JSON-ready: no NaN anywhere


def test_evaluate_run_gives_none_for_did_not_settle():
    result = evaluate_run(synthetic_series(), (Window("transient", 0.0, 5.0),))
    y_e = result["windows"]["transient"]["tracking"]["y_e"]
    assert y_e["adjust_time"] is None
    assert y_e["max_after_settling"] is None
    assert y_e["rmse"] == pytest.approx(1.0)


def test_evaluate_run_starts_one_settling_interval_per_burst_of_changes():
    # s_L: one step at 1 s. s_R: the step at 1 s, then a burst of +-0.05 flips (every sample a
    # change) from 3 s to 4 s, which is one episode. Episodes are those of the true slip as a
    # whole, so every variable is timed from the same ones; settling counts from an episode's end.
    settling = evaluate_run(synthetic_series(), (Window("whole", 0.0, 10.0),))["slip_settling"]
    for name in ("s_L", "s_R", "alpha"):
        assert [e["change_at"] for e in settling[name]] == [1.0, 3.0]
    # The burst ends with the jump back to 0.4 at the 4.0 s sample.
    assert settling["s_R"][1]["settled_from"] == pytest.approx(4.0)
    assert settling["s_L"][0]["settling_time"] == pytest.approx(0.05 * math.log(20.0), abs=0.01)
    assert settling["s_L"][1]["settling_time"] == 0.0
    assert settling["alpha"][0]["settling_time"] == 0.0


def test_evaluate_run_skips_missing_variables():
    series = synthetic_series()
    series.tracking = {"x_e": series.tracking["x_e"]}
    series.estimate = {}
    series.saturated = None
    result = evaluate_run(series, (Window("whole", 0.0, 10.0),))
    assert list(result["windows"]["whole"]["tracking"]) == ["x_e"]
    assert result["windows"]["whole"]["slip"] == {}
    assert result["slip_settling"] == {}
    assert result["saturated_share"] is None


# ----------------------------------------------------------------------------- errors


def test_mismatched_shapes_raise():
    with pytest.raises(ValueError, match="time and signal shapes differ"):
        response_metrics(T, np.zeros(T.size - 1), WHOLE, band_floor=0.01)


def test_a_window_without_samples_raises():
    with pytest.raises(ValueError, match=r"window 'late' \[20.0, 30.0\) holds no samples"):
        response_metrics(T, np.zeros_like(T), Window("late", 20.0, 30.0), band_floor=0.01)


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_samples_in_the_window_raise(bad):
    e = np.exp(-T)
    e[1234] = bad
    with pytest.raises(ValueError, match="non-finite samples in window 'whole'"):
        response_metrics(T, e, WHOLE, band_floor=0.01)
    # Outside the window they are not looked at.
    assert response_metrics(T, e, Window("late", 2.0, 10.0), band_floor=0.01).oscillations == 0
