"""Offline closed-loop simulation: scenario in, time series out, deterministic.

Each control step k, at ``t_k = k * period`` (integer nanoseconds):

1. the plant's measurement at ``t_k`` (pose, mean body twist and encoder speeds over the last
   step) goes to the observer, which returns the slip estimate at ``t_k``;
2. the tracker computes the wheel command from the measured pose, the reference at ``t_k`` and
   that estimate;
3. the plant holds the command for one period, in sub-steps, and measures at ``t_{k+1}``.

The ROS pipeline in lockstep performs exactly these calls in this order (the nodes call the
same objects' ``update`` and ``step``, which compute what their ``advance`` computes and add
the records), which is why its trajectory equals this one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from .controllers import ControllerSpec
from .evaluation import RunSeries
from .geometry import Pose2D
from .kinematics import BodyTwist, Slip, WheelSpeeds
from .metrics import FloatArray, Window
from .observer import ObserverConfig, ObserverInput, ObserverStepError, SlidingModeSlipObserver
from .physics_config import build_plant
from .plant import MeasuredValues, PlantConfig, PlantMeasurement
from .slip import SlipField
from .timebase import NS_PER_S
from .tracker import ControlDivergenceError, SlidingModeTracker, TrackerValues, TrackingError
from .trajectories import ReferenceSample, TrajectorySpec


@dataclass(frozen=True)
class Scenario:
    """A complete closed-loop run.

    Attributes:
        control_period_ns: controller period; the plant integrates in sub-steps within it.
        duration_ns: run length; ``duration_ns // control_period_ns`` control steps are taken.
        windows: named evaluation windows.
    """

    name: str
    trajectory: TrajectorySpec
    plant: PlantConfig
    slip: SlipField
    observer: ObserverConfig
    controller: ControllerSpec
    control_period_ns: int
    duration_ns: int
    windows: tuple[Window, ...] = ()

    def __post_init__(self) -> None:
        if self.control_period_ns <= 0:
            raise ValueError(f"control period must be positive, got {self.control_period_ns} ns")
        if self.duration_ns < self.control_period_ns:
            raise ValueError("duration must cover at least one control period")

    @property
    def steps(self) -> int:
        return self.duration_ns // self.control_period_ns


def _prefixed(prefix: str, group: type[NamedTuple]) -> tuple[str, ...]:
    return tuple(prefix + name for name in group._fields)


COLUMNS = (
    "t", *Pose2D._fields, *_prefixed("true_", Pose2D), *_prefixed("ref_", ReferenceSample), "v", "omega",
    *_prefixed("err_", TrackingError), "s4", "s5",
    *_prefixed("cmd_", WheelSpeeds), *_prefixed("cmd_", BodyTwist), *_prefixed("demanded_", BodyTwist), "saturated",
    *_prefixed("est_", Slip), *_prefixed("true_", Slip),
)
"""Columns of a :class:`SimulationResult`, as :func:`simulation_row` fills them: time (s);
measured pose ``x, y, yaw`` and true pose (m, m, rad); reference pose and twist (m/s, rad/s);
measured body twist (the mean over the last step); the tracker's error and surfaces; wheel
commands (rad/s) and their twist after and before saturation; 1.0 where saturated, else 0.0;
the slip estimate and the true slip (``left, right, sigma``)."""


def simulation_row(t: float, measured: MeasuredValues, truth: tuple[float, ...], reference: ReferenceSample,
                   tracked: TrackerValues, estimate: tuple[float, float, float]) -> tuple[float, ...]:
    """One step's values in the order of :data:`COLUMNS`: the plant's measured values and its
    ``true_values()``, the reference, the tracker's :data:`~.tracker.TrackerValues` and the slip
    estimate.

    Rows stay plain tuples of floats: those are untracked by the garbage collector, and a named
    tuple per step would cost the simulator 7 % of its run time.
    """
    x, y, yaw, forward, _lateral, yaw_rate, _left, _right = measured
    return (t, x, y, yaw, *truth[:3], *reference, forward, yaw_rate, *tracked, *estimate, *truth[3:])


@dataclass
class SimulationResult:
    """Time series of a run, one row per control step, columns as in :data:`COLUMNS`."""

    scenario: Scenario
    data: dict[str, FloatArray] = field(repr=False)

    def __getitem__(self, column: str) -> FloatArray:
        return self.data[column]

    def series(self) -> RunSeries:
        """The run in the form :func:`~.evaluation.evaluate_run` takes."""
        d = self.data
        return RunSeries(
            t=d["t"],
            tracking={"x_e": d["err_x"], "y_e": d["err_y"], "theta_e": d["err_yaw"],
                      "v": d["v"] - d["ref_v"], "omega": d["omega"] - d["ref_omega"]},
            estimate={"s_L": d["est_left"], "s_R": d["est_right"], "alpha": np.arctan(d["est_sigma"])},
            truth={"s_L": d["true_left"], "s_R": d["true_right"], "alpha": np.arctan(d["true_sigma"])},
            commands={"left": d["cmd_left"], "right": d["cmd_right"]},
            saturated=d["saturated"],
        )


def measured_input(measurement: PlantMeasurement) -> ObserverInput:
    """The observer's view of a plant measurement (what the ROS node builds from /odom and
    /joint_states)."""
    pose = measurement.pose
    return ObserverInput(measurement.stamp_ns, pose.x, pose.y, pose.yaw, measurement.forward_speed,
                         measurement.encoder_left, measurement.encoder_right)


def simulate(scenario: Scenario) -> SimulationResult:
    """Run ``scenario`` and return its time series.

    The loop calls the plant's, the observer's and the tracker's ``advance``: their ``step`` and
    ``update``, which the nodes call, without building a record per call (that would double the
    time of a run; docs/performance.md).
    """
    trajectory = scenario.trajectory.build()
    plant = build_plant(scenario.plant, scenario.slip)
    observer = SlidingModeSlipObserver(scenario.observer)
    tracker = scenario.controller.build()
    # The reference feedforward (off by default) needs the reference's rates; only the
    # sliding-mode tracker takes them.
    feedforward = (tracker if scenario.controller.reference_feedforward and isinstance(tracker, SlidingModeTracker)
                   else None)
    period_ns = scenario.control_period_ns
    dt = period_ns / NS_PER_S
    # One flat list of floats rather than a tuple per step: floats are not tracked by the garbage
    # collector, so the rows add no survivors that make its full collections more frequent (with
    # a batch's results alive in the process, those cost the simulator a tenth of its run time).
    values: list[float] = []
    measured = plant.measured
    for _ in range(scenario.steps):
        stamp_ns = plant.time_ns
        t = stamp_ns / NS_PER_S
        x, y, yaw, forward, _lateral, _yaw_rate, encoder_left, encoder_right = measured
        if feedforward is not None:
            reference, rates = trajectory.sample_with_rates(t)
        else:
            reference = trajectory.sample(t)
        try:
            slip = observer.advance(stamp_ns, x, y, yaw, forward, encoder_left, encoder_right)
            if feedforward is not None:
                tracked = feedforward.advance(x, y, yaw, reference, slip, dt, rates.domega)
            else:
                tracked = tracker.advance(x, y, yaw, reference, slip, dt)
        except (ControlDivergenceError, ObserverStepError) as exc:
            raise ControlDivergenceError(
                f"{scenario.name}: the closed loop diverged at t={t:.3f} s ({exc}); at this control "
                "rate these gains need saturated actuators") from exc
        values.extend(simulation_row(t, measured, plant.true_values(), reference, tracked, slip))
        measured = plant.advance(tracked[5], tracked[6], period_ns)
    table = np.array(values, dtype=np.float64).reshape(-1, len(COLUMNS))
    return SimulationResult(scenario, {name: column.copy() for name, column in zip(COLUMNS, table.T, strict=True)})
