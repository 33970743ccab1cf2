"""``wmr_bringup --single-process``: the five nodes in one process and one executor leave the same
bag as the five processes, equal to the offline simulation, and stop the same way."""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from test_end_to_end import STEPS, _contents, _short

from wmr_slip_control.core.simulator import simulate
from wmr_slip_control.core.timebase import NS_PER_S
from wmr_slip_control.nodes import convert
from wmr_slip_control.params.scenario import load_scenario
from wmr_slip_control.tools.launch import find_executable


def _bringup(output: Path, *options: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(find_executable("wmr_bringup")), "paper_circle", "--output", str(output), *options],
                          capture_output=True, text=True, timeout=300)


def _stamp(msg) -> int:
    return convert.to_ns(msg.header.stamp)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("single_process")
    extra = _short(tmp)
    single = _bringup(tmp / "single", "--params-file", str(extra), "--single-process")
    assert single.returncode == 0, single.stderr + single.stdout
    five = _bringup(tmp / "five", "--params-file", str(extra), "--quiet")
    assert five.returncode == 0, five.stderr + five.stdout
    return extra, (single, tmp / "single"), tmp / "five"


def test_every_node_runs_in_the_one_process_and_the_bag_is_printed_last(runs):
    _extra, (completed, bag), _five = runs
    lines = completed.stdout.strip().splitlines()
    assert lines[-1] == f"bag: {bag}"
    # All output comes through the one child process (each node process would have its own prefix).
    assert all(line.startswith("[single_process] ") for line in lines[:-1])
    for name in ("bag_recorder", "skid_steer_sim"):
        assert any(f"[{name}]" in line for line in lines), name


def test_the_bag_equals_the_five_process_bag_message_for_message(runs):
    _extra, (_completed, single_bag), five_bag = runs
    single, five = _contents(single_bag), _contents(five_bag)
    assert single.keys() == five.keys()
    assert len(single["/odom"]) == STEPS and len(single["/reference"]) == STEPS + 1
    for topic in five:
        assert len(single[topic]) == len(five[topic]), topic
        for a, b in zip(single[topic], five[topic]):
            # Same stamps, same values, bit for bit: the same computations in the same order.
            assert repr(a) == repr(b), topic


def test_the_plant_observer_and_tracker_outputs_equal_the_offline_simulation(runs):
    extra, (_completed, bag), _five = runs
    topics = _contents(bag)
    expected = simulate(load_scenario("paper_circle", extra=[extra]))
    period = round(expected["t"][1] * NS_PER_S)
    odom, estimate, command = (sorted(topics[t], key=_stamp) for t in ("/odom", "/slip_estimate", "/wheel_cmd"))
    for series in (odom, estimate, command):
        assert [_stamp(m) for m in series] == [k * period for k in range(STEPS)]
    yaw = np.array([2 * math.atan2(m.pose.pose.orientation.z, m.pose.pose.orientation.w) for m in odom])
    actual = {
        "x": [m.pose.pose.position.x for m in odom], "y": [m.pose.pose.position.y for m in odom],
        "est_left": [m.vector.x for m in estimate], "est_right": [m.vector.y for m in estimate],
        "cmd_left": [m.velocity[0] for m in command], "cmd_right": [m.velocity[2] for m in command],
    }
    for column, values in actual.items():
        assert np.max(np.abs(np.array(values) - expected[column])) < 1e-9, column
    assert np.max(np.abs(np.angle(np.exp(1j * (yaw - expected["yaw"]))))) < 1e-9


def test_a_parameter_problem_is_one_line_and_a_failed_run(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("tracker:\n  ros__parameters:\n    min_traction: -1.0\n")
    completed = _bringup(tmp_path / "bag", "--params-file", str(bad), "--single-process", "--quiet")
    assert completed.returncode != 0
    assert "Traceback" not in completed.stderr + completed.stdout
    assert "min_traction" in completed.stderr
    assert completed.stdout.strip().splitlines()[-1] == f"bag: {tmp_path / 'bag'}"


def test_a_run_past_its_timeout_is_stopped_and_fails(tmp_path):
    # The lockstep loop keeps the executor busy without a pause: the deadline must still end it.
    extra = _short(tmp_path, seconds=600.0)
    completed = _bringup(tmp_path / "bag", "--params-file", str(extra), "--single-process", "--quiet",
                         "--timeout", "3")
    assert completed.returncode != 0
    assert "the run did not end within 3 s" in completed.stderr
    with AnyReader([tmp_path / "bag"]) as reader:
        assert sum(c.msgcount for c in reader.connections if c.topic == "/odom") > 0
