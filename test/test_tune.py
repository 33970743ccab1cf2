"""wmr_tune: the cost, the paper's constraints, the settling bound, the study and its params file."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import yaml

from wmr_slip_control.core.gains import GAIN_PRESETS, GainSet
from wmr_slip_control.params.scenario import load_scenario, node_values
from wmr_slip_control.params.schemas import TRACKER, gain_set
from wmr_slip_control.tools import tune
from wmr_slip_control.tools.backends import LocalBackend

SHORT = {"skid_steer_sim.duration": 3.0, "skid_steer_sim.control_period": 0.02,
         "skid_steer_sim.slip.step_times": [1.5], "skid_steer_sim.slip.perturbation.amplitude": 0.0}


def spec(tmp_path: Path, name: str, **document: object) -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump({"base": "paper_circle", "overrides": SHORT, **document}))
    return path


def complete_trials(out: Path) -> list:
    import optuna

    study = optuna.load_study(study_name=tune.STUDY_NAME, storage=optuna.storages.JournalStorage(
        optuna.storages.journal.JournalFileBackend(str(out / tune.JOURNAL))))
    return [t for t in study.trials if t.state.name == "COMPLETE"]


@pytest.fixture
def specs(tmp_path):
    train = spec(tmp_path, "train", parameters={"skid_steer_sim.initial_pose.yaw": {"values": [2.0, 0.5]}})
    holdout = spec(tmp_path, "holdout")
    return train, holdout


def test_the_paper_preset_breaks_two_of_its_own_constraints_and_consistent_none():
    assert tune.constraint_violations(GAIN_PRESETS["paper"]) == ["lambda1 = 0.2 breaks lambda1 > 1",
                                                                 "B = 1.5 breaks 0 < B < 1"]
    assert tune.constraint_violations(GAIN_PRESETS["consistent"]) == []
    bad = GainSet(**{**vars(GAIN_PRESETS["consistent"]), "lambda2": 1.0, "B": 1.0})
    assert tune.constraint_violations(bad) == ["lambda2 = 1 breaks lambda2 > 1", "B = 1 breaks 0 < B < 1"]


def test_the_constrained_search_space_cannot_break_them():
    for name, value in (("lambda1", 0), ("lambda2", 0), ("B", 1)):
        low, high, _log = tune.CONSTRAINED_SPACE[name]
        assert (low > 1.0) if value == 0 else (0.0 < low and high < 1.0)


def test_case_objectives_add_the_adjust_times_and_count_an_unsettled_variable_as_its_window():
    row = {"diverged": False, "transient.start": 0.0, "transient.end": 4.0, "transient.x_e.adjust_time": 1.0,
           "transient.y_e.adjust_time": None, "transient.theta_e.adjust_time": 0.5,
           "after_onset.x_e.rmse": 0.01, "after_onset.y_e.rmse": 0.02, "after_onset.theta_e.rmse": 0.03,
           "chattering_index.left": 1.0, "chattering_index.right": 3.0, "saturated_share": 0.25}
    objectives = tune.case_objectives(row)
    assert objectives == pytest.approx({"adjust": 5.5, "rmse": 0.06, "chattering": 2.0, "saturation": 0.25})
    assert tune.scalar_cost(objectives, tune.DEFAULT_WEIGHTS) == pytest.approx(5.5 + 0.6 + 0.1 + 0.25)
    diverged = tune.case_objectives({"diverged": True, "transient.start": 0.0, "transient.end": 4.0})
    assert diverged["adjust"] == 12.0 and diverged["rmse"] == tune.DIVERGED["rmse"]


def test_reach_under_acceleration_and_speed_limits():
    assert tune._reach(0.1, 7.5, 30.0) == pytest.approx(0.5 * 30.0 * 0.01)
    assert tune._reach(1.0, 7.5, 30.0) == pytest.approx(7.5 - 7.5 * 0.25 / 2)
    assert tune._reach(2.0, 7.5, math.inf) == 15.0


def test_the_settling_bound_of_the_paper_circle_and_that_no_run_beats_it():
    scenario = load_scenario("paper_circle")
    bound = tune.settling_lower_bound(scenario)
    # 7.5 m/s and 30 m/s^2 of forward speed and acceleration (r = 0.05 m, 150 rad/s, 600 rad/s^2)
    # against a 1 m start offset from a reference moving at 1.8 m/s: about 0.29 s; the heading
    # error of 1 rad at 300 rad/s^2 of yaw acceleration: under 0.1 s.
    assert 0.25 < bound["position"] < 0.35
    assert 0.03 < bound["heading"] < 0.1
    rows = tune.evaluate_gains(LocalBackend(), [scenario], [GAIN_PRESETS["consistent"]])[0]
    assert rows[0]["transient.x_e.adjust_time"] >= bound["position"]
    assert rows[0]["transient.theta_e.adjust_time"] >= bound["heading"]


def test_unlimited_wheels_allow_settling_at_once():
    import dataclasses

    from wmr_slip_control.core.plant import ActuatorLimits

    scenario = load_scenario("paper_circle")
    ideal = dataclasses.replace(scenario, plant=dataclasses.replace(scenario.plant, limits=ActuatorLimits()))
    # Any time after the start: the first step of the search.
    assert tune.settling_lower_bound(ideal) == {"position": 1e-3, "heading": 1e-3}


def test_tuning_writes_a_tracker_params_file_the_schema_accepts_and_a_report(tmp_path, specs):
    train, holdout = specs
    out = tmp_path / "out"
    assert tune.main(["--output", str(out), "--train", str(train), "--holdout", str(holdout),
                      "--trials", "3", "--batch", "2", "--seed", "4"]) == 0
    values = node_values(TRACKER, None, [out / "tracker_tuned.yaml"])
    report = json.loads((out / "report.json").read_text())
    assert values["gains.preset"] == "custom"
    assert gain_set(values) == GainSet(**report["gains"])
    assert report["constraint_violations"] == []
    assert set(report["holdout"][str(holdout)]) == {"tuned", "paper", "consistent"}
    text = (out / "report.md").read_text()
    assert "paper: lambda1 = 0.2 breaks lambda1 > 1, B = 1.5 breaks 0 < B < 1" in text
    assert (out / "pareto.png").is_file()
    # The study resumes: more trials add to the three already made.
    assert tune.main(["--output", str(out), "--train", str(train), "--holdout", str(holdout),
                      "--trials", "4", "--batch", "2", "--seed", "4"]) == 0
    assert len(complete_trials(out)) == 4


def test_unconstrained_tuning_reports_the_constraints_its_result_breaks(tmp_path, specs):
    train, holdout = specs
    out = tmp_path / "out"
    assert tune.main(["--output", str(out), "--train", str(train), "--holdout", str(holdout),
                      "--trials", "3", "--batch", "3", "--unconstrained", "--seed", "2"]) == 0
    report = json.loads((out / "report.json").read_text())
    broken = tune.constraint_violations(GainSet(**report["gains"]))
    assert report["constraint_violations"] == broken
    header = (out / "tracker_tuned.yaml").read_text().splitlines()[2]
    assert header == "# paper constraints: " + (", ".join(broken) or "all hold")
    assert tune.UNCONSTRAINED_SPACE["lambda1"][0] < 1.0 < tune.UNCONSTRAINED_SPACE["B"][1]


def test_the_same_seed_tunes_the_same_gains_locally_and_in_processes(tmp_path, specs):
    train, holdout = specs
    gains = []
    for backend in ("local", "process"):
        out = tmp_path / backend
        assert tune.main(["--output", str(out), "--train", str(train), "--holdout", str(holdout), "--trials", "3",
                          "--batch", "3", "--seed", "9", "--backend", backend, "--workers", "2"]) == 0
        gains.append(json.loads((out / "report.json").read_text())["gains"])
    assert gains[0] == gains[1]


def test_a_study_of_other_settings_is_not_resumed(tmp_path, specs, capsys):
    train, holdout = specs
    out = tmp_path / "out"
    common = ["--output", str(out), "--train", str(train), "--holdout", str(holdout), "--trials", "1"]
    assert tune.main(common) == 0
    assert tune.main([*common, "--seed", "5"]) == 2
    assert "other settings" in capsys.readouterr().err


@pytest.mark.parametrize(("arguments", "message"), [
    (["--weights", "rmse=-1"], "--weights"),
    (["--objectives", "adjust,speed"], "--objectives"),
    (["--trials", "0"], "at least 1"),
])
def test_bad_arguments_get_one_line(tmp_path, specs, capsys, arguments, message):
    train, holdout = specs
    assert tune.main(["--output", str(tmp_path / "o"), "--train", str(train), "--holdout", str(holdout),
                      *arguments]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_nsga2_tunes_several_objectives(tmp_path, specs):
    train, holdout = specs
    out = tmp_path / "out"
    assert tune.main(["--output", str(out), "--train", str(train), "--holdout", str(holdout), "--sampler", "nsga2",
                      "--objectives", "adjust,rmse,chattering", "--trials", "3", "--batch", "3"]) == 0
    assert json.loads((out / "report.json").read_text())["constraint_violations"] == []


def test_a_study_of_other_training_cases_or_weights_is_not_resumed(tmp_path, specs, capsys):
    train, holdout = specs
    out = tmp_path / "out"
    common = ["--output", str(out), "--holdout", str(holdout), "--trials", "1"]
    assert tune.main([*common, "--train", str(train)]) == 0
    capsys.readouterr()
    assert tune.main([*common, "--train", str(train), "--weights", "rmse=20"]) == 2
    assert "--weights" in capsys.readouterr().err
    # The same file with other content is other cases, whatever its name.
    document = yaml.safe_load(train.read_text())
    document["parameters"]["skid_steer_sim.initial_pose.yaw"]["values"] = [1.0, 0.5]
    train.write_text(yaml.safe_dump(document))
    assert tune.main([*common, "--train", str(train)]) == 2
    assert "other training cases" in capsys.readouterr().err


def test_training_cases_that_sweep_the_gains_are_refused(tmp_path, capsys):
    swept = spec(tmp_path, "gains", parameters={"tracker.gains.mu21": {"values": [1.0, 2.0]}})
    assert tune.main(["--output", str(tmp_path / "o"), "--train", str(swept), "--holdout", str(swept)]) == 2
    err = capsys.readouterr().err
    assert "tracker.gains.mu21 is swept" in err and err.count("\n") == 1


def test_an_output_that_is_a_file_gets_one_line(tmp_path, specs, capsys):
    train, holdout = specs
    output = tmp_path / "file"
    output.write_text("not a directory")
    assert tune.main(["--output", str(output), "--train", str(train), "--holdout", str(holdout)]) == 2
    err = capsys.readouterr().err
    assert "is not a directory" in err and err.count("\n") == 1


def test_a_torn_last_journal_line_is_dropped_and_a_damaged_one_before_it_refused(tmp_path, specs, capsys):
    train, holdout = specs
    out = tmp_path / "out"
    common = ["--output", str(out), "--train", str(train), "--holdout", str(holdout), "--batch", "1"]
    assert tune.main([*common, "--trials", "1"]) == 0
    journal = out / tune.JOURNAL
    whole = journal.read_bytes()
    journal.write_bytes(whole + b'{"op_code": 4, "worker_id": "torn')
    assert tune.main([*common, "--trials", "2"]) == 0
    assert journal.read_bytes().startswith(whole)
    lines = journal.read_bytes().split(b"\n")
    assert all(json.loads(line) for line in lines if line)
    journal.write_bytes(b"\n".join([lines[0], b"garbage", *lines[1:]]))
    capsys.readouterr()
    assert tune.main([*common, "--trials", "3"]) == 2
    err = capsys.readouterr().err
    assert "line 2 is not an Optuna journal record" in err and err.count("\n") == 1


def interrupted_in(step: str, tmp_path: Path, specs, monkeypatch, trials: int) -> tuple[Path, list[str]]:
    """A study of ``trials`` trials, interrupted (exit 130) where ``step`` is first called; its
    output directory and the arguments that resume it."""
    train, holdout = specs
    out = tmp_path / "out"
    common = ["--output", str(out), "--train", str(train), "--holdout", str(holdout), "--batch", "1",
              "--trials", str(trials)]

    def interrupted(*_args, **_kwargs):
        raise KeyboardInterrupt

    with monkeypatch.context() as patch:
        patch.setattr(tune, step, interrupted)
        assert tune.main(common) == 130
    return out, common


def test_an_interrupt_in_the_held_out_comparison_exits_130_and_the_study_resumes(tmp_path, specs, capsys,
                                                                               monkeypatch):
    out, common = interrupted_in("compare_on", tmp_path, specs, monkeypatch, trials=2)
    err = capsys.readouterr().err
    assert err.splitlines()[-1] == "wmr_tune: interrupted; the same command resumes the study"
    assert not (out / "report.json").exists()
    assert tune.main(common) == 0
    assert (out / "report.json").is_file() and len(complete_trials(out)) == 2


def test_an_interrupted_trial_is_asked_again_with_the_same_gains(tmp_path, specs, monkeypatch):
    out, common = interrupted_in("evaluate_gains", tmp_path, specs, monkeypatch, trials=1)
    assert tune.main(common) == 0
    complete = complete_trials(out)
    space = tune.CONSTRAINED_SPACE
    start = {n: tune._clip(getattr(GAIN_PRESETS["consistent"], n), space[n]) for n in space}
    assert [t.params for t in complete] == [start]


def test_cmaes_starts_from_the_consistent_preset_without_a_warning(recwarn):
    tune._sampler("cmaes", 3, tune.CONSTRAINED_SPACE)
    assert not [w for w in recwarn if issubclass(w.category, FutureWarning)]
