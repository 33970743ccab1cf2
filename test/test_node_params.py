"""Node parameters: start-up checks with one-line errors, runtime updates validated as a whole."""

from __future__ import annotations

import subprocess

import pytest
from rclpy.parameter import Parameter
from ros_harness import CONFIG, params_args

from wmr_slip_control.core.gains import PAPER_GAINS
from wmr_slip_control.nodes.bag_recorder import BagRecorder
from wmr_slip_control.nodes.reference_generator import ReferenceGenerator
from wmr_slip_control.nodes.skid_steer_sim import SkidSteerSim
from wmr_slip_control.nodes.slip_observer import SlipObserverNode
from wmr_slip_control.nodes.tracker import TrackerNode
from wmr_slip_control.params.spec import ParameterError
from wmr_slip_control.tools.launch import (
    find_executable,
    ros_environment,
    session_domain_id,
)

NODES = {
    "tracker": TrackerNode,
    "slip_observer": SlipObserverNode,
    "reference_generator": ReferenceGenerator,
    "skid_steer_sim": SkidSteerSim,
}


@pytest.mark.parametrize("node, name, value, message", [
    ("tracker", "min_traction", -1.0, "tracker: invalid min_traction: must be > 0 and <= 1"),
    ("tracker", "controller", "magic", "tracker: invalid controller: expected one of sliding_mode, fuzzy_pid"),
    ("tracker", "limits.max_wheel_speed", 0.0, "tracker: invalid limits.max_wheel_speed: must be > 0"),
    ("slip_observer", "gain_margin", 1.0, "slip_observer: invalid gain_margin: must be > 1"),
    ("slip_observer", "slip_max", -0.6, "slip_observer: invalid slip_max: must be >= 0"),
    ("reference_generator", "trajectory.kind", "spiral", "reference_generator: invalid trajectory.kind"),
    ("skid_steer_sim", "control_period", 2.0, "skid_steer_sim: invalid control_period: must be >= 1e-06 and <= 1"),
])
def test_a_bad_value_at_start_up_is_one_line_naming_the_parameter(harness, node, name, value, message):
    with pytest.raises(ParameterError) as caught:
        NODES[node](context=harness.context, cli_args=params_args(CONFIG / f"{node}.yaml", **{name: value}))
    text = str(caught.value)
    assert text.startswith(message)
    assert "\n" not in text


def test_an_integer_for_a_float_parameter_is_explained(harness):
    with pytest.raises(ParameterError, match=r"tracker: invalid min_traction: expected a floating-point number"):
        TrackerNode(context=harness.context, cli_args=["--ros-args", "-p", "min_traction:=1"])


def test_parameters_that_only_fail_together_are_rejected_at_start_up(harness, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("skid_steer_sim:\n  ros__parameters:\n    slip: {step_times: [1.0, 2.0], step_left: [0.1],"
                   " step_right: [0.1, 0.2], step_sigma: [0.0, 0.0]}\n")
    with pytest.raises(ParameterError, match="slip.step_times: the lists must have equal lengths"):
        SkidSteerSim(context=harness.context, cli_args=params_args(CONFIG / "skid_steer_sim.yaml", bad))


def test_runtime_update_is_validated_before_it_is_applied(harness):
    node = harness.add(TrackerNode(context=harness.context, cli_args=params_args(CONFIG / "tracker.yaml")))
    before = node._tracker
    result = node.set_parameters([Parameter("min_traction", value=2.0)])[0]
    assert not result.successful and "min_traction" in result.reason
    assert node.get_parameter("min_traction").value == pytest.approx(0.1)
    assert node._tracker is before
    result = node.set_parameters([Parameter("gains.preset", value="paper")])[0]
    assert result.successful
    assert node._tracker.gains.n1 == PAPER_GAINS.n1
    assert node._tracker.gains.heading_law.exponent == PAPER_GAINS.lambda1


def test_an_atomic_update_with_one_bad_value_changes_nothing(harness):
    node = harness.add(TrackerNode(context=harness.context, cli_args=params_args(CONFIG / "tracker.yaml")))
    result = node.set_parameters_atomically([Parameter("gains.preset", value="paper"),
                                             Parameter("odom_timeout", value=-1.0)])
    assert not result.successful and "odom_timeout" in result.reason
    assert node.get_parameter("gains.preset").value == "consistent"


def test_a_runtime_update_that_breaks_a_cross_check_is_rejected(harness):
    node = harness.add(SlipObserverNode(context=harness.context, cli_args=params_args(CONFIG / "slip_observer.yaml")))
    assert node.set_parameters([Parameter("slip_min", value=0.0)])[0].successful
    result = node.set_parameters([Parameter("slip_max", value=0.0)])[0]
    assert not result.successful and "slip_max: must be above slip_min" in result.reason
    assert node.get_parameter("slip_max").value == pytest.approx(0.9)


def test_read_only_parameters_cannot_change_while_running(harness):
    node = harness.add(TrackerNode(context=harness.context, cli_args=params_args(CONFIG / "tracker.yaml")))
    result = node.set_parameters([Parameter("robot.wheel_radius", value=0.1)])[0]
    assert not result.successful
    assert node.get_parameter("robot.wheel_radius").value == pytest.approx(0.05)


def test_descriptors_carry_units_ranges_and_read_only_flags(harness):
    tracker = harness.add(TrackerNode(context=harness.context, cli_args=params_args(CONFIG / "tracker.yaml")))
    observer = harness.add(SlipObserverNode(context=harness.context,
                                            cli_args=params_args(CONFIG / "slip_observer.yaml")))
    # ROS ranges are inclusive, so only inclusive finite ranges become descriptor ranges ...
    (closed,) = observer.describe_parameter("slip_min").floating_point_range
    assert (closed.from_value, closed.to_value) == (-1.0, 0.0)
    # ... and every range is also spelled out in additional_constraints.
    assert tracker.describe_parameter("min_traction").additional_constraints == "> 0 and <= 1"
    assert tracker.describe_parameter("odom_timeout").description.endswith("[s]")
    assert tracker.describe_parameter("robot.track_width").read_only


def test_recorder_refuses_to_overwrite_an_existing_bag(harness, tmp_path):
    existing = tmp_path / "bag"
    existing.mkdir()
    with pytest.raises(ParameterError, match="already exists"):
        BagRecorder(context=harness.context, cli_args=params_args(CONFIG / "bag_recorder.yaml", output=str(existing)))


@pytest.mark.parametrize("executable", ["tracker", "slip_observer", "reference_generator", "skid_steer_sim",
                                        "bag_recorder"])
def test_each_executable_exits_2_with_one_line_on_a_bad_params_file(executable, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"{executable}:\n  ros__parameters:\n    nonsense_only_here: 1\n"
                   "/**:\n  ros__parameters:\n    robot: {wheel_radius: -1.0}\n    output: ''\n    topics: []\n"
                   "    publish_rate: -5.0\n")
    completed = subprocess.run([str(find_executable(executable)), "--ros-args", "--params-file",
                                str(CONFIG / f"{executable}.yaml"), "--params-file", str(bad)],
                               env=ros_environment(session_domain_id()), capture_output=True, text=True, timeout=60)
    assert completed.returncode == 2, completed.stderr
    errors = [line for line in completed.stderr.splitlines() if "ERROR" in line]
    assert len(errors) == 1 and f"{executable}: invalid" in errors[0]
    assert "Traceback" not in completed.stderr


def test_malformed_ros_arguments_exit_2_without_a_traceback():
    completed = subprocess.run([str(find_executable("slip_observer")), "--ros-args", "-p"],
                               env=ros_environment(session_domain_id()), capture_output=True, text=True, timeout=60)
    assert completed.returncode == 2
    assert "invalid ROS arguments" in completed.stderr and "Traceback" not in completed.stderr


def test_gains_that_break_the_papers_constraints_are_warned_about(harness, capfd):
    harness.add(TrackerNode(context=harness.context, cli_args=params_args(CONFIG / "tracker.yaml",
                                                                          gains__preset="paper")))
    err = capfd.readouterr().err
    assert "the heading variable_exponent law" in err and "breaks the paper's constraints" in err
    harness.add(TrackerNode(context=harness.context, cli_args=params_args(CONFIG / "tracker.yaml")))
    assert "breaks the paper's constraints" not in capfd.readouterr().err
