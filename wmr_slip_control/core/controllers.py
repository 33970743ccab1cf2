"""Controller selection: which tracker runs, with which gains, shared by the tracker node and the
offline simulator so that both build the same tracker from the same parameters."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TypeAlias

from .fuzzy_pid import FuzzyPidConfig, FuzzyPidTracker
from .gains import CONSISTENT_GAINS, GainSet
from .tracker import SlidingModeGains, SlidingModeTracker, WheelMapping

CONTROLLERS = ("sliding_mode", "fuzzy_pid")

Tracker: TypeAlias = SlidingModeTracker | FuzzyPidTracker


@dataclass(frozen=True)
class ControllerSpec:
    """Which tracker runs, with which gains.

    Attributes:
        kind: "sliding_mode" or "fuzzy_pid".
        reaching_law: for sliding mode: "variable_exponent", "double_power" or "exponential".
        gains: sliding-mode gains in the paper's notation.
        lateral_gain: the optional lateral feedback k_y (1/m^2; 0 is the paper's law).
        reaching_step_limit: the discrete-time cap kappa on the reaching terms (0 is the
            paper's continuous-time law; see core.tracker.sliding_mode_twist).
        reference_feedforward: for sliding mode, the tracker takes the reference's
            (dv_r/dt, domega_r/dt) (offline from the trajectory, in ROS from /reference/rates)
            and adds the feedforward that makes the s5 dynamics exact for a varying omega_r
            (False: the paper's law; ignored for the fuzzy PID).
        fuzzy: fuzzy PID gains.
        mapping: wheel mapping (geometry, limits, slip compensation on/off).
        sliding_mode_gains: derived, not passed: for sliding mode the tracker gains built from
            ``gains``, ``reaching_law``, ``lateral_gain`` and ``reaching_step_limit`` (None for the fuzzy PID); building
            them here validates the spec, and every tracker from :meth:`build` shares them.
    """

    kind: str = "sliding_mode"
    reaching_law: str = "variable_exponent"
    gains: GainSet = CONSISTENT_GAINS
    lateral_gain: float = 0.0
    reaching_step_limit: float = 0.0
    reference_feedforward: bool = False
    fuzzy: FuzzyPidConfig = FuzzyPidConfig()
    mapping: WheelMapping = WheelMapping()
    sliding_mode_gains: SlidingModeGains | None = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.kind not in CONTROLLERS:
            raise ValueError(f"controller kind must be one of {CONTROLLERS}, got {self.kind!r}")
        built = (self.gains.sliding_mode_gains(self.reaching_law, self.lateral_gain, self.reaching_step_limit)
                 if self.kind == "sliding_mode" else None)
        # Frozen: a derived field can only be set through object.__setattr__.
        object.__setattr__(self, "sliding_mode_gains", built)

    def build(self) -> Tracker:
        """A fresh tracker (no previous command) for this spec."""
        if self.sliding_mode_gains is None:
            return FuzzyPidTracker(self.fuzzy, self.mapping)
        return SlidingModeTracker(self.sliding_mode_gains, self.mapping)
