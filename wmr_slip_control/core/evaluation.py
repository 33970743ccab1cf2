"""Evaluation of a run's time series: the paper's indicators per variable and window, slip
estimation error, chattering and saturation. Used by ``wmr_paper`` (offline runs) and
``wmr_evaluate`` (bags); see :mod:`.metrics` for the definitions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .metrics import (
    FloatArray,
    Window,
    change_episodes,
    chattering_index,
    response_metrics,
    rms,
    settling_after,
    window_mask,
)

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


def slip_episodes(t: FloatArray, *truth: FloatArray) -> list[tuple[float, float]]:
    """The intervals in which the true slip changes (:func:`~.metrics.change_episodes`)."""
    return change_episodes(t, truth)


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
    for window in windows:
        if not window_mask(t, window).any():
            continue
        entry: dict[str, Any] = {"start": window.start, "end": window.end, "tracking": {}, "slip": {}}
        for name, _unit, floor in TRACKING_VARIABLES:
            if name not in series.tracking:
                continue
            m = response_metrics(t, series.tracking[name], window, floor)
            entry["tracking"][name] = {
                "adjust_time": _finite_or_none(m.adjust_time), "oscillations": m.oscillations,
                "overshoot": m.overshoot, "rmse": m.rmse,
                "max_after_settling": _finite_or_none(m.max_after_settling), "band": m.band,
            }
        mask = window_mask(t, window)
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
