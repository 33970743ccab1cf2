"""Cost of the core's control-loop pieces and the offline simulator's real-time factor.

Run: ``.venv/bin/python benchmarks/bench_core.py`` (or ``make bench``).

Every figure is the best of several repeats, and each is also printed as a ratio to a baseline
measured in the same process: one explicit-Euler step of a bare unicycle written in plain
Python, the least any Python control loop step can cost. Ratios travel between machines;
microseconds do not.
"""

from __future__ import annotations

import dataclasses
import math
import time

from bench_timing import CALLS, baseline, best_per_call

from wmr_slip_control.core.kinematics import WheelSpeeds
from wmr_slip_control.core.observer import ObserverInput, SlidingModeSlipObserver
from wmr_slip_control.core.plant import SkidSteerPlant
from wmr_slip_control.core.simulator import simulate
from wmr_slip_control.params.scenario import load_scenario

CONTROL_RATE_NS = 1_000_000
"""1 kHz, the rate the issue asks the real-time factor for."""


def main() -> None:
    scenario = load_scenario("paper_circle")
    fast = dataclasses.replace(scenario, control_period_ns=CONTROL_RATE_NS)
    reference = baseline()
    rows = []

    plant = SkidSteerPlant(fast.plant, fast.slip)
    commands = [WheelSpeeds(30.0 + 0.01 * (i % 7), 36.0 - 0.01 * (i % 5)) for i in range(CALLS)]
    rows.append(("plant step, 1 ms (1 sub-step)", best_per_call(lambda i: plant.step(commands[i], CONTROL_RATE_NS))))
    plant = SkidSteerPlant(scenario.plant, scenario.slip)
    rows.append(("plant step, 10 ms (10 sub-steps)",
                 best_per_call(lambda i: plant.step(commands[i], scenario.control_period_ns), CALLS // 10)))

    observer = SlidingModeSlipObserver(scenario.observer)
    inputs = [ObserverInput(i * CONTROL_RATE_NS, 1.5 * math.cos(1.2e-3 * i), 1.5 * math.sin(1.2e-3 * i),
                            1.2e-3 * i + math.pi / 2, 1.08, 21.0, 22.2) for i in range(CALLS)]
    state = {"k": 0}

    def observe(i: int) -> None:
        state["k"] += 1
        m = inputs[i]
        observer.update(m._replace(stamp_ns=state["k"] * CONTROL_RATE_NS))

    rows.append(("observer update", best_per_call(observe)))

    trajectory = scenario.trajectory.build()
    samples = [trajectory.sample(i * 1e-3) for i in range(CALLS)]
    tracker = scenario.controller.build()
    estimate = observer.estimate.slip
    from wmr_slip_control.core.geometry import Pose2D

    poses = [Pose2D(s.x - 0.01, s.y + 0.02, s.yaw + 0.01) for s in samples]
    rows.append(("tracker update", best_per_call(lambda i: tracker.update(poses[i], samples[i], estimate, 1e-3))))
    rows.append(("reference sample", best_per_call(lambda i: trajectory.sample(i * 1e-3 + 5e-4))))

    print(f"baseline (bare unicycle Euler step): {reference * 1e6:.2f} us\n")
    # Each node calls one of these per message; its budget is its control period.
    period = scenario.control_period_ns / 1e9
    print(f"| step | us per call | x baseline | share of a {period * 1e3:g} ms control period |")
    print("|---|---|---|---|")
    for name, seconds in rows:
        print(f"| {name} | {seconds * 1e6:.2f} | {seconds / reference:.0f} | {seconds / period:.2%} |")

    best = math.inf
    for _ in range(3):
        start = time.perf_counter()
        simulate(fast)
        best = min(best, time.perf_counter() - start)
    simulated = fast.duration_ns / 1e9
    print(f"\noffline simulator, {fast.name}, {simulated:g} s at 1 kHz ({fast.steps} steps, limited actuators): "
          f"{best:.2f} s wall, real-time factor {simulated / best:.0f}, "
          f"{best / fast.steps * 1e6:.1f} us per control step = {best / fast.steps / reference:.0f} x baseline")


if __name__ == "__main__":
    main()
