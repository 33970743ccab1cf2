"""config/scenarios/path_following.yaml end to end: wmr_bringup runs the S-curve with an oil patch
through every node; the robot reaches the goal, the run ends on goal_reached plus the settle time,
two runs give the same trajectory, and slip compensation cuts the post-slip error (docs/paths.md)."""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from wmr_slip_control.core.path_files import read_path_file
from wmr_slip_control.params.scenario import config_dir
from wmr_slip_control.tools.launch import find_executable

PERIOD = 0.01
SETTLE = 2.0  # end_on_goal_after of the scenario
DURATION = 30.0


def _bringup(output: Path, *extra: Path) -> subprocess.CompletedProcess:
    args = [str(find_executable("wmr_bringup")), "path_following", "--output", str(output), "--quiet"]
    for path in extra:
        args += ["--params-file", str(path)]
    return subprocess.run(args, capture_output=True, text=True, timeout=300)


def _topics(bag: Path) -> dict[str, list]:
    topics: dict[str, list] = {}
    with AnyReader([bag]) as reader:
        for connection, _t, raw in reader.messages():
            topics.setdefault(connection.topic, []).append(reader.deserialize(raw, connection.msgtype))
    return topics


def _summary(bag: Path) -> dict[str, float]:
    topics = _topics(bag)
    goal = read_path_file(config_dir() / "paths" / "s_curve.csv")
    odom = topics["/odom"]
    last = odom[-1].pose.pose.position
    error = np.array([math.hypot(m.vector.x, m.vector.y) for m in topics["/tracker/error"]])
    truth = np.array([abs(m.vector.x) + abs(m.vector.y) + abs(m.vector.z) for m in topics["/sim/slip_truth"]])
    assert truth.any(), "the robot never reached the oil patch"
    slip_from = int(np.argmax(truth > 0.0))
    return {
        "steps": len(odom),
        "final_error": math.hypot(last.x - goal.x[-1], last.y - goal.y[-1]),
        "post_slip_rms": float(np.sqrt(np.mean(error[slip_from:] ** 2))),
        "x": np.array([m.pose.pose.position.x for m in odom]),
        "y": np.array([m.pose.pose.position.y for m in odom]),
    }


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("path_following")
    # A loaded machine may miss the shipped 2 s lockstep timeout; a held command would change the run.
    slow = tmp / "slow.yaml"
    slow.write_text("skid_steer_sim:\n  ros__parameters:\n    lockstep_timeout: 60.0\n")
    uncompensated = tmp / "uncompensated.yaml"
    uncompensated.write_text("tracker:\n  ros__parameters:\n    slip_compensation: false\n")
    results = {}
    for name, extra in (("first", [slow]), ("second", [slow]), ("uncompensated", [slow, uncompensated])):
        completed = _bringup(tmp / name, *extra)
        assert completed.returncode == 0, completed.stderr + completed.stdout
        assert completed.stdout.strip().splitlines()[-1] == f"bag: {tmp / name}"
        results[name] = _summary(tmp / name)
    return results


def test_the_robot_reaches_the_goal_and_the_run_ends_on_it(runs):
    first = runs["first"]
    # Measured: 3.3 mm. The goal tolerance is 5 cm; the robot ends well inside it.
    assert first["final_error"] < 0.01
    # The run ended on goal_reached + 2 s, long before the 30 s duration: the S takes about 8.6 s.
    assert SETTLE / PERIOD < first["steps"] < 15.0 / PERIOD


def test_two_runs_of_the_path_give_the_same_trajectory(runs):
    first, second = runs["first"], runs["second"]
    # goal_reached carries no stamp, so the end may fall one step apart; the steps both ran agree.
    assert abs(first["steps"] - second["steps"]) <= 1
    n = min(first["steps"], second["steps"])
    assert np.array_equal(first["x"][:n], second["x"][:n]) and np.array_equal(first["y"][:n], second["y"][:n])


def test_slip_compensation_cuts_the_post_slip_tracking_error(runs):
    with_compensation, without = runs["first"]["post_slip_rms"], runs["uncompensated"]["post_slip_rms"]
    # Measured: 9.7 mm with compensation, 43 mm without.
    assert with_compensation < 0.015
    assert without > 3.0 * with_compensation
    assert runs["uncompensated"]["final_error"] > runs["first"]["final_error"]
