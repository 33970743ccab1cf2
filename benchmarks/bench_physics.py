"""The physics plant's cost beside the kinematic plant's, measured in the same run.

Run: ``.venv/bin/python benchmarks/bench_physics.py [--ros-duration S]`` (or ``make bench``).

1. One 10 ms plant step (10 sub-steps; motor ramp and lag on, as in the oil-patch scenarios) of
   each plant, and MuJoCo's own ``mj_step`` of the same model (1 ms) for what the package adds.
2. Offline: the paper's circle, 40 s, 1 ms physics, the whole closed loop (observer, tracker,
   plant) at the scenario's 100 Hz and at 1 kHz control: real-time factors on both plants.
3. The ROS lockstep pipeline (five node processes and the recorder, ``wmr_bringup``): the
   real-time factor of oil_patch_physics beside oil_patch, the same run on the kinematic plant.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import mujoco
from bench_timing import baseline, best_per_call

from wmr_slip_control.core.kinematics import WheelSpeeds
from wmr_slip_control.core.physics import PhysicsPlant
from wmr_slip_control.core.physics_config import PhysicsPlantConfig
from wmr_slip_control.core.plant import ActuatorLimits, SkidSteerPlant
from wmr_slip_control.core.simulator import simulate
from wmr_slip_control.core.slip import SlipField
from wmr_slip_control.params.scenario import load_scenario
from wmr_slip_control.tools.launch import find_executable, ros_environment, session_domain_id
from wmr_slip_control.tools.physics_experiments import on_physics

STEP_NS = 10_000_000
STEPS = 2_000


def plant_steps(reference: float) -> None:
    limits = ActuatorLimits(30.0, 60.0, 0.05)
    commands = [WheelSpeeds(12.0 + 0.01 * (i % 7), 13.0 - 0.01 * (i % 5)) for i in range(STEPS)]
    kinematic = SkidSteerPlant(dataclasses.replace(load_scenario("oil_patch").plant, limits=limits), SlipField())
    physical = PhysicsPlant(PhysicsPlantConfig(limits=limits), SlipField())
    noslip = PhysicsPlant(PhysicsPlantConfig(limits=limits, noslip_iterations=3), SlipField())
    bare = PhysicsPlant(PhysicsPlantConfig(limits=limits), SlipField())
    bare.data.ctrl[:] = 12.0
    rows = [
        ("kinematic plant, 10 ms step", best_per_call(lambda i: kinematic.step(commands[i], STEP_NS), STEPS)),
        ("physics plant, 10 ms step", best_per_call(lambda i: physical.step(commands[i], STEP_NS), STEPS)),
        ("physics plant with noslip_iterations 3, 10 ms step",
         best_per_call(lambda i: noslip.step(commands[i], STEP_NS), STEPS)),
        ("MuJoCo alone, 10 x mj_step (1 ms)", best_per_call(lambda i: mujoco.mj_step(bare.model, bare.data, 10),
                                                            STEPS)),
    ]
    kinematic_cost = rows[0][1]
    print("plant step cost (best of 5):")
    print("| step | us | / baseline | / kinematic plant |")
    print("|---|---|---|---|")
    for name, seconds in rows:
        print(f"| {name} | {seconds * 1e6:.1f} | {seconds / reference:.0f} | {seconds / kinematic_cost:.2f} |")


def offline() -> None:
    circle = load_scenario("paper_circle")
    print("\noffline closed loop, paper_circle, 40 s simulated, physics time step 1 ms (best of 3):")
    print("| plant | control | wall [s] | real-time factor | / kinematic |")
    print("|---|---|---|---|---|")
    for period_ns in (10_000_000, 1_000_000):
        kinematic = dataclasses.replace(circle, control_period_ns=period_ns)
        walls = {}
        for label, scenario in (("kinematic", kinematic), ("mujoco", on_physics(kinematic))):
            best = float("inf")
            for _ in range(3):
                start = time.perf_counter()
                simulate(scenario)
                best = min(best, time.perf_counter() - start)
            walls[label] = best
            seconds = scenario.duration_ns / 1e9
            print(f"| {label} | {1e9 / period_ns:.0f} Hz | {best:.2f} | {seconds / best:.1f} | "
                  f"{walls['kinematic'] / best:.2f} |")
    print("  aim: >= 20x real time with 1 kHz physics")


def pipeline_factor(scenario: str, duration: float, domain: int, workdir: Path, run: int) -> float:
    extra = workdir / f"{scenario}.yaml"
    extra.write_text(f"skid_steer_sim:\n  ros__parameters:\n    duration: {duration}\n")
    completed = subprocess.run([str(find_executable("wmr_bringup")), scenario, "--output",
                                str(workdir / f"{scenario}_{run}"),
                                "--params-file", str(extra), "--domain-id", str(domain)],
                               capture_output=True, text=True, env=ros_environment(domain), timeout=600)
    output = completed.stdout + completed.stderr
    if completed.returncode != 0:
        raise SystemExit(f"wmr_bringup {scenario} failed:\n{output[-3000:]}")
    return next(float(line.rsplit("real-time factor ", 1)[1].split(")")[0])
                for line in output.splitlines() if "real-time factor" in line)


def ros(duration: float, repeats: int) -> None:
    domain = session_domain_id()
    factors: dict[str, list[float]] = {"oil_patch": [], "oil_patch_physics": []}
    with tempfile.TemporaryDirectory() as tmp:
        # Alternating, so that a change in the machine's load falls on both alike.
        for run in range(repeats):
            for name, values in factors.items():
                values.append(pipeline_factor(name, duration, domain, Path(tmp), run))
    kinematic, physical = (statistics.median(factors[name]) for name in factors)
    print(f"\nROS lockstep pipeline, {duration:g} s simulated at 100 Hz, 5 node processes + recorder "
          f"(median of {repeats} alternating runs):")
    print(f"  oil_patch (kinematic plant): real-time factor {kinematic:.2f} "
          f"({', '.join(f'{v:.2f}' for v in factors['oil_patch'])})")
    print(f"  oil_patch_physics (MuJoCo plant): real-time factor {physical:.2f} "
          f"({', '.join(f'{v:.2f}' for v in factors['oil_patch_physics'])})")
    print(f"  ratio physics / kinematic: {physical / kinematic:.2f} (aim: >= 0.8)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ros-duration", type=float, default=10.0,
                        help="simulated seconds of each ROS run (0: skip the ROS comparison)")
    parser.add_argument("--ros-repeats", type=int, default=3, help="ROS runs of each plant")
    args = parser.parse_args()
    plant_steps(baseline())
    offline()
    if args.ros_duration > 0.0:
        ros(args.ros_duration, max(1, args.ros_repeats))


if __name__ == "__main__":
    main()
