"""Parameter declarations, params files and scenarios (wmr_slip_control/params/)."""

import math
from pathlib import Path

import pytest

from wmr_slip_control.core.simulator import Scenario
from wmr_slip_control.params.files import node_overrides, read_params_file
from wmr_slip_control.params.scenario import config_dir, default_windows, load_scenario
from wmr_slip_control.params.schemas import SCHEMAS
from wmr_slip_control.params.spec import NodeSchema, ParameterError, ParamSpec

SCENARIOS = ("paper_circle", "paper_figure8", "paper_figure8_lateral", "paper_sine",
             "baseline_no_compensation", "baseline_double_power", "baseline_fuzzy_pid", "oil_patch", "path_following",
             "oil_patch_physics")


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def one_line(message):
    return "\n" not in message and message.strip() == message and message


# ----------------------------------------------------------------------------- ParamSpec


def test_bool_spec_accepts_only_booleans():
    spec = ParamSpec("flag", True, "A flag.")
    assert spec.kind == "bool"
    assert spec.check(False) is None
    assert spec.check(1) == "expected true or false, got 1"
    assert spec.check("true") == "expected true or false, got 'true'"


def test_int_spec_rejects_floats_and_booleans():
    spec = ParamSpec("count", 3, "A count.", minimum=0)
    assert spec.kind == "int"
    assert spec.check(0) is None
    assert spec.check(2.0) == "expected an integer, got 2.0"
    assert spec.check(True) == "expected an integer, got True"
    assert spec.check(-1) == "must be >= 0, got -1"


def test_float_spec_accepts_ints_and_coerces_them():
    spec = ParamSpec("gain", 1.5, "A gain.", minimum=0.0, maximum=10.0)
    assert spec.kind == "float"
    assert spec.check(2) is None
    coerced = spec.coerce(2)
    assert coerced == 2.0 and isinstance(coerced, float)
    assert spec.coerce(True) is True  # a bool is not coerced ...
    assert spec.check(True) == "expected a number, got True"  # ... and rejected
    assert spec.check("1.0") == "expected a number, got '1.0'"
    assert spec.check(math.nan) == "is NaN"
    assert spec.check(10.5) == "must be >= 0 and <= 10, got 10.5"


def test_exclusive_bounds_reject_the_bound_itself():
    spec = ParamSpec("ratio", 0.5, "A ratio.", minimum=0.0, maximum=1.0,
                     exclusive_minimum=True, exclusive_maximum=True)
    assert spec.check(0.0) == "must be > 0 and < 1, got 0.0"
    assert spec.check(1.0) == "must be > 0 and < 1, got 1.0"
    assert spec.check(1e-12) is None and spec.check(1.0 - 1e-12) is None
    inclusive = ParamSpec("ratio", 0.5, "A ratio.", minimum=0.0, maximum=1.0)
    assert inclusive.check(0.0) is None and inclusive.check(1.0) is None


def test_infinity_needs_allow_infinite():
    finite = ParamSpec("limit", 1.0, "A limit.", minimum=0.0, exclusive_minimum=True)
    assert finite.check(math.inf) == "must be finite, got inf"
    unlimited = ParamSpec("limit", math.inf, "A limit.", "rad/s", minimum=0.0, exclusive_minimum=True,
                          allow_infinite=True)
    assert unlimited.check(math.inf) is None
    assert unlimited.check(-math.inf) == "must be > 0 (.inf for no limit), got -inf"
    assert unlimited.requirement() == "> 0 (.inf for no limit)"


def test_string_spec_with_choices():
    spec = ParamSpec("mode", "a", "A mode.", choices=("a", "b"))
    assert spec.kind == "str"
    assert spec.check("b") is None
    assert spec.check("c") == "expected one of a, b, got 'c'"
    assert spec.check(3) == "expected a string, got 3"
    assert ParamSpec("name", "x", "Any name.").check("anything") is None


def test_list_specs_check_every_element():
    floats = ParamSpec("times", [], "Times.", minimum=0.0, list_kind="float_list")
    assert floats.kind == "float_list"
    assert floats.coerce(None) == []  # ROS reads [] as an unset value
    assert floats.coerce((1, 2.5)) == [1.0, 2.5] and isinstance(floats.coerce([1])[0], float)
    assert floats.check([0.0, 3]) is None
    assert floats.check([0.0, -1.0]) == "element 1: must be >= 0, got -1.0"
    assert floats.check([0.0, "x"]) == "element 1: expected a number, got 'x'"
    assert floats.check(1.0) == "expected a list, got 1.0"
    ints = ParamSpec("ids", [1], "Ids.", minimum=0, list_kind="int_list")
    assert ints.check([0, 7]) is None
    assert ints.check([1.0]) == "element 0: expected an integer, got 1.0"
    strings = ParamSpec("topics", ["/a"], "Topics.", list_kind="str_list")
    assert strings.check(["/a", "/b"]) is None
    assert strings.check(["/a", 2]) == "element 1: expected a string, got 2"
    chosen = ParamSpec("modes", ["a"], "Modes.", list_kind="str_list", choices=("a", "b"))
    assert chosen.check(["b", "z"]) == "element 1: expected one of a, b, got 'z'"


def test_spec_rejects_an_invalid_default_and_a_list_without_kind():
    with pytest.raises(TypeError, match="default of gain is invalid: must be >= 0"):
        ParamSpec("gain", -1.0, "A gain.", minimum=0.0)
    with pytest.raises(TypeError, match="list parameters need list_kind"):
        ParamSpec("items", [], "Items.")


def test_schema_rejects_duplicate_names():
    with pytest.raises(TypeError, match=r"node: duplicate parameter names \['a'\]"):
        NodeSchema("node", (ParamSpec("a", 1.0, "A."), ParamSpec("a", 2.0, "A.")))


# ----------------------------------------------------------------------------- NodeSchema.resolve


def test_resolve_gives_the_defaults():
    values = SCHEMAS["slip_observer"].resolve({})
    assert values["gain_margin"] == 1.5
    assert values["discretisation"] == "implicit"
    assert values["robot.wheel_radius"] == 0.05
    assert set(values) == {spec.name for spec in SCHEMAS["slip_observer"].params}


def test_resolve_applies_overrides_and_coerces_int_to_float():
    values = SCHEMAS["slip_observer"].resolve({"gain_margin": 2, "discretisation": "explicit"})
    assert values["gain_margin"] == 2.0 and isinstance(values["gain_margin"], float)
    assert values["discretisation"] == "explicit"
    assert values["linear_gain"] == 5.0  # untouched


def test_resolve_rejects_unknown_names_with_one_line():
    with pytest.raises(ParameterError, match=r"^slip_observer: unknown parameter 'bogus' in x\.yaml$"):
        SCHEMAS["slip_observer"].resolve({"bogus": 1}, source="x.yaml")
    with pytest.raises(ParameterError, match=r"unknown parameter 'aaa' in parameters \(and 1 more\)$"):
        SCHEMAS["slip_observer"].resolve({"zzz": 1, "aaa": 2})


@pytest.mark.parametrize("name, suggestion", [
    ("odom_timout", " (did you mean 'odom_timeout'?)"),
    ("limits.max_wheel_sped", " (did you mean 'limits.max_wheel_speed'?)"),
    ("gains.mu_11", " (did you mean 'gains.mu11'?)"),
    ("wholly_unrelated", ""),
])
def test_resolve_suggests_the_closest_known_name(name, suggestion):
    with pytest.raises(ParameterError) as info:
        SCHEMAS["tracker"].resolve({name: 1.0}, source="x.yaml")
    assert one_line(str(info.value)) == f"tracker: unknown parameter {name!r}{suggestion} in x.yaml"


@pytest.mark.parametrize("node, overrides, message", [
    ("slip_observer", {"gain_margin": 1.0}, "slip_observer: invalid gain_margin: must be > 1 and <= 100, got 1.0"),
    ("slip_observer", {"gain_margin": True}, "slip_observer: invalid gain_margin: expected a number, got True"),
    ("slip_observer", {"discretisation": "rk4"},
     "slip_observer: invalid discretisation: expected one of implicit, explicit, got 'rk4'"),
    ("slip_observer", {"slip_max": 1.0}, "slip_observer: invalid slip_max: must be >= 0 and < 1, got 1.0"),
    ("tracker", {"limits.max_wheel_speed": 0.0},
     "tracker: invalid limits.max_wheel_speed: must be > 0 and <= 10000 (.inf for no limit), got 0.0"),
    ("tracker", {"gains.B": math.nan}, "tracker: invalid gains.B: is NaN"),
    ("skid_steer_sim", {"slip.step_left": [1.5]},
     "skid_steer_sim: invalid slip.step_left: element 0: must be >= -1 and <= 0.99, got 1.5"),
])
def test_resolve_rejects_invalid_values_naming_node_and_parameter(node, overrides, message):
    with pytest.raises(ParameterError) as info:
        SCHEMAS[node].resolve(overrides)
    assert one_line(str(info.value)) == message


def test_resolve_counts_further_problems():
    with pytest.raises(ParameterError, match=r"invalid gain_margin: .* \(and 1 more\)$"):
        SCHEMAS["slip_observer"].resolve({"gain_margin": 0.5, "linear_gain": -1.0})


def test_infinite_limits_are_accepted_where_declared():
    values = SCHEMAS["tracker"].resolve({"limits.max_wheel_speed": math.inf})
    assert values["limits.max_wheel_speed"] == math.inf


# ----------------------------------------------------------------------------- cross checks


@pytest.mark.parametrize("node, overrides, message", [
    ("slip_observer", {"slip_min": 0.0, "slip_max": 0.0}, "slip_observer: invalid slip_max: must be above slip_min"),
    ("skid_steer_sim", {"slip.step_times": [1.0], "slip.step_left": [0.4]},
     "skid_steer_sim: invalid slip.step_times: the lists must have equal lengths (slip.step_times=1, "
     "slip.step_left=1, slip.step_right=0, slip.step_sigma=0)"),
    ("skid_steer_sim", {"slip.patches.radius": [0.5]},
     "skid_steer_sim: invalid slip.patches.center_x: the lists must have equal lengths (slip.patches.center_x=0, "
     "slip.patches.center_y=0, slip.patches.radius=1, slip.patches.longitudinal=0, slip.patches.lateral=0)"),
    ("skid_steer_sim", {"duration": 0.005}, "skid_steer_sim: invalid duration: must cover at least one control_period"),
    ("skid_steer_sim", {"control_period": 0.0100000000003},
     "skid_steer_sim: invalid control_period: must be a whole number of nanoseconds"),
    ("skid_steer_sim", {"slip.step_times": [2.0, 1.0], "slip.step_left": [0.1, 0.1], "slip.step_right": [0.1, 0.1],
                        "slip.step_sigma": [0.0, 0.0]},
     "skid_steer_sim: invalid slip.step_times: must be in increasing order"),
    ("skid_steer_sim", {"slip.perturbation.amplitude": 0.1, "slip.perturbation.end": 30.0},
     "skid_steer_sim: invalid slip.perturbation.end: must be after slip.perturbation.start"),
    ("skid_steer_sim", {"joints": ["a", "b", "c"]},
     "skid_steer_sim: invalid joints: must name four distinct joints (front left, rear left, front right, rear right)"),
    ("skid_steer_sim", {"joints": ["a", "b", "c", "c"]},
     "skid_steer_sim: invalid joints: joint names must be distinct, got ['a', 'b', 'c', 'c']"),
    ("reference_generator", {"trajectory.yaw_rate": 0},
     "reference_generator: invalid trajectory.yaw_rate: must be non-zero for a circle"),
    ("tracker", {"left_joints": ["j"], "right_joints": ["j"]},
     "tracker: invalid right_joints: a joint cannot be on both sides"),
    ("bag_recorder", {"topics": []}, "bag_recorder: invalid topics: must list at least one topic"),
])
def test_cross_checks_report_one_line_naming_the_parameter(node, overrides, message):
    with pytest.raises(ParameterError) as info:
        SCHEMAS[node].resolve(overrides)
    assert one_line(str(info.value)) == message


def test_cross_checks_pass_for_consistent_values():
    values = SCHEMAS["skid_steer_sim"].resolve({"slip.step_times": [1.0, 2.0], "slip.step_left": [0.1, 0.2],
                                                "slip.step_right": [0.1, 0.2], "slip.step_sigma": [0, 0.1],
                                                "duration": 0.01})
    assert values["slip.step_sigma"] == [0.0, 0.1]
    assert SCHEMAS["reference_generator"].resolve({"trajectory.kind": "line", "trajectory.yaw_rate": 0})


# ----------------------------------------------------------------------------- params files


def test_nested_mappings_become_dotted_names(tmp_path):
    path = write(tmp_path, "p.yaml", "tracker:\n  ros__parameters:\n    limits:\n      max_wheel_speed: 80.0\n"
                                     "      deeper: {a: {b: 1}}\n    controller: fuzzy_pid\n")
    assert read_params_file(path) == {"tracker": {"limits.max_wheel_speed": 80.0, "limits.deeper.a.b": 1,
                                                  "controller": "fuzzy_pid"}}


@pytest.mark.parametrize("wildcard", ["/**", "'**'"])
def test_wildcard_sections_apply_to_every_node(tmp_path, wildcard):
    path = write(tmp_path, "p.yaml", f"{wildcard}:\n  ros__parameters:\n    use_sim_time: true\n    x: 1\n")
    assert node_overrides([path], "tracker") == {"use_sim_time": True, "x": 1}
    assert node_overrides([path], "slip_observer") == {"use_sim_time": True, "x": 1}


def test_sections_apply_in_the_order_they_first_appear_as_in_rcl(tmp_path):
    # Measured with rclpy 7.1.5 (see the comparison below): within one file the node's own section
    # does NOT always win over the wildcard; whichever section comes later in the file wins.
    wildcard = "/**:\n  ros__parameters:\n    x: 2\n    w: 2\n"
    own = "tracker:\n  ros__parameters:\n    x: 1\n"
    assert node_overrides([write(tmp_path, "a.yaml", wildcard + own)], "tracker") == {"x": 1, "w": 2}
    assert node_overrides([write(tmp_path, "b.yaml", own + wildcard)], "tracker") == {"x": 2, "w": 2}
    assert node_overrides([write(tmp_path, "c.yaml", own + wildcard)], "slip_observer") == {"x": 2, "w": 2}


def test_later_file_wins_over_an_earlier_one(tmp_path):
    first = write(tmp_path, "a.yaml", "tracker:\n  ros__parameters:\n    x: 1\n    y: 1\n")
    second = write(tmp_path, "b.yaml", "tracker:\n  ros__parameters:\n    x: 2\n")
    assert node_overrides([first, second], "tracker") == {"x": 2, "y": 1}
    assert node_overrides([second, first], "tracker") == {"x": 1, "y": 1}


def test_leading_slash_and_bare_node_names_both_match(tmp_path):
    slash = write(tmp_path, "a.yaml", "/tracker:\n  ros__parameters:\n    x: 1\n")
    bare = write(tmp_path, "b.yaml", "tracker:\n  ros__parameters:\n    y: 2\nother:\n  ros__parameters:\n    z: 3\n")
    assert node_overrides([slash, bare], "tracker") == {"x": 1, "y": 2}
    assert node_overrides([slash, bare], "other") == {"z": 3}


SECTION_FILES = {
    "own": "tracker:\n  ros__parameters:\n    x: 1\n",
    "slash_own": "/tracker:\n  ros__parameters:\n    x: 4\n",
    "wild": "/**:\n  ros__parameters:\n    x: 2\n    w: 2\n",
    "wild3": "/**:\n  ros__parameters:\n    x: 3\n",
    "wild_then_own": "/**:\n  ros__parameters:\n    x: 2\n    w: 2\ntracker:\n  ros__parameters:\n    x: 1\n",
    "own_then_wild": "tracker:\n  ros__parameters:\n    x: 1\n/**:\n  ros__parameters:\n    x: 2\n    w: 2\n",
    "other": "other:\n  ros__parameters:\n    x: 9\n",
}


@pytest.mark.parametrize("files", [
    ["own", "wild"], ["wild", "own"], ["wild_then_own"], ["own_then_wild"], ["wild", "own", "wild3"],
    ["own", "other"], ["slash_own", "own"], ["own", "slash_own"],
    # rcl keeps 'tracker' and '/tracker' apart, so the later 'tracker' section wins.
    ["slash_own", "wild", "own"],
])
def test_node_overrides_match_what_rclpy_gives_the_node(tmp_path, files):
    rclpy = pytest.importorskip("rclpy")
    from rclpy.context import Context
    from rclpy.node import Node

    paths = [write(tmp_path, f"{i}_{name}.yaml", SECTION_FILES[name]) for i, name in enumerate(files)]
    context = Context()
    rclpy.init(args=["--ros-args", *(arg for p in paths for arg in ("--params-file", str(p)))], context=context)
    try:
        node = Node("tracker", context=context, automatically_declare_parameters_from_overrides=True)
        ros = {name: node.get_parameter(name).value for name in ("x", "w") if node.has_parameter(name)}
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    assert node_overrides(paths, "tracker") == ros


def test_empty_file_and_empty_section_give_no_overrides(tmp_path):
    assert read_params_file(write(tmp_path, "e.yaml", "")) == {}
    assert read_params_file(write(tmp_path, "s.yaml", "tracker:\n  ros__parameters:\n")) == {"tracker": {}}


@pytest.mark.parametrize("text, message", [
    ("tracker: [1, 2\n", r"is not valid YAML at line 2$"),
    ("tracker:\n  foo: 1\n", r": section 'tracker' has no ros__parameters$"),
    ("tracker: 3\n", r": section 'tracker' has no ros__parameters$"),
    ("- 1\n- 2\n", r": expected node names at the top level$"),
    ("tracker:\n  ros__parameters: 5\n", r": tracker\.ros__parameters must be a mapping$"),
])
def test_malformed_params_files_raise_one_line(tmp_path, text, message):
    path = write(tmp_path, "bad.yaml", text)
    with pytest.raises(ParameterError, match=message) as info:
        read_params_file(path)
    assert one_line(str(info.value)).startswith(f"params file {path}")


def test_missing_params_file_raises_one_line(tmp_path):
    with pytest.raises(ParameterError, match=r"^cannot read params file .*missing\.yaml: No such file or directory$"):
        read_params_file(tmp_path / "missing.yaml")


def test_a_params_file_that_is_not_utf8_raises_one_line(tmp_path):
    path = tmp_path / "latin1.yaml"
    path.write_bytes("tracker:\n  ros__parameters:\n    frame_id: b\xe4se\n".encode("latin-1"))
    with pytest.raises(ParameterError, match=r"^params file .*latin1\.yaml is not UTF-8 text \(byte 43\)$"):
        read_params_file(path)


def test_a_params_file_is_read_again_once_it_changes_and_callers_get_their_own_copy(tmp_path):
    path = write(tmp_path, "p.yaml", "tracker:\n  ros__parameters:\n    limits:\n      max_wheel_speed: 80.0\n"
                                     "    gains:\n      list: [1.0, 2.0]\n")
    first = read_params_file(path)
    first["tracker"]["gains.list"].append(3.0)
    first["tracker"]["limits.max_wheel_speed"] = 1.0
    assert read_params_file(path) == {"tracker": {"limits.max_wheel_speed": 80.0, "gains.list": [1.0, 2.0]}}
    path.write_text("tracker:\n  ros__parameters:\n    limits:\n      max_wheel_speed: 90.0\n", encoding="utf-8")
    assert read_params_file(path) == {"tracker": {"limits.max_wheel_speed": 90.0}}


# ----------------------------------------------------------------------------- shipped files


@pytest.mark.parametrize("node", sorted(SCHEMAS))
def test_every_shipped_node_config_resolves_against_its_schema(node):
    path = config_dir() / f"{node}.yaml"
    sections = read_params_file(path)
    assert set(sections) == {node}
    assert sections[node], "the shipped file sets parameters"
    values = SCHEMAS[node].resolve(sections[node], source=str(path))
    for name, value in sections[node].items():
        assert values[name] == value


def test_every_shipped_scenario_is_tested():
    assert sorted(p.stem for p in (config_dir() / "scenarios").glob("*.yaml")) == sorted(SCENARIOS)


@pytest.mark.parametrize("name", SCENARIOS)
def test_every_shipped_scenario_loads(name):
    scenario = load_scenario(name)
    assert isinstance(scenario, Scenario)
    assert scenario.name == name
    assert scenario.control_period_ns == 10_000_000
    assert scenario.windows[-1].name == "whole"
    assert scenario.steps == scenario.duration_ns // 10_000_000


def test_paper_circle_scenario_has_the_papers_setup():
    scenario = load_scenario("paper_circle")
    assert scenario.duration_ns == 40_000_000_000
    assert tuple(scenario.plant.initial_pose) == (2.0, 1.0, 2.0)
    assert (scenario.trajectory.kind, scenario.trajectory.speed, scenario.trajectory.yaw_rate) == ("circle", 1.8, 1.2)
    (step,) = scenario.slip.schedule.steps
    assert (step.time, step.left, step.right) == (20.0, 0.4, 0.4)
    perturbation = scenario.slip.schedule.perturbation
    assert (perturbation.start, perturbation.end, perturbation.amplitude, perturbation.seed) == (32.0, 35.0, 0.05, 7)
    assert [tuple(w) for w in scenario.windows] == [("transient", 0.0, 20.0), ("after_onset", 20.0, 32.0),
                                                   ("perturbation", 32.0, 37.0), ("whole", 0.0, 40.0)]
    # The node's config file gives the limits, the scenario does not override them.
    assert scenario.controller.mapping.limits.max_wheel_speed == 150.0
    assert scenario.controller.mapping.slip_compensation


def test_baseline_scenarios_select_their_controllers():
    assert load_scenario("baseline_no_compensation").controller.mapping.slip_compensation is False
    assert load_scenario("baseline_double_power").controller.reaching_law == "double_power"
    assert load_scenario("baseline_fuzzy_pid").controller.kind == "fuzzy_pid"
    assert load_scenario("paper_figure8_lateral").controller.lateral_gain == 1.0
    assert load_scenario("paper_figure8").controller.lateral_gain == 0.0
    oil = load_scenario("oil_patch")
    (patch,) = oil.slip.patches
    assert (patch.radius, patch.longitudinal, patch.lateral) == (0.5, 0.5, 0.1)
    assert oil.plant.noise.enabled and oil.plant.limits.motor_time_constant == 0.05


def test_load_scenario_of_an_unknown_name_lists_the_available_ones():
    with pytest.raises(ParameterError) as info:
        load_scenario("no_such_scenario")
    message = one_line(str(info.value))
    assert message.startswith("unknown scenario 'no_such_scenario'; available: ")
    assert message.endswith(", ".join(sorted(SCENARIOS)))


def test_load_scenario_of_a_missing_file_says_so(tmp_path):
    with pytest.raises(ParameterError, match=r"^scenario file .*nope\.yaml does not exist$"):
        load_scenario(str(tmp_path / "nope.yaml"))


def test_load_scenario_applies_extra_files_last(tmp_path):
    extra = write(tmp_path, "extra.yaml", "tracker:\n  ros__parameters:\n    lateral_gain: 0.5\n"
                                          "skid_steer_sim:\n  ros__parameters:\n    duration: 12.0\n")
    scenario = load_scenario("paper_circle", extra=[extra])
    assert scenario.controller.lateral_gain == 0.5
    assert scenario.duration_ns == 12_000_000_000
    assert scenario.windows == default_windows(scenario.slip, 12.0)
    assert [w.name for w in scenario.windows] == ["transient", "whole"]


def test_load_scenario_from_a_file_with_an_invalid_value_names_node_and_parameter(tmp_path):
    path = write(tmp_path, "broken.yaml", "slip_observer:\n  ros__parameters:\n    use_sim_time: true\n"
                                          "    sigma_max: 1.5\n")
    with pytest.raises(ParameterError) as info:
        load_scenario(str(path))
    assert one_line(str(info.value)) == "slip_observer: invalid sigma_max: must be > 0 and <= 1, got 1.5"


def test_load_scenario_reports_unknown_parameters_with_the_files(tmp_path):
    path = write(tmp_path, "typo.yaml", "tracker:\n  ros__parameters:\n    lateral_gian: 1.0\n")
    with pytest.raises(ParameterError, match=r"^tracker: unknown parameter 'lateral_gian' \(did you mean "
                                             r"'lateral_gain'\?\) in .*tracker\.yaml, .*typo\.yaml$"):
        load_scenario(str(path))


def test_config_dir_is_the_source_tree_config():
    assert config_dir() == Path(__file__).resolve().parents[1] / "config"
