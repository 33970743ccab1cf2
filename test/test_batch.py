"""The batch simulator (core/batch.py) against the scalar one (core/simulator.py), run by run.

One batch mixes every kind of difference the batch vectorises (gains, slip compensation,
reaching-step cap, slip steps and perturbation, oil patches, initial pose, noise and its seed,
trajectory parameters, wheel and actuator limits, motor lag) and the structural ones it groups by
(reaching law, fuzzy PID, observer discretisation, sub-step count). Runs are 3 s long (300
control steps) to keep the module near 20 s.
"""

import dataclasses
import functools
import math

import numpy as np
import pytest

from wmr_slip_control.core.batch import METRIC_COLUMNS, simulate_batch, structure_key
from wmr_slip_control.core.evaluation import evaluate_run, run_windows
from wmr_slip_control.core.gains import CONSISTENT_GAINS, PAPER_GAINS
from wmr_slip_control.core.geometry import Pose2D
from wmr_slip_control.core.limits import WheelCommandLimits
from wmr_slip_control.core.plant import ActuatorLimits, SensorNoise
from wmr_slip_control.core.simulator import COLUMNS, simulate
from wmr_slip_control.core.slip import OilPatch, Perturbation, SlipField, SlipSchedule, SlipStep
from wmr_slip_control.core.tracker import ControlDivergenceError
from wmr_slip_control.params.scenario import load_scenario

SECONDS = 3.0
POSE_COLUMNS = ("x", "y", "yaw", "true_x", "true_y", "true_yaw", "err_x", "err_y", "err_yaw")
POSE_TOLERANCE = 1e-9
COLUMN_TOLERANCE = 1e-7
"""numpy's exp, arctan, power and hypot differ from libm's in the last bit for some arguments
(sin, cos, sqrt and fmod agree), and the fractional reaching term |s|^B, whose slope is
unbounded at the surface, amplifies such a bit in the commands near the surface (measured: at
most 7e-8 rad/s on paper_sine over 10 s, 2e-10 rad on its heading; 0 on paper_circle)."""


def short(scenario, **changes):
    return dataclasses.replace(scenario, duration_ns=int(SECONDS * 1e9), **changes)


def with_controller(scenario, **changes):
    return dataclasses.replace(scenario, controller=dataclasses.replace(scenario.controller, **changes))


def with_plant(scenario, **changes):
    return dataclasses.replace(scenario, plant=dataclasses.replace(scenario.plant, **changes))


def with_limits(scenario, speed, accel):
    mapping = dataclasses.replace(scenario.controller.mapping, limits=WheelCommandLimits(speed, accel))
    return with_controller(with_plant(scenario, limits=ActuatorLimits(speed, accel)), mapping=mapping)


@functools.cache
def mixed_batch():
    circle = short(load_scenario("paper_circle"))
    # Slip that changes inside the 3 s: a step at 1.005 s (inside a plant sub-step) and a perturbation.
    early_slip = SlipField(SlipSchedule((SlipStep(1.0055, 0.3, 0.2, 0.05),), Perturbation(1.5, 2.5, 0.05, 2.0, 3)))
    scenarios = [
        circle,
        with_controller(circle, gains=dataclasses.replace(CONSISTENT_GAINS, mu21=9.0, n1=12.0)),
        with_controller(circle, gains=PAPER_GAINS, reaching_step_limit=0.5, lateral_gain=0.3),
        with_controller(circle, mapping=dataclasses.replace(circle.controller.mapping, slip_compensation=False)),
        dataclasses.replace(circle, slip=early_slip),
        dataclasses.replace(circle, slip=SlipField(SlipSchedule((SlipStep(0.5, 0.1, 0.1), SlipStep(2.0, 0.5, 0.3)),))),
        with_plant(circle, initial_pose=Pose2D(2.5, 0.5, 1.5)),
        with_plant(circle, noise=SensorNoise(position_std=1e-3, yaw_std=1e-3, speed_std=1e-2, encoder_std=0.1,
                                             seed=5)),
        with_plant(circle, noise=SensorNoise(position_std=1e-3, yaw_std=1e-3, seed=6)),
        dataclasses.replace(circle, trajectory=dataclasses.replace(circle.trajectory, speed=1.2, start_y=0.5)),
        with_limits(circle, 60.0, 300.0),
        with_limits(circle, math.inf, math.inf),
        with_plant(circle, limits=ActuatorLimits(150.0, 600.0, 0.02)),
        with_controller(circle, reaching_law="double_power"),
        with_controller(circle, reaching_law="exponential", gains=dataclasses.replace(CONSISTENT_GAINS, mu13=0.5)),
        with_controller(circle, kind="fuzzy_pid"),
        with_controller(with_plant(circle, initial_pose=Pose2D(2.2, 1.0, 1.8)), kind="fuzzy_pid"),
        with_plant(circle, max_substep=2.5e-3),
        with_controller(circle, reference_feedforward=True),
        short(load_scenario("oil_patch")),
        dataclasses.replace(short(load_scenario("oil_patch")),
                            slip=SlipField(patches=(OilPatch(3.5, 2.5, 0.6, 0.4, 0.1), OilPatch(1.0, 1.0, 0.3, 0.2)))),
        short(load_scenario("paper_sine")),
        short(load_scenario("paper_figure8_lateral")),
    ]
    return scenarios, simulate_batch(scenarios, keep_series=True)


def test_the_mixed_batch_covers_several_groups_and_several_runs_per_group():
    scenarios, _runs = mixed_batch()
    keys = [structure_key(s) for s in scenarios]
    assert len(set(keys)) >= 6
    assert max(keys.count(k) for k in keys) >= 10


@pytest.mark.parametrize("index", range(23))
def test_each_run_of_a_mixed_batch_equals_the_scalar_simulator(index):
    scenarios, runs = mixed_batch()
    run = runs[index]
    assert run.index == index and run.scenario is scenarios[index]
    try:
        expected = simulate(scenarios[index])
    except ControlDivergenceError as exc:
        # Ideal actuators at 100 Hz with the paper's initial error: the scalar run diverges too.
        assert run.diverged and f"diverged at t={run.diverged_at:.3f} s" in str(exc)
        expected = simulate(dataclasses.replace(scenarios[index], duration_ns=round(run.diverged_at * 1e9)))
    else:
        assert not run.diverged
    for column in COLUMNS:
        tolerance = POSE_TOLERANCE if column in POSE_COLUMNS else COLUMN_TOLERANCE
        np.testing.assert_allclose(run.result[column], expected[column], rtol=0.0, atol=tolerance, err_msg=column)


@pytest.mark.parametrize("index", [0, 4, 7, 15, 19])
def test_metrics_equal_the_scalar_evaluation(index):
    scenarios, runs = mixed_batch()
    series = simulate(scenarios[index]).series()
    expected = evaluate_run(series, run_windows(series, SECONDS))
    assert runs[index].metrics.keys() == expected.keys()
    assert runs[index].metrics["windows"].keys() == expected["windows"].keys()
    flat_ours, flat_theirs = _flatten(runs[index].metrics), _flatten(expected)
    assert flat_ours.keys() == flat_theirs.keys()
    for key, value in flat_theirs.items():
        if value is None or isinstance(value, int):
            assert flat_ours[key] == value, key
        else:
            assert flat_ours[key] == pytest.approx(value, rel=1e-6, abs=1e-9), key


def _flatten(value, prefix=""):
    if isinstance(value, dict):
        return {k: v for key, item in value.items() for k, v in _flatten(item, f"{prefix}{key}.").items()}
    if isinstance(value, list):
        return {k: v for i, item in enumerate(value) for k, v in _flatten(item, f"{prefix}{i}.").items()}
    return {prefix.rstrip("."): value}


def test_without_series_a_run_keeps_only_its_metrics_and_chunks_change_nothing():
    scenarios, runs = mixed_batch()
    chunked = simulate_batch(scenarios[:8], chunk_size=3)
    assert [r.index for r in chunked] == list(range(8))
    assert all(r.result is None for r in chunked)
    assert [r.metrics for r in chunked] == [r.metrics for r in runs[:8]]


def test_saturation_is_flagged_per_run():
    _scenarios, runs = mixed_batch()
    # Tighter limits saturate longer at the start.
    assert runs[0].saturated and runs[10].saturated
    assert runs[10].metrics["saturated_share"] > runs[0].metrics["saturated_share"] > 0.0


def test_the_first_zero_command_is_not_saturation():
    # Without limits only the start rule's zero command is marked in the series; the run is not flagged.
    unlimited = with_limits(short(load_scenario("paper_circle")), math.inf, math.inf)
    (batched,) = simulate_batch([unlimited], keep_series=True)
    assert batched.result is not None and batched.result["saturated"][0] == 1.0
    assert not batched.result["saturated"][1:].any() and not batched.saturated
    tight = with_limits(short(load_scenario("paper_circle")), 20.0, 50.0)
    assert simulate_batch([tight])[0].saturated


def test_a_diverging_run_is_flagged_and_leaves_the_others_of_its_batch_unchanged():
    circle = short(load_scenario("paper_circle"))
    explicit = dataclasses.replace(circle.observer, discretisation="explicit")
    stable = dataclasses.replace(circle, observer=explicit)
    # The explicit form diverges once dt * linear_gain > 2 (docs/observer.md); here 0.01 * 5000 = 50.
    diverging = dataclasses.replace(circle, observer=dataclasses.replace(explicit, linear_gain=5000.0))
    with pytest.raises(ControlDivergenceError, match="diverged at t=") as raised:
        simulate(diverging)
    runs = simulate_batch([stable, diverging, stable], keep_series=True)
    assert structure_key(stable) == structure_key(diverging)
    assert [r.diverged for r in runs] == [False, True, False]
    assert runs[1].metrics is None and "observer" in runs[1].reason
    assert f"diverged at t={runs[1].diverged_at:.3f} s" in str(raised.value)
    assert runs[1].result["t"].size == round(runs[1].diverged_at * 100)
    expected = simulate(stable)
    for run in (runs[0], runs[2]):
        for column in METRIC_COLUMNS:
            np.testing.assert_allclose(run.result[column], expected[column], rtol=0.0, atol=POSE_TOLERANCE)


def test_an_unusable_trajectory_is_flagged_for_its_run_only():
    circle = short(load_scenario("paper_circle"))
    # A line reference has omega_r = 0 everywhere; a zero speed makes its heading undefined.
    broken = dataclasses.replace(circle, trajectory=dataclasses.replace(circle.trajectory, yaw_rate=0.0))
    runs = simulate_batch([circle, broken])
    assert [r.diverged for r in runs] == [False, True]
    assert "yaw_rate" in runs[1].reason and runs[1].diverged_at == 0.0
    assert runs[0].metrics == simulate_batch([circle])[0].metrics


def test_an_empty_batch_and_a_bad_chunk_size():
    assert simulate_batch([]) == []
    with pytest.raises(ValueError, match="chunk_size must be at least 1"):
        simulate_batch([short(load_scenario("paper_circle"))], chunk_size=0)


def test_a_physics_plant_run_goes_through_the_scalar_simulator_beside_a_batch():
    physics = dataclasses.replace(load_scenario("oil_patch_physics"), duration_ns=int(1e9))
    circle = short(load_scenario("paper_circle"))
    runs = simulate_batch([physics, circle], keep_series=True)
    assert [r.index for r in runs] == [0, 1] and not runs[0].diverged
    expected = simulate(physics)
    np.testing.assert_array_equal(runs[0].result["x"], expected["x"])
    series = expected.series()
    assert runs[0].metrics == evaluate_run(series, run_windows(series, 1.0))


def test_without_metrics_and_series_only_the_flags_are_kept():
    scenarios, runs = mixed_batch()
    bare = simulate_batch(scenarios[:12], evaluate=False)
    assert all(r.metrics is None and r.result is None for r in bare)
    assert [(r.diverged, r.diverged_at, r.saturated) for r in bare] == [
        (r.diverged, r.diverged_at, r.saturated) for r in runs[:12]]
