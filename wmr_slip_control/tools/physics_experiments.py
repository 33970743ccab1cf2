"""``wmr_physics``: the paper's experiments on the physics plant beside the kinematic one.

Offline (no ROS process), every run from the shipped scenarios (docs/physics.md shows the output):

1. the paper's circle, figure 8 and sine (Section 5.1) with each controller of Section 5.2: on
   the kinematic plant as shipped (slip 0.4 injected from 20 s), and on the physics plant with a
   pool of oil (mu 0.15, 1 m radius) where the reference is at 20 s;
2. the turning skid on dry ground: the no-slip wheel speeds of a circle, open loop, for a range
   of radii, on both robot presets; the slip and the effective track it amounts to;
3. a circle whose centripetal demand exceeds mu g on the oil (1.5 m/s on a 1 m radius: 2.25 m/s^2
   against 1.47 m/s^2), with the improved law and the observer;
4. the oil-patch experiment (Section 5.3): oil_patch (kinematic) beside oil_patch_physics;
5. what MuJoCo's soft friction costs: creep on a slope, deceleration of a sliding robot.

Markdown goes to stdout; ``--figures DIR`` writes ``physics_*.png``. ``make physics`` runs it into
docs/results/physics.md and docs/figures/.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np

from ..core.evaluation import evaluate_run
from ..core.kinematics import NO_SLIP, BodyTwist, SkidSteerGeometry, WheelSpeeds, inverse_kinematics
from ..core.metrics import Window
from ..core.physics import PhysicsPlant
from ..core.physics_config import PRESETS, SURFACES, FrictionPatch, PhysicsPlantConfig, Terrain, WheelServo
from ..core.simulator import Scenario, SimulationResult, simulate
from ..core.slip import SlipField
from ..core.tracker import ControlDivergenceError
from ..core.trajectories import TrajectorySpec
from ..params.scenario import load_scenario

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (backend must be chosen first)

ONSET = 20.0
"""s: the paper's slip step; the oil lies where the reference is then."""
OIL_RADIUS = 1.0
"""m: long enough along the path (1.1 s at the circle's 1.8 m/s) for the observer to settle."""
OIL = SURFACES["oil_on_concrete"]
TRAJECTORIES = ("paper_circle", "paper_figure8", "paper_sine")
CONTROLLERS = (("improved law + observer", "paper_circle"),
               ("improved law, no compensation", "baseline_no_compensation"),
               ("double power law + observer", "baseline_double_power"),
               ("fuzzy PID", "baseline_fuzzy_pid"))
WINDOWS = (Window("dry", 5.0, ONSET), Window("after_onset", ONSET, 40.0))
TURN_RADII = (0.15, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0)
TURN_SPEED = 0.5
"""m/s of the open-loop turns: slow, so that the skid is the turning's, not the centripetal's."""
PLANT_B_EFF = "mujoco, b_eff"
"""The physics plant with the tracker and observer on the effective track."""
CLEARPATH_HUSKY_MULTIPLIER = 1.875
"""Clearpath's wheel_separation_multiplier of the Husky (config/robots/husky_a200.yaml)."""
Row = dict[str, Any]


def on_physics(scenario: Scenario, patches: tuple[FrictionPatch, ...] = ()) -> Scenario:
    """``scenario`` on the physics plant (paper robot, dry concrete plus ``patches``): the same
    geometry, limits, noise, start and sub-step; no injected slip."""
    fields = {f.name: getattr(scenario.plant, f.name) for f in dataclasses.fields(scenario.plant)}
    plant = PhysicsPlantConfig(**{**fields, "terrain": Terrain(patches=patches)})
    return dataclasses.replace(scenario, name=scenario.name + "_physics", plant=plant, slip=SlipField(), windows=())


def oil_on_path(trajectory: TrajectorySpec, t: float = ONSET, radius: float = OIL_RADIUS) -> FrictionPatch:
    sample = trajectory.build().sample(t)
    return FrictionPatch("disk", sample.x, sample.y, radius, OIL)


def _evaluate(result: SimulationResult, windows: tuple[Window, ...]) -> dict[str, Any]:
    return evaluate_run(result.series(), windows)


def _summary(info: dict[str, Any], window: str) -> Row:
    entry = info["windows"].get(window, {"tracking": {}, "slip": {}})
    tracking, slip = entry["tracking"], entry["slip"]
    return {
        **{f"{v}_rmse": tracking[v]["rmse"] for v in ("x_e", "y_e", "theta_e") if v in tracking},
        **{f"{v}_est_rmse": slip[v]["rmse"] for v in ("s_L", "s_R", "alpha") if v in slip},
        "chattering": 0.5 * (info["chattering_index"]["left"] + info["chattering_index"]["right"]),
        "saturated": info["saturated_share"],
    }


def _run(scenario: Scenario) -> SimulationResult | None:
    try:
        return simulate(scenario)
    except ControlDivergenceError:
        return None


def with_track(scenario: Scenario, track_width: float) -> Scenario:
    """``scenario`` with the tracker's and the observer's kinematics on another track width (the
    plant keeps its own): the calibration a diff_drive_controller's wheel_separation_multiplier makes."""
    geometry = dataclasses.replace(scenario.controller.mapping.geometry, track_width=track_width)
    mapping = dataclasses.replace(scenario.controller.mapping, geometry=geometry)
    return dataclasses.replace(scenario, controller=dataclasses.replace(scenario.controller, mapping=mapping),
                               observer=dataclasses.replace(scenario.observer, geometry=geometry))


def paper_runs(track_ratio: float) -> tuple[list[Row], dict[str, SimulationResult]]:
    """Each trajectory and controller on the kinematic plant, on the physics plant, and on the
    physics plant with the tracker and observer on the effective track ``track_ratio`` b."""
    rows: list[Row] = []
    kept: dict[str, SimulationResult] = {}
    for trajectory_name in TRAJECTORIES:
        base = load_scenario(trajectory_name)
        patch = oil_on_path(base.trajectory)
        for label, controller_name in CONTROLLERS:
            source = load_scenario(controller_name)
            kinematic = dataclasses.replace(base, controller=source.controller, observer=source.observer)
            physical = on_physics(kinematic, (patch,))
            effective = with_track(physical, track_ratio * physical.plant.geometry.track_width)
            for plant, scenario in (("kinematic", kinematic), ("mujoco", physical), (PLANT_B_EFF, effective)):
                result = _run(scenario)
                row: Row = {"trajectory": trajectory_name, "controller": label, "plant": plant,
                            "diverged": result is None}
                if result is not None:
                    info = _evaluate(result, WINDOWS)
                    row["dry"] = _summary(info, "dry")
                    row["after"] = _summary(info, "after_onset")
                    kept[f"{trajectory_name}/{label}/{plant}"] = result
                rows.append(row)
    return rows, kept


def turning_skid(preset_name: str) -> list[Row]:
    """Open loop: the wheels turn at the no-slip speeds of a circle of each radius."""
    preset = PRESETS[preset_name]
    geometry: SkidSteerGeometry = preset.geometry
    rows = []
    for radius in TURN_RADII:
        plant = PhysicsPlant(PhysicsPlantConfig(geometry=geometry, body=preset.body, servo=preset.servo,
                                                limits=preset.limits), SlipField())
        wheels = inverse_kinematics(BodyTwist(TURN_SPEED, TURN_SPEED / radius), NO_SLIP, geometry)
        late = [plant.step(wheels, 10_000_000) for _ in range(500)][-100:]
        yaw_rate = float(np.mean([m.yaw_rate for m in late]))
        left = float(np.mean([m.encoder_left for m in late]))
        right = float(np.mean([m.encoder_right for m in late]))
        rows.append({
            "radius": radius, "commanded_yaw_rate": TURN_SPEED / radius, "yaw_rate": yaw_rate,
            "speed": float(np.mean([m.forward_speed for m in late])),
            "s_L": float(np.mean([m.true_slip.left for m in late])),
            "s_R": float(np.mean([m.true_slip.right for m in late])),
            "alpha": float(np.mean([math.atan(m.true_slip.sigma) for m in late])),
            "track_ratio": geometry.wheel_radius * (right - left) / yaw_rate / geometry.track_width,
            "torque": float(np.max(np.abs(plant.data.actuator_force))), "max_torque": preset.servo.max_torque,
        })
    return rows


def centripetal(track_ratio: float) -> tuple[list[Row], dict[str, SimulationResult]]:
    """1.5 m/s on a 1 m circle: 2.25 m/s^2, between the oil's mu g and the concrete's; the tracker
    and observer on the effective track, so that the dry run shows what the oil adds."""
    base = load_scenario("oil_patch_physics")
    trajectory = dataclasses.replace(base.trajectory, speed=1.5, yaw_rate=1.5)
    limits = dataclasses.replace(base.plant.limits, max_wheel_speed=80.0, max_wheel_accel=200.0)
    patch = FrictionPatch("disk", *trajectory.build().sample(2.0)[:2], 0.6, OIL)
    rows, kept = [], {}
    for controller_label, source in (("improved law + observer", base.controller),
                                     ("fuzzy PID", load_scenario("baseline_fuzzy_pid").controller)):
        command_limits = dataclasses.replace(source.mapping.limits, max_wheel_speed=80.0, max_wheel_accel=200.0)
        mapping = dataclasses.replace(source.mapping, limits=command_limits)
        controller = dataclasses.replace(source, mapping=mapping)
        for label, patches in (("dry", ()), ("oil on the circle", (patch,))):
            plant = dataclasses.replace(base.plant, limits=limits, terrain=Terrain(patches=patches))
            scenario = with_track(dataclasses.replace(base, trajectory=trajectory, plant=plant, controller=controller,
                                                      duration_ns=8_000_000_000),
                                  track_ratio * base.plant.geometry.track_width)
            result = simulate(scenario)
            d = result.data
            # The centre of mass' acceleration across its path, from the true positions.
            dt = scenario.control_period_ns / 1e9
            vx, vy = np.gradient(d["true_x"], dt), np.gradient(d["true_y"], dt)
            ax, ay = np.gradient(vx, dt), np.gradient(vy, dt)
            lateral = np.abs(vx * ay - vy * ax) / np.maximum(np.hypot(vx, vy), 1e-3)
            on_oil = np.array([patch.weight(x, y) > 0.99 for x, y in zip(d["true_x"], d["true_y"])])
            mask = on_oil if patches and on_oil.any() else d["t"] > 2.0
            info = _evaluate(result, (Window("all", 2.0, 8.0),))
            rows.append({"case": f"{controller_label}, {label}", "lateral_accel": float(np.median(lateral[mask])),
                         "alpha_true": float(np.mean(np.arctan(d["true_sigma"][mask]))),
                         "alpha_true_peak": float(np.max(np.abs(np.arctan(d["true_sigma"][d["t"] > 2.0])))),
                         "alpha_est": float(np.mean(np.arctan(d["est_sigma"][mask]))),
                         "s_L": float(np.mean(d["true_left"][mask])), "s_R": float(np.mean(d["true_right"][mask])),
                         "s_L_est": float(np.mean(d["est_left"][mask])),
                         "s_R_est": float(np.mean(d["est_right"][mask])),
                         "position_error_max": float(np.max(np.hypot(d["err_x"], d["err_y"])[d["t"] > 2.0])),
                         "samples_on_oil": int(on_oil.sum()) if patches else 0, **_summary(info, "all")})
            kept[f"{controller_label}, {label}"] = result
    return rows, kept


def friction_artifacts() -> list[Row]:
    """Why the friction time constant is 0.5 s (a turn on the spot at MuJoCo's default 0.02 s and at
    0.5 s), and what it costs: creep of a robot held on a slope below atan(mu), the deceleration of
    one sliding on locked wheels."""
    rows = []
    geometry = PhysicsPlantConfig().geometry
    coulomb_factor = 2.0 * geometry.track_width / (geometry.track_width ** 2 + geometry.wheelbase ** 2)
    for time_constant in (0.02, 0.5):
        plant = PhysicsPlant(PhysicsPlantConfig(friction_time_constant=time_constant), SlipField())
        contacts = []
        late = []
        for k in range(300):
            m = plant.step(WheelSpeeds(-10.0, 10.0), 10_000_000)
            if k >= 150:
                late.append(m)
                contacts.append(plant.data.ncon)
        rolling = geometry.wheel_radius * float(np.mean([m.encoder_right for m in late]))
        yaw_rate = float(np.mean([m.yaw_rate for m in late]))
        rows.append({"case": f"turn on the spot, friction time constant {time_constant:g} s",
                     "value": yaw_rate / (coulomb_factor * rolling), "unit": "yaw rate / Coulomb rate"})
        rows.append({"case": f"turn on the spot, friction time constant {time_constant:g} s",
                     "value": 1.0 - float(np.mean(contacts)) / 4.0, "unit": "share of wheel contacts lost"})
    stiff = WheelServo(50.0, 20.0)  # holds the wheels: mu N r is far below 20 N m
    mu = SURFACES["dry_concrete"].sliding
    for degrees in (10.0, 20.0, 30.0):
        plant = PhysicsPlant(PhysicsPlantConfig(servo=stiff, terrain=Terrain(slope=math.radians(degrees))), SlipField())
        late = [plant.step(WheelSpeeds(0.0, 0.0), 10_000_000) for _ in range(300)][-100:]
        rows.append({"case": f"wheels held on a {degrees:g} degree slope (atan mu = {math.degrees(math.atan(mu)):.1f})",
                     "value": float(np.mean([m.forward_speed for m in late])), "unit": "m/s (creep)"})
    for speed in (2.0, 0.5):
        plant = PhysicsPlant(PhysicsPlantConfig(servo=stiff), SlipField())
        plant.step(WheelSpeeds(0.0, 0.0), 100_000_000)
        plant.data.qvel[0] = speed
        sliding = [plant.step(WheelSpeeds(0.0, 0.0), 10_000_000) for _ in range(10)]
        deceleration = (speed - sliding[-1].forward_speed) / 0.1
        rows.append({"case": f"sliding on locked wheels from {speed:g} m/s, first 0.1 s",
                     "value": deceleration / (mu * 9.81), "unit": "deceleration / (mu g)"})
    return rows


def oil_patch_runs() -> tuple[list[Row], dict[str, SimulationResult]]:
    windows = (Window("dry", 0.5, 2.3), Window("oil", 2.3, 4.4), Window("after", 4.4, 10.0))
    rows, kept = [], {}
    for name in ("oil_patch", "oil_patch_physics"):
        result = simulate(load_scenario(name))
        info = _evaluate(result, windows)
        rows.append({"scenario": name, **{w.name: _summary(info, w.name) for w in windows}})
        kept[name] = result
    return rows, kept


def _f(value: float | None, digits: int = 3) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.{digits}g}"


def report(paper: list[Row], turns: dict[str, list[Row]], centripetal_rows: list[Row], oil: list[Row],
           artifacts: list[Row]) -> str:
    lines = ["# The paper's experiments on the physics plant (wmr_physics)", "",
             "Generated by `make physics` (`wmr_physics --figures docs/figures`); discussed in docs/physics.md.", ""]
    for window, title in (("after", f"after the onset [{ONSET:g}, 40) s"), ("dry", f"on dry ground [5, {ONSET:g}) s")):
        lines += [f"## 1. Circle, figure 8, sine: {title}", "",
                  "Kinematic plant: slip 0.4 injected from 20 s (as shipped); mujoco: the oil where the reference "
                  f"is at 20 s; {PLANT_B_EFF}: the same with the tracker and observer on the effective track "
                  "(section 2). RMSE of the pose errors and of the slip estimate against the truth; chattering: mean "
                  "RMS second difference of the wheel commands (rad/s); saturated: share of commands at a limit.", "",
                  "| trajectory | controller | plant | x_e [m] | y_e [m] | theta_e [rad] | s_L est. | s_R est. | "
                  "alpha est. [rad] | chattering | saturated |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for row in paper:
            if row["diverged"]:
                lines.append(f"| {row['trajectory']} | {row['controller']} | {row['plant']} | diverged |||||||| ")
                continue
            s = row[window]
            lines.append(f"| {row['trajectory']} | {row['controller']} | {row['plant']} | {_f(s.get('x_e_rmse'))} | "
                         f"{_f(s.get('y_e_rmse'))} | {_f(s.get('theta_e_rmse'))} | {_f(s.get('s_L_est_rmse'))} | "
                         f"{_f(s.get('s_R_est_rmse'))} | {_f(s.get('alpha_est_rmse'))} | {_f(s['chattering'])} | "
                         f"{_f(s['saturated'], 2)} |")
        lines.append("")
    lines += ["## 2. Turning skid on dry concrete (open loop, no-slip wheel speeds, "
              f"{TURN_SPEED:g} m/s)", "",
              "track ratio: the effective track r (w_R - w_L) / omega over the geometric one.", "",
              "| robot | radius [m] | yaw rate commanded [rad/s] | yaw rate [rad/s] | speed [m/s] | s_L | s_R | "
              "alpha [rad] | track ratio | peak torque / limit |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for robot, rows in turns.items():
        for r in rows:
            lines.append(f"| {robot} | {r['radius']:g} | {_f(r['commanded_yaw_rate'])} | {_f(r['yaw_rate'])} | "
                         f"{_f(r['speed'])} | {_f(r['s_L'])} | {_f(r['s_R'])} | {_f(r['alpha'])} | "
                         f"{_f(r['track_ratio'])} | {_f(r['torque'] / r['max_torque'], 2)} |")
    lines += ["", f"Clearpath's own calibration of the Husky's effective track: wheel_separation_multiplier "
              f"{CLEARPATH_HUSKY_MULTIPLIER:g}.", "",
              "## 3. Centripetal demand beyond mu g on the oil (1.5 m/s on a 1 m circle, effective track; "
              "the observer runs beside both trackers)",
              "", f"mu g: dry {SURFACES['dry_concrete'].sliding * 9.81:.2f} m/s^2, oil {OIL.sliding * 9.81:.2f} m/s^2; "
              "demand 2.25 m/s^2. Means over the samples with every wheel on the oil (dry, or a robot that never "
              "gets onto it: after 2 s).", "",
              "| case | centripetal accel. [m/s^2] | alpha true [rad] | alpha est. [rad] | alpha true, peak [rad] | "
              "s_L true | s_L est. | s_R true | s_R est. | max position error [m] | chattering | saturated |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in centripetal_rows:
        lines.append(f"| {r['case']} | {_f(r['lateral_accel'])} | {_f(r['alpha_true'])} | {_f(r['alpha_est'])} | "
                     f"{_f(r['alpha_true_peak'])} | "
                     f"{_f(r['s_L'])} | {_f(r['s_L_est'])} | {_f(r['s_R'])} | {_f(r['s_R_est'])} | "
                     f"{_f(r['position_error_max'])} | {_f(r['chattering'])} | {_f(r['saturated'], 2)} |")
    lines += ["", "## 4. The oil-patch experiment (Section 5.3): kinematic beside physics", "",
              "| scenario | window | x_e [m] | y_e [m] | theta_e [rad] | s_L est. | s_R est. | alpha est. [rad] | "
              "chattering | saturated |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in oil:
        for window in ("dry", "oil", "after"):
            s = r[window]
            lines.append(f"| {r['scenario']} | {window} | {_f(s.get('x_e_rmse'))} | {_f(s.get('y_e_rmse'))} | "
                         f"{_f(s.get('theta_e_rmse'))} | {_f(s.get('s_L_est_rmse'))} | {_f(s.get('s_R_est_rmse'))} | "
                         f"{_f(s.get('alpha_est_rmse'))} | {_f(s['chattering'])} | {_f(s['saturated'], 2)} |")
    lines += ["", "## 5. Why the friction time constant is 0.5 s, and what it costs (dry concrete, paper robot)", "",
              "| case | value | unit |", "|---|---|---|"]
    lines += [f"| {r['case']} | {_f(r['value'])} | {r['unit']} |" for r in artifacts]
    return "\n".join(lines) + "\n"


def _save(fig: plt.Figure, path: Path) -> Path:
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=72)
    plt.close(fig)
    return path


def figures(runs: dict[str, SimulationResult], turns: dict[str, list[Row]], circles: dict[str, SimulationResult],
            oil: dict[str, SimulationResult], directory: Path) -> list[Path]:
    paths = []
    fig, axes = plt.subplots(len(TRAJECTORIES), 3, figsize=(18, 10), sharex=True)
    for row, trajectory in zip(axes, TRAJECTORIES):
        for ax, plant in zip(row, ("kinematic", "mujoco", PLANT_B_EFF)):
            for label, _name in CONTROLLERS:
                result = runs.get(f"{trajectory}/{label}/{plant}")
                if result is not None:
                    ax.semilogy(result["t"], np.hypot(result["err_x"], result["err_y"]) + 1e-6, lw=1, label=label)
            ax.axvline(ONSET, color="k", ls=":", lw=1)
            ax.set_title(f"{trajectory}, {plant} plant")
            ax.set_ylabel("position error [m]")
            ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    paths.append(_save(fig, directory / "physics_trajectories.png"))

    result = runs[f"paper_sine/improved law + observer/{PLANT_B_EFF}"]
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    for ax, name, label in zip(axes, ("left", "right", "sigma"), ("s_L", "s_R", "alpha [rad]")):
        truth, estimate = result[f"true_{name}"], result[f"est_{name}"]
        if name == "sigma":
            truth, estimate = np.arctan(truth), np.arctan(estimate)
        ax.plot(result["t"], truth, "k", lw=1, label="truth (physics)")
        ax.plot(result["t"], estimate, "r", lw=1, label="observer")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].set_title(f"paper_sine, {PLANT_B_EFF}, improved law + observer: oil from about 20 s")
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("t [s]")
    paths.append(_save(fig, directory / "physics_slip_estimate.png"))

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    for robot, rows in turns.items():
        curvature = [1.0 / r["radius"] for r in rows]
        axes[0].plot(curvature, [r["s_L"] for r in rows], "o-", label=f"{robot} s_L (inner)")
        axes[0].plot(curvature, [r["s_R"] for r in rows], "s--", label=f"{robot} s_R (outer)")
        axes[1].plot(curvature, [r["track_ratio"] for r in rows], "o-", label=robot)
    axes[1].axhline(CLEARPATH_HUSKY_MULTIPLIER, color="k", ls=":", lw=1, label="Clearpath's Husky multiplier")
    axes[0].set_title("true slip on dry concrete, no-slip wheel speeds")
    axes[1].set_title("effective track / geometric track")
    for ax in axes:
        ax.set_xlabel("curvature 1/R [1/m]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    paths.append(_save(fig, directory / "physics_turning_skid.png"))

    fig, axes = plt.subplots(1, 2, figsize=(13, 5))
    for label, result in circles.items():
        if not label.startswith("fuzzy"):
            continue
        axes[0].plot(result["true_x"], result["true_y"], lw=1, label=label)
        axes[1].plot(result["t"], np.arctan(result["true_sigma"]), lw=1, label=f"{label}: truth")
        axes[1].plot(result["t"], np.arctan(result["est_sigma"]), lw=1, ls="--", label=f"{label}: estimate")
    first = circles["fuzzy PID, dry"]
    axes[0].plot(first["ref_x"], first["ref_y"], "k--", lw=1, label="reference")
    patch = circles["fuzzy PID, oil on the circle"].scenario.plant
    if isinstance(patch, PhysicsPlantConfig) and patch.terrain.patches:
        p = patch.terrain.patches[0]
        axes[0].add_patch(plt.Circle((p.center_x, p.center_y), p.half_x, color="orange", alpha=0.3, label="oil"))
    axes[0].set_aspect("equal", adjustable="datalim")
    axes[0].set_title("1.5 m/s on a 1 m circle, fuzzy PID (the observer runs beside it)")
    axes[1].set_title("sideslip alpha [rad]")
    axes[1].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    paths.append(_save(fig, directory / "physics_centripetal.png"))

    fig, axes = plt.subplots(1, 3, figsize=(16, 4.5))
    for name, result in oil.items():
        axes[0].plot(result["true_x"], result["true_y"], lw=1, label=name)
        axes[1].plot(result["t"], result["true_left"], lw=1, label=f"{name} truth")
        axes[1].plot(result["t"], result["est_left"], lw=1, ls="--", label=f"{name} estimate")
        axes[2].plot(result["t"], np.hypot(result["err_x"], result["err_y"]), lw=1, label=name)
    axes[0].set_aspect("equal", adjustable="datalim")
    for ax, title in zip(axes, ("path", "s_L", "position error [m]")):
        ax.set_title(title)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    paths.append(_save(fig, directory / "physics_oil_patch.png"))
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="wmr_physics", description=__doc__.split("\n\n")[0])
    parser.add_argument("--figures", type=Path, help="write physics_*.png to this directory")
    args = parser.parse_args(argv)
    turns = {name: turning_skid(name) for name in ("paper", "husky")}
    # The measured ratio to one decimal (1.98-2.01 over the radii): a calibration, not a fit.
    track_ratio = round(float(np.median([r["track_ratio"] for r in turns["paper"]])), 1)
    paper, runs = paper_runs(track_ratio)
    centripetal_rows, circles = centripetal(track_ratio)
    oil_rows, oil = oil_patch_runs()
    print(report(paper, turns, centripetal_rows, oil_rows, friction_artifacts()), end="")
    if args.figures:
        for path in figures(runs, turns, circles, oil, args.figures):
            print(f"figure: {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
