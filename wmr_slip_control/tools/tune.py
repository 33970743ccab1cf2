"""``wmr_tune``: sliding-mode gains tuned by Optuna across a set of slip scenarios and initial errors.

Each trial's gains run every case of the training sweep spec (``--train``, the sweep format of
docs/sweeps.md: a base scenario with grid axes and draws); its cost is the mean over the cases
of the objectives of :func:`case_objectives` (docs/tuning.md §5). The result is a tracker
params file (``DIR/tracker_tuned.yaml``) that ``tracker --ros-args --params-file`` takes as it
is, and a report comparing it with the ``paper`` and ``consistent`` presets on held-out specs
(``--holdout``), with the Pareto front as a figure.

The study lives in an Optuna journal file (``DIR/study.journal``): the driver asks for a batch
of trials, runs their cases through the sweep backends (local, process or Ray) and tells the
results, so an interrupted study resumes and the trials need no shared file system.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import sys
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..core.evaluation import TRACKING_VARIABLES
from ..core.gains import GAIN_PRESETS, GainSet
from ..core.geometry import wrap_angle
from ..core.kinematics import NO_SLIP, WheelSpeeds, forward_kinematics
from ..core.metrics import DEFAULT_BAND_FRACTION
from ..core.simulator import Scenario
from ..core.tracker import sideslip_reference, tracking_error
from ..params.scenario import config_dir
from ..params.spec import ParameterError
from .backends import BACKENDS, BackendError, Row, open_backend
from .interrupts import run_interruptible
from .sweep import Progress
from .sweep_spec import GAIN_PREFIX, SpecError, SweepSpec, load_spec

SAMPLERS = ("tpe", "cmaes", "nsga2")
OBJECTIVES = ("adjust", "rmse", "chattering", "saturation")
DEFAULT_WEIGHTS = {"adjust": 1.0, "rmse": 10.0, "chattering": 0.05, "saturation": 1.0}
"""Weights of the single-objective cost (s per unit): 0.1 m or rad of RMSE after the slip onset
costs as much as 1 s of adjust time, 20 rad/s of chattering index as 1 s, and commands at a limit
all the time as 1 s."""
DIVERGED = {"rmse": 10.0, "chattering": 1000.0, "saturation": 1.0}
"""What a diverged case counts for; its adjust objective is three times its transient window."""
POSITION_AND_HEADING = ("x_e", "y_e", "theta_e")
GAIN_NAMES = tuple(field.name for field in dataclasses.fields(GainSet))
CONSTRAINED_SPACE: dict[str, tuple[float, float, bool]] = {
    # name: (low, high, log scale); the paper's lambda > 1 and 0 < B < 1 hold by construction
    **{f"mu{i}{j}": (0.2, 50.0, True) for i in (1, 2) for j in (1, 2, 3)},
    "lambda1": (1.05, 4.0, False), "lambda2": (1.05, 4.0, False), "B": (0.05, 0.95, False),
    "n1": (0.5, 100.0, True), "n2": (0.5, 100.0, True),
}
UNCONSTRAINED_SPACE = {**CONSTRAINED_SPACE, "lambda1": (0.1, 4.0, False), "lambda2": (0.1, 4.0, False),
                       "B": (0.05, 2.0, False)}
FLOOR = {name: floor for name, _unit, floor in TRACKING_VARIABLES}
STUDY_NAME = "wmr_tune"
JOURNAL = "study.journal"


class TuneError(ValueError):
    """Bad tuning input; one line."""


# ----------------------------------------------------------------------------- constraints

def constraint_violations(gains: GainSet) -> list[str]:
    """The paper's constraints (lambda1, lambda2 > 1, 0 < B < 1, n1, n2 > 0) that ``gains`` break,
    each as ``"lambda1 = 0.2 breaks lambda1 > 1"``."""
    checks = (("lambda1", gains.lambda1 > 1.0, "lambda1 > 1"), ("lambda2", gains.lambda2 > 1.0, "lambda2 > 1"),
              ("B", 0.0 < gains.B < 1.0, "0 < B < 1"), ("n1", gains.n1 > 0.0, "n1 > 0"),
              ("n2", gains.n2 > 0.0, "n2 > 0"))
    return [f"{name} = {getattr(gains, name):g} breaks {rule}" for name, ok, rule in checks if not ok]


# ----------------------------------------------------------------------------- cost

def case_objectives(row: Row) -> dict[str, float]:
    """One case's objectives from its sweep row:

    ``adjust``
        sum of the transient adjust times of x_e, y_e and theta_e (s); a variable that does not
        settle counts the whole transient window;
    ``rmse``
        sum of the RMSE of x_e, y_e (m) and theta_e (rad) after the slip onset (the whole run
        when there is no onset);
    ``chattering``
        mean of the left and right chattering index (rad/s);
    ``saturation``
        share of commands at a limit.

    A diverged case counts three transient windows and :data:`DIVERGED`.
    """
    window = float(row.get("transient.end") or 0.0) - float(row.get("transient.start") or 0.0)
    if row.get("diverged"):
        return {"adjust": 3.0 * window, **DIVERGED}
    adjust = 0.0
    for name in POSITION_AND_HEADING:
        value = row.get(f"transient.{name}.adjust_time")
        adjust += window if value is None or not math.isfinite(value) else float(value)
    after = "after_onset" if f"after_onset.{POSITION_AND_HEADING[0]}.rmse" in row else "whole"
    rmse = sum(float(row[f"{after}.{name}.rmse"]) for name in POSITION_AND_HEADING)
    chattering = 0.5 * (float(row["chattering_index.left"]) + float(row["chattering_index.right"]))
    return {"adjust": adjust, "rmse": rmse, "chattering": chattering,
            "saturation": float(row.get("saturated_share") or 0.0)}


def mean_objectives(rows: Sequence[Row]) -> dict[str, float]:
    per_case = [case_objectives(row) for row in rows]
    return {name: float(np.mean([c[name] for c in per_case])) for name in OBJECTIVES}


def scalar_cost(objectives: Mapping[str, float], weights: Mapping[str, float]) -> float:
    return float(sum(weights[name] * objectives[name] for name in OBJECTIVES))


# ----------------------------------------------------------------------------- lower bound

def settling_lower_bound(scenario: Scenario, step: float = 1e-3) -> dict[str, float]:
    """Lower bounds (s) on the transient adjust times that the plant's wheel limits allow,
    without slip, for a robot that starts at rest (docs/tuning.md §6):

    ``position``
        x_e and y_e cannot both be within their bands before the robot could have reached the
        reference's position: driving straight, with full wheel acceleration up to full wheel
        speed (bang-bang on v), it covers at most ``a t^2 / 2``, then ``v t - v^2 / (2 a)``;
    ``heading``
        theta_e cannot be within its band before a turn at full yaw acceleration up to full
        yaw rate (bang-bang on omega) could have removed it.

    Each bound relaxes the others' use of the same wheels, so both hold at once. ``inf`` when
    the limits never allow it within 60 s.
    """
    plant = scenario.plant
    geometry = plant.geometry
    speed = forward_kinematics(WheelSpeeds(plant.limits.max_wheel_speed, plant.limits.max_wheel_speed), NO_SLIP,
                               geometry).v
    accel = forward_kinematics(WheelSpeeds(plant.limits.max_wheel_accel, plant.limits.max_wheel_accel), NO_SLIP,
                               geometry).v
    yaw_rate = forward_kinematics(WheelSpeeds(-plant.limits.max_wheel_speed, plant.limits.max_wheel_speed),
                                  NO_SLIP, geometry).omega
    yaw_accel = forward_kinematics(WheelSpeeds(-plant.limits.max_wheel_accel, plant.limits.max_wheel_accel),
                                   NO_SLIP, geometry).omega
    trajectory = scenario.trajectory.build()
    start = plant.initial_pose
    initial = tracking_error(start, sideslip_reference(trajectory.sample(0.0), 0.0), 0.0)

    def band(name: str, value: float) -> float:
        return max(DEFAULT_BAND_FRACTION * abs(value), FLOOR[name])

    position_band = math.hypot(band("x_e", initial.x), band("y_e", initial.y))
    heading_band = band("theta_e", initial.yaw)
    bounds = {"position": math.inf, "heading": math.inf}
    previous_yaw = trajectory.sample(0.0).yaw
    turned = wrap_angle(previous_yaw - start.yaw)  # the reference's heading, unwrapped, minus the robot's start
    for t in np.arange(0.0, 60.0, step):
        sample = trajectory.sample(float(t))
        turned += wrap_angle(sample.yaw - previous_yaw)
        previous_yaw = sample.yaw
        if math.isinf(bounds["position"]) and (
                math.hypot(sample.x - start.x, sample.y - start.y) - _reach(float(t), speed, accel) <= position_band):
            bounds["position"] = float(t)
        if math.isinf(bounds["heading"]) and abs(turned) - _reach(float(t), yaw_rate, yaw_accel) <= heading_band:
            bounds["heading"] = float(t)
        if not any(math.isinf(v) for v in bounds.values()):
            break
    return bounds


def _reach(t: float, top: float, accel: float) -> float:
    """Largest distance covered from rest in ``t`` at acceleration ``accel`` up to speed ``top``."""
    if t <= 0.0:
        return 0.0
    if math.isinf(accel):
        return top * t
    ramp = top / accel
    return 0.5 * accel * t * t if t <= ramp else top * t - 0.5 * top * ramp


# ----------------------------------------------------------------------------- runs

def with_gains(scenario: Scenario, gains: GainSet) -> Scenario:
    return dataclasses.replace(scenario, controller=dataclasses.replace(scenario.controller, gains=gains))


def load_cases(path: Path) -> tuple[SweepSpec, list[Scenario]]:
    spec = load_spec(path)
    swept = [a.path for a in spec.axes if a.node == "tracker" and a.name.startswith(GAIN_PREFIX)]
    if swept:
        raise TuneError(f"{path}: {swept[0]} is swept, but every trial and candidate sets the gains itself, so the "
                        "cases would repeat; remove it")
    cases = [spec.scenario(run) for run in range(spec.total)]
    kinds = {case.controller.kind for case in cases}
    if kinds != {"sliding_mode"}:
        raise TuneError(f"{path}: the cases must use the sliding-mode tracker, not {', '.join(sorted(kinds))}")
    return spec, cases


def cases_fingerprint(cases: Sequence[Scenario]) -> str:
    """Changes with anything in the cases that changes a trial's cost, whatever file or base
    scenario they came from; not with their names, their order (the cost is a mean) or their
    gains (each trial sets its own)."""
    neutral = sorted(repr(with_gains(dataclasses.replace(case, name=""), GAIN_PRESETS["consistent"]))
                     for case in cases)
    return hashlib.sha256("\n".join(neutral).encode()).hexdigest()[:16]


def evaluate_gains(backend: Any, cases: Sequence[Scenario], gain_sets: Sequence[GainSet]) -> list[list[Row]]:
    """The rows of every case under each gain set, one chunk (one task) per gain set."""
    chunks = [[(g * len(cases) + k, with_gains(case, gains)) for k, case in enumerate(cases)]
              for g, gains in enumerate(gain_sets)]
    rows: dict[int, Row] = {}
    for chunk_rows in backend.imap(chunks):
        rows.update({int(row["run"]): row for row in chunk_rows})
    return [[rows[g * len(cases) + k] for k in range(len(cases))] for g in range(len(gain_sets))]


# ----------------------------------------------------------------------------- study

def _sampler(name: str, seed: int, space: Mapping[str, Sequence[float]]) -> Any:
    import optuna

    if name == "tpe":
        return optuna.samplers.TPESampler(seed=seed, multivariate=True)
    if name == "cmaes":
        with warnings.catch_warnings():
            # Optuna 4.9 deprecated x0 without a replacement (removal planned for 6.0; setup.py pins
            # 5.1). Starting from the consistent preset is what docs/tuning.md §7 measured; the
            # default start, the middle of the space, would be another search.
            warnings.filterwarnings("ignore", message="`x0` has been deprecated", category=FutureWarning)
            return optuna.samplers.CmaEsSampler(x0=start_gains(space), seed=seed, warn_independent_sampling=False)
    return optuna.samplers.NSGAIISampler(seed=seed, population_size=8)


def _clip(value: float, bounds: Sequence[float]) -> float:
    return min(max(value, bounds[0]), bounds[1])


def start_gains(space: Mapping[str, Sequence[float]]) -> dict[str, float]:
    """The consistent preset clipped into ``space``: the first trial, and CMA-ES's mean."""
    return {n: _clip(getattr(GAIN_PRESETS["consistent"], n), space[n]) for n in space}


def _as_stored(value: Any) -> Any:
    """``value`` as the journal gives it back (tuples become lists)."""
    return json.loads(json.dumps(value))


def study_settings(sampler: str, seed: int, objectives: Sequence[str], space: Mapping[str, tuple[float, float, bool]],
                   weights: Mapping[str, float], train: Sequence[Scenario]) -> dict[str, Any]:
    """Everything a stored trial's gains and cost depend on: a study resumes only with the same.
    The weights count for NSGA-II too, whose reported trial they pick."""
    return _as_stored({"sampler": sampler, "seed": seed, "objectives": list(objectives), "space": dict(space),
                       "weights": dict(weights), "train": cases_fingerprint(train)})


def _differences(stored: Mapping[str, Any], settings: Mapping[str, Any]) -> list[str]:
    """The stored study's settings that differ from ``settings``, as the options that gave them."""
    shown = {"sampler": lambda v: f"--sampler {v}", "seed": lambda v: f"--seed {v}",
             "objectives": lambda v: "--objectives " + ",".join(v),
             "space": lambda v: "--unconstrained" if v == _as_stored(UNCONSTRAINED_SPACE) else "no --unconstrained",
             "weights": lambda v: "--weights " + ",".join(f"{k}={w:g}" for k, w in v.items()),
             "train": lambda _v: "other training cases"}
    differing = [k for k in settings if stored.get(k) != settings[k]]
    if "sampler" in differing and "objectives" in differing:
        differing.remove("objectives")  # they follow from the sampler
    options = {"space": "--unconstrained", "train": "--train"}
    return [shown[k](stored[k]) if k in stored else f"no record of its {options.get(k, '--' + k)}" for k in differing]


def repair_journal(path: Path) -> None:
    """Drop a torn last line of the journal (a write cut short by a kill): Optuna skips it when
    reading but would append its next record to it, making a line that no longer parses. Optuna
    writes every record whole with its newline, and a record depends only on those before it, so
    the lines before a torn one are a study as it was. A damaged line before the last is not a
    torn write; it is refused."""
    try:
        data = path.read_bytes()
        end = data.rfind(b"\n") + 1
        for number, line in enumerate(data[:end].split(b"\n")[:-1], start=1):
            try:
                json.loads(line)
            except ValueError:
                raise TuneError(f"{path}: line {number} is not an Optuna journal record; keep the lines before it "
                                f"(head -n {number - 1}) or choose a new --output") from None
        if end < len(data):
            with path.open("r+b") as stream:
                stream.truncate(end)
    except FileNotFoundError:
        return
    except OSError as exc:
        raise TuneError(f"cannot repair {path}: {exc.strerror}") from exc


def open_study(directory: Path, settings: Mapping[str, Any]) -> Any:
    """The study in ``directory``, new or resumed with the same ``settings`` (:func:`study_settings`)."""
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise TuneError(f"--output {directory} exists and is not a directory") from None
    except OSError as exc:
        raise TuneError(f"cannot create --output {directory}: {exc.strerror}") from exc
    path = directory / JOURNAL
    repair_journal(path)
    sampler, space = settings["sampler"], settings["space"]
    directions = ["minimize"] * (len(settings["objectives"]) if sampler == "nsga2" else 1)
    try:
        study = optuna.create_study(storage=JournalStorage(JournalFileBackend(str(path))), study_name=STUDY_NAME,
                                    directions=directions, load_if_exists=True)
    except OSError as exc:
        raise TuneError(f"cannot write {path}: {exc.strerror}") from exc
    stored = study.user_attrs.get("settings")
    if stored is None:
        study.set_user_attr("settings", dict(settings))
    elif stored != settings:
        raise TuneError(f"{directory} holds a study with other settings ({'; '.join(_differences(stored, settings))}); "
                        "resume it with those or choose a new --output")
    made = len(study.get_trials(deepcopy=False))
    # The seed alone would give a resumed session the random draws of the session before it
    # again, repeating its trials; it moves on by the trials already made.
    study.sampler = _sampler(sampler, settings["seed"] + made, space)
    if not made:
        # The consistent preset (clipped into the space) is the first trial: the tuned gains are
        # never worse on the training cases than where one would start by hand. Enqueued once the
        # settings are stored, so that an interrupt between the two cannot lose it.
        study.enqueue_trial(start_gains(space))
    # Trials asked but never told (an interrupt, a kill) are marked failed and their gains asked
    # again: Optuna would sample new ones, and the consistent preset could be lost. Enqueued
    # before the failure is told, so that an interrupt in between repeats them, never loses them.
    for trial in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        gains = trial.system_attrs.get("fixed_params") or trial.params
        if gains:
            study.enqueue_trial(gains)
        study.tell(trial.number, state=optuna.trial.TrialState.FAIL)
    return study


def suggest(trial: Any, space: Mapping[str, tuple[float, float, bool]]) -> GainSet:
    return GainSet(**{name: trial.suggest_float(name, low, high, log=log) for name, (low, high, log) in space.items()})


def run_study(study: Any, backend: Any, cases: Sequence[Scenario], trials: int, batch: int,
              objectives: Sequence[str], weights: Mapping[str, float], multi: bool, stream: Any) -> None:
    """Ask, evaluate and tell until ``trials`` trials are complete."""
    import optuna

    space = study.user_attrs["settings"]["space"]
    complete = len(study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)))
    progress = Progress(trials, min(complete, trials), stream, "trials")
    try:
        while complete < trials:
            asked = [study.ask() for _ in range(min(batch, trials - complete))]
            gain_sets = [suggest(trial, {k: tuple(v) for k, v in space.items()}) for trial in asked]
            for trial, rows in zip(asked, evaluate_gains(backend, cases, gain_sets)):
                values = mean_objectives(rows)
                for name, value in values.items():
                    trial.set_user_attr(name, value)
                trial.set_user_attr("cost", scalar_cost(values, weights))
                trial.set_user_attr("diverged", sum(bool(r.get("diverged")) for r in rows))
                study.tell(trial, [values[n] for n in objectives] if multi else scalar_cost(values, weights))
            complete += len(asked)
            progress.update(len(asked))
    finally:
        progress.close()


def best_trial(study: Any, weights: Mapping[str, float]) -> Any:
    """The lowest weighted cost among the complete trials (on the Pareto front for NSGA-II)."""
    import optuna

    candidates = (study.best_trials if len(study.directions) > 1
                  else study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)))
    if not candidates:
        raise TuneError("no trial completed")
    return min(candidates, key=lambda t: (t.user_attrs["cost"], t.number))


def pareto_front(points: Sequence[tuple[float, float]]) -> list[int]:
    """Indices of the points no other point beats in both coordinates (both minimised)."""
    return [i for i, (a, b) in enumerate(points)
            if not any((c <= a and d <= b) and (c < a or d < b) for c, d in points)]


# ----------------------------------------------------------------------------- outputs

def write_params(gains: GainSet, reaching_law: str, path: Path, note: Sequence[str]) -> Path:
    """A tracker params file with these gains (``gains.preset: custom``)."""
    document = {"tracker": {"ros__parameters": {"reaching_law": reaching_law, "gains": {
        "preset": "custom", **{name: float(getattr(gains, name)) for name in GAIN_NAMES}}}}}
    header = [f"# {line}" for line in note] + [
        f"# Use: ros2 run wmr_slip_control tracker --ros-args --params-file config/tracker.yaml --params-file {path}",
        f"#  or: wmr_bringup SCENARIO --params-file {path}"]
    path.write_text("\n".join(header) + "\n" + yaml.safe_dump(document, sort_keys=False))
    return path


def compare_on(backend: Any, cases: Sequence[Scenario], candidates: Mapping[str, GainSet]) -> dict[str, Any]:
    """Per candidate: mean objectives, mean transient adjust time and post-onset RMSE per
    variable, diverged count, over ``cases``."""
    results = {}
    for (label, _gains), rows in zip(candidates.items(), evaluate_gains(backend, cases, list(candidates.values()))):
        ok = [r for r in rows if not r.get("diverged")]

        def mean(column: str, rows_: Sequence[Row] = ok) -> float | None:
            values = [r.get(column) for r in rows_]
            finite = [float(v) for v in values if v is not None and math.isfinite(v)]
            return float(np.mean(finite)) if finite and len(finite) == len(values) else None

        after = "after_onset" if ok and "after_onset.x_e.rmse" in ok[0] else "whole"
        results[label] = {
            "objectives": mean_objectives(rows), "diverged": len(rows) - len(ok), "cases": len(rows),
            "adjust_time": {n: mean(f"transient.{n}.adjust_time") for n in POSITION_AND_HEADING},
            "settled": {n: sum(r.get(f"transient.{n}.adjust_time") is not None for r in ok)
                        for n in POSITION_AND_HEADING},
            "rmse_after_onset": {n: mean(f"{after}.{n}.rmse") for n in POSITION_AND_HEADING},
        }
    return results


def _fmt(value: float | None, digits: int = 3) -> str:
    return "n/s" if value is None else f"{value:.{digits}g}"


def report_lines(best: Any, gains: GainSet, args: argparse.Namespace, trials: int, holdouts: Mapping[str, Any],
                 bounds: Mapping[str, Mapping[str, float]], weights: Mapping[str, float]) -> list[str]:
    lines = [f"# Tuning report ({args.sampler}, {trials} trials, seed {args.seed})", "",
             f"- training cases: {args.train}; held out: " + ", ".join(map(str, args.holdout)),
             f"- best trial {best.number}: cost {best.user_attrs['cost']:.4g} ("
             + ", ".join(f"{n} {best.user_attrs[n]:.4g}" for n in OBJECTIVES) + "), weights "
             + ", ".join(f"{n} {w:g}" for n, w in weights.items()), "",
             "| gain | tuned | paper | consistent |", "|---|---|---|---|"]
    for name in GAIN_NAMES:
        lines.append(f"| {name} | {getattr(gains, name):.4g} | {getattr(GAIN_PRESETS['paper'], name):g} | "
                     f"{getattr(GAIN_PRESETS['consistent'], name):g} |")
    broken = {label: constraint_violations(g) for label, g in (("tuned", gains), *GAIN_PRESETS.items())}
    lines += ["", "Paper constraints (lambda1, lambda2 > 1, 0 < B < 1, n1, n2 > 0): " + "; ".join(
        f"{label}: " + (", ".join(v) if v else "all hold") for label, v in broken.items())]
    for spec_name, result in holdouts.items():
        lines += ["", f"## Held out: {spec_name}", "",
                  "| gains | cost | adjust x_e | adjust y_e | adjust theta_e | RMSE x_e | RMSE y_e | RMSE theta_e | "
                  "chattering | saturation | diverged |", "|---" * 11 + "|"]
        for label, entry in result.items():
            o = entry["objectives"]
            adjust = " | ".join(f"{_fmt(entry['adjust_time'][n])} ({entry['settled'][n]}/{entry['cases']})"
                                for n in POSITION_AND_HEADING)
            rmse = " | ".join(_fmt(entry["rmse_after_onset"][n]) for n in POSITION_AND_HEADING)
            lines.append(f"| {label} | {scalar_cost(o, weights):.4g} | {adjust} | {rmse} | {o['chattering']:.3g} | "
                         f"{o['saturation']:.3g} | {entry['diverged']} |")
        bound = bounds[spec_name]
        lines += ["", f"Lower bound from the wheel limits (mean over the cases): position {bound['position']:.3f} s, "
                  f"heading {bound['heading']:.3f} s. Adjust times in s, mean over the cases that settled "
                  "(settled/cases); n/s: some case did not settle."]
    return lines


def plot_front(study: Any, presets: Mapping[str, Mapping[str, float]], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import optuna

    trials = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    points = [(t.user_attrs["adjust"], t.user_attrs["rmse"]) for t in trials]
    front = sorted(points[i] for i in pareto_front(points))
    fig, ax = plt.subplots(figsize=(6, 4.5))
    ax.scatter(*zip(*points), s=12, color="0.6", label="trials")
    ax.plot(*zip(*front), "o-", color="tab:blue", label="Pareto front")
    for label, objectives in presets.items():
        ax.scatter([objectives["adjust"]], [objectives["rmse"]], marker="*", s=120, label=f"{label} preset")
    ax.set_xlabel("adjust: sum of transient adjust times of x_e, y_e, theta_e [s]")
    ax.set_ylabel("rmse: RMSE of x_e, y_e, theta_e after the slip onset")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    ax.set_title("training cases: trials and Pareto front")
    fig.tight_layout()
    fig.savefig(path, dpi=72)
    plt.close(fig)
    return path


# ----------------------------------------------------------------------------- command line

def _weights(text: str | None) -> dict[str, float]:
    weights = dict(DEFAULT_WEIGHTS)
    for item in (text.split(",") if text else []):
        name, _, value = item.partition("=")
        try:
            number = float(value)
        except ValueError:
            number = math.nan
        if name not in OBJECTIVES or not math.isfinite(number) or number < 0:
            raise TuneError(f"--weights: {item!r} is not OBJECTIVE=WEIGHT with an objective of "
                            f"{', '.join(OBJECTIVES)} and a weight >= 0")
        weights[name] = number
    return weights


def parser() -> argparse.ArgumentParser:
    sweeps = config_dir() / "sweeps"
    p = argparse.ArgumentParser(prog="wmr_tune", description=__doc__.split("\n\n")[0])
    p.add_argument("--output", type=Path, required=True, help="study, tuned params and report; an existing one resumes")
    p.add_argument("--train", type=Path, default=sweeps / "tune_train.yaml", help="sweep spec of the training cases")
    p.add_argument("--holdout", type=Path, action="append",
                   help="sweep spec of held-out cases (repeatable; default: tune_holdout.yaml, tune_paper.yaml)")
    p.add_argument("--sampler", choices=SAMPLERS, default="tpe")
    p.add_argument("--trials", type=int, default=12, help="complete trials in the study (default 12)")
    p.add_argument("--batch", type=int, default=4, help="trials asked and evaluated together (default 4)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--objectives", default="adjust,rmse", help="NSGA-II objectives, of " + ",".join(OBJECTIVES))
    p.add_argument("--weights", help="single-objective weights, e.g. rmse=5,chattering=0.1 (docs/tuning.md)")
    p.add_argument("--unconstrained", action="store_true",
                   help="search lambda in [0.1, 4] and B in [0.05, 2] too (the report names broken constraints)")
    p.add_argument("--backend", choices=BACKENDS, default="local")
    p.add_argument("--address", help="Ray cluster address (ray backend)")
    p.add_argument("--workers", type=int, help="as wmr_sweep's --workers")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    # The journal holds every trial told; open_study asks again the ones that were running.
    return run_interruptible("wmr_tune", "the same command resumes the study", lambda: _tune(parser().parse_args(argv)))


def _tune(args: argparse.Namespace) -> int:
    sweeps = config_dir() / "sweeps"
    args.holdout = args.holdout or [sweeps / "tune_holdout.yaml", sweeps / "tune_paper.yaml"]
    try:
        if args.trials < 1 or args.batch < 1 or (args.workers is not None and args.workers < 1):
            raise TuneError("--trials, --batch and --workers must be at least 1")
        if args.address and args.backend != "ray":
            raise TuneError("--address needs --backend ray")
        objectives = [o for o in args.objectives.split(",") if o]
        if not objectives or any(o not in OBJECTIVES for o in objectives) or len(set(objectives)) != len(objectives):
            raise TuneError(f"--objectives: expected distinct names of {', '.join(OBJECTIVES)}")
        weights = _weights(args.weights)
        train_spec, train = load_cases(args.train)
        holdouts = {str(path): load_cases(path) for path in args.holdout}
        space = UNCONSTRAINED_SPACE if args.unconstrained else CONSTRAINED_SPACE
        multi = args.sampler == "nsga2"
        study = open_study(args.output, study_settings(args.sampler, args.seed, objectives if multi else ["cost"],
                                                       space, weights, train))
    except (TuneError, SpecError, ParameterError) as exc:
        print(f"wmr_tune: {exc}", file=sys.stderr)
        return 2
    try:
        backend = open_backend(args.backend, args.workers, args.address)
    except BackendError as exc:
        print(f"wmr_tune: {exc}", file=sys.stderr)
        return 2
    try:
        run_study(study, backend, train, args.trials, args.batch, objectives, weights, multi, sys.stderr)
        best = best_trial(study, weights)
        gains = GainSet(**{name: best.params[name] for name in GAIN_NAMES})
        law = train[0].controller.reaching_law
        candidates = {"tuned": gains, **GAIN_PRESETS}
        results = {}
        for name, (_spec, cases) in holdouts.items():
            print(f"wmr_tune: {', '.join(candidates)} on the {len(cases)} held-out cases of {name}", file=sys.stderr,
                  flush=True)
            results[name] = compare_on(backend, cases, candidates)
        presets_on_train = {label: mean_objectives(rows) for label, rows in
                            zip(GAIN_PRESETS, evaluate_gains(backend, train, list(GAIN_PRESETS.values())))}
    finally:
        backend.close()
    bounds = {name: {k: float(np.mean([settling_lower_bound(c)[k] for c in cases])) for k in ("position", "heading")}
              for name, (_spec, cases) in holdouts.items()}
    complete = len([t for t in study.trials if t.state.name == "COMPLETE"])
    params = write_params(gains, law, args.output / "tracker_tuned.yaml", [
        f"wmr_tune {args.sampler}, {complete} trials, seed {args.seed}, training cases {train_spec.source}",
        f"best trial {best.number}: " + ", ".join(f"{n} {best.user_attrs[n]:.4g}" for n in OBJECTIVES),
        "paper constraints: " + (", ".join(constraint_violations(gains)) or "all hold")])
    lines = report_lines(best, gains, args, complete, results, bounds, weights)
    figure = plot_front(study, presets_on_train, args.output / "pareto.png")
    lines += ["", f"Pareto front of the training cases: [{figure.name}]({figure.name}); tuned params: "
              f"[{params.name}]({params.name})"]
    report = args.output / "report.md"
    report.write_text("\n".join(lines) + "\n")
    (args.output / "report.json").write_text(json.dumps(
        {"best_trial": best.number, "gains": dataclasses.asdict(gains), "objectives": {
            n: best.user_attrs[n] for n in OBJECTIVES}, "constraint_violations": constraint_violations(gains),
         "holdout": results, "presets_on_train": presets_on_train, "lower_bounds": bounds}, indent=1) + "\n")
    print("\n".join(lines))
    for path in (params, report, figure):
        print(f"{path.suffix[1:]}: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
