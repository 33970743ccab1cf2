"""``wmr_evaluate BAG [BAG ...]``: evaluate recorded runs from their bags alone.

From ``/odom`` and ``/reference`` it recomputes the pose errors in the paper's frame (Eq. 29,
with the recorded slip estimate's sigma, or sigma = 0 with ``--sigma zero``), the deviations of
v and omega from v_r and omega_r, and the indicators of :mod:`wmr_slip_control.core.metrics`
per window; it cross-checks the tracker's own ``/tracker/error`` when present. With
``/slip_estimate`` and ``/sim/slip_truth`` it adds the estimation error and the settling time
after each change of the true slip; with ``/wheel_cmd`` the chattering index and the share of
commands at a limit. A bag that lacks a topic is evaluated as far as it can be, with a note on
what is missing.

``--rerun-observer PARAMS`` feeds the recorded ``/odom`` and ``/joint_states`` through the core
observer with other parameters; ``--rerun-tracker PARAMS`` recomputes the tracker's commands
from the recorded states (open loop: what the new law would have commanded, not what the robot
would then have done). Neither needs DDS.

Windows: ``--window NAME:START:END`` (seconds from the first odometry stamp), repeatable; else
``transient`` (before the first change of the true slip), ``after_onset`` (from the first change
to the next), then from each later change to the next: ``perturbation`` for a change that goes
on for at least half a second (the paper's 32-35 s perturbation), ``change_<k>`` for a step or a
short crossing, and always ``whole``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..bag.reader import BagReadError, Deserializer, RawMessage, read_bag
from ..core.evaluation import (
    SLIP_VARIABLES,
    TRACKING_VARIABLES,
    RunSeries,
    evaluate_run,
    slip_episodes,
)
from ..core.geometry import Pose2D
from ..core.kinematics import Slip
from ..core.limits import WheelCommandLimits
from ..core.metrics import Window, chattering_index, rms
from ..core.observer import ObserverStepError, SlidingModeSlipObserver
from ..core.tracker import ControlDivergenceError, sideslip_reference, tracking_error
from ..core.trajectories import ReferenceSample
from ..messages import (
    observer_input,
    pose_of,
    reference_of,
    side_speeds,
    slip_of,
    stamp_ns,
)
from ..params.scenario import node_values
from ..params.schemas import (
    LEFT_JOINTS,
    RIGHT_JOINTS,
    SLIP_OBSERVER,
    TRACKER,
    controller_spec,
    observer_config,
)
from ..params.spec import ParameterError
from ..tools.plots import plot_comparison, plot_run

EVALUATED_TOPICS = ("/odom", "/reference", "/slip_estimate", "/sim/slip_truth", "/wheel_cmd", "/tracker/error",
                    "/tracker/cmd_twist", "/joint_states")
PERTURBATION_MIN_DURATION = 0.5
"""A later change of the true slip that goes on this long (s) is a perturbation, not a step."""
CROSS_CHECK_TOLERANCE = 1e-6
"""Largest difference (m, rad) between /tracker/error and the recomputed error that counts as agreement."""


class EvaluationError(RuntimeError):
    """A bag from which nothing can be evaluated; the message is one line."""


@dataclass
class Signals:
    """The arrays extracted from one bag, each with its own stamps (s from the run's start).

    ``dropped`` counts, per topic, the messages left out for a repeated stamp or a non-finite
    value."""

    start_ns: int
    dropped: dict[str, int] = field(default_factory=dict)
    odom: dict[str, np.ndarray] = field(default_factory=dict)
    reference: dict[str, np.ndarray] = field(default_factory=dict)
    estimate: dict[str, np.ndarray] = field(default_factory=dict)
    truth: dict[str, np.ndarray] = field(default_factory=dict)
    command: dict[str, np.ndarray] = field(default_factory=dict)
    tracker_error: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass
class BagRun:
    name: str
    path: Path
    start_ns: int
    columns: dict[str, np.ndarray]
    series: RunSeries | None
    windows: tuple[Window, ...]
    notes: list[str]
    cross_check: dict[str, Any] | None
    evaluation: dict[str, Any] | None = None


def _sorted_unique(stamps: list[int], *rows: list[float]) -> tuple[np.ndarray, ...]:
    """Samples sorted by stamp, without repeated stamps or non-finite values."""
    order = np.argsort(np.asarray(stamps, dtype=np.int64), kind="stable")
    t = np.asarray(stamps, dtype=np.int64)[order]
    values = [np.asarray(r, dtype=np.float64)[order] for r in rows]
    keep = np.concatenate(([True], np.diff(t) > 0)) if t.size else np.zeros(0, bool)
    for v in values:
        keep &= np.isfinite(v)
    return (t[keep], *(v[keep] for v in values))


def extract(messages: dict[str, list[RawMessage]], deserialize: Deserializer,
            left_joints: Sequence[str], right_joints: Sequence[str]) -> Signals:
    """Arrays per topic, sorted by header stamp (duplicated stamps dropped)."""
    decoded = {topic: list(deserialize.all(raw)) for topic, raw in messages.items() if topic in EVALUATED_TOPICS}
    # Time zero is the first odometry or reference stamp, or, in a bag with neither, the first stamp.
    origin_topics = ("/odom", "/reference") if decoded.get("/odom") or decoded.get("/reference") else tuple(decoded)
    stamps = [stamp_ns(m) for topic in origin_topics for m in decoded.get(topic, []) if hasattr(m, "header")]
    signals = Signals(min(stamps) if stamps else 0)

    def seconds(t: np.ndarray, topic: str, count: int) -> np.ndarray:
        if t.size < count:
            signals.dropped[topic] = count - t.size
        return (t - signals.start_ns) * 1e-9

    if decoded.get("/odom"):
        poses = [pose_of(m) for m in decoded["/odom"]]
        t, x, y, yaw, v, w = _sorted_unique([stamp_ns(m) for m in decoded["/odom"]], [p.x for p in poses],
                                            [p.y for p in poses], [p.yaw for p in poses],
                                            [m.twist.twist.linear.x for m in decoded["/odom"]],
                                            [m.twist.twist.angular.z for m in decoded["/odom"]])
        signals.odom = {"t": seconds(t, "/odom", len(poses)), "x": x, "y": y, "yaw": yaw, "v": v, "omega": w}
    if decoded.get("/reference"):
        refs = [reference_of(m) for m in decoded["/reference"]]
        t, x, y, yaw, v, w = _sorted_unique([stamp_ns(m) for m in decoded["/reference"]], [r.x for r in refs],
                                            [r.y for r in refs], [r.yaw for r in refs], [r.v for r in refs],
                                            [r.omega for r in refs])
        signals.reference = {"t": seconds(t, "/reference", len(refs)), "x": x, "y": y, "yaw": np.unwrap(yaw), "v": v, "omega": w}
    for topic, target in (("/slip_estimate", signals.estimate), ("/sim/slip_truth", signals.truth)):
        if decoded.get(topic):
            slips = [slip_of(m) for m in decoded[topic]]
            t, left, right, sigma = _sorted_unique([stamp_ns(m) for m in decoded[topic]], [s.left for s in slips],
                                                   [s.right for s in slips], [s.sigma for s in slips])
            target.update({"t": seconds(t, topic, len(slips)), "left": left, "right": right, "sigma": sigma})
    if decoded.get("/wheel_cmd"):
        pairs = [(stamp_ns(m), side_speeds(m, left_joints, right_joints)) for m in decoded["/wheel_cmd"]]
        pairs = [(s, w) for s, w in pairs if w is not None]
        if pairs:
            t, left, right = _sorted_unique([s for s, _ in pairs], [w.left for _, w in pairs],
                                            [w.right for _, w in pairs])
            signals.command = {"t": seconds(t, "/wheel_cmd", len(decoded["/wheel_cmd"])), "left": left, "right": right}
    if decoded.get("/tracker/error"):
        msgs = decoded["/tracker/error"]
        t, x, y, yaw = _sorted_unique([stamp_ns(m) for m in msgs], [m.vector.x for m in msgs],
                                      [m.vector.y for m in msgs], [m.vector.z for m in msgs])
        signals.tracker_error = {"t": seconds(t, "/tracker/error", len(msgs)), "x": x, "y": y, "yaw": yaw}
    return signals


def _on(t: np.ndarray, source: dict[str, np.ndarray], key: str) -> np.ndarray:
    """``source[key]`` at times ``t`` (exact where the stamps coincide, linear in between)."""
    return np.interp(t, source["t"], source[key])


def default_windows(t: np.ndarray, truth: dict[str, np.ndarray]) -> tuple[Window, ...]:
    """The windows described in the module docstring, from the true slip's changes."""
    end = float(t[-1]) + 1e-9
    windows = []
    if truth:
        episodes = [e for e in slip_episodes(truth["t"], truth["left"], truth["right"], truth["sigma"])
                    if t[0] < e[0] < end]
        boundaries = [start for start, _ in episodes] + [end]
        windows.append(Window("transient", float(t[0]), boundaries[0]))
        perturbations = 0
        for k, ((start, last_change), stop) in enumerate(zip(episodes, boundaries[1:])):
            if k == 0:
                name = "after_onset"
            elif last_change - start >= PERTURBATION_MIN_DURATION:
                perturbations += 1
                name = "perturbation" if perturbations == 1 else f"perturbation_{perturbations}"
            else:
                name = f"change_{k + 1}"
            windows.append(Window(name, start, stop))
    windows.append(Window("whole", float(t[0]), end))
    return tuple(w for w in windows if w.end > w.start)


def build_run(path: Path, contents_messages: dict[str, list[RawMessage]], deserialize: Deserializer,
              notes: list[str], windows: Sequence[Window], use_estimate_sigma: bool,
              limits: WheelCommandLimits, joints: tuple[Sequence[str], Sequence[str]]) -> BagRun:
    """Evaluate one bag's messages."""
    signals = extract(contents_messages, deserialize, *joints)
    missing = [topic for topic, arrays in (("/odom", signals.odom), ("/reference", signals.reference),
                                           ("/slip_estimate", signals.estimate), ("/sim/slip_truth", signals.truth),
                                           ("/wheel_cmd", signals.command)) if not arrays]
    consequences = {
        "/odom": "no pose errors, v or omega", "/reference": "no pose errors, v or omega",
        "/slip_estimate": "no slip estimation error (errors use sigma = 0)",
        "/sim/slip_truth": "no slip estimation error; windows are only 'whole' unless given",
        "/wheel_cmd": "no chattering index or saturation share",
    }
    for topic in missing:
        notes.append(f"missing {topic}: {consequences[topic]}")
    for topic, count in signals.dropped.items():
        notes.append(f"dropped {count} {topic} message(s) with a repeated stamp or a non-finite value")
    columns: dict[str, np.ndarray] = {}
    series = None
    cross = None
    if signals.odom and signals.reference:
        odom, ref = signals.odom, signals.reference
        inside = (odom["t"] >= ref["t"][0]) & (odom["t"] <= ref["t"][-1])
        t = odom["t"][inside]
        if t.size < 3:
            raise EvaluationError(f"{path}: /odom and /reference overlap in fewer than 3 samples")
        ref_cols = {k: _on(t, ref, k) for k in ("x", "y", "yaw", "v", "omega")}
        sigma = (_on(t, signals.estimate, "sigma") if use_estimate_sigma and signals.estimate
                 else np.zeros_like(t))
        errors = np.empty((t.size, 3))
        odom_cols = {k: odom[k][inside] for k in ("x", "y", "yaw", "v", "omega")}
        for i in range(t.size):
            reference = ReferenceSample(ref_cols["x"][i], ref_cols["y"][i], ref_cols["yaw"][i],
                                        ref_cols["v"][i], ref_cols["omega"][i])
            s = float(sigma[i])
            errors[i] = tracking_error(Pose2D(odom_cols["x"][i], odom_cols["y"][i], odom_cols["yaw"][i]),
                                       sideslip_reference(reference, s), s)
        columns.update({"t": t, **odom_cols, **{f"ref_{k}": v for k, v in ref_cols.items()},
                        "err_x": errors[:, 0], "err_y": errors[:, 1], "err_yaw": errors[:, 2]})
        tracking = {"x_e": errors[:, 0], "y_e": errors[:, 1], "theta_e": errors[:, 2],
                    "v": odom_cols["v"] - ref_cols["v"], "omega": odom_cols["omega"] - ref_cols["omega"]}
        series = RunSeries(t=t, tracking=tracking, estimate={}, truth={}, commands={})
        if signals.tracker_error:
            cross = _cross_check(t, errors, signals.tracker_error)
    elif signals.estimate and signals.truth:
        t = signals.truth["t"]
        columns["t"] = t
        series = RunSeries(t=t, tracking={}, estimate={}, truth={}, commands={})
    else:
        raise EvaluationError(f"{path}: nothing to evaluate (missing {', '.join(missing)})")
    t = series.t
    if signals.estimate and signals.truth:
        for side in ("left", "right"):
            columns[f"est_{side}"] = _on(t, signals.estimate, side)
            columns[f"true_{side}"] = _on(t, signals.truth, side)
        series.estimate = {"s_L": columns["est_left"], "s_R": columns["est_right"],
                           "alpha": np.arctan(_on(t, signals.estimate, "sigma"))}
        series.truth = {"s_L": columns["true_left"], "s_R": columns["true_right"],
                        "alpha": np.arctan(_on(t, signals.truth, "sigma"))}
    if signals.command:
        series.commands = {"left": signals.command["left"], "right": signals.command["right"]}
        series.saturated = saturated_samples(signals.command, limits)
        columns["cmd_left"] = _on(t, signals.command, "left")
        columns["cmd_right"] = _on(t, signals.command, "right")
    chosen = tuple(windows) or default_windows(t, signals.truth)
    return BagRun(path.name if path.name != "" else str(path), path, signals.start_ns, columns, series, chosen,
                  notes, cross)


def _cross_check(t: np.ndarray, errors: np.ndarray, recorded: dict[str, np.ndarray]) -> dict[str, Any]:
    common, ours, theirs = np.intersect1d(np.round(t * 1e9).astype(np.int64),
                                          np.round(recorded["t"] * 1e9).astype(np.int64), return_indices=True)
    if common.size == 0:
        return {"samples": 0}
    diff = {name: float(np.max(np.abs(errors[ours, i] - recorded[key][theirs])))
            for i, (name, key) in enumerate((("x_e", "x"), ("y_e", "y"), ("theta_e", "yaw")))}
    diff["theta_e"] = float(np.max(np.abs(np.angle(np.exp(1j * (errors[ours, 2] - recorded["yaw"][theirs]))))))
    return {"samples": int(common.size), "max_difference": diff,
            "agrees": all(v <= CROSS_CHECK_TOLERANCE for v in diff.values())}


def saturated_samples(command: dict[str, np.ndarray], limits: WheelCommandLimits) -> np.ndarray:
    """1.0 where a command sits at the speed limit or changed at the acceleration limit."""
    left, right = command["left"], command["right"]
    peak = np.maximum(np.abs(left), np.abs(right))
    at_speed = peak >= limits.max_wheel_speed * (1.0 - 1e-9) if math.isfinite(limits.max_wheel_speed) \
        else np.zeros(left.shape, bool)
    at_accel = np.zeros(left.shape, bool)
    if math.isfinite(limits.max_wheel_accel) and left.size > 1:
        dt = np.diff(command["t"])
        change = np.maximum(np.abs(np.diff(left)), np.abs(np.diff(right)))
        at_accel[1:] = change >= limits.max_wheel_accel * dt * (1.0 - 1e-6)
    return (at_speed | at_accel).astype(np.float64)


# ---------------------------------------------------------------------------------------- re-runs

def rerun_observer(messages: dict[str, list[RawMessage]], deserialize: Deserializer, params_file: Path,
                   run: BagRun) -> dict[str, Any]:
    """The core observer with other parameters on the recorded measurements."""
    values = node_values(SLIP_OBSERVER, None, [params_file])
    observer = SlidingModeSlipObserver(observer_config(values))
    odom = {stamp_ns(m): m for m in deserialize.all(messages.get("/odom", []))}
    wheels = {}
    for m in deserialize.all(messages.get("/joint_states", [])):
        speeds = side_speeds(m, values["left_joints"], values["right_joints"])
        if speeds is not None:
            wheels[stamp_ns(m)] = speeds
    stamps = sorted(set(odom) & set(wheels))
    if not stamps:
        raise EvaluationError("--rerun-observer needs /odom and /joint_states with equal stamps")
    start = run.start_ns
    t, left, right, sigma = [], [], [], []
    for stamp in stamps:
        try:
            estimate = observer.update(observer_input(odom[stamp], wheels[stamp]))
        except ObserverStepError:
            continue
        t.append((stamp - start) * 1e-9)
        left.append(estimate.left)
        right.append(estimate.right)
        sigma.append(estimate.sigma)
    t_arr = np.asarray(t)
    result: dict[str, Any] = {"params": str(params_file), "samples": len(t)}
    if run.series is not None and run.series.truth:
        truth_t = run.series.t
        new = {"s_L": np.interp(truth_t, t_arr, left), "s_R": np.interp(truth_t, t_arr, right),
               "alpha": np.arctan(np.interp(truth_t, t_arr, sigma))}
        result["windows"] = {}
        for window in run.windows:
            mask = (truth_t >= window.start) & (truth_t < window.end)
            if not mask.any():
                continue
            entry = {}
            for name, _unit in SLIP_VARIABLES:
                truth = run.series.truth[name][mask]
                entry[name] = {"recorded_rmse": rms(run.series.estimate[name][mask] - truth),
                               "rerun_rmse": rms(new[name][mask] - truth)}
            result["windows"][window.name] = entry
    return result


def rerun_tracker(messages: dict[str, list[RawMessage]], deserialize: Deserializer, params_file: Path,
                  run: BagRun) -> dict[str, Any]:
    """The tracker's law with other parameters on the recorded odometry, reference and estimate."""
    values = node_values(TRACKER, None, [params_file])
    tracker = controller_spec(values).build()
    references = {stamp_ns(m): reference_of(m) for m in deserialize.all(messages.get("/reference", []))}
    estimates = {stamp_ns(m): slip_of(m) for m in deserialize.all(messages.get("/slip_estimate", []))}
    odoms = sorted(((stamp_ns(m), pose_of(m)) for m in deserialize.all(messages.get("/odom", []))))
    if not odoms or not references:
        raise EvaluationError("--rerun-tracker needs /odom and /reference")
    reference_stamps = np.array(sorted(references))
    estimate_stamps = np.array(sorted(estimates)) if estimates else np.zeros(0, np.int64)
    previous = None
    left, right, stamps, saturated = [], [], [], []
    for stamp, pose in odoms:
        k = np.searchsorted(reference_stamps, stamp, side="right") - 1
        if k < 0:
            continue
        j = np.searchsorted(estimate_stamps, stamp, side="right") - 1
        estimate: Slip | None = estimates[int(estimate_stamps[j])] if j >= 0 else None
        dt = (stamp - previous) * 1e-9 if previous is not None else 0.01
        previous = stamp
        try:
            out = tracker.update(pose, references[int(reference_stamps[k])], estimate, max(dt, 1e-9))
        except ControlDivergenceError:
            tracker.reset(None)
            continue
        stamps.append(stamp)
        left.append(out.wheels.left)
        right.append(out.wheels.right)
        saturated.append(1.0 if out.limits.saturated else 0.0)
    new_left, new_right = np.asarray(left), np.asarray(right)
    result: dict[str, Any] = {
        "params": str(params_file), "samples": len(stamps),
        "rerun": {"chattering_index": {"left": chattering_index(new_left), "right": chattering_index(new_right)},
                  "saturated_share": float(np.mean(saturated)) if saturated else None},
    }
    if run.series is not None and run.series.commands:
        recorded = run.series.commands
        result["recorded"] = {"chattering_index": {side: chattering_index(values_) for side, values_ in
                                                   recorded.items()},
                              "saturated_share": (float(run.series.saturated.mean())
                                                  if run.series.saturated is not None else None)}
    return result


# ---------------------------------------------------------------------------------------- output

def _fmt(value: Any, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/s"
    if isinstance(value, int):
        return str(value)
    return f"{value:.{digits}g}" if abs(value) >= 1e-3 or value == 0 else f"{value:.2e}"


def markdown(run: BagRun) -> list[str]:
    lines = [f"## {run.name}", ""]
    for note in run.notes:
        lines.append(f"- note: {note}")
    if run.cross_check is not None:
        check = run.cross_check
        if check.get("samples"):
            verdict = "agrees" if check["agrees"] else "DIFFERS"
            diffs = ", ".join(f"{k} {v:.1e}" for k, v in check["max_difference"].items())
            lines.append(f"- /tracker/error cross-check over {check['samples']} samples: {verdict} (max |diff|: {diffs})")
    evaluation = run.evaluation or {}
    for name, window in evaluation.get("windows", {}).items():
        lines += ["", f"### window {name} [{window['start']:.2f}, {window['end']:.2f}) s", ""]
        if window["tracking"]:
            lines += ["| variable | adjust time [s] | oscillations | overshoot | RMSE | max after settling |",
                      "|---|---|---|---|---|---|"]
            for variable, unit, _floor in TRACKING_VARIABLES:
                m = window["tracking"].get(variable)
                if m is not None:
                    lines.append(f"| {variable} [{unit}] | {_fmt(m['adjust_time'])} | {m['oscillations']} | "
                                 f"{_fmt(m['overshoot'])} | {_fmt(m['rmse'])} | {_fmt(m['max_after_settling'])} |")
        if window["slip"]:
            lines += ["", "| estimate | RMSE | max error |", "|---|---|---|"]
            for variable, values in window["slip"].items():
                lines.append(f"| {variable} | {_fmt(values['rmse'])} | {_fmt(values['max'])} |")
    settling = evaluation.get("slip_settling", {})
    if any(settling.values()):
        lines += ["", "Estimate settling after each change of the true slip (s): " + "; ".join(
            f"{name} " + ", ".join(f"{_fmt(e['settling_time'])} at {e['change_at']:.2f} s" for e in entries)
            for name, entries in settling.items() if entries)]
    chattering = evaluation.get("chattering_index")
    if chattering:
        lines.append("")
        lines.append(f"Chattering index (RMS second difference, rad/s): left {_fmt(chattering['left'])}, "
                     f"right {_fmt(chattering['right'])}; share of commands at a limit: "
                     f"{_fmt(evaluation.get('saturated_share'))}")
    return lines + [""]


def comparison(runs: Sequence[BagRun], window: str) -> list[str]:
    names = [name for name, _unit, _floor in TRACKING_VARIABLES]
    rows = [(run.name, (run.evaluation or {}).get("windows", {}).get(window, {}).get("tracking")) for run in runs]
    if not all(tracking for _name, tracking in rows):
        return []
    lines = [f"## Comparison: adjust time [s], window {window}", "",
             "| bag | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for name, tracking in rows:
        lines.append(f"| {name} | " + " | ".join(_fmt(tracking[n]["adjust_time"]) for n in names) + " |")
    return lines + [""]


def rerun_markdown(kind: str, result: dict[str, Any]) -> list[str]:
    lines = [f"### re-run of the {kind} with {result['params']} ({result['samples']} samples)", ""]
    if kind == "observer":
        lines += ["| window | estimate | recorded RMSE | re-run RMSE |", "|---|---|---|---|"]
        for window, entry in result.get("windows", {}).items():
            for name, values in entry.items():
                lines.append(f"| {window} | {name} | {_fmt(values['recorded_rmse'])} | {_fmt(values['rerun_rmse'])} |")
        if "windows" not in result:
            lines.append("(no /sim/slip_truth: nothing to compare the estimates with)")
    else:
        lines += ["| | chattering left | chattering right | share at a limit |", "|---|---|---|---|"]
        for label in ("recorded", "rerun"):
            if label in result:
                r = result[label]
                lines.append(f"| {label} | {_fmt(r['chattering_index']['left'])} | "
                             f"{_fmt(r['chattering_index']['right'])} | {_fmt(r['saturated_share'])} |")
    return lines + [""]


def csv_rows(runs: Sequence[BagRun]) -> list[list[Any]]:
    rows: list[list[Any]] = [["bag", "window", "group", "variable", "metric", "value"]]
    for run in runs:
        evaluation = run.evaluation or {}
        for window, entry in evaluation.get("windows", {}).items():
            for group in ("tracking", "slip"):
                for variable, metrics in entry[group].items():
                    for metric, value in metrics.items():
                        rows.append([run.name, window, group, variable, metric, value])
        for side, value in (evaluation.get("chattering_index") or {}).items():
            rows.append([run.name, "whole", "command", side, "chattering_index", value])
        rows.append([run.name, "whole", "command", "both", "saturated_share", evaluation.get("saturated_share")])
    return rows


def parse_window(text: str) -> Window:
    try:
        name, start, end = text.rsplit(":", 2)
        window = Window(name, float(start), float(end))
    except ValueError:
        raise argparse.ArgumentTypeError(f"window {text!r} is not NAME:START:END") from None
    if not window.name or not window.end > window.start:
        raise argparse.ArgumentTypeError(f"window {text!r} needs a name and END > START")
    return window


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="wmr_evaluate", description=__doc__.split("\n\n")[0])
    parser.add_argument("bags", nargs="+", type=Path, help="rosbag2 directories or .mcap files")
    parser.add_argument("--window", type=parse_window, action="append", default=[], metavar="NAME:START:END")
    parser.add_argument("--sigma", choices=("estimate", "zero"), default="estimate",
                        help="sigma of the error frame (Eq. 29): the recorded estimate, or 0")
    parser.add_argument("--tracker-params", type=Path,
                        help="tracker params file whose limits define saturation (default: config/tracker.yaml)")
    parser.add_argument("--left-joints", default=",".join(LEFT_JOINTS))
    parser.add_argument("--right-joints", default=",".join(RIGHT_JOINTS))
    parser.add_argument("--rerun-observer", type=Path, metavar="PARAMS.yaml")
    parser.add_argument("--rerun-tracker", type=Path, metavar="PARAMS.yaml")
    parser.add_argument("--json", type=Path)
    parser.add_argument("--csv", type=Path)
    parser.add_argument("--figures", type=Path)
    args = parser.parse_args(argv)
    try:
        limits_values = node_values(TRACKER, None, [args.tracker_params] if args.tracker_params else [])
        limits = WheelCommandLimits(limits_values["limits.max_wheel_speed"], limits_values["limits.max_wheel_accel"])
        joints = (args.left_joints.split(","), args.right_joints.split(","))
        runs: list[BagRun] = []
        output: list[str] = []
        reruns: dict[str, dict[str, Any]] = {}
        for path in args.bags:
            contents = read_bag(path, EVALUATED_TOPICS)
            deserialize = Deserializer(contents.schemas)
            run = build_run(path, contents.messages, deserialize, list(contents.warnings), args.window,
                            args.sigma == "estimate", limits, joints)
            run.evaluation = evaluate_run(run.series, run.windows)
            if any(other.name == run.name for other in runs):
                run.name = str(path)
            runs.append(run)
            output += markdown(run)
            if args.rerun_observer:
                result = rerun_observer(contents.messages, deserialize, args.rerun_observer, run)
                reruns.setdefault(run.name, {})["observer"] = result
                output += rerun_markdown("observer", result)
            if args.rerun_tracker:
                result = rerun_tracker(contents.messages, deserialize, args.rerun_tracker, run)
                reruns.setdefault(run.name, {})["tracker"] = result
                output += rerun_markdown("tracker", result)
    except (BagReadError, EvaluationError, ParameterError) as exc:
        print(f"wmr_evaluate: {exc}", file=sys.stderr)
        return 2
    if len(runs) > 1:
        for window in ("transient", "after_onset", "whole"):
            output += comparison(runs, window)
    print("\n".join(output))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        document = {run.name: {"path": str(run.path), "notes": run.notes, "cross_check": run.cross_check,
                               **(run.evaluation or {}), **({"reruns": reruns[run.name]} if run.name in reruns else {})}
                    for run in runs}
        args.json.write_text(json.dumps(document, indent=1) + "\n")
        print(f"json: {args.json}")
    if args.csv:
        args.csv.parent.mkdir(parents=True, exist_ok=True)
        with args.csv.open("w", newline="") as stream:
            csv.writer(stream).writerows(csv_rows(runs))
        print(f"csv: {args.csv}")
    if args.figures:
        for run in runs:
            print(f"figure: {plot_run(run.columns, args.figures / f'{run.name}.png', run.name)}")
        if len(runs) > 1:
            print(f"figure: {plot_comparison({r.name: r.columns for r in runs}, args.figures / 'comparison.png', 'comparison')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
