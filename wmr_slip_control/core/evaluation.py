"""Evaluation of a run's time series, for every tool that evaluates: ``wmr_paper`` (offline runs),
``wmr_evaluate`` (bags) and sweeps. One home for each rule, so that the same run gives the same
numbers whichever tool looks at it:

* the windows, from the changes of the true slip (:func:`change_windows`, :func:`slip_windows`);
* the per-sample tracking errors in the paper's frame (:func:`tracking_errors`, the tracker's own
  Eq. 29) and angle differences (:func:`angle_differences`, wrapped like every angle here);
* the saturation share of recorded commands (:func:`saturated_samples`);
* the paper's indicators per variable and window, slip estimation error, chattering
  (:func:`evaluate_run`; the definitions are in :mod:`.metrics`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .geometry import Pose2D, wrap_angle
from .limits import WheelCommandLimits
from .metrics import (
    FloatArray,
    Window,
    change_episodes,
    chattering_index,
    rms,
    settling_after,
    window_mask,
    windowed_response,
)
from .tracker import sideslip_reference, tracking_error
from .trajectories import ReferenceSample

TRACKING_VARIABLES = (
    # name, unit, band floor
    ("x_e", "m", 0.01),
    ("y_e", "m", 0.01),
    ("theta_e", "rad", 0.01),
    ("v", "m/s", 0.02),
    ("omega", "rad/s", 0.02),
)
"""The five variables of the paper's tables; v and omega are deviations from v_r and omega_r."""

SLIP_VARIABLES = (("s_L", ""), ("s_R", ""), ("alpha", "rad"))
SLIP_SETTLING_BAND = 0.02
"""An estimate has settled once it stays within this of the truth."""


PERTURBATION_MIN_DURATION = 0.5
"""A later change of the true slip that goes on this long (s) is a perturbation, not a step."""
WINDOW_AFTER_PERTURBATION = 2.0
"""Seconds after a perturbation's end that still belong to its window, to see the recovery."""
CROSS_CHECK_TOLERANCE = 1e-6
"""Largest difference (m, rad) between recorded and recomputed errors that counts as agreement."""


def slip_episodes(t: FloatArray, *truth: FloatArray) -> list[tuple[float, float]]:
    """The intervals in which the true slip changes (:func:`~.metrics.change_episodes`)."""
    return change_episodes(t, truth)


def change_windows(start: float, end: float,
                   episodes: Sequence[tuple[float, float]] | None) -> tuple[Window, ...]:
    """The evaluation windows of a run over ``[start, end)`` whose true slip changes in
    ``episodes`` ((first changed sample, last) in time order; those not strictly inside the run
    are ignored; ``None`` when the true slip is not known):

    ``transient``
        from the start to the first change;
    ``after_onset``
        from the first change to the next;
    ``perturbation`` (``perturbation_<k>`` for the k-th)
        a later change that goes on for at least :data:`PERTURBATION_MIN_DURATION`, up to
        :data:`WINDOW_AFTER_PERTURBATION` after its end or the next change, whichever is first
        (the paper's 32-35 s perturbation: [32, 37) s);
    ``change_<k>``
        a later, shorter change (a step, a wheel crossing an oil patch's rim), up to the next;
    ``whole``
        the run.

    Without the true slip only ``whole``; empty windows are left out.
    """
    windows = []
    if episodes is not None:
        inside = [(first, last) for first, last in episodes if start < first < end]
        boundaries = [first for first, _last in inside] + [end]
        windows.append(Window("transient", start, boundaries[0]))
        perturbations = 0
        for k, ((first, last), following) in enumerate(zip(inside, boundaries[1:])):
            if k == 0:
                windows.append(Window("after_onset", first, following))
            elif last - first >= PERTURBATION_MIN_DURATION:
                perturbations += 1
                name = "perturbation" if perturbations == 1 else f"perturbation_{perturbations}"
                windows.append(Window(name, first, min(following, last + WINDOW_AFTER_PERTURBATION)))
            else:
                windows.append(Window(f"change_{k + 1}", first, following))
    windows.append(Window("whole", start, end))
    return tuple(w for w in windows if w.end > w.start)


def slip_windows(truth_t: FloatArray | None, truth: Sequence[FloatArray], start: float,
                 end: float) -> tuple[Window, ...]:
    """:func:`change_windows` of a run over ``[start, end)`` from its true slip sampled at
    ``truth_t`` (s_L, s_R and alpha; ``truth_t`` ``None``: not known)."""
    return change_windows(start, end, None if truth_t is None else slip_episodes(truth_t, *truth))


def run_windows(series: RunSeries, end: float) -> tuple[Window, ...]:
    """The windows of a run's series up to ``end`` (its duration: the last sample plus a step)."""
    truth = [series.truth[name] for name, _unit in SLIP_VARIABLES if name in series.truth]
    return slip_windows(series.t if truth else None, truth, float(series.t[0]), end)


def angle_differences(a: FloatArray, b: FloatArray) -> FloatArray:
    """``a - b`` wrapped to (-pi, pi] per sample, with :func:`~.geometry.wrap_angle`."""
    return np.fromiter((wrap_angle(float(d)) for d in np.subtract(a, b)), dtype=np.float64, count=np.size(a))


def tracking_errors(pose: dict[str, FloatArray], reference: dict[str, FloatArray],
                    sigma: FloatArray) -> FloatArray:
    """Per sample (rows), x_e, y_e, theta_e of Eq. 29 for the measured pose (``x``, ``y``,
    ``yaw``) against the reference (``x``, ``y``, ``yaw``, ``v``, ``omega``) in the tracker's
    sideslip form for the lateral slip ``sigma``: what the tracker itself computes."""
    errors = np.empty((sigma.size, 3))
    for i in range(sigma.size):
        s = float(sigma[i])
        sample = ReferenceSample(reference["x"][i], reference["y"][i], reference["yaw"][i],
                                 reference["v"][i], reference["omega"][i])
        errors[i] = tracking_error(Pose2D(pose["x"][i], pose["y"][i], pose["yaw"][i]),
                                   sideslip_reference(sample, s), s)
    return errors


def compare_errors(t: FloatArray, errors: FloatArray, recorded_t: FloatArray,
                   recorded: FloatArray) -> dict[str, Any]:
    """The largest differences between ``errors`` (rows x_e, y_e, theta_e at ``t``) and
    ``recorded`` ones at equal stamps (to the nanosecond): ``{"samples"}``, and when there are
    any ``{"max_difference": {x_e, y_e, theta_e}, "agrees"}`` (all within
    :data:`CROSS_CHECK_TOLERANCE`)."""
    common, ours, theirs = np.intersect1d(np.round(t * 1e9).astype(np.int64),
                                          np.round(recorded_t * 1e9).astype(np.int64), return_indices=True)
    if common.size == 0:
        return {"samples": 0}
    diff = {"x_e": float(np.max(np.abs(errors[ours, 0] - recorded[theirs, 0]))),
            "y_e": float(np.max(np.abs(errors[ours, 1] - recorded[theirs, 1]))),
            "theta_e": float(np.max(np.abs(angle_differences(errors[ours, 2], recorded[theirs, 2]))))}
    return {"samples": int(common.size), "max_difference": diff,
            "agrees": all(v <= CROSS_CHECK_TOLERANCE for v in diff.values())}


def saturated_samples(t: FloatArray, left: FloatArray, right: FloatArray,
                      limits: WheelCommandLimits) -> FloatArray:
    """1.0 where a recorded wheel command (rad/s, at ``t``) sits at the speed limit, or changed
    from the previous one by the acceleration limit (how :mod:`.limits` leaves a command it
    limited), else 0.0. The first command has no previous one to be compared with."""
    peak = np.maximum(np.abs(left), np.abs(right))
    at_speed = (peak >= limits.max_wheel_speed * (1.0 - 1e-9) if math.isfinite(limits.max_wheel_speed)
                else np.zeros(left.shape, bool))
    at_accel = np.zeros(left.shape, bool)
    if math.isfinite(limits.max_wheel_accel) and left.size > 1:
        change = np.maximum(np.abs(np.diff(left)), np.abs(np.diff(right)))
        at_accel[1:] = change >= limits.max_wheel_accel * np.diff(t) * (1.0 - 1e-6)
    return (at_speed | at_accel).astype(np.float64)


@dataclass
class RunSeries:
    """Time series of one run, sampled at the control steps.

    ``tracking`` maps each :data:`TRACKING_VARIABLES` name to its deviation; ``estimate`` and
    ``truth`` map ``s_L``, ``s_R`` and ``alpha`` to values (either may be empty when the run
    lacks them); ``commands`` holds the left and right wheel commands (rad/s); ``saturated``
    is 1.0 where the tracker limited its command.
    """

    t: FloatArray
    tracking: dict[str, FloatArray]
    estimate: dict[str, FloatArray]
    truth: dict[str, FloatArray]
    commands: dict[str, FloatArray]
    saturated: FloatArray | None = None


def _finite_or_none(value: float) -> float | None:
    return None if math.isnan(value) else value


def evaluate_run(series: RunSeries, windows: tuple[Window, ...]) -> dict[str, Any]:
    """Every indicator of a run, as plain JSON-ready data (``None`` for "did not settle").

    Layout: ``{"windows": {name: {"start", "end", "tracking": {var: {...}}, "slip": {var:
    {"rmse", "max"}}}}, "slip_settling": {var: [{"change_at", "settled_from", "settling_time"}]},
    "chattering_index": {"left", "right"}, "saturated_share"}``.
    """
    result: dict[str, Any] = {"windows": {}}
    t = series.t
    for signals in (series.tracking, series.estimate, series.truth):
        for name, values in signals.items():
            if values.shape != t.shape:
                raise ValueError(f"time and {name} shapes differ: {t.shape} vs {values.shape}")
    for window in windows:
        mask = window_mask(t, window)
        if not mask.any():
            continue
        tw = t[mask]
        entry: dict[str, Any] = {"start": window.start, "end": window.end, "tracking": {}, "slip": {}}
        for name, _unit, floor in TRACKING_VARIABLES:
            if name not in series.tracking:
                continue
            m = windowed_response(tw, series.tracking[name][mask], window, floor)
            entry["tracking"][name] = {
                "adjust_time": _finite_or_none(m.adjust_time), "oscillations": m.oscillations,
                "overshoot": m.overshoot, "rmse": m.rmse,
                "max_after_settling": _finite_or_none(m.max_after_settling), "band": m.band,
            }
        for name, _unit in SLIP_VARIABLES:
            if name in series.estimate and name in series.truth:
                error = series.estimate[name][mask] - series.truth[name][mask]
                entry["slip"][name] = {"rmse": rms(error), "max": float(np.abs(error).max())}
        result["windows"][window.name] = entry
    settling: dict[str, list[dict[str, float | None]]] = {}
    pairs = [name for name, _unit in SLIP_VARIABLES if name in series.estimate and name in series.truth]
    if pairs:
        episodes = slip_episodes(t, *(series.truth[name] for name in pairs))
        # Settling is counted from the end of each change (a step's instant, a perturbation's
        # last sample) until the next change begins.
        intervals = [(end, next_start) for (_s, end), (next_start, _e)
                     in zip(episodes, [*episodes[1:], (math.inf, math.inf)])]
        for name in pairs:
            times = settling_after(t, series.estimate[name], series.truth[name], intervals, SLIP_SETTLING_BAND)
            settling[name] = [{"change_at": start, "settled_from": end, "settling_time": _finite_or_none(s)}
                              for (start, end), s in zip(episodes, times)]
    result["slip_settling"] = settling
    result["chattering_index"] = {side: chattering_index(values) for side, values in series.commands.items()}
    result["saturated_share"] = (float(series.saturated.mean())
                                 if series.saturated is not None and series.saturated.size else None)
    return result
