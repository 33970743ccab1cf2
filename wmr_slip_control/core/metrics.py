"""Response metrics with written definitions (the paper defines none of its indicators).

For a signal deviation ``e(t)`` (an error, or ``v - v_r``) over a window ``[start, end)``:

band
    ``max(band_fraction * |e(start)|, band_floor)``: 5 % of the deviation at the start of the
    window (the "step" the response has to remove), but never below a floor in the signal's
    unit, so that a window that starts near zero (after a slip change) is judged against the
    floor rather than against its own noise.
adjust time
    Seconds from ``start`` until ``|e|`` enters the band for good: the time of the first sample
    after the last one outside the band. 0 if the signal never leaves the band; ``nan`` if it
    is still outside at the end of the window (did not settle).
oscillations
    The number of sign changes between successive excursions outside the band. A monotone
    decay gives 0; one overshoot beyond the band gives 1.
overshoot
    The largest deviation on the side opposite to the first excursion, in the signal's unit
    (0 if there is none).
RMSE
    Root mean square of ``e`` over the window.
max after settling
    ``max|e|`` from the adjust time to the end of the window (``nan`` if it did not settle).
chattering index
    RMS of the second difference of a command sequence, in its unit. A smooth command changes
    its second difference by about ``u'' dt^2``, which is negligible at control rates, while a
    command that flips between ``+-A`` every step gives about ``4 A``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

DEFAULT_BAND_FRACTION = 0.05


class Window(NamedTuple):
    """A named time window [start, end) in seconds."""

    name: str
    start: float
    end: float


class ResponseMetrics(NamedTuple):
    """Metrics of one signal over one window (see the module docstring)."""

    adjust_time: float
    oscillations: int
    overshoot: float
    rmse: float
    max_after_settling: float
    band: float


def window_mask(t: FloatArray, window: Window) -> npt.NDArray[np.bool_]:
    return (t >= window.start) & (t < window.end)


def response_metrics(
    t: FloatArray,
    e: FloatArray,
    window: Window,
    band_floor: float,
    band_fraction: float = DEFAULT_BAND_FRACTION,
) -> ResponseMetrics:
    """Metrics of deviation ``e`` sampled at times ``t`` within ``window``.

    Raises:
        ValueError: for mismatched arrays, a window with no samples, or non-finite samples.
    """
    if t.shape != e.shape:
        raise ValueError(f"time and signal shapes differ: {t.shape} vs {e.shape}")
    mask = window_mask(t, window)
    if not mask.any():
        raise ValueError(f"window {window.name!r} [{window.start}, {window.end}) holds no samples")
    return windowed_response(t[mask], e[mask], window, band_floor, band_fraction)


def windowed_response(tw: FloatArray, ew: FloatArray, window: Window, band_floor: float,
                      band_fraction: float = DEFAULT_BAND_FRACTION) -> ResponseMetrics:
    """:func:`response_metrics` of the samples ``tw``, ``ew`` already cut to ``window`` (at least
    one), for a caller that cuts several signals to the same window once.

    Raises:
        ValueError: for non-finite samples.
    """
    if not np.isfinite(ew).all():
        raise ValueError(f"non-finite samples in window {window.name!r}")
    magnitude = np.abs(ew)
    band = max(band_fraction * float(magnitude[0]), band_floor)
    outside = (magnitude > band).nonzero()[0]
    rmse = float(np.sqrt((ew * ew).mean()))
    if outside.size == 0:
        return ResponseMetrics(0.0, 0, 0.0, rmse, float(magnitude.max()), band)
    last = int(outside[-1])
    if last == tw.size - 1:
        adjust_time = math.nan
        max_after = math.nan
    else:
        adjust_time = float(tw[last + 1] - window.start)
        max_after = float(magnitude[last + 1:].max())
    signs = np.sign(ew[outside])
    oscillations = int(np.count_nonzero(signs[1:] != signs[:-1]))
    first_sign = signs[0]
    opposite = -first_sign * ew
    overshoot = float(max(opposite.max(), 0.0))
    return ResponseMetrics(adjust_time, oscillations, overshoot, rmse, max_after, band)


def chattering_index(command: FloatArray) -> float:
    """RMS second difference of a command sequence (same unit as the command)."""
    if command.size < 3:
        return 0.0
    second = command[2:] - 2.0 * command[1:-1] + command[:-2]
    return float(np.sqrt(np.mean(second * second)))


EPISODE_GAP = 0.1
"""Changes less than this apart (s) belong to one episode."""


def join_episodes(intervals: Sequence[tuple[float, float]], gap: float = EPISODE_GAP) -> list[tuple[float, float]]:
    """Time-ordered (first, last) intervals, those that overlap or are less than ``gap`` apart
    joined into one."""
    episodes: list[tuple[float, float]] = []
    for first, last in intervals:
        if episodes and first - episodes[-1][1] < gap:
            episodes[-1] = (episodes[-1][0], max(episodes[-1][1], last))
        else:
            episodes.append((first, last))
    return episodes


def change_episodes(t: FloatArray, signals: Sequence[FloatArray], tolerance: float = 1e-6,
                    gap: float = EPISODE_GAP) -> list[tuple[float, float]]:
    """Intervals in which any of ``signals`` changes: samples that differ from the previous one by
    more than ``tolerance``, grouped while less than ``gap`` seconds apart. Each episode is
    (time of its first changed sample, time of its last); a step gives (t_step, t_step), a
    continuous perturbation one episode over its whole length. ``t`` is in time order, as every
    run's series is (the simulator's steps; a bag's messages sorted by their stamps), so that
    this is :func:`join_episodes` of the changed samples, without a Python loop over them."""
    if t.size < 2:
        return []
    changed = np.zeros(t.size - 1, dtype=bool)
    for signal in signals:
        changed |= np.abs(np.diff(signal)) > tolerance
    times = t[1:][changed]
    if times.size == 0:
        return []
    # join_episodes joins a sample to the episode before it while it is less than gap after it.
    breaks = (~(np.diff(times) < gap)).nonzero()[0]
    firsts = times[np.concatenate(([0], breaks + 1))].tolist()
    lasts = times[np.concatenate((breaks, [times.size - 1]))].tolist()
    return list(zip(firsts, lasts, strict=True))


def settling_after(t: FloatArray, estimate: FloatArray, truth: FloatArray,
                   intervals: Sequence[tuple[float, float]], band: float) -> list[float]:
    """For each interval (from, to): seconds from ``from`` until ``|estimate - truth|`` stays
    within ``band`` up to ``to`` (``nan`` if it never does)."""
    results = []
    error = np.abs(estimate - truth)
    for start, end in intervals:
        mask = (t >= start) & (t < end)
        if not mask.any():
            results.append(math.nan)
            continue
        tw = t[mask]
        outside = np.flatnonzero(error[mask] > band)
        if outside.size == 0:
            results.append(0.0)
        elif outside[-1] == tw.size - 1:
            results.append(math.nan)
        else:
            results.append(float(tw[outside[-1] + 1] - start))
    return results


def rms(values: FloatArray) -> float:
    return float(np.sqrt(np.mean(values * values))) if values.size else math.nan
