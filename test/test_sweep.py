"""wmr_sweep: spec checks, run counting and sharing, backends, resume, outputs, export of a run."""

from __future__ import annotations

import csv
import fcntl
import itertools
import json
import math
import os
import pty
import re
import shutil
import signal
import socket
import struct
import subprocess
import sys
import termios
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import yaml

from wmr_slip_control.params import scenario as scenario_module
from wmr_slip_control.params.scenario import config_dir, load_scenario
from wmr_slip_control.tools import backends, sweep
from wmr_slip_control.tools.backends import run_row
from wmr_slip_control.tools.sweep_spec import SpecError, load_spec, parse_spec

# Short runs: 3 s at 50 Hz with the slip step at 1.5 s, so that every window exists.
SHORT = {"skid_steer_sim.duration": 3.0, "skid_steer_sim.control_period": 0.02,
         "skid_steer_sim.slip.step_times": [1.5], "skid_steer_sim.slip.perturbation.amplitude": 0.0}


def write_spec(tmp_path: Path, **document: object) -> Path:
    body = {"base": "paper_circle", "overrides": SHORT, **document}
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump(body))
    return path


def free_loopback_port() -> int:
    """A loopback TCP port that was free a moment ago."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def small_spec(tmp_path: Path) -> Path:
    return write_spec(tmp_path, runs=2, seed=5, parameters={
        "skid_steer_sim.initial_pose.yaw": {"uniform": [1.0, 3.0]},
        "tracker.slip_compensation": {"values": [True, False]}})


@pytest.mark.parametrize(("parameters", "message"), [
    ({"planner.speed": {"uniform": [0, 1]}}, "expected node.parameter with a node of"),
    ({"tracker.gains.mu2l": {"uniform": [1, 2]}}, r"unknown parameter 'gains.mu2l' \(did you mean"),
    ({"tracker.gains.mu21": {"gauss": [1, 2]}}, "unknown distribution 'gauss'"),
    ({"tracker.gains.mu21": {"uniform": [2, 1]}}, "low < high"),
    ({"tracker.gains.mu21": {"uniform": [1]}}, "expected two finite numbers"),
    ({"tracker.gains.mu21": {"loguniform": [0.0, 1.0]}}, "low must be > 0"),
    ({"tracker.gains.mu21": {"normal": [1.0, 0.0]}}, "standard deviation must be > 0"),
    ({"tracker.controller": {"uniform": [0, 1]}}, "needs a numeric parameter"),
    ({"skid_steer_sim.noise.seed": {"normal": [3, 1]}}, "needs a float parameter"),
    ({"skid_steer_sim.noise.seed": {"uniform": [0.5, 0.9]}}, "noise.seed is an integer; expected integer bounds"),
    ({"skid_steer_sim.noise.seed": {"lhs": [0, 9.5]}}, "expected integer bounds"),
    ({"tracker.min_traction": {"values": [0.5, 2.0]}}, "tracker.min_traction: value 2.0: must be"),
    ({"tracker.gains.B": {"uniform": [-1.0, 0.5]}}, "tracker.gains.B: draw"),
    ({"tracker.gains.mu21": {"values": []}}, "non-empty list"),
])
def test_a_bad_spec_gets_a_one_line_error_naming_its_key(tmp_path, parameters, message):
    with pytest.raises(SpecError, match=message) as caught:
        grid_only = all("values" in axis for axis in parameters.values())
        load_spec(write_spec(tmp_path, runs=1 if grid_only else 2, parameters=parameters))
    assert "\n" not in str(caught.value) and str(tmp_path / "spec.yaml") in str(caught.value)


@pytest.mark.parametrize(("document", "message"), [
    ({"base": "paper_circle", "runs": 3, "parameters": {"tracker.slip_compensation": {"values": [True]}}},
     "need a random parameter"),
    ({"base": "paper_circle", "runs": 0}, "runs: expected an integer"),
    ({"base": "no_such_scenario"}, "unknown scenario 'no_such_scenario'"),
    ({"base": "paper_circle", "sed": 3}, "unknown key 'sed'"),
    ({"base": "paper_circle", "overrides": {"tracker.min_traction": 7.0}}, "tracker: invalid min_traction"),
    ({"base": "paper_circle", "overrides": {"skid_steer_sim.slip.step_left": [0.1, 0.2]}},
     "skid_steer_sim: invalid slip"),
])
def test_bad_top_level_values_are_named(document, message):
    with pytest.raises((SpecError, Exception), match=message):
        parse_spec(document, Path("spec.yaml"))


def test_a_sweep_that_cannot_load_exits_2_without_traceback(tmp_path, capsys):
    assert sweep.main([str(write_spec(tmp_path, runs=2, parameters={"tracker.gains.mu21": {"uniform": [2, 1]}})),
                       "--output", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("wmr_sweep: ") and err.count("\n") == 1


def test_grid_axes_cross_the_draws_and_every_grid_point_shares_them(tmp_path):
    spec = load_spec(write_spec(tmp_path, runs=4, seed=3, parameters={
        "skid_steer_sim.initial_pose.yaw": {"uniform": [1.0, 3.0]},
        "tracker.gains.n1": {"loguniform": [5.0, 30.0]},
        "tracker.slip_compensation": {"values": [True, False]},
        "tracker.reaching_law": {"values": ["variable_exponent", "double_power", "exponential"]}}))
    assert spec.total == 2 * 3 * 4
    points = {}
    for run in range(spec.total):
        values = spec.run_parameters(run)
        key = (values["tracker.slip_compensation"], values["tracker.reaching_law"])
        points.setdefault(key, []).append((values["skid_steer_sim.initial_pose.yaw"], values["tracker.gains.n1"]))
    assert len(points) == 6
    first_of_each_point = [spec.run_parameters(4 * g) for g in range(6)]
    assert [tuple(v[a.path] for a in spec.grid_axes) for v in first_of_each_point] == list(
        itertools.product(*(a.args for a in spec.grid_axes)))
    draws = list(points.values())
    assert all(d == draws[0] for d in draws) and len(set(draws[0])) == 4
    assert all(1.0 <= yaw <= 3.0 and 5.0 <= n1 <= 30.0 for yaw, n1 in draws[0])
    with pytest.raises(SpecError, match="run 24 does not exist"):
        spec.run_parameters(24)


def test_draws_depend_on_the_seed_only(tmp_path):
    parameters = {"skid_steer_sim.initial_pose.yaw": {"normal": [2.0, 0.1]},
                  "skid_steer_sim.noise.seed": {"uniform": [0, 1000]}}
    first = load_spec(write_spec(tmp_path, runs=5, seed=8, parameters=parameters)).draws
    assert load_spec(write_spec(tmp_path, runs=5, seed=8, parameters=parameters)).draws == first
    assert load_spec(write_spec(tmp_path, runs=5, seed=9, parameters=parameters)).draws != first
    assert all(isinstance(seed, int) for seed in first["skid_steer_sim.noise.seed"])


def test_latin_hypercube_puts_one_draw_in_each_stratum(tmp_path):
    runs = 10
    spec = load_spec(write_spec(tmp_path, runs=runs, parameters={
        "skid_steer_sim.initial_pose.yaw": {"lhs": [1.0, 3.0]}, "tracker.gains.n2": {"lhs": [10.0, 20.0]}}))
    for path, (low, high) in (("skid_steer_sim.initial_pose.yaw", (1.0, 3.0)), ("tracker.gains.n2", (10.0, 20.0))):
        strata = sorted(int((v - low) / (high - low) * runs) for v in spec.draws[path])
        assert strata == list(range(runs))


def test_swept_gains_switch_the_base_preset_to_custom_with_its_other_values(tmp_path):
    spec = load_spec(write_spec(tmp_path, runs=2, parameters={"tracker.gains.n1": {"uniform": [5.0, 6.0]}}))
    gains = spec.scenario(1).controller.gains
    assert gains.n1 == spec.draws["tracker.gains.n1"][1]
    assert (gains.lambda1, gains.B, gains.n2) == (1.5, 0.5, 17.8)  # the consistent preset's


def test_a_scalar_for_a_list_parameter_sets_every_element(tmp_path):
    spec = load_spec(write_spec(tmp_path, parameters={"skid_steer_sim.slip.step_left": {"values": [0.1, 0.3]}}))
    assert spec.scenario(1).slip.schedule.steps[0].left == 0.3


def test_a_diverging_run_is_flagged_in_its_row_and_the_sweep_goes_on(tmp_path):
    ideal = {"skid_steer_sim.duration": 0.3, "skid_steer_sim.control_period": 0.001,
             "skid_steer_sim.limits.max_wheel_speed": math.inf, "skid_steer_sim.limits.max_wheel_accel": math.inf,
             "tracker.limits.max_wheel_accel": math.inf}
    spec = write_spec(tmp_path, overrides=ideal, parameters={"tracker.limits.max_wheel_speed": {"values": [150.0,
                                                                                                         math.inf]}})
    assert sweep.main([str(spec), "--output", str(tmp_path / "out")]) == 0
    rows = list(csv.DictReader((tmp_path / "out" / "results.csv").open()))
    assert [r["diverged"] for r in rows] == ["False", "True"]
    assert "diverged" in rows[1]["failure"] and rows[0]["failure"] == ""
    assert float(rows[0]["whole.x_e.rmse"]) > 0 and rows[1]["whole.x_e.rmse"] == ""


def _rows(directory: Path) -> list[dict[str, object]]:
    return pq.read_table(directory / "results.parquet").to_pylist()


def test_every_backend_gives_the_same_rows(tmp_path):
    spec = small_spec(tmp_path)
    results = {}
    for backend in ("local", "process", "ray"):
        out = tmp_path / backend
        assert sweep.main([str(spec), "--output", str(out), "--backend", backend, "--workers", "2",
                           "--chunk-size", "1"]) == 0
        results[backend] = _rows(out)
    assert len(results["local"]) == 4
    assert results["process"] == results["local"]
    assert results["ray"] == results["local"]


def test_the_local_ray_instance_stays_on_loopback():
    backend = backends.open_backend("ray", 1)
    try:
        import ray

        assert {node["NodeManagerAddress"] for node in ray.nodes()} == {"127.0.0.1"}
        assert ray.util.get_node_ip_address() == "127.0.0.1"
    finally:
        backend.close()


def test_the_tables_hold_a_row_per_run_with_parameter_and_metric_columns(tmp_path):
    out = tmp_path / "out"
    assert sweep.main([str(small_spec(tmp_path)), "--output", str(out)]) == 0
    table = pq.read_table(out / "results.parquet")
    with (out / "results.csv").open() as stream:
        header = next(csv.reader(stream))
    assert header == table.column_names
    for column in ("run", "draw", "skid_steer_sim.initial_pose.yaw", "tracker.slip_compensation", "diverged",
                   "transient.x_e.adjust_time", "after_onset.x_e.rmse", "after_onset.s_L.rmse",
                   "chattering_index.left", "saturated_share"):
        assert column in header
    assert table.column("run").to_pylist() == [0, 1, 2, 3]
    assert table.column("draw").to_pylist() == [0, 1, 0, 1]
    assert str(table.schema.field("after_onset.x_e.rmse").type) == "double"
    summary = (out / "summary.md").read_text()
    assert "runs: 4 of 4" in summary and "Worst runs by after_onset.x_e.rmse" in summary
    assert "| tracker.slip_compensation | diverged | after_onset.x_e.rmse |" in summary
    assert "| True | 0/2 |" in summary and "| False | 0/2 |" in summary
    assert (out / "figures" / "distributions.png").is_file() and (out / "figures" / "worst_cases.png").is_file()


def test_a_two_axis_grid_gets_a_heat_map(tmp_path):
    out = tmp_path / "out"
    spec = write_spec(tmp_path, parameters={"tracker.gains.n1": {"values": [10.0, 16.4]},
                                            "tracker.gains.n2": {"values": [12.0, 17.8]}})
    assert sweep.main([str(spec), "--output", str(out)]) == 0
    assert (out / "figures" / "heatmap.png").is_file()


def test_an_interrupted_sweep_keeps_its_finished_runs_and_resumes(tmp_path, monkeypatch):
    spec = small_spec(tmp_path)
    out = tmp_path / "out"
    real_open = sweep.open_backend
    executed: list[int] = []

    class InterruptedAfterFirstChunk:
        workers = 1

        def imap(self, chunks):
            for chunk in chunks:
                executed.extend(run for run, _scenario in chunk)
                yield backends.run_chunk(chunk)
                raise KeyboardInterrupt

        def close(self):
            pass

    monkeypatch.setattr(sweep, "open_backend", lambda *args: InterruptedAfterFirstChunk())
    assert sweep.main([str(spec), "--output", str(out), "--chunk-size", "1"]) == 130
    assert [row["run"] for row in _rows(out)] == [0]
    assert "incomplete" in (out / "summary.md").read_text()

    def counting(*args):
        backend = real_open(*args)
        original = backend.imap

        def imap(chunks):
            for rows in original(chunks):
                executed.extend(row["run"] for row in rows)
                yield rows
        backend.imap = imap
        return backend

    monkeypatch.setattr(sweep, "open_backend", counting)
    assert sweep.main([str(spec), "--output", str(out)]) == 0
    assert executed == [0, 1, 2, 3]
    fresh = tmp_path / "fresh"
    assert sweep.main([str(spec), "--output", str(fresh)]) == 0
    assert _rows(out) == _rows(fresh)


def test_a_directory_of_another_spec_is_not_resumed(tmp_path, capsys):
    out = tmp_path / "out"
    assert sweep.main([str(small_spec(tmp_path)), "--output", str(out)]) == 0
    other = write_spec(tmp_path, runs=2, seed=6, parameters={"skid_steer_sim.initial_pose.yaw": {"uniform": [1, 3]}})
    assert sweep.main([str(other), "--output", str(out)]) == 2
    assert "another sweep spec" in capsys.readouterr().err


def test_an_exported_run_is_a_scenario_that_reproduces_its_row(tmp_path):
    spec_path = small_spec(tmp_path)
    out = tmp_path / "out"
    assert sweep.main([str(spec_path), "--output", str(out)]) == 0
    assert sweep.main([str(spec_path), "--output", str(out), "--export-run", "3"]) == 0
    exported = out / "runs" / "run_3.yaml"
    scenario = load_scenario(str(exported))
    spec = load_spec(spec_path)
    assert scenario.plant == spec.scenario(3).plant and scenario.controller == spec.scenario(3).controller
    row = run_row(3, scenario)
    recorded = next(r for r in _rows(out) if r["run"] == 3)
    metrics = [k for k in row if "." in k]
    assert len(metrics) > 50
    assert all(row[k] == recorded[k] for k in metrics)
    # wmr_bringup takes it as its scenario argument (a path ending in .yaml).
    from wmr_slip_control.params.scenario import scenario_path

    assert scenario_path(str(exported)) == exported


def test_rows_jsonl_survives_a_torn_last_line(tmp_path):
    spec_path = small_spec(tmp_path)
    out = tmp_path / "out"
    assert sweep.main([str(spec_path), "--output", str(out)]) == 0
    lines = (out / "rows.jsonl").read_text().splitlines()
    (out / "rows.jsonl").write_text("\n".join(lines[:2]) + "\n" + lines[2][:40])
    assert sweep.main([str(spec_path), "--output", str(out)]) == 0
    assert [row["run"] for row in _rows(out)] == [0, 1, 2, 3]
    # The rows appended after the torn line are whole lines themselves.
    resumed = [json.loads(line)["run"] for line in (out / "rows.jsonl").read_text().splitlines()[3:]]
    assert resumed == [2, 3]


def test_runs_on_the_physics_plant_go_through_the_same_sweep(tmp_path):
    no_injected_slip = {"skid_steer_sim.duration": 1.0, "skid_steer_sim.slip.step_times": [],
                        "skid_steer_sim.slip.step_left": [], "skid_steer_sim.slip.step_right": [],
                        "skid_steer_sim.slip.step_sigma": [], "skid_steer_sim.slip.perturbation.amplitude": 0.0}
    out = tmp_path / "out"
    spec = write_spec(tmp_path, overrides=no_injected_slip,
                      parameters={"skid_steer_sim.plant": {"values": ["kinematic", "mujoco"]}})
    assert sweep.main([str(spec), "--output", str(out)]) == 0
    rows = _rows(out)
    assert [r["skid_steer_sim.plant"] for r in rows] == ["kinematic", "mujoco"]
    assert not any(r["diverged"] for r in rows)
    assert rows[0]["whole.x_e.rmse"] != rows[1]["whole.x_e.rmse"]


def test_the_summary_puts_each_grid_value_under_its_own_axis(tmp_path):
    out = tmp_path / "out"
    spec = write_spec(tmp_path, parameters={"tracker.gains.mu21": {"values": [1.0, 5.0, 20.0]},
                                            "tracker.gains.n1": {"values": [2.0, 8.0]}})
    assert sweep.main([str(spec), "--output", str(out)]) == 0
    summary = (out / "summary.md").read_text().splitlines()
    header = next(k for k, line in enumerate(summary)
                  if line.startswith("| tracker.gains.mu21 | tracker.gains.n1 | diverged |"))
    cells = [line.split(" | ")[:2] for line in summary[header + 2:header + 8]]
    assert cells == [[f"| {mu21}", str(n1)] for mu21, n1 in itertools.product((1.0, 5.0, 20.0), (2.0, 8.0))]


def test_a_run_that_breaks_a_check_across_parameters_is_refused_before_any_runs(tmp_path, capsys):
    # The physics plant takes no injected slip: its grid point's run (1) breaks the check.
    no_steps = {"skid_steer_sim.duration": 1.0, "skid_steer_sim.slip.step_times": [],
                "skid_steer_sim.slip.step_left": [], "skid_steer_sim.slip.step_right": [],
                "skid_steer_sim.slip.step_sigma": []}
    spec = write_spec(tmp_path, overrides=no_steps,
                      parameters={"skid_steer_sim.plant": {"values": ["kinematic", "mujoco"]}})
    out = tmp_path / "out"
    assert sweep.main([str(spec), "--output", str(out)]) == 2
    err = capsys.readouterr().err
    assert "run 1: skid_steer_sim: invalid plant: mujoco takes no injected slip" in err and err.count("\n") == 1
    assert not out.exists()


def test_overridden_lists_need_only_agree_with_the_swept_whole_lists(tmp_path):
    lists = {**SHORT, "skid_steer_sim.slip.step_times": [1.0, 2.0], "skid_steer_sim.slip.step_sigma": [0.0, 0.0],
             "skid_steer_sim.slip.step_right": [0.25, 0.25]}
    spec = load_spec(write_spec(tmp_path, overrides=lists, parameters={
        "skid_steer_sim.slip.step_left": {"values": [[0.1, 0.2], [0.3, 0.0]]}}))
    assert [step.left for step in spec.scenario(1).slip.schedule.steps] == [0.3, 0.0]


def _finished(tmp_path: Path) -> tuple[Path, Path]:
    spec = small_spec(tmp_path)
    out = tmp_path / "out"
    assert sweep.main([str(spec), "--output", str(out)]) == 0
    return spec, out


@pytest.mark.parametrize(("damage", "message"), [
    (lambda out: (out / "sweep.json").unlink(), "holds rows.jsonl but no sweep.json"),
    (lambda out: (out / "sweep.json").write_text('{"fingerprint": "ab'), "is not a sweep's state"),
    (lambda out: (out / "sweep.json").write_text("[1, 2]"), "holds the results of another sweep spec"),
    (lambda out: (out / "rows.jsonl").write_text('{"run": 999, "diverged": false}\n'), "line 1 is not a row"),
    (lambda out: (out / "rows.jsonl").write_text('{"foo": 1}\n[1, 2]\n'), "line 1 is not a row"),
    (lambda out: ((out / "rows.jsonl").unlink(), (out / "rows.jsonl").mkdir()), "cannot use .*rows.jsonl"),
])
def test_a_damaged_results_directory_is_refused_in_one_line(tmp_path, capsys, damage, message):
    spec, out = _finished(tmp_path)
    capsys.readouterr()
    damage(out)
    assert sweep.main([str(spec), "--output", str(out)]) == 2
    err = capsys.readouterr().err
    assert re.search(message, err) and err.startswith("wmr_sweep: ") and err.count("\n") == 1


def test_garbage_bytes_in_the_rows_are_left_out_like_a_torn_line(tmp_path):
    spec, out = _finished(tmp_path)
    with (out / "rows.jsonl").open("ab") as rows:
        rows.write(b"\xff\xfe{\"run\"\n")
    assert sweep.main([str(spec), "--output", str(out)]) == 0
    assert [row["run"] for row in _rows(out)] == [0, 1, 2, 3]


def test_an_output_that_is_a_file_or_edited_node_defaults_are_refused(tmp_path, capsys, monkeypatch):
    spec = small_spec(tmp_path)
    existing = tmp_path / "file"
    existing.write_text("x")
    assert sweep.main([str(spec), "--output", str(existing)]) == 2
    assert "cannot use" in capsys.readouterr().err
    config = tmp_path / "config"
    shutil.copytree(config_dir(), config)
    monkeypatch.setattr(scenario_module, "config_dir", lambda: config)
    before = load_spec(spec).fingerprint()
    tracker = config / "tracker.yaml"
    tracker.write_text(tracker.read_text().replace("max_wheel_speed: 150.0", "max_wheel_speed: 140.0"))
    assert load_spec(spec).fingerprint() != before


def test_a_spec_that_is_not_utf8_is_refused_in_one_line(tmp_path, capsys):
    path = tmp_path / "spec.yaml"
    path.write_bytes("base: paper_circle\n# caf\xe9\n".encode("latin-1"))
    assert sweep.main([str(path), "--output", str(tmp_path / "out")]) == 2
    assert "is not UTF-8 text" in capsys.readouterr().err


def test_every_metric_column_of_an_evaluation_is_a_metric_name_and_a_typo_is_not(tmp_path):
    row = run_row(0, load_spec(small_spec(tmp_path)).scenario(0))
    metrics = [k for k in row if k not in ("run", "diverged", "saturated", "failure")]
    assert len(metrics) > 50 and all(backends.is_metric_name(k) for k in metrics)
    assert not any(backends.is_metric_name(k) for k in ("after_onset.xe.rmse", "after_onset.x_e", "onset.x_e.rmse",
                                                        "after_onset.s_L.adjust_time", "saturated"))


def test_a_metric_typo_is_refused_and_a_metric_no_run_has_is_reported(tmp_path, capsys):
    with pytest.raises(SpecError, match=r"metric: 'after_onset\.xe\.rmse' is not a metric column"):
        load_spec(write_spec(tmp_path, metric="after_onset.xe.rmse"))
    # The slip changes at 1.5 s, after these 1 s runs have ended: no after_onset window.
    spec = write_spec(tmp_path, overrides={**SHORT, "skid_steer_sim.duration": 1.0}, metric="after_onset.x_e.rmse",
                      parameters={"tracker.slip_compensation": {"values": [True, False]}})
    assert sweep.main([str(spec), "--output", str(tmp_path / "out")]) == 0
    assert "no run has the metric after_onset.x_e.rmse" in capsys.readouterr().err
    assert "No run has after_onset.x_e.rmse" in (tmp_path / "out" / "summary.md").read_text()


def test_a_sweep_whose_runs_all_diverge_lists_them_and_why(tmp_path):
    ideal = {"skid_steer_sim.duration": 0.3, "skid_steer_sim.control_period": 0.001,
             "skid_steer_sim.limits.max_wheel_speed": math.inf, "skid_steer_sim.limits.max_wheel_accel": math.inf,
             "tracker.limits.max_wheel_speed": math.inf, "tracker.limits.max_wheel_accel": math.inf}
    spec = write_spec(tmp_path, overrides=ideal, parameters={"tracker.gains.mu21": {"values": [7.0, 8.0]}})
    assert sweep.main([str(spec), "--output", str(tmp_path / "out")]) == 0
    summary = (tmp_path / "out" / "summary.md").read_text()
    assert "- diverged: 2; some command at a limit: 0" in summary
    assert "## Diverged runs" in summary and summary.count("| diverged at t=") == 2


@pytest.mark.parametrize(("address", "expected"), [
    ("127.0.0.1:6379", ("127.0.0.1", 6379)), ("ray://head.example:10001", ("head.example", 10001)),
    ("[::1]:6379", ("::1", 6379)), ("head.example", ("head.example", None)), ("::1", ("::1", None)),
])
def test_ray_addresses_are_split_into_host_and_port(address, expected):
    assert backends._host_port(address) == expected


def test_loopback_ray_addresses_are_recognised():
    assert backends._is_loopback("127.0.0.1:6379") and backends._is_loopback("ray://localhost:10001")
    assert backends._is_loopback("[::1]:6379") and not backends._is_loopback("10.0.0.5:6379")


def test_a_ray_address_where_nothing_listens_is_refused_at_once_in_one_line(tmp_path, capsys):
    port = free_loopback_port()
    assert sweep.main([str(small_spec(tmp_path)), "--output", str(tmp_path / "out"), "--backend", "ray",
                       "--address", f"127.0.0.1:{port}"]) == 2
    err = capsys.readouterr().err
    assert f"cannot reach Ray at 127.0.0.1:{port}: Connection refused" in err
    assert "Traceback" not in err and "wmr_sweep: --address" not in err
    with pytest.raises(backends.BackendError, match="expected host:port"):
        backends.check_reachable("head-without-port")


def test_sigterm_stops_a_sweep_like_ctrl_c_keeping_its_runs_and_tables(tmp_path):
    spec = write_spec(tmp_path, runs=2000, parameters={"skid_steer_sim.initial_pose.yaw": {"uniform": [1.0, 3.0]}})
    out = tmp_path / "out"
    sweeping = subprocess.Popen([sys.executable, "-m", "wmr_slip_control.tools.sweep", str(spec), "--output",
                                 str(out), "--chunk-size", "1"], stderr=subprocess.PIPE, text=True)
    rows = out / sweep.ROWS_FILE
    deadline = time.monotonic() + 300  # waits for the first run, not for a speed
    while not (rows.is_file() and rows.stat().st_size) and sweeping.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    os.kill(sweeping.pid, signal.SIGTERM)
    _out, err = sweeping.communicate(timeout=300)
    assert sweeping.returncode == 130, err
    assert "Traceback" not in err and "the same command resumes" in err.splitlines()[-1]
    kept = _rows(out)
    assert 1 <= len(kept) < 2000 and (out / "results.parquet").is_file() and (out / "summary.md").is_file()


@pytest.mark.parametrize(("columns", "bar"), [(0, False), (80, True)])
def test_progress_draws_a_bar_only_on_a_terminal_with_a_width(columns, bar):
    leader, follower = pty.openpty()
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 24, columns, 0, 0))
    with os.fdopen(follower, "w") as terminal:
        progress = sweep.Progress(3, 0, terminal)
        progress.update(3)
        progress.close()
    # A pty hands its output over in pieces; once the follower is closed, reading drains what is
    # left and then fails (EIO on Linux), so this waits for everything without a timeout.
    pieces = []
    while True:
        try:
            piece = os.read(leader, 4096)
        except OSError:
            break
        if not piece:
            break
        pieces.append(piece)
    os.close(leader)
    written = b"".join(pieces).decode()
    assert ("100%|" in written) == bar and ("3/3 runs (" in written) != bar and "3/3" in written


def test_a_sweep_on_a_ray_cluster_at_a_loopback_address_gives_the_local_rows(tmp_path):
    spec = small_spec(tmp_path)
    port = free_loopback_port()
    # A head as docs/sweeps.md §4 starts one, on loopback (the switch the local instance also sets).
    head = subprocess.Popen(
        [str(Path(sys.executable).with_name("ray")), "start", "--head", "--node-ip-address", "127.0.0.1", "--port",
         str(port), "--include-dashboard", "false", "--num-cpus", "2", "--disable-usage-stats", "--block"],
        env={**os.environ, "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_USAGE_STATS_ENABLED": "0"},
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 300  # waits for the head, not for a speed
        while head.poll() is None and time.monotonic() < deadline:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1.0).close()
                break
            except OSError:
                time.sleep(0.2)
        assert head.poll() is None, "ray start --head failed"
        assert sweep.main([str(spec), "--output", str(tmp_path / "cluster"), "--backend", "ray", "--address",
                           f"127.0.0.1:{port}", "--chunk-size", "1"]) == 0
    finally:
        head.terminate()
        head.wait(timeout=120)
    assert sweep.main([str(spec), "--output", str(tmp_path / "local"), "--chunk-size", "1"]) == 0
    assert _rows(tmp_path / "cluster") == _rows(tmp_path / "local")
