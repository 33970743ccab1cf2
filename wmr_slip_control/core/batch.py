"""Many closed-loop runs at once: :func:`simulate` for N scenarios as numpy computations.

Each run is one element of the arrays. The equations are the scalar path's own functions
(:mod:`.arraymath` states the rule), called with :data:`~.arraymath.ARRAY`: the plant's
:func:`~.plant.wheel_motion`, :func:`~.plant.rk4_substep` and the kinematics, the slip field's
:func:`~.slip.field_slip`, the observer's :func:`~.observer.observer_channels`,
:func:`~.observer.filter_step` and :func:`~.observer.filtered_slip`, the reaching laws'
``rate_of``, :func:`~.tracker.sliding_mode_law`, :func:`~.fuzzy_pid.pid_step` and the wheel
limits of :mod:`.limits`. This module only keeps the state and calls them in the order
:mod:`.simulator` does, so each run's trajectory equals the scalar simulator's (tested to 1e-9).

What may differ between the runs of one batch, and what groups them:

* vectorised within a group: every numeric parameter (gains and reaching-law parameters,
  fuzzy PID gains, slip compensation on/off, wheel and actuator limits, geometry, observer
  parameters, slip steps, perturbations and oil patches, initial pose, noise and its seed,
  trajectory parameters);
* one group per structural choice: controller kind, reaching-law kind, reference feedforward,
  observer discretisation, control period, duration, number of plant
  sub-steps per control step, and whether the slip field has oil patches. Groups run one
  after the other; :func:`simulate_batch` returns the runs in their input order;
* on its own: a run on the physics plant (``PhysicsPlantConfig``), through the scalar
  simulator, with the same metrics and flags.

The reference is open loop, so it is sampled by the scalar trajectory code once per distinct
trajectory spec and step. Without oil patches the slip depends on time alone, and then the yaw,
and after it the position, of all the sub-steps of a control step are computed at once
(sequential cumulative sums, so the additions are the scalar path's, in its order); with oil
patches the sub-steps go one by one.

A run that diverges (a non-finite or overflowing value where the scalar path raises
:class:`~.tracker.ControlDivergenceError`, or an unusable trajectory) is flagged with the time
and the reason and gets no metrics; the other runs are unaffected (their arithmetic is
element-wise). The first call sets the C heap's trimming for the process (:mod:`.heap`): without
it the first batch of a process takes nearly twice as long, faulting pages in. Memory is bounded by
``chunk_size`` runs at a time: about ``chunk_size * steps * 8 B`` per recorded column, 16
columns for the metrics (all of :data:`~.simulator.COLUMNS` with ``keep_series``).
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from collections import defaultdict
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np

from .arraymath import ARRAY
from .evaluation import evaluate_run, run_windows
from .fuzzy_pid import fuzzy_pid_law, pid_step
from .heap import retain_freed_heap
from .kinematics import believed_twist, slip_velocity, traction, wheel_speeds_for, wheel_twist
from .limits import wheel_command_limited
from .metrics import FloatArray
from .observer import INPUT_BOUND, filter_step, filtered_slip, gain_constants, observer_channels
from .plant import NOISE_DRAWS, PlantConfig, clamp_command, rk4_increment, rk4_substep, wheel_motion, with_noise
from .simulator import COLUMNS, Scenario, SimulationResult, simulate
from .slip import PatchRow, PerturbationRow, StepRow, field_slip
from .timebase import NS_PER_S
from .tracker import ControlDivergenceError, sideslip_heading_speed, sliding_mode_law, tracking_error_of
from .trajectories import ParametricTrajectory, TrajectoryError, TrajectorySpec

DEFAULT_CHUNK_SIZE = 1000
"""Runs computed together: 1,000 cost a fifth less per run than 500 and a third less than 250
(and 2,000 more again, out of the caches); the memory grows with it (module docstring)."""

METRIC_COLUMNS = ("t", "err_x", "err_y", "err_yaw", "v", "ref_v", "omega", "ref_omega", "est_left", "est_right",
                  "est_sigma", "true_left", "true_right", "true_sigma", "cmd_left", "cmd_right", "saturated")
"""The columns :meth:`~.simulator.SimulationResult.series` reads, all a run's metrics need."""

RECORD_BLOCK = 64
"""Control steps recorded between two write-outs of the series (see :meth:`_Chunk.run`)."""

NOISE_BLOCK = 256
"""Measurements of noise drawn at once per run (the draws are those of one draw per step)."""


@dataclass
class BatchRun:
    """One run of a batch.

    Attributes:
        index: position in the input sequence.
        diverged: True when the run diverged (see the module docstring); then ``metrics`` is None.
        diverged_at: simulated time of the divergence, s (None otherwise, and for a run on
            the physics plant, which runs on its own; its ``reason`` gives the time).
        reason: what diverged.
        saturated: whether the limits cut any command (the first command, zero by the
            tracker's start rule, does not count).
        metrics: :func:`~.evaluation.evaluate_run` of the run, windowed by
            :func:`~.evaluation.run_windows` as ``wmr_paper`` does.
        result: the time series, with ``keep_series`` (the columns up to the divergence only).
    """

    index: int
    scenario: Scenario
    diverged: bool
    diverged_at: float | None
    reason: str | None
    saturated: bool
    metrics: dict[str, Any] | None
    result: SimulationResult | None = None


def structure_key(scenario: Scenario) -> tuple[Any, ...]:
    """What must be equal for two scenarios to run in one vectorised group."""
    controller = scenario.controller
    substep_ns = scenario.plant.max_substep * NS_PER_S
    return (controller.kind, controller.reaching_law if controller.kind == "sliding_mode" else None,
            controller.reference_feedforward and controller.kind == "sliding_mode",
            scenario.observer.discretisation, scenario.control_period_ns,
            scenario.duration_ns, max(1, math.ceil(scenario.control_period_ns / substep_ns - 1e-9)),
            bool(scenario.slip.patches))


def simulate_batch(scenarios: Sequence[Scenario], keep_series: bool = False,
                   chunk_size: int = DEFAULT_CHUNK_SIZE, evaluate: bool = True) -> list[BatchRun]:
    """Run every scenario; the runs in input order (see the module docstring). ``keep_series``
    keeps every run's time series; ``evaluate`` False skips the metrics (and, without the
    series, all recording: the runs then carry only their flags)."""
    runs: list[BatchRun | None] = [None] * len(scenarios)
    for run in iterate_batch(scenarios, keep_series, chunk_size, evaluate):
        runs[run.index] = run
    return [run for run in runs if run is not None]


def iterate_batch(scenarios: Sequence[Scenario], keep_series: bool = False,
                  chunk_size: int = DEFAULT_CHUNK_SIZE, evaluate: bool = True) -> Iterator[BatchRun]:
    """The runs of :func:`simulate_batch` as each chunk finishes (grouped, not in input order),
    so that a caller that keeps only the metrics holds one chunk's series at a time."""
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be at least 1, got {chunk_size}")
    retain_freed_heap()
    groups: dict[tuple[Any, ...], list[int]] = defaultdict(list)
    for index, scenario in enumerate(scenarios):
        if type(scenario.plant) is not PlantConfig:
            yield _independent_run(index, scenario, keep_series, evaluate)
            continue
        groups[structure_key(scenario)].append(index)
    for indices in groups.values():
        for start in range(0, len(indices), chunk_size):
            chunk = indices[start:start + chunk_size]
            yield from _Chunk([scenarios[i] for i in chunk], chunk, keep_series, evaluate).run()


def _independent_run(index: int, scenario: Scenario, keep_series: bool, evaluate: bool) -> BatchRun:
    """A run on another plant than the kinematic one (the physics plant): the scalar simulator's,
    with the same metrics and flags."""
    try:
        result = simulate(scenario)
    except ControlDivergenceError as exc:
        return BatchRun(index, scenario, True, None, str(exc), False, None)
    metrics = None
    if evaluate:
        series = result.series()
        metrics = evaluate_run(series, run_windows(series, scenario.duration_ns / NS_PER_S))
    return BatchRun(index, scenario, False, None, None, bool(result["saturated"][1:].any()), metrics,
                    result if keep_series else None)


def _running_sums(start: FloatArray, increments: FloatArray) -> FloatArray:
    """``start`` and its sums with the increments (rows) one after the other, as the scalar
    path adds them sub-step by sub-step (a loop over rows: numpy's cumsum along the first axis
    is the same sum, several times slower)."""
    sums = np.empty((increments.shape[0] + 1, *np.shape(start)))
    sums[0] = start
    for k, increment in enumerate(increments):
        np.add(sums[k], increment, out=sums[k + 1])
    return sums


def _sum_from(start: Any, increments: FloatArray) -> Any:
    """The last of :func:`_running_sums`."""
    total = start
    for increment in increments:
        total = total + increment
    return total


def _cos_sin_reusing(angles: FloatArray, known: FloatArray, known_cos: FloatArray,
                     known_sin: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``np.cos`` and ``np.sin`` of ``angles``, taken from those of ``known`` (same shape) where
    the angles are equal and computed elsewhere: the same values, fewer evaluations."""
    same = angles == known
    if same.all():
        return known_cos, known_sin
    if not same.any():
        return np.cos(angles), np.sin(angles)
    other = ~same
    cos, sin = known_cos.copy(), known_sin.copy()
    cos[other] = np.cos(angles[other])
    sin[other] = np.sin(angles[other])
    return cos, sin


def _uniform(values: FloatArray) -> FloatArray | float:
    """``values`` as one float when all are equal, else as they are."""
    first = float(values[0])
    return first if bool(np.all(values == first)) else values


def _stack(objects: Sequence[Any]) -> Any:
    """The field values of equal-typed dataclasses as arrays (one element per object), nested
    dataclasses as namespaces of their own: what the equation functions read as a config."""
    first = objects[0]
    values = {}
    for f in dataclasses.fields(first):
        items = [getattr(o, f.name) for o in objects]
        if dataclasses.is_dataclass(items[0]):
            values[f.name] = _stack(items)
        elif isinstance(items[0], tuple) and hasattr(items[0], "_fields"):
            values[f.name] = SimpleNamespace(**{name: np.array([getattr(item, name) for item in items],
                                                               dtype=np.float64) for name in items[0]._fields})
        elif isinstance(items[0], int | float):
            values[f.name] = np.array(items, dtype=np.float64 if isinstance(items[0], float) else None)
    return SimpleNamespace(**values)


def _padded_rows(rows: Sequence[Sequence[tuple[float, ...]]], filler: tuple[float, ...]) -> list[tuple[Any, ...]]:
    """Each run's rows (steps, patches) padded with ``filler`` to the longest, as columns."""
    width = max((len(r) for r in rows), default=0)
    table = np.array([list(r) + [filler] * (width - len(r)) for r in rows], dtype=np.float64).reshape(
        len(rows), width, len(filler))
    return [tuple(table[:, k, j] for j in range(len(filler))) for k in range(width)]


class _References:
    """The reference of each run, sampled once per distinct trajectory spec."""

    def __init__(self, specs: Sequence[TrajectorySpec], rates: bool) -> None:
        positions = {spec: k for k, spec in enumerate(dict.fromkeys(specs))}
        self._unique = list(positions)
        self._lanes = np.array([positions[s] for s in specs])
        self._trajectories: list[ParametricTrajectory | None] = []
        self.failures: dict[int, str] = {}
        for u, spec in enumerate(self._unique):
            try:
                self._trajectories.append(spec.build())
            except TrajectoryError as exc:
                self._trajectories.append(None)
                self.failures[u] = str(exc)
        self._rates = rates

    def sample(self, t: float) -> tuple[list[FloatArray], FloatArray | None, FloatArray]:
        """Reference (x, y, yaw, v, omega) per run, domega_r/dt per run (None without the
        feedforward), and which runs' trajectories failed at ``t``."""
        table = np.zeros((len(self._unique), 6))
        failed = np.zeros(len(self._unique), dtype=bool)
        for u, trajectory in enumerate(self._trajectories):
            if trajectory is None:
                failed[u] = True
                continue
            try:
                table[u, :5] = trajectory.sample(t)
                if self._rates:
                    table[u, 5] = trajectory.rates(t).domega
            except TrajectoryError as exc:
                self.failures.setdefault(u, str(exc))
                self._trajectories[u] = None
                failed[u] = True
        lanes = table[self._lanes]
        return [lanes[:, j] for j in range(5)], lanes[:, 5] if self._rates else None, failed[self._lanes]

    def failure(self, lane: int) -> str:
        return self.failures.get(int(self._lanes[lane]), "trajectory failed")


class _Chunk:
    """One vectorised group of runs (equal :func:`structure_key`)."""

    def __init__(self, scenarios: Sequence[Scenario], indices: Sequence[int], keep_series: bool,
                 evaluate: bool) -> None:
        self.scenarios = scenarios
        self.indices = indices
        self.keep_series = keep_series
        self.evaluate = evaluate
        self.n = n = len(scenarios)
        first = scenarios[0]
        self.steps = first.steps
        self.period_ns = first.control_period_ns
        substep_ns = first.plant.max_substep * NS_PER_S
        self.substeps = max(1, math.ceil(self.period_ns / substep_ns - 1e-9))
        self.plant = _stack([s.plant for s in scenarios])
        self.observer = _stack([s.observer for s in scenarios])
        self.controller = first.controller
        self.mapping = _stack([s.controller.mapping for s in scenarios])
        self.implicit = first.observer.discretisation == "implicit"
        self.spatial = bool(first.slip.patches)
        self.feedforward = first.controller.reference_feedforward and first.controller.kind == "sliding_mode"
        self.references = _References([s.trajectory for s in scenarios], self.feedforward)
        self._slip_rows([s.slip for s in scenarios])
        self._events = self._event_table([s.slip.schedule.event_times() for s in scenarios])
        self._event_times = sorted({float(e) for e in self._events.ravel() if math.isfinite(e)})
        # The motors' lag and acceleration cap, as floats where every run has the same: wheel_motion's
        # tests of them are then a float's, once per call rather than per element (the same values).
        self._motor = tuple(_uniform(values) for values in (self.plant.limits.motor_time_constant,
                                                               self.plant.limits.max_wheel_accel))
        initial = self.plant.initial_pose
        self.x: Any = initial.x.copy()
        self.y: Any = initial.y.copy()
        self.yaw: Any = initial.yaw.copy()
        self.wheel_speed: Any = np.zeros((2, n))
        self.wheel_angle: Any = np.zeros((2, n))
        self.time_ns = 0
        self.t = 0.0
        self.diverged: Any = np.zeros(n, dtype=bool)
        self.ever_saturated: Any = np.zeros(n, dtype=bool)
        self.reasons: dict[int, tuple[float, str]] = {}
        self.constants: Any = gain_constants(self.observer)
        # The observer measures its step from the stamps, as SlidingModeSlipObserver.update does.
        self.observer_dt = self.period_ns * 1e-9
        self.last_yaw: Any = None
        # The heading at the end of the last step with its cosine and sine (see _time_substeps).
        self._end_heading: tuple[FloatArray, FloatArray, FloatArray] | None = None
        self.estimates: Any = None
        self.filtered: Any = None
        self.held: Any = None
        self.measured: Any = None
        self.true_slip: Any = None
        self.previous: Any = (np.zeros(n), np.zeros(n))
        self.pid_state: list[Any] = [(np.zeros(n), np.zeros(n), np.zeros(n)) for _ in range(2)]
        noise = [s.plant.noise for s in scenarios]
        self.noisy = [i for i, nz in enumerate(noise) if nz.enabled]
        self.rngs = {i: np.random.default_rng(noise[i].seed) for i in self.noisy}
        self.noise_stds = tuple(np.array([nz.stds[j] for nz in noise]) for j in range(NOISE_DRAWS))
        self.noise_block = np.zeros((NOISE_DRAWS, n, NOISE_BLOCK))
        self.noise_used = NOISE_BLOCK
        if first.controller.kind == "sliding_mode":
            gains = [s.controller.sliding_mode_gains for s in scenarios]
            self.gains = SimpleNamespace(
                **{k: np.array([getattr(g, k) for g in gains]) for k in ("n1", "n2", "lateral_gain",
                                                                          "reaching_step_limit")},
                **{name: self._law([getattr(g, name) for g in gains]) for name in ("heading_law", "position_law")})
        else:
            self.fuzzy = _stack([s.controller.fuzzy for s in scenarios])

    def _slip_rows(self, fields: Sequence[Any]) -> None:
        step_filler: StepRow = (math.inf, 0.0, 0.0, 0.0)
        self.step_rows = _padded_rows([f.schedule.step_rows for f in fields], step_filler)
        perturbations = [f.schedule.perturbation for f in fields]
        self.perturbation: PerturbationRow | None = None
        if any(p is not None for p in perturbations):
            filler: PerturbationRow = (math.inf, math.inf, 0.0, 0.0, 0.0, 0.0)
            self.perturbation = _padded_rows([[filler if p is None else p.row] for p in perturbations], filler)[0]
        patch_filler: PatchRow = (0.0, 0.0, 1.0, 0.0, 0.0, 0.05)
        self.patch_rows = _padded_rows([[p.row for p in f.patches] for f in fields], patch_filler)

    def _event_table(self, events: Sequence[tuple[float, ...]]) -> FloatArray:
        width = max((len(e) for e in events), default=0)
        table = np.full((self.n, width), math.inf)
        for i, e in enumerate(events):
            table[i, :len(e)] = e
        return table

    @staticmethod
    def _law(laws: Sequence[Any]) -> Any:
        kind = type(laws[0])
        parameters = [np.array([getattr(law, f.name) for law in laws]) for f in dataclasses.fields(kind)]
        return lambda s: kind.rate_of(s, *parameters, xp=ARRAY)

    # ----------------------------------------------------------------------------- plant

    def _slip(self, t: Any, x: Any, y: Any, yaw: Any, before: bool) -> tuple[Any, Any, Any]:
        """The slip field of every run at ``t`` (s; a float, (n,) or (pieces, n))."""
        geometry = self.plant.geometry
        return field_slip(t, x, y, yaw, before, self.step_rows, self.perturbation, self.patch_rows,
                          0.5 * geometry.wheelbase, 0.5 * geometry.track_width, ARRAY)

    def _boundaries(self, time_ns: int) -> FloatArray:
        """Sub-step boundaries of the step from ``time_ns`` (s), as a (pieces + 1, 1) column when
        no slip event falls inside it for any run, else (pieces + 1, n) with zero-length pieces
        at the end for the runs with fewer."""
        count, dt_ns = self.substeps, self.period_ns
        grid = np.array([(time_ns + dt_ns * k // count) / NS_PER_S for k in range(count + 1)])[:, None]
        # Most steps hold no run's event: one look-up in the sorted union of them says so.
        times = self._event_times
        k = bisect.bisect_right(times, float(grid[0, 0]))
        if k == len(times) or times[k] >= float(grid[-1, 0]):
            return grid
        events = self._events
        inside = (events > grid[0]) & (events < grid[-1]) & ~np.isin(events, grid)
        if not inside.any():
            return grid
        extra = np.sort(np.where(inside, events, math.inf), axis=1)[:, :int(inside.sum(axis=1).max())].T
        merged = np.sort(np.concatenate([np.broadcast_to(grid, (count + 1, self.n)), extra]), axis=0)
        return np.sort(np.where(np.isinf(merged), grid[-1], merged), axis=0)

    def _wheels(self, commands: FloatArray, h: FloatArray, active: Any) -> tuple[FloatArray, ...]:
        """Each side's wheel_motion over every piece (arrays (2, pieces, n)), piece after piece
        while any wheel still moves; once every wheel holds its command without lag, the
        remaining pieces (which then all start from the same speed) in one call. Each piece
        starts at the speed the one before ended with, to the last bit."""
        lag, accel = self._motor
        speeds = self.wheel_speed
        pieces = h.shape[0]
        outputs = tuple(np.empty((2, pieces, self.n)) for _ in range(4))
        still = not np.any(lag)
        for k in range(pieces):
            if still and np.array_equal(speeds, commands):
                rest = h[k:]
                safe_rest = rest if active is None else np.where(active[k:], rest, 1.0)
                for out, value in zip(outputs, wheel_motion(speeds[:, None], commands[:, None], lag, accel, safe_rest,
                                                             ARRAY)):
                    out[:, k:] = value
                if active is not None:
                    outputs[3][:, k:] = np.where(active[k:], outputs[3][:, k:], 0.0)
                break
            hk = h[k] if active is None else np.where(active[k], h[k], 1.0)
            for out, value in zip(outputs, wheel_motion(speeds, commands, lag, accel, hk, ARRAY)):
                out[:, k] = value
            if active is not None:
                # A zero-length piece leaves the wheel as it was.
                for out, value in zip(outputs, (speeds, speeds, speeds, 0.0)):
                    out[:, k] = np.where(active[k], out[:, k], value)
            speeds = outputs[2][:, k]
        self.wheel_speed = outputs[2][:, -1].copy()
        return outputs

    def _plant_step(self, command_left: FloatArray, command_right: FloatArray) -> None:
        p = self.plant
        limits = p.limits
        commands = np.stack([clamp_command(command_left, limits.max_wheel_speed, ARRAY),
                             clamp_command(command_right, limits.max_wheel_speed, ARRAY)])
        dt = self.period_ns / NS_PER_S
        bounds = self._boundaries(self.time_ns)
        starts, ends = bounds[:-1], bounds[1:]
        h = ends - starts
        active = (h > 0.0) if h.shape[1] > 1 else None
        w0, wm, w1, travel = self._wheels(commands, h, active)
        start_yaw = self.yaw
        if self.spatial:
            forward_integral, lateral_integral = self._spatial_substeps(starts, ends, w0, wm, w1, active)
        else:
            forward_integral, lateral_integral = self._time_substeps(starts, ends, h, w0, wm, w1, active)
        angle_start = self.wheel_angle
        self.wheel_angle = _sum_from(angle_start, travel.swapaxes(0, 1))
        self.time_ns += self.period_ns
        self._measure(forward_integral / dt, lateral_integral / dt, (self.yaw - start_yaw) / dt,
                      (self.wheel_angle[0] - angle_start[0]) / dt, (self.wheel_angle[1] - angle_start[1]) / dt)

    def _time_substeps(self, starts: FloatArray, ends: FloatArray, h: FloatArray, w0: FloatArray, wm: FloatArray,
                       w1: FloatArray, active: Any) -> tuple[FloatArray, FloatArray]:
        """All sub-steps of the step at once for a slip of time alone (see the module docstring);
        the stages are rk4_substep's, whose stages 2 and 3 see the same wheels and slip. Arrays
        are (pieces, n)."""
        geometry = self.plant.geometry
        r, b = geometry.wheel_radius, geometry.track_width
        half = 0.5 * h
        t0 = float(starts[0, 0])
        perturbation = self.perturbation
        running = perturbation is not None and bool(np.any((perturbation[0] <= t0) & (t0 < perturbation[1])))
        constant = active is None and not running
        if constant:
            # No jump inside the step and no perturbation running: rk4_substep's "constant" slip,
            # the one _measure took at the step's start (a slip of time alone reads no pose).
            slip = self.true_slip
            slips = [slip, slip, slip]
        else:
            slips = [self._slip(starts, 0.0, 0.0, 0.0, False), self._slip(starts + half, 0.0, 0.0, 0.0, False),
                     self._slip(ends, 0.0, 0.0, 0.0, True)]
        f1, k1 = wheel_twist(r, b, w0[0], w0[1], slips[0][0], slips[0][1])
        f2, k2 = wheel_twist(r, b, wm[0], wm[1], slips[1][0], slips[1][1])
        if constant:
            # A piece ends at the wheel speeds the next one starts from (see _wheels), under the
            # same slip: the fourth stage's twist is the next piece's first, but for the last piece.
            f_end, k_end = wheel_twist(r, b, w1[0, -1:], w1[1, -1:], slip[0], slip[1])
            f4, k4 = np.concatenate([f1[1:], f_end]), np.concatenate([k1[1:], k_end])
        else:
            f4, k4 = wheel_twist(r, b, w1[0], w1[1], slips[2][0], slips[2][1])

        def masked(increment: FloatArray) -> FloatArray:
            return increment if active is None else np.where(active, increment, 0.0)

        yaws = _running_sums(self.yaw, masked(rk4_increment(h, k1, k2, k2, k4)))
        yaw = yaws[:-1]
        # The stages' sines and cosines are a third of a batch's time. Where a run's wheels hold
        # their speed, the third stage's heading equals the second's and the fourth's the next
        # sub-step's start, to the last bit; those values are reused, not computed again.
        previous = self._end_heading
        if previous is not None and np.array_equal(previous[0], yaws[0]):
            start_cos, start_sin = previous[1], previous[2]
        else:
            start_cos, start_sin = np.cos(yaws[0]), np.sin(yaws[0])
        end_cos, end_sin = np.cos(yaws[1:]), np.sin(yaws[1:])
        self._end_heading = (yaws[-1], end_cos[-1], end_sin[-1])
        second = yaw + half * k1
        second_cos, second_sin = np.cos(second), np.sin(second)
        first = (np.concatenate([start_cos[None], end_cos[:-1]]), np.concatenate([start_sin[None], end_sin[:-1]]))
        third = _cos_sin_reusing(yaw + half * k2, second, second_cos, second_sin)
        fourth = _cos_sin_reusing(yaw + h * k2, yaws[1:], end_cos, end_sin)
        stage_trig = (first, (second_cos, second_sin), third, fourth)
        sigmas = (slips[0][2], slips[1][2], slips[1][2], slips[2][2])
        forwards = (f1, f2, f2, f4)
        rates = [slip_velocity(f, sigma, c, s, ARRAY) for f, sigma, (c, s) in zip(forwards, sigmas, stage_trig)]
        self.x = _sum_from(self.x, masked(rk4_increment(h, *(rate[0] for rate in rates))))
        self.y = _sum_from(self.y, masked(rk4_increment(h, *(rate[1] for rate in rates))))
        self.yaw = yaws[-1]
        forward = _sum_from(0.0, masked(rk4_increment(h, *forwards)))
        lateral = _sum_from(0.0, masked(rk4_increment(h, *(-s * f for s, f in zip(sigmas, forwards)))))
        return forward, lateral

    def _spatial_substeps(self, starts: FloatArray, ends: FloatArray, w0: FloatArray, wm: FloatArray, w1: FloatArray,
                          active: Any) -> tuple[FloatArray, FloatArray]:
        """The sub-steps one by one through rk4_substep, for a slip that depends on the pose."""
        geometry = self.plant.geometry
        forward = np.zeros(self.n)
        lateral = np.zeros(self.n)

        def slip_at(t: Any, x: Any, y: Any, yaw: Any, before: bool) -> tuple[Any, Any, Any]:
            return self._slip(t, x, y, yaw, before)

        for k in range(starts.shape[0]):
            x, y, yaw, f, lat = rk4_substep(self.x, self.y, self.yaw, starts[k], ends[k],
                                            tuple(w[0, k] for w in (w0, wm, w1)), tuple(w[1, k] for w in (w0, wm, w1)),
                                            geometry.wheel_radius, geometry.track_width, slip_at, False, True, ARRAY)
            on = True if active is None else active[k]
            self.x, self.y, self.yaw = np.where(on, x, self.x), np.where(on, y, self.y), np.where(on, yaw, self.yaw)
            forward = forward + np.where(on, f, 0.0)
            lateral = lateral + np.where(on, lat, 0.0)
        return forward, lateral

    def _measure(self, forward: FloatArray, lateral: FloatArray, yaw_rate: FloatArray, encoder_left: FloatArray,
                 encoder_right: FloatArray) -> None:
        values = (self.x, self.y, self.yaw, forward, lateral, yaw_rate, encoder_left, encoder_right)
        if self.noisy:
            if self.noise_used == NOISE_BLOCK:
                for i in self.noisy:
                    self.noise_block[:, i, :] = self.rngs[i].standard_normal((NOISE_BLOCK, NOISE_DRAWS)).T
                self.noise_used = 0
            draws = self.noise_block[:, :, self.noise_used]
            self.noise_used += 1
            values = with_noise(values, self.noise_stds, draws)
        self.measured = values
        self.true_slip = self._slip(self.time_ns / NS_PER_S, self.x, self.y, self.yaw, False)

    # ----------------------------------------------------------------------------- control

    def _observe(self, k: int, dt: float) -> tuple[Any, Any, Any]:
        x, y, yaw, forward, _lateral, _yaw_rate, wheel_left, wheel_right = self.measured
        inputs = np.stack([x, y, yaw, forward, wheel_left, wheel_right])
        self._diverge(~np.all(np.abs(inputs) <= INPUT_BOUND, axis=0), "observer input non-finite or out of bounds")
        if k == 0:
            two_r_over_b = 2.0 * self.observer.geometry.wheel_radius / self.observer.geometry.track_width
            self.estimates = (yaw, yaw, x, y)
            self.filtered = [two_r_over_b * wheel_right, wheel_right, -two_r_over_b * wheel_left, wheel_left,
                             np.zeros(self.n), forward]
            self.held = (np.zeros(self.n), np.zeros(self.n), np.zeros(self.n))
        else:
            estimates, u_right, u_left, lateral = observer_channels(
                self.estimates, self.last_yaw, x, y, yaw, forward, wheel_left, wheel_right, self.observer_dt,
                self.constants,
                self.implicit, ARRAY)
            filtered = filter_step(self.filtered, self.observer_dt / (self.observer.filter_time_constant
                                                                      + self.observer_dt), u_right,
                                   wheel_right, u_left, wheel_left, lateral, forward)
            self._diverge(~np.isfinite(sum(filtered) + sum(estimates)), "observer diverged")
            self.estimates, self.filtered = estimates, filtered
            b_over_2r = self.observer.geometry.track_width / (2.0 * self.observer.geometry.wheel_radius)
            self.held = filtered_slip(filtered, self.held, b_over_2r, self.observer, ARRAY)[:3]
        self.last_yaw = yaw
        return self.held

    def _track(self, k: int, dt: float, reference: list[FloatArray], domega: FloatArray | None,
               estimate: tuple[Any, Any, Any]) -> dict[str, Any]:
        m = self.mapping
        compensate = m.slip_compensation.astype(bool)
        slip = tuple(np.where(compensate, e, 0.0) for e in estimate)
        ref_x, ref_y, ref_yaw, ref_v, ref_omega = reference
        yaw_r, v_r = sideslip_heading_speed(ref_yaw, ref_v, slip[2], ARRAY)
        x, y, yaw = self.measured[:3]
        ex, ey, eyaw = tracking_error_of(x, y, yaw, ref_x, ref_y, yaw_r, slip[2], ARRAY)
        if self.controller.kind == "sliding_mode":
            v, omega, s4, s5 = sliding_mode_law(ex, ey, eyaw, v_r, ref_omega, slip[2], self.gains, dt, domega, ARRAY)
            self._diverge(~(np.isfinite(v) & np.isfinite(omega)), "control law not finite")
        else:
            step = dt if k > 0 else 0.0
            v, omega = fuzzy_pid_law(ex, ey, eyaw, v_r, ref_omega, self.fuzzy.lateral_weight,
                                     lambda e: self._pid(0, e, step, k > 0), lambda e: self._pid(1, e, step, k > 0),
                                     ARRAY)
            s4 = s5 = np.full(self.n, math.nan)
        zero = np.zeros(self.n)
        wheels: tuple[Any, Any]
        twist: tuple[Any, Any]
        if k == 0:
            # The tracker's first step commands zero (core.tracker.CommandHistory).
            wheels, twist, saturated = (zero, zero), (zero, zero), np.ones(self.n, dtype=bool)
        else:
            r, b = m.geometry.wheel_radius, m.geometry.track_width
            traction_left = traction(slip[0], m.min_traction, ARRAY)
            traction_right = traction(slip[1], m.min_traction, ARRAY)
            raw = wheel_speeds_for(r, b, v, omega, traction_left, traction_right)
            self._diverge(~(np.isfinite(raw[0]) & np.isfinite(raw[1])), "wheel speeds not finite")
            left, right, speed_scale, accel_scale, _kept = wheel_command_limited(
                np.where(self.diverged, 0.0, raw[0]), np.where(self.diverged, 0.0, raw[1]), self.previous[0],
                self.previous[1], m.limits.max_wheel_speed, m.limits.max_wheel_accel, dt, ARRAY)
            saturated = (speed_scale < 1.0) | (accel_scale < 1.0) | np.zeros(self.n, dtype=bool)
            twist = (v, omega)
            if saturated.any():
                believed = believed_twist(r, b, left, right, traction_left, traction_right)
                self._diverge(saturated & ~(np.isfinite(believed[0]) & np.isfinite(believed[1])),
                              "limited wheel speeds give a non-finite twist")
                twist = (np.where(saturated, believed[0], v), np.where(saturated, believed[1], omega))
            wheels = (left + zero, right + zero)
        self.previous = wheels
        return {"err_x": ex, "err_y": ey, "err_yaw": eyaw, "s4": s4, "s5": s5, "cmd_left": wheels[0],
                "cmd_right": wheels[1], "cmd_v": twist[0], "cmd_omega": twist[1], "demanded_v": v,
                "demanded_omega": omega, "saturated": saturated.astype(np.float64)}

    def _pid(self, channel: int, error: Any, dt: float, has_last: bool) -> Any:
        gains = self.fuzzy.longitudinal if channel == 0 else self.fuzzy.heading
        f = self.fuzzy
        integral, rate, last = self.pid_state[channel]
        output, integral, rate = pid_step(error, integral, rate, last, has_last, dt, gains.kp, gains.ki, gains.kd,
                                          gains.error_scale, gains.rate_scale, f.rate_filter, f.integral_limit,
                                          f.tuning_range, ARRAY)
        self.pid_state[channel] = (integral, rate, error)
        return output

    def _diverge(self, condition: Any, reason: str) -> None:
        new = condition & ~self.diverged
        if new.any():
            for lane in np.flatnonzero(new):
                self.reasons[int(lane)] = (self.t, reason)
            self.diverged |= new

    # ----------------------------------------------------------------------------- run

    def run(self) -> Iterator[BatchRun]:
        n, steps = self.n, self.steps
        columns = COLUMNS if self.keep_series else METRIC_COLUMNS if self.evaluate else ()
        # Each run's series contiguous (run, step); steps gather in a block (step, run) that is
        # written out transposed every RECORD_BLOCK steps, a cheap transpose of a small block.
        record = {name: np.empty((n, steps)) for name in columns if name != "t"}
        block = {name: np.empty((RECORD_BLOCK, n)) for name in record}
        with np.errstate(all="ignore"):
            self._measure(*(np.zeros(n) for _ in range(5)))
            dt = self.period_ns / NS_PER_S
            for k in range(steps):
                self.t = t = self.time_ns / NS_PER_S
                reference, domega, failed = self.references.sample(t)
                for lane in np.flatnonzero(failed & ~self.diverged):
                    self.reasons[int(lane)] = (t, self.references.failure(int(lane)))
                self.diverged |= failed
                estimate = self._observe(k, dt)
                out = self._track(k, dt, reference, domega, estimate)
                row = self._row(reference, estimate, out)
                if k > 0:  # the first command is zero by the start rule, not by a limit
                    self.ever_saturated |= (out["saturated"] > 0.0) & ~self.diverged
                for name, values in block.items():
                    values[k % RECORD_BLOCK] = row[name]
                if (k + 1) % RECORD_BLOCK == 0 or k + 1 == steps:
                    first = k - k % RECORD_BLOCK
                    for name, values in block.items():
                        record[name][:, first:k + 1] = values[:k + 1 - first].T
                if self.diverged.any():
                    # A diverged run stands still, so that its values cannot keep the others on a slow path.
                    out["cmd_left"], out["cmd_right"] = (np.where(self.diverged, 0.0, out[side])
                                                         for side in ("cmd_left", "cmd_right"))
                    self.wheel_speed = np.where(self.diverged, 0.0, self.wheel_speed)
                self._plant_step(out["cmd_left"], out["cmd_right"])
        times = np.arange(steps) * self.period_ns / NS_PER_S
        for run in range(n):
            yield self._result(run, times, record)

    def _row(self, reference: list[FloatArray], estimate: tuple[Any, Any, Any], out: dict[str, Any]) -> dict[str, Any]:
        x, y, yaw, forward, _lateral, yaw_rate = self.measured[:6]
        row = {"x": x, "y": y, "yaw": yaw, "true_x": self.x, "true_y": self.y, "true_yaw": self.yaw,
               "v": forward, "omega": yaw_rate, "est_left": estimate[0], "est_right": estimate[1],
               "est_sigma": estimate[2], "true_left": self.true_slip[0], "true_right": self.true_slip[1],
               "true_sigma": self.true_slip[2], **out}
        row.update(zip(("ref_x", "ref_y", "ref_yaw", "ref_v", "ref_omega"), reference))
        return row

    def _result(self, lane: int, t: FloatArray, record: dict[str, FloatArray]) -> BatchRun:
        scenario = self.scenarios[lane]
        failure = self.reasons.get(lane)
        # A run that diverged at step k recorded steps 0..k-1, as the scalar simulator would have
        # before raising.
        steps = self.steps if failure is None else int(round(failure[0] * NS_PER_S)) // self.period_ns
        result = None
        if record:
            data = {"t": t[:steps], **{name: values[lane, :steps].copy() for name, values in record.items()}}
            result = SimulationResult(scenario, data)
        metrics = None
        if failure is None and self.evaluate and result is not None:
            series = result.series()
            metrics = evaluate_run(series, run_windows(series, scenario.duration_ns / NS_PER_S))
        return BatchRun(self.indices[lane], scenario, failure is not None, None if failure is None else failure[0],
                        None if failure is None else failure[1], bool(self.ever_saturated[lane]), metrics,
                        result if self.keep_series else None)
