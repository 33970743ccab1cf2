"""The parameters of every node, and how they become core configurations.

This module is the single place where a parameter is declared (name, type, default, unit,
range, description) and where the rules that involve several parameters are stated.
``docs/parameters.md`` is generated from it: ``python -m wmr_slip_control.params.doc`` (or
``make params-doc``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

from ..core.base_output import AxisLimits, BaseGeometry, TwistLimits
from ..core.bounds import MAX_LOCAL_POSITION as MAX_POSITION
from ..core.bounds import MAX_SPEED, MAX_WHEEL_SPEED, MAX_YAW_RATE
from ..core.controllers import CONTROLLERS, ControllerSpec
from ..core.fuzzy_pid import FuzzyPidConfig, PidGains
from ..core.gains import GAIN_PRESETS, REACHING_LAWS, GainSet
from ..core.geometry import Pose2D
from ..core.kinematics import SkidSteerGeometry
from ..core.limits import WheelCommandLimits
from ..core.observer import DISCRETISATIONS, ObserverConfig
from ..core.paths import SpeedLimits
from ..core.physics_config import (
    MAX_NOSLIP_ITERATIONS,
    MAX_SLOPE,
    PRESETS,
    Friction,
    FrictionPatch,
    PhysicsPlantConfig,
    RobotBody,
    Terrain,
    WheelServo,
)
from ..core.plant import ActuatorLimits, PlantConfig, SensorNoise
from ..core.slip import (
    MAX_WHEEL_SLIP,
    MIN_WHEEL_SLIP,
    OilPatch,
    Perturbation,
    SlipField,
    SlipSchedule,
    SlipStep,
)
from ..core.timebase import MAX_DURATION_S
from ..core.tracker import WheelMapping
from ..core.trajectories import TRAJECTORY_KINDS, TrajectoryError, TrajectorySpec
from .spec import CrossCheck, NodeSchema, ParamSpec

LEFT_JOINTS = ["front_left_wheel_joint", "rear_left_wheel_joint"]
RIGHT_JOINTS = ["front_right_wheel_joint", "rear_right_wheel_joint"]

# --------------------------------------------------------------------------- physical bounds
# Every numeric parameter has a finite range, so that no value that passes the checks can
# overflow what the nodes derive from it (nanoseconds, 1 / rate, duration / period) and a slip
# of the keyboard (1e30 for 1e3) is rejected with the parameter's name instead of failing later.
# The ranges are generous: they exclude only what no robot or simulation of one can mean.

MAX_RATE = 10_000.0
"""Hz. A 0.1 ms period: faster than any loop an rclpy timer or this controller can keep."""
MIN_RATE = 1.0 / MAX_DURATION_S
"""Hz. Once a day, so that the period 1 / rate is itself a duration of at most a day."""
MIN_LENGTH = 1.0e-3
"""m. Nothing on a wheeled robot, its path or its floor is meaningfully smaller than 1 mm."""
MAX_ROBOT_LENGTH = 10.0
"""m: wheel radius, track width, wheelbase of the largest skid-steer vehicle."""
MAX_WHEEL_ACCEL = 1.0e6
"""rad/s^2: from rest to MAX_WHEEL_SPEED in 10 ms."""
MAX_ANGLE = 2.0 * math.pi
"""rad: a start heading or phase needs at most one turn either way."""
MIN_FREQUENCY = 1.0e-4
"""rad/s: a curve that repeats in about 17 hours; slower is a standstill."""
MAX_GAIN = 1.0e4
"""Controller and observer gains and weights: a gain of 1e4 1/s acts within one period of the
fastest rate (MAX_RATE); larger ones only amplify noise."""
MAX_EXPONENT = 10.0
"""Reaching-law exponents: |s|^10 is already steeper than any actuator can follow, and far larger
exponents overflow a double for moderate |s|."""
MIN_SCALE = 1.0e-6
"""Normalising scales of the fuzzy PID (1 um, 1 urad): a smaller one makes every error saturate."""
MAX_INTEGRAL = 1.0e6
"""Clamp of the fuzzy PID integrals (error times seconds)."""
MAX_SEED = 2**32 - 1
"""Seeds: the 32-bit range every random generator accepts."""
MAX_PATH_POSES = 100_000
"""Poses in /reference/path: about 10 MB in one message, beyond which a viewer gains nothing."""
MAX_PATH_DURATION = 3600.0
"""s of /reference/path. The path is a preview for a viewer, sampled at once before the first
reference goes out; an hour of it costs about half a second of CPU, a day ten seconds without
/reference."""
MAX_REALTIME_FACTOR = 1.0e3
"""Simulated seconds per wall-clock second (and its inverse as the smallest factor)."""
MAX_PUBLISHERS = 100
"""Command publishers to wait for: more than any graph of this package has."""


def _length(name: str, default: float, description: str) -> ParamSpec:
    return ParamSpec(name, default, description, "m", minimum=MIN_LENGTH, maximum=MAX_ROBOT_LENGTH, read_only=True)


def _duration(name: str, default: float | list[float], description: str, *, positive: bool = False,
              **flags: Any) -> ParamSpec:
    return ParamSpec(name, default, description, "s", minimum=0.0, exclusive_minimum=positive,
                     maximum=MAX_DURATION_S, **flags)


def _rate(name: str, default: float, description: str, **flags: Any) -> ParamSpec:
    return ParamSpec(name, default, description, "Hz", minimum=MIN_RATE, maximum=MAX_RATE, **flags)


def _position(name: str, default: float | list[float], description: str, **flags: Any) -> ParamSpec:
    return ParamSpec(name, default, description, "m", minimum=-MAX_POSITION, maximum=MAX_POSITION, **flags)


def _angle(name: str, default: float, description: str) -> ParamSpec:
    return ParamSpec(name, default, description, "rad", minimum=-MAX_ANGLE, maximum=MAX_ANGLE)


def _gain(name: str, default: float, description: str, unit: str = "", *, positive: bool = False,
          **flags: Any) -> ParamSpec:
    return ParamSpec(name, default, description, unit, minimum=0.0, exclusive_minimum=positive, maximum=MAX_GAIN,
                     **flags)


def _robot(with_wheelbase: bool) -> tuple[ParamSpec, ...]:
    specs = [
        _length("robot.wheel_radius", 0.05, "Wheel radius r."),
        _length("robot.track_width", 0.2, "Distance b between the left and right wheel contact lines."),
    ]
    if with_wheelbase:
        specs.append(_length("robot.wheelbase", 0.2, "Distance l between the front and rear axles."))
    return tuple(specs)


def _joints() -> tuple[ParamSpec, ...]:
    return (
        ParamSpec("left_joints", list(LEFT_JOINTS), "Joint names of the left wheels in /joint_states and /wheel_cmd.",
                  list_kind="str_list", read_only=True),
        ParamSpec("right_joints", list(RIGHT_JOINTS), "Joint names of the right wheels.",
                  list_kind="str_list", read_only=True),
    )


def _joint_name_problems(values: Mapping[str, Any], name: str) -> list[str]:
    joints = list(values[name])
    if any(not joint.strip() for joint in joints):
        return [f"{name}: joint names must not be empty, got {joints}"]
    if len(set(joints)) != len(joints):
        return [f"{name}: joint names must be distinct, got {joints}"]
    return []


def _check_side_joints(values: Mapping[str, Any]) -> list[str]:
    problems = []
    for name in ("left_joints", "right_joints"):
        if not values[name]:
            problems.append(f"{name}: must name at least one joint")
        problems.extend(_joint_name_problems(values, name))
    if set(values["left_joints"]) & set(values["right_joints"]):
        problems.append("right_joints: a joint cannot be on both sides")
    return problems


SIDE_JOINTS = CrossCheck(
    "left_joints and right_joints each name at least one joint, none empty, none twice, none on both sides.",
    _check_side_joints)


def _timeout(name: str, default: float, what: str) -> ParamSpec:
    return _duration(name, default, f"{what} (0 disables the check).")


# --------------------------------------------------------------------------- reference generator


def _check_circle(values: Mapping[str, Any]) -> list[str]:
    if values["trajectory.kind"] != "circle":
        return []
    yaw_rate = values["trajectory.yaw_rate"]
    if yaw_rate == 0.0:
        return ["trajectory.yaw_rate: must be non-zero for a circle"]
    radius = values["trajectory.speed"] / abs(yaw_rate)
    if radius > MAX_POSITION:
        return [f"trajectory.yaw_rate: the circle's radius speed / |yaw_rate| = {radius:g} m must be "
                f"<= {MAX_POSITION:g} m"]
    return []


def _top_speed(values: Mapping[str, Any]) -> tuple[str, float]:
    """The parameter that sets the reference's speed scale, and an upper bound of that speed."""
    kind = values["trajectory.kind"]
    if kind in ("figure8", "lissajous"):
        frequency_y = 0.5 * values["trajectory.frequency_x"] if kind == "figure8" else values["trajectory.frequency_y"]
        return "trajectory.frequency_x", math.hypot(values["trajectory.amplitude_x"] * values["trajectory.frequency_x"],
                                                    values["trajectory.amplitude_y"] * frequency_y)
    if kind == "sine":
        slope = 2.0 * math.pi * values["trajectory.amplitude"] / values["trajectory.wavelength"]
        return "trajectory.wavelength", values["trajectory.speed"] * math.hypot(1.0, slope)
    return "trajectory.speed", values["trajectory.speed"]


def _check_top_speed(values: Mapping[str, Any]) -> list[str]:
    if values["trajectory.kind"] == "path":
        return []  # path.v_max is bounded by its own range
    name, speed = _top_speed(values)
    if speed > MAX_SPEED:
        return [f"{name}: the {values['trajectory.kind']} reference would reach {speed:g} m/s, "
                f"more than {MAX_SPEED:g} m/s"]
    return []


def _check_trajectory_builds(values: Mapping[str, Any]) -> list[str]:
    if values["trajectory.kind"] == "path":
        return []  # the node reads trajectory.file at start-up and checks every path it gets
    if _check_circle(values):
        return []  # already reported, in the words of the parameters
    try:
        trajectory_spec(values).build()
    except TrajectoryError as exc:
        return [f"trajectory.kind: {exc}"]
    return []


def _check_path_poses(values: Mapping[str, Any]) -> list[str]:
    # The node publishes int(duration / resolution) + 1 poses at once.
    count = int(values["path.duration"] / values["path.resolution"]) + 1
    if count > MAX_PATH_POSES:
        return [f"path.resolution: path.duration / path.resolution gives {count} poses, more than {MAX_PATH_POSES}"]
    return []


def _check_start_on(values: Mapping[str, Any]) -> list[str]:
    # clock_zero fixes time 0 at ROS time 0, so a start event could only cut the reference in
    # where it already is: the very run-away that start_on exists to prevent.
    if values["start_on"] != "first_tick" and values["time_origin"] == "clock_zero":
        return [f"start_on: '{values['start_on']}' needs time_origin first_tick (clock_zero fixes the reference's "
                "time 0 at ROS time 0)"]
    return []


REFERENCE_GENERATOR_KINDS = (*TRAJECTORY_KINDS, "path")
"""The reference generator also follows a path (core/paths.py); the offline simulator does not:
a path's progress depends on the robot's pose (ProgressClock), which only the node closes."""

REFERENCE_GENERATOR = NodeSchema("reference_generator", (
    ParamSpec("trajectory.kind", "circle", "Reference curve; 'path' follows trajectory.file or, if that is empty, "
              "the nav_msgs/Path on the topic path (docs/paths.md).", choices=REFERENCE_GENERATOR_KINDS),
    ParamSpec("trajectory.file", "",
              "Path: a CSV x,y[,speed] or a YAML waypoints: file; relative to the package's config directory "
              "unless absolute; empty: take the path from the topic path.", read_only=True),
    ParamSpec("trajectory.speed", 1.8, "Circle and line: speed v_r; sine: speed along x.", "m/s",
              minimum=0.0, exclusive_minimum=True, maximum=MAX_SPEED),
    ParamSpec("trajectory.yaw_rate", 1.2, "Circle: yaw rate w_r (> 0 turns left); radius = speed / |yaw_rate|.",
              "rad/s", minimum=-MAX_YAW_RATE, maximum=MAX_YAW_RATE),
    _position("trajectory.start_x", 0.0, "Circle and line: start x; other curves: origin x."),
    _position("trajectory.start_y", 0.0, "Circle and line: start y; other curves: origin y."),
    _angle("trajectory.start_yaw", 0.0, "Circle and line: start heading."),
    ParamSpec("trajectory.amplitude_x", 30.0, "Figure 8 / Lissajous: x amplitude.", "m",
              minimum=MIN_LENGTH, maximum=MAX_POSITION),
    ParamSpec("trajectory.amplitude_y", 30.0, "Figure 8 / Lissajous: y amplitude.", "m",
              minimum=MIN_LENGTH, maximum=MAX_POSITION),
    ParamSpec("trajectory.frequency_x", 0.1, "Figure 8 / Lissajous: x angular frequency (figure 8: y uses half).",
              "rad/s", minimum=MIN_FREQUENCY, maximum=MAX_YAW_RATE),
    ParamSpec("trajectory.frequency_y", 0.05, "Lissajous: y angular frequency.", "rad/s",
              minimum=MIN_FREQUENCY, maximum=MAX_YAW_RATE),
    _angle("trajectory.phase_x", 0.0, "Figure 8 / Lissajous: x phase."),
    _angle("trajectory.phase_y", 0.0, "Figure 8 / Lissajous: y phase."),
    ParamSpec("trajectory.amplitude", 1.0, "Sine: lateral amplitude.", "m", minimum=MIN_LENGTH, maximum=MAX_POSITION),
    ParamSpec("trajectory.wavelength", 2.0 * math.pi, "Sine: wavelength along x.", "m",
              minimum=MIN_LENGTH, maximum=MAX_POSITION),
    _rate("publish_rate", 100.0, "Reference publication rate."),
    ParamSpec("time_origin", "first_tick",
              "Reference time 0: 'clock_zero' is ROS time 0 (simulated time), 'first_tick' the first publication.",
              choices=("first_tick", "clock_zero"), read_only=True),
    ParamSpec("start_on", "first_tick",
              "What starts the reference's clock: 'first_tick' its first publication (time_origin), 'trigger' a "
              "call of the std_srvs/Trigger service ~/start, 'enable' the first rising edge of enable (std_msgs/Bool, "
              "latched); time 0 is that moment, and before it nothing is published (the tracker commands zero).",
              choices=("first_tick", "trigger", "enable"), read_only=True),
    ParamSpec("path.duration", 40.0, "Length in time of the published /reference/path.", "s",
              minimum=0.0, exclusive_minimum=True, maximum=MAX_PATH_DURATION),
    ParamSpec("path.resolution", 0.05, "Time between poses of /reference/path.", "s",
              minimum=1.0 / MAX_RATE, maximum=MAX_PATH_DURATION),
    ParamSpec("path.v_max", 0.5, "Path: top speed of the speed profile.", "m/s", minimum=1e-3, maximum=MAX_SPEED,
              read_only=True),
    ParamSpec("path.a_max", 0.5, "Path: largest acceleration.", "m/s^2", minimum=1e-3, maximum=1e3, read_only=True),
    ParamSpec("path.d_max", 0.5, "Path: largest deceleration (positive).", "m/s^2", minimum=1e-3, maximum=1e3,
              read_only=True),
    ParamSpec("path.a_lat_max", 0.5, "Path: largest lateral acceleration v^2 |kappa| (slows the turns).", "m/s^2",
              minimum=1e-3, maximum=1e3, read_only=True),
    ParamSpec("path.regulated_radius", 0.0, "Path: Regulated Pure Pursuit's R_min, v <= v_max R / R_min below it "
              "(0: off).", "m", minimum=0.0, maximum=MAX_POSITION, read_only=True),
    ParamSpec("path.max_lead", 0.3, "Path: the reference waits while its arc length leads the robot's projection "
              "onto the path by more than this.", "m", minimum=MIN_LENGTH, maximum=MAX_POSITION, read_only=True),
    ParamSpec("path.window", 3.0, "Path: half width of the search for the robot's projection around the previous "
              "one (arc length).", "m", minimum=MIN_LENGTH, maximum=MAX_POSITION, read_only=True),
    ParamSpec("path.anchor", "robot", "Path: 'path' takes the poses as given, in frame_id (a path on the topic "
              "must carry that frame); 'robot' moves the path rigidly to start where the robot stands, along its "
              "heading, when the path arrives.", choices=("path", "robot"), read_only=True),
    ParamSpec("path.join_length", 0.5, "Path: a path that replaces a running one starts from the current "
              "reference; its poses closer than this ahead of it are dropped to give the join room to turn.", "m",
              minimum=0.0, maximum=MAX_POSITION, read_only=True),
    ParamSpec("path.min_spacing", 1e-6, "Path: poses closer than this to the previous kept one are dropped.", "m",
              minimum=0.0, maximum=MAX_POSITION, read_only=True),
    ParamSpec("path.goal_tolerance", 0.05, "Path: goal_reached turns true once the reference has come to rest at "
              "the final pose and the robot is within this distance of it.", "m", minimum=MIN_LENGTH,
              maximum=MAX_POSITION, read_only=True),
    ParamSpec("frame_id", "odom", "Frame of the reference poses (REP-105 odom).", read_only=True),
), cross_checks=(
    CrossCheck(f"A circle has a non-zero trajectory.yaw_rate and a radius speed / |yaw_rate| of at most "
               f"{MAX_POSITION:g} m.", _check_circle),
    CrossCheck(f"The reference never exceeds {MAX_SPEED:g} m/s: figure 8 and Lissajous "
               "hypot(amplitude_x frequency_x, amplitude_y frequency_y), sine speed hypot(1, 2 pi amplitude / "
               "wavelength).", _check_top_speed),
    CrossCheck("The curve has a defined heading at its start (no zero speed at t = 0).", _check_trajectory_builds),
    CrossCheck(f"/reference/path has at most {MAX_PATH_POSES} poses: int(path.duration / path.resolution) + 1.",
               _check_path_poses),
    CrossCheck("start_on trigger or enable needs time_origin first_tick.", _check_start_on),
))


def path_limits(values: Mapping[str, Any]) -> SpeedLimits:
    """The speed profile a reference_generator with these parameters gives a path."""
    return SpeedLimits(v_max=values["path.v_max"], a_max=values["path.a_max"], d_max=values["path.d_max"],
                       a_lat_max=values["path.a_lat_max"], regulated_radius=values["path.regulated_radius"])


def trajectory_spec(values: Mapping[str, Any]) -> TrajectorySpec:
    """The trajectory a reference_generator with these parameters publishes."""
    return TrajectorySpec(
        kind=values["trajectory.kind"], speed=values["trajectory.speed"], yaw_rate=values["trajectory.yaw_rate"],
        start_x=values["trajectory.start_x"], start_y=values["trajectory.start_y"],
        start_yaw=values["trajectory.start_yaw"], amplitude_x=values["trajectory.amplitude_x"],
        amplitude_y=values["trajectory.amplitude_y"], frequency_x=values["trajectory.frequency_x"],
        frequency_y=values["trajectory.frequency_y"], phase_x=values["trajectory.phase_x"],
        phase_y=values["trajectory.phase_y"], amplitude=values["trajectory.amplitude"],
        wavelength=values["trajectory.wavelength"],
    )


# --------------------------------------------------------------------------- slip observer

_DEFAULT_OBSERVER = ObserverConfig()

SLIP_OBSERVER = NodeSchema("slip_observer", (
    *_robot(with_wheelbase=False),
    ParamSpec("gain_margin", _DEFAULT_OBSERVER.gain_margin,
              "Factor k > 1 on the paper's switching-gain bounds (Eq. 25-27).", minimum=1.0, exclusive_minimum=True,
              maximum=100.0),
    ParamSpec("yaw_gain_floor", _DEFAULT_OBSERVER.yaw_gain_floor, "Switching gain floor of the yaw channels.",
              "rad/s", minimum=0.0, exclusive_minimum=True, maximum=MAX_YAW_RATE),
    ParamSpec("position_gain_floor", _DEFAULT_OBSERVER.position_gain_floor,
              "Switching gain floor of the X and Y channels.", "m/s", minimum=0.0, exclusive_minimum=True,
              maximum=MAX_SPEED),
    _gain("linear_gain", _DEFAULT_OBSERVER.linear_gain, "Linear gain L2 of every channel.", "1/s"),
    _duration("filter_time_constant", _DEFAULT_OBSERVER.filter_time_constant,
              "Low-pass filter of the equivalent injections and of the speeds they are divided by."),
    ParamSpec("slip_min", _DEFAULT_OBSERVER.slip_min, "Lower clamp of the slip estimates.", minimum=-1.0, maximum=0.0),
    ParamSpec("slip_max", _DEFAULT_OBSERVER.slip_max, "Upper clamp of the slip estimates.",
              minimum=0.0, maximum=1.0, exclusive_maximum=True),
    ParamSpec("sigma_max", _DEFAULT_OBSERVER.sigma_max, "Clamp of |sigma| = |tan(alpha)|.",
              minimum=0.0, maximum=1.0, exclusive_minimum=True),
    ParamSpec("min_wheel_speed", _DEFAULT_OBSERVER.min_wheel_speed,
              "Below this filtered wheel speed a side's slip estimate holds (unobservable).", "rad/s",
              minimum=0.0, exclusive_minimum=True, maximum=MAX_WHEEL_SPEED),
    ParamSpec("min_forward_speed", _DEFAULT_OBSERVER.min_forward_speed,
              "Below this filtered forward speed the sigma estimate holds.", "m/s",
              minimum=0.0, exclusive_minimum=True, maximum=MAX_SPEED),
    ParamSpec("discretisation", _DEFAULT_OBSERVER.discretisation,
              "Discrete form of the sign terms: implicit (chattering-free) or explicit (the paper's Euler form).",
              choices=DISCRETISATIONS),
    *_joints(),
    _duration("sync_tolerance", 0.0,
              "The wheel speeds at a pose's stamp are interpolated between the joint states around it when both "
              "lie within this of it (0: only a joint state of the same stamp pairs, as in lockstep)."),
    ParamSpec("pose_topic", "odom",
              "The pose source (nav_msgs/Odometry): must not be integrated from the wheel encoders (an EKF with "
              "lidar, visual or GNSS odometry, RTK GNSS, motion capture).", read_only=True),
    ParamSpec("joint_states_topic", "joint_states", "The wheel encoders (sensor_msgs/JointState, e.g. "
              "joint_state_broadcaster's).", read_only=True),
    ParamSpec("odom_frame", "odom", "The frame the pose must be in (header.frame_id); another one is dropped.",
              read_only=True),
    ParamSpec("frame_id", "base_link",
              "Frame of the slip_estimate header; a pose of another child_frame_id is dropped.", read_only=True),
    ParamSpec("autostart", True, "Configure and activate at start-up; false: wait for a lifecycle manager.",
              read_only=True),
), cross_checks=(
    SIDE_JOINTS,
    CrossCheck("slip_min < slip_max.",
               lambda v: ([] if v["slip_min"] < v["slip_max"] else ["slip_max: must be above slip_min"])),
))


def observer_config(values: Mapping[str, Any]) -> ObserverConfig:
    return ObserverConfig(
        geometry=SkidSteerGeometry(values["robot.wheel_radius"], values["robot.track_width"]),
        gain_margin=values["gain_margin"], yaw_gain_floor=values["yaw_gain_floor"],
        position_gain_floor=values["position_gain_floor"], linear_gain=values["linear_gain"],
        filter_time_constant=values["filter_time_constant"], slip_min=values["slip_min"],
        slip_max=values["slip_max"], sigma_max=values["sigma_max"], min_wheel_speed=values["min_wheel_speed"],
        min_forward_speed=values["min_forward_speed"], discretisation=values["discretisation"],
    )


# --------------------------------------------------------------------------- tracker

_GAIN_FIELDS = ("mu11", "mu12", "mu13", "mu21", "mu22", "mu23", "lambda1", "lambda2", "B", "n1", "n2")
_EXPONENT_FIELDS = ("lambda1", "lambda2", "B")
_GAIN_TEXT = {
    "mu11": "Heading law linear gain mu11.", "mu12": "Heading law power gain mu12.",
    "mu13": "Heading law fractional gain mu13.", "mu21": "Position law linear gain mu21.",
    "mu22": "Position law power gain mu22.", "mu23": "Position law fractional gain mu23.",
    "lambda1": "Heading law exponent for |s4| >= 1.", "lambda2": "Position law exponent for |s5| >= 1.",
    "B": "Fractional exponent of both laws.", "n1": "Surface weight n1 of x_e in s5.",
    "n2": "Surface weight n2 of omega_r y_e in s5.",
}
_FUZZY = FuzzyPidConfig()


def _gain_spec(name: str) -> ParamSpec:
    return ParamSpec(f"gains.{name}", float(getattr(GAIN_PRESETS["consistent"], name)),
                     _GAIN_TEXT[name] + " Used when gains.preset is custom.", minimum=0.0, exclusive_minimum=True,
                     maximum=MAX_EXPONENT if name in _EXPONENT_FIELDS else MAX_GAIN)


def _pid_specs(channel: str, gains: PidGains, error_unit: str, max_error: float, max_rate: float
               ) -> tuple[ParamSpec, ...]:
    prefix = f"fuzzy.{channel}."
    return (
        _gain(prefix + "kp", gains.kp, f"Fuzzy PID {channel} base proportional gain."),
        _gain(prefix + "ki", gains.ki, f"Fuzzy PID {channel} base integral gain."),
        _gain(prefix + "kd", gains.kd, f"Fuzzy PID {channel} base derivative gain."),
        ParamSpec(prefix + "error_scale", gains.error_scale, f"Fuzzy PID {channel} error that maps to 1.",
                  error_unit, minimum=MIN_SCALE, maximum=max_error),
        ParamSpec(prefix + "rate_scale", gains.rate_scale, f"Fuzzy PID {channel} error rate that maps to 1.",
                  error_unit + "/s", minimum=MIN_SCALE, maximum=max_rate),
    )


def _check_gains(values: Mapping[str, Any]) -> list[str]:
    if values["controller"] != "sliding_mode":
        return []
    try:
        gain_set(values).sliding_mode_gains(values["reaching_law"], values["lateral_gain"])
    except ValueError as exc:
        return [f"gains: {exc}"]
    return []


def _wheel_limits(description_speed: str, description_accel: str) -> tuple[ParamSpec, ...]:
    return (
        ParamSpec("limits.max_wheel_speed", math.inf, description_speed, "rad/s",
                  minimum=0.0, exclusive_minimum=True, maximum=MAX_WHEEL_SPEED, allow_infinite=True),
        ParamSpec("limits.max_wheel_accel", math.inf, description_accel, "rad/s^2",
                  minimum=0.0, exclusive_minimum=True, maximum=MAX_WHEEL_ACCEL, allow_infinite=True),
    )


OUTPUT_KINDS = ("joint_state", "diff_drive", "wheel_array")


def _axis_limits(axis: str, unit: str, bound: float) -> tuple[ParamSpec, ...]:
    prefix = f"base.{axis}."
    what = "forward speed" if axis == "linear.x" else "yaw rate"
    return (
        ParamSpec(prefix + "max_velocity", math.inf, f"diff_drive: largest commanded {what}; set it inside the "
                  "base controller's own limit.", unit, minimum=0.0, exclusive_minimum=True, maximum=bound,
                  allow_infinite=True),
        ParamSpec(prefix + "max_acceleration", math.inf, f"diff_drive: largest rate of change of the {what} "
                  "while it grows.", unit + "/s", minimum=0.0, exclusive_minimum=True, maximum=MAX_WHEEL_ACCEL,
                  allow_infinite=True),
        ParamSpec(prefix + "max_deceleration", math.inf, f"diff_drive: largest rate of change of the {what} "
                  "while it shrinks (and on a disable's ramp to zero).", unit + "/s", minimum=0.0,
                  exclusive_minimum=True, maximum=MAX_WHEEL_ACCEL, allow_infinite=True),
        ParamSpec(prefix + "max_jerk", math.inf, f"diff_drive: largest rate of change of the {what}'s "
                  "acceleration.", unit + "/s^2", minimum=0.0, exclusive_minimum=True, maximum=MAX_WHEEL_ACCEL,
                  allow_infinite=True),
    )


def _base_length(name: str, default: float, description: str) -> ParamSpec:
    return ParamSpec("base." + name, default, description, "m", minimum=MIN_LENGTH, maximum=MAX_ROBOT_LENGTH,
                     read_only=True)


def _base_multiplier(name: str, description: str) -> ParamSpec:
    return ParamSpec("base." + name, 1.0, description, minimum=0.1, maximum=10.0, read_only=True)


def _check_output_joints(values: Mapping[str, Any]) -> list[str]:
    known = {*values["left_joints"], *values["right_joints"]}
    joints = values["output.joints"]
    problems = [f"output.joints: {name!r} is in neither left_joints nor right_joints"
                for name in joints if name not in known]
    if len(set(joints)) != len(joints):
        problems.append("output.joints: a joint is named twice")
    return problems


TRACKER = NodeSchema("tracker", (
    *_robot(with_wheelbase=False),
    ParamSpec("controller", "sliding_mode", "Tracking law.", choices=CONTROLLERS),
    ParamSpec("reaching_law", "variable_exponent", "Reaching law of the sliding-mode tracker.",
              choices=REACHING_LAWS),
    ParamSpec("gains.preset", "consistent",
              "Gain values: the paper's printed ones, the constraint-satisfying set, or the gains.* parameters.",
              choices=(*GAIN_PRESETS, "custom")),
    *(_gain_spec(name) for name in _GAIN_FIELDS),
    _gain("lateral_gain", 0.0,
          "Extension, not in the paper: adds lateral_gain * v_r * y_e to omega so that a lateral offset "
          "on straight parts of the path (omega_r = 0) is removed; 0 is the paper's law.", "1/m^2"),
    ParamSpec("slip_compensation", True, "Use the slip estimate in the law and in Eq. 35."),
    ParamSpec("min_traction", 0.1, "Lower bound of 1 - s_hat in the inverse kinematics (Eq. 35).",
              minimum=0.0, maximum=1.0, exclusive_minimum=True),
    *_wheel_limits("Largest commanded wheel speed; both sides scale together.",
                   "Largest change of the commanded wheel speed per second."),
    *_pid_specs("longitudinal", _FUZZY.longitudinal, "m", MAX_POSITION, MAX_SPEED),
    *_pid_specs("heading", _FUZZY.heading, "rad", MAX_ANGLE, MAX_YAW_RATE),
    _gain("fuzzy.lateral_weight", _FUZZY.lateral_weight, "Weight c_y of y_e in the heading channel.", "rad/m"),
    ParamSpec("fuzzy.tuning_range", _FUZZY.tuning_range, "Largest relative gain change the fuzzy rules make.",
              minimum=0.0, maximum=1.0, exclusive_maximum=True),
    ParamSpec("fuzzy.integral_limit", _FUZZY.integral_limit, "Clamp of the PID integrals (anti-windup).",
              minimum=0.0, exclusive_minimum=True, maximum=MAX_INTEGRAL),
    _duration("fuzzy.rate_filter", _FUZZY.rate_filter, "Time constant of the error-rate filter.", positive=True),
    ParamSpec("sync", "latest",
              "'exact': act on odometry only once the reference and estimate of the same stamp have arrived "
              "(lockstep simulation); 'latest': act on each odometry message with the newest inputs.",
              choices=("exact", "latest"), read_only=True),
    _timeout("odom_timeout", 0.5, "Odometry older than this stops the robot (zero wheel speed)"),
    _timeout("reference_timeout", 0.5, "A reference older than this stops the robot"),
    _timeout("slip_estimate_timeout", 0.5, "An estimate older than this turns slip compensation off"),
    _rate("watchdog_rate", 20.0, "Rate at which input staleness is checked when no odometry arrives.",
          read_only=True),
    *_joints(),
    ParamSpec("frame_id", "base_link",
              "The robot's body frame: frame of tracker/cmd_twist, tracker/error and cmd_vel; odometry whose "
              "child_frame_id names another frame stops the robot.", read_only=True),
    ParamSpec("odom_frame", "odom",
              "The frame odometry and reference poses must be in (header.frame_id); another one stops the robot.",
              read_only=True),
    ParamSpec("pose_topic", "odom", "The robot's pose (nav_msgs/Odometry), best the same encoder-independent "
              "source the observer uses.", read_only=True),
    ParamSpec("goal_tolerance", 0.05, "Where the reference is at rest (v_r = omega_r = 0) and the robot within this "
              "of it, the wheels ramp down and hold zero (0: never).", "m", minimum=0.0, maximum=MAX_ROBOT_LENGTH),
    ParamSpec("reaching_step_limit", 0.0,
              "Extension, not in the paper: caps each reaching term at kappa |s| / dt, the discrete-time "
              "reaching condition that keeps the law stable at 20-50 Hz (0: the paper's law; 0.5 recommended "
              "on a robot).", minimum=0.0, maximum=1.0),
    ParamSpec("reference_feedforward", False,
              "Extension, not in the paper: adds -n2 (domega_r/dt) y_e / (n1 (1 + sigma^2)) to v, which makes the "
              "s5 dynamics exact when omega_r varies (false: the paper's law). The rates come from reference/rates "
              "(geometry_msgs/AccelStamped, same stamps as the reference); without fresh ones the tracker commands "
              "zero."),
    _duration("latency.max_compensation", 0.1,
              "Odometry is predicted forward by its age (now - stamp), up to this long, and the reference "
              "taken at the same instant (0 disables)."),
    ParamSpec("output.kind", "joint_state",
              "'joint_state': sensor_msgs/JointState on wheel_cmd (the simulator); 'diff_drive': a twist on "
              "cmd_vel for a base's diff_drive_controller; 'wheel_array': std_msgs/Float64MultiArray on "
              "<output.controller>/commands for a JointGroupVelocityController.",
              choices=OUTPUT_KINDS, read_only=True),
    ParamSpec("output.stamped", True, "diff_drive: geometry_msgs/TwistStamped (Jazzy's diff_drive_controller); "
              "false: geometry_msgs/Twist (AgileX Scout, Rover Robotics, twist_mux).", read_only=True),
    ParamSpec("output.controller", "wheel_velocity_controller",
              "wheel_array: the JointGroupVelocityController, whose topic <name>/commands is published.",
              read_only=True),
    ParamSpec("output.joints", [], "wheel_array: the controller's joints in its order (empty: left_joints then "
              "right_joints).", list_kind="str_list", read_only=True),
    _base_length("wheel_separation", 0.2, "diff_drive: the base controller's wheel_separation."),
    _base_length("wheel_radius", 0.05, "diff_drive: the base controller's wheel_radius."),
    _base_multiplier("wheel_separation_multiplier", "diff_drive: the base controller's wheel_separation_multiplier."),
    _base_multiplier("left_wheel_radius_multiplier", "diff_drive: the base controller's left_wheel_radius_multiplier."),
    _base_multiplier("right_wheel_radius_multiplier",
                     "diff_drive: the base controller's right_wheel_radius_multiplier."),
    *_axis_limits("linear.x", "m/s", MAX_SPEED),
    *_axis_limits("angular.z", "rad/s", MAX_YAW_RATE),
    ParamSpec("require_enable", False,
              "Command zero until enable (std_msgs/Bool) is true; recommended on a robot.", read_only=True),
    ParamSpec("autostart", True, "Configure and activate at start-up; false: wait for a lifecycle manager.",
              read_only=True),
), cross_checks=(
    SIDE_JOINTS,
    CrossCheck("For sliding mode, the gains build the selected reaching law.", _check_gains),
    CrossCheck("output.joints names distinct joints of left_joints and right_joints.", _check_output_joints),
))


def gain_set(values: Mapping[str, Any]) -> GainSet:
    preset = values["gains.preset"]
    if preset in GAIN_PRESETS:
        return GAIN_PRESETS[preset]
    return GainSet(**{name: values[f"gains.{name}"] for name in _GAIN_FIELDS})


def _pid_gains(values: Mapping[str, Any], channel: str) -> PidGains:
    prefix = f"fuzzy.{channel}."
    return PidGains(values[prefix + "kp"], values[prefix + "ki"], values[prefix + "kd"],
                    values[prefix + "error_scale"], values[prefix + "rate_scale"])


def controller_spec(values: Mapping[str, Any]) -> ControllerSpec:
    return ControllerSpec(
        kind=values["controller"],
        reaching_law=values["reaching_law"],
        gains=gain_set(values),
        lateral_gain=values["lateral_gain"],
        reaching_step_limit=values["reaching_step_limit"],
        reference_feedforward=values["reference_feedforward"],
        fuzzy=FuzzyPidConfig(
            longitudinal=_pid_gains(values, "longitudinal"), heading=_pid_gains(values, "heading"),
            lateral_weight=values["fuzzy.lateral_weight"], tuning_range=values["fuzzy.tuning_range"],
            integral_limit=values["fuzzy.integral_limit"], rate_filter=values["fuzzy.rate_filter"],
        ),
        mapping=WheelMapping(
            geometry=SkidSteerGeometry(values["robot.wheel_radius"], values["robot.track_width"]),
            limits=WheelCommandLimits(values["limits.max_wheel_speed"], values["limits.max_wheel_accel"]),
            slip_compensation=values["slip_compensation"],
            min_traction=values["min_traction"],
        ),
    )


def base_geometry(values: Mapping[str, Any]) -> BaseGeometry:
    """The base controller's effective geometry, as its diff_drive_controller YAML gives it."""
    return BaseGeometry(values["base.wheel_separation"], values["base.wheel_radius"],
                        values["base.wheel_separation_multiplier"], values["base.left_wheel_radius_multiplier"],
                        values["base.right_wheel_radius_multiplier"])


def twist_limits(values: Mapping[str, Any]) -> TwistLimits:
    def axis(name: str) -> AxisLimits:
        prefix = f"base.{name}."
        return AxisLimits(values[prefix + "max_velocity"], values[prefix + "max_acceleration"],
                          values[prefix + "max_deceleration"], values[prefix + "max_jerk"])
    return TwistLimits(axis("linear.x"), axis("angular.z"))


# --------------------------------------------------------------------------- simulated plant

_PATCH_FIELDS = ("center_x", "center_y", "radius", "longitudinal", "lateral")
_STEP_FIELDS = ("step_times", "step_left", "step_right", "step_sigma")


def _equal_lengths(prefix: str, fields: Sequence[str]) -> CrossCheck:
    def check(values: Mapping[str, Any]) -> list[str]:
        lengths = {name: len(values[prefix + name]) for name in fields}
        if len(set(lengths.values())) > 1:
            listed = ", ".join(f"{prefix}{n}={count}" for n, count in lengths.items())
            return [f"{prefix}{fields[0]}: the lists must have equal lengths ({listed})"]
        return []
    return CrossCheck(f"The lists {', '.join(prefix + name for name in fields)} have equal lengths.", check)


def _check_perturbation(values: Mapping[str, Any]) -> list[str]:
    if values["slip.perturbation.amplitude"] > 0.0 and \
            values["slip.perturbation.end"] <= values["slip.perturbation.start"]:
        return ["slip.perturbation.end: must be after slip.perturbation.start"]
    return []


def _check_steps_sorted(values: Mapping[str, Any]) -> list[str]:
    times = list(values["slip.step_times"])
    return [] if times == sorted(times) else ["slip.step_times: must be in increasing order"]


def _check_patch_rims(values: Mapping[str, Any]) -> list[str]:
    # OilPatch: the rim lies within the patch, edge_width <= 2 radius.
    edge = values["slip.patches.edge_width"]
    for index, radius in enumerate(values["slip.patches.radius"]):
        if edge > 2.0 * radius:
            return [f"slip.patches.edge_width: {edge:g} m is more than twice the radius {radius:g} m of patch {index}"]
    return []


def _check_period(values: Mapping[str, Any]) -> list[str]:
    if values["duration"] < values["control_period"]:
        return ["duration: must cover at least one control_period"]
    period_ns = values["control_period"] * 1e9
    if abs(period_ns - round(period_ns)) > 1e-6:
        return ["control_period: must be a whole number of nanoseconds"]
    return []


def _check_free_running_period(values: Mapping[str, Any]) -> list[str]:
    # Without lockstep the node steps on a wall-clock timer of this period.
    period = values["control_period"] / values["realtime_factor"]
    if not values["lockstep"] and period < 1.0 / MAX_RATE:
        return [f"realtime_factor: control_period / realtime_factor = {period:g} s is shorter than "
                f"{1.0 / MAX_RATE:g} s (a {MAX_RATE:g} Hz timer)"]
    return []


def _check_joint_count(values: Mapping[str, Any]) -> list[str]:
    named = _joint_name_problems(values, "joints")
    if named:
        return named
    return [] if len(values["joints"]) == 4 else \
        ["joints: must name four distinct joints (front left, rear left, front right, rear right)"]


def _read_only_except(specs: tuple[ParamSpec, ...], *mutable: str) -> tuple[ParamSpec, ...]:
    return tuple(spec if spec.name in mutable or spec.read_only else dataclasses.replace(spec, read_only=True)
                 for spec in specs)


PLANTS = ("kinematic", "mujoco")
PHYSICS_ROBOTS = ("custom", *PRESETS)
_PAPER = PRESETS["paper"]
_DISK_FIELDS = ("center_x", "center_y", "radius", "sliding", "torsional", "rolling")
_RECTANGLE_FIELDS = ("center_x", "center_y", "half_length", "half_width", "yaw", "sliding", "torsional", "rolling")
_CUSTOM_ROBOT = ("physics.body_mass", "physics.body_inertia", "physics.com_height", "physics.wheel_mass",
                 "physics.wheel_inertia", "physics.servo.gain", "physics.servo.max_torque")
MAX_MASS = 1.0e4
"""kg: the heaviest skid-steer vehicle (a tracked loader) is a few tonnes."""
MAX_TORQUE = 1.0e5
"""N m at a wheel: far beyond any motor and gearbox of such a vehicle."""


def _friction_specs(prefix: str, default: Friction | None, what: str) -> tuple[ParamSpec, ...]:
    """sliding, torsional, rolling of ``what``: numbers for the floor, lists for patches."""
    flags: dict[str, Any] = {"list_kind": "float_list"} if default is None else {}
    return (
        ParamSpec(f"{prefix}.sliding", [] if default is None else default.sliding,
                  f"Coulomb coefficient mu of a wheel on {what}.", minimum=0.0, maximum=10.0, **flags),
        ParamSpec(f"{prefix}.torsional", [] if default is None else default.torsional,
                  f"Torsional friction of a wheel on {what}: torque about the contact normal per unit normal force.",
                  "m", minimum=0.0, maximum=1.0, **flags),
        ParamSpec(f"{prefix}.rolling", [] if default is None else default.rolling,
                  f"Rolling resistance of a wheel on {what}: torque per unit normal force (C_rr times r).",
                  "m", minimum=0.0, maximum=1.0, **flags),
    )


def _physics_specs() -> tuple[ParamSpec, ...]:
    body, servo = _PAPER.body, _PAPER.servo
    return (
        ParamSpec("physics.robot", "paper",
                  "plant mujoco: the robot's masses, inertias and motors, a preset ('paper', 'husky'; robot.* must "
                  "then be the preset's geometry) or 'custom' (from physics.body_mass to physics.servo.max_torque); "
                  "docs/physics.md.", choices=PHYSICS_ROBOTS),
        ParamSpec("physics.body_mass", body.body_mass, "custom: chassis mass without the wheels.", "kg",
                  minimum=0.0, exclusive_minimum=True, maximum=MAX_MASS),
        ParamSpec("physics.body_inertia", list(body.body_inertia),
                  "custom: the chassis' principal moments of inertia (roll, pitch, yaw axes).", "kg m^2",
                  minimum=0.0, exclusive_minimum=True, maximum=MAX_MASS * MAX_ROBOT_LENGTH ** 2,
                  list_kind="float_list"),
        ParamSpec("physics.com_height", body.com_height, "custom: chassis centre of mass above the axle plane.", "m",
                  minimum=-MAX_ROBOT_LENGTH, maximum=MAX_ROBOT_LENGTH),
        ParamSpec("physics.wheel_mass", body.wheel_mass, "custom: mass of one wheel.", "kg",
                  minimum=0.0, exclusive_minimum=True, maximum=MAX_MASS),
        ParamSpec("physics.wheel_inertia", body.wheel_inertia, "custom: one wheel's moment of inertia about its axle.",
                  "kg m^2", minimum=0.0, exclusive_minimum=True, maximum=MAX_MASS * MAX_ROBOT_LENGTH ** 2),
        ParamSpec("physics.servo.gain", servo.gain,
                  "custom: each wheel's velocity servo, torque = gain (target - wheel speed).", "N m s/rad",
                  minimum=0.0, exclusive_minimum=True, maximum=MAX_TORQUE),
        ParamSpec("physics.servo.max_torque", servo.max_torque, "custom: each wheel motor's torque limit.", "N m",
                  minimum=0.0, exclusive_minimum=True, maximum=MAX_TORQUE),
        *_friction_specs("physics.floor", Terrain().floor, "the floor (default: dry concrete)"),
        _position("physics.disks.center_x", [], "Friction disks: centres, x.", list_kind="float_list"),
        _position("physics.disks.center_y", [], "Friction disks: centres, y.", list_kind="float_list"),
        ParamSpec("physics.disks.radius", [], "Friction disks: radii.", "m", minimum=MIN_LENGTH, maximum=MAX_POSITION,
                  list_kind="float_list"),
        *_friction_specs("physics.disks", None, "each disk"),
        _position("physics.rectangles.center_x", [], "Friction rectangles: centres, x.", list_kind="float_list"),
        _position("physics.rectangles.center_y", [], "Friction rectangles: centres, y.", list_kind="float_list"),
        ParamSpec("physics.rectangles.half_length", [], "Friction rectangles: half length along their own x axis.",
                  "m", minimum=MIN_LENGTH, maximum=MAX_POSITION, list_kind="float_list"),
        ParamSpec("physics.rectangles.half_width", [], "Friction rectangles: half width along their own y axis.",
                  "m", minimum=MIN_LENGTH, maximum=MAX_POSITION, list_kind="float_list"),
        ParamSpec("physics.rectangles.yaw", [], "Friction rectangles: heading of their x axis in odom.", "rad",
                  minimum=-MAX_ANGLE, maximum=MAX_ANGLE, list_kind="float_list"),
        *_friction_specs("physics.rectangles", None, "each rectangle"),
        ParamSpec("physics.patch_edge_width", 0.05,
                  "Width of every friction patch's rim, over which its friction blends into the surroundings'.", "m",
                  minimum=0.0, maximum=2.0 * MAX_POSITION),
        ParamSpec("physics.slope", 0.0, "Inclination of the floor (plant mujoco; gravity is tilted, odom stays the "
                  "floor's plane).", "rad", minimum=0.0, maximum=MAX_SLOPE),
        _angle("physics.slope_direction", 0.0, "The downhill heading in odom."),
        ParamSpec("physics.noslip_iterations", 0,
                  "MuJoCo's noslip post-solver iterations (0: off); a few remove the soft friction's creep under "
                  "static loads at several times the cost (docs/physics.md).", minimum=0,
                  maximum=MAX_NOSLIP_ITERATIONS),
    )


def _physics_patches(values: Mapping[str, Any]) -> tuple[FrictionPatch, ...]:
    edge = values["physics.patch_edge_width"]
    disks = tuple(FrictionPatch("disk", cx, cy, radius, Friction(mu, torsional, rolling), edge_width=edge)
                  for cx, cy, radius, mu, torsional, rolling in zip(
                      *(values["physics.disks." + name] for name in _DISK_FIELDS)))
    rectangles = tuple(FrictionPatch("rectangle", cx, cy, half_length, Friction(mu, torsional, rolling),
                                     half_y=half_width, yaw=yaw, edge_width=edge)
                       for cx, cy, half_length, half_width, yaw, mu, torsional, rolling in zip(
                           *(values["physics.rectangles." + name] for name in _RECTANGLE_FIELDS)))
    return disks + rectangles


def _close(a: Any, b: Any) -> bool:
    """Equal to a millionth: a params file may round the preset's values it repeats."""
    pairs = zip(a, b) if isinstance(a, list) and isinstance(b, list) else [(a, b)]
    return all(math.isclose(x, y, rel_tol=1e-6) for x, y in pairs)


def _check_physics(values: Mapping[str, Any]) -> list[str]:
    if values["plant"] == "kinematic":
        terrain = [name for name in ("physics.disks.center_x", "physics.rectangles.center_x") if values[name]]
        if terrain or values["physics.slope"] > 0.0:
            return [f"plant: the terrain ({', '.join(terrain) or 'physics.slope'}) needs plant mujoco; the kinematic "
                    "plant's slip is slip.*"]
        return []
    injected = [name for name in ("slip.step_times", "slip.patches.radius") if values[name]]
    if values["slip.perturbation.amplitude"] > 0.0:
        injected.append("slip.perturbation.amplitude")
    if injected:
        return [f"plant: mujoco takes no injected slip ({', '.join(injected)}): its slip comes from friction "
                "(physics.*)"]
    preset = values["physics.robot"]
    if preset != "custom":
        set_here = [name for name in _CUSTOM_ROBOT if not _close(values[name], SKID_STEER_SIM_DEFAULTS[name])]
        if set_here:
            return [f"{set_here[0]}: is used with physics.robot custom only (physics.robot is {preset})"]
        geometry = PRESETS[preset].geometry
        actual = (values["robot.wheel_radius"], values["robot.track_width"], values["robot.wheelbase"])
        if actual != (geometry.wheel_radius, geometry.track_width, geometry.wheelbase):
            return [f"physics.robot: preset {preset} has robot.wheel_radius {geometry.wheel_radius:g} m, "
                    f"robot.track_width {geometry.track_width:g} m, robot.wheelbase {geometry.wheelbase:g} m; set "
                    "those (or physics.robot: custom)"]
    try:
        plant_config(values)
    except ValueError as exc:
        return [f"physics: {exc}"]
    return []


# The simulated robot is built once; only the lockstep timeout may change while it runs.
SKID_STEER_SIM = NodeSchema("skid_steer_sim", _read_only_except((
    ParamSpec("plant", "kinematic",
              "The simulated robot: 'kinematic' (the slip model of paper Eq. 5/12 with slip.* injected) or 'mujoco' "
              "(a MuJoCo rigid body whose slip comes from the friction of physics.*; docs/physics.md).",
              choices=PLANTS),
    *_robot(with_wheelbase=True),
    *_wheel_limits("Motor speed limit.", "Motor acceleration (torque) limit."),
    _duration("limits.motor_time_constant", 0.0, "First-order lag from command to wheel speed."),
    _position("initial_pose.x", 0.0, "Start x in odom."),
    _position("initial_pose.y", 0.0, "Start y in odom."),
    _angle("initial_pose.yaw", 0.0, "Start heading in odom."),
    _duration("slip.step_times", [], "Times from which the slip steps to the values below.",
              list_kind="float_list"),
    ParamSpec("slip.step_left", [], "Left slip ratio from each step time.", minimum=MIN_WHEEL_SLIP,
              maximum=MAX_WHEEL_SLIP, list_kind="float_list"),
    ParamSpec("slip.step_right", [], "Right slip ratio from each step time.", minimum=MIN_WHEEL_SLIP,
              maximum=MAX_WHEEL_SLIP, list_kind="float_list"),
    ParamSpec("slip.step_sigma", [], "Lateral slip sigma = tan(alpha) from each step time.",
              minimum=-1.0, maximum=1.0, list_kind="float_list"),
    _duration("slip.perturbation.start", 32.0, "Perturbation start."),
    _duration("slip.perturbation.end", 35.0, "Perturbation end."),
    ParamSpec("slip.perturbation.amplitude", 0.0, "Perturbation amplitude added to both sides (0: none).",
              minimum=0.0, maximum=1.0),
    ParamSpec("slip.perturbation.frequency", 1.0, "Perturbation sine frequency.", "Hz", minimum=0.0, maximum=MAX_RATE),
    ParamSpec("slip.perturbation.seed", 0, "Seed of the two perturbation phases.", minimum=0, maximum=MAX_SEED),
    _position("slip.patches.center_x", [], "Oil patch centres, x.", list_kind="float_list"),
    _position("slip.patches.center_y", [], "Oil patch centres, y.", list_kind="float_list"),
    ParamSpec("slip.patches.radius", [], "Oil patch radii.", "m", minimum=MIN_LENGTH, maximum=MAX_POSITION,
              list_kind="float_list"),
    ParamSpec("slip.patches.longitudinal", [], "Longitudinal slip on each patch.",
              minimum=MIN_WHEEL_SLIP, maximum=MAX_WHEEL_SLIP, list_kind="float_list"),
    ParamSpec("slip.patches.lateral", [], "Lateral slip sigma on each patch.", minimum=-1.0, maximum=1.0,
              list_kind="float_list"),
    ParamSpec("slip.patches.edge_width", 0.05, "Width of every patch's smooth rim.", "m", minimum=0.0,
              maximum=2.0 * MAX_POSITION),
    ParamSpec("noise.position_std", 0.0, "Pose x, y noise.", "m", minimum=0.0, maximum=MAX_POSITION),
    ParamSpec("noise.yaw_std", 0.0, "Pose yaw noise.", "rad", minimum=0.0, maximum=math.pi),
    ParamSpec("noise.speed_std", 0.0, "Body forward and lateral speed noise.", "m/s", minimum=0.0, maximum=MAX_SPEED),
    ParamSpec("noise.yaw_rate_std", 0.0, "Body yaw rate noise.", "rad/s", minimum=0.0, maximum=MAX_YAW_RATE),
    ParamSpec("noise.encoder_std", 0.0, "Encoder speed noise.", "rad/s", minimum=0.0, maximum=MAX_WHEEL_SPEED),
    ParamSpec("noise.seed", 0, "Seed of the measurement noise.", minimum=0, maximum=MAX_SEED),
    *_physics_specs(),
    ParamSpec("control_period", 0.01, "Simulated time per step (one command per step in lockstep).", "s",
              minimum=1e-6, maximum=1.0, read_only=True),
    _duration("duration", 40.0, "Simulated run length; the node exits after it.", positive=True, read_only=True),
    _duration("end_on_goal_after", 0.0, "End the run this long (simulated) after goal_reached (std_msgs/Bool) turned "
              "true, if before duration (0: never).", read_only=True),
    ParamSpec("max_substep", 0.001, "Longest integration sub-step (plant mujoco: the longest physics time step).",
              "s", minimum=1e-6, maximum=0.1, read_only=True),
    ParamSpec("lockstep", True, "Advance only when the command for the current step has arrived.", read_only=True),
    _duration("lockstep_timeout", 2.0, "Wall-clock wait for a command before warning and holding the last one.",
              positive=True),
    ParamSpec("realtime_factor", 1.0,
              "Without lockstep: simulated seconds per wall-clock second.",
              minimum=1.0 / MAX_REALTIME_FACTOR, maximum=MAX_REALTIME_FACTOR, read_only=True),
    ParamSpec("publish_clock", True, "Publish /clock (own the simulated time).", read_only=True),
    ParamSpec("startup.wait_for", [],
              "'topic:count' pairs: before step 0, wait until each topic has that many subscribers.",
              list_kind="str_list", read_only=True),
    ParamSpec("startup.command_publishers", 1, "Before step 0, wait for this many publishers of the command input.",
              minimum=0, maximum=MAX_PUBLISHERS, read_only=True),
    _duration("startup.timeout", 30.0, "Give up waiting for the graph after this long (wall clock).",
              positive=True, read_only=True),
    _duration("startup.settle_time", 0.5, "Extra wall-clock wait after the graph is complete.", read_only=True),
    ParamSpec("joints", [*LEFT_JOINTS, *RIGHT_JOINTS],
              "The four wheel joints: front left, rear left, front right, rear right.",
              list_kind="str_list", read_only=True),
    ParamSpec("odom_frame", "odom", "Parent frame of /odom.", read_only=True),
    ParamSpec("base_frame", "base_link", "Child frame of /odom.", read_only=True),
    ParamSpec("input.kind", "joint_state",
              "What the simulated base takes: 'joint_state' (wheel_cmd, sensor_msgs/JointState), 'diff_drive' "
              "(cmd_vel, turned into wheel speeds by a diff_drive_controller's no-slip inverse kinematics with "
              "base.*) or 'wheel_array' (<input.controller>/commands, std_msgs/Float64MultiArray in "
              "input.joints order).", choices=OUTPUT_KINDS),
    ParamSpec("input.stamped", True, "diff_drive: geometry_msgs/TwistStamped; false: geometry_msgs/Twist."),
    ParamSpec("input.controller", "wheel_velocity_controller", "wheel_array: the controller's name."),
    ParamSpec("input.joints", [], "wheel_array: the joint order of the array (empty: joints).",
              list_kind="str_list"),
    _base_length("wheel_separation", 0.2, "diff_drive: the simulated base controller's wheel_separation."),
    _base_length("wheel_radius", 0.05, "diff_drive: the simulated base controller's wheel_radius."),
    _base_multiplier("wheel_separation_multiplier", "diff_drive: its wheel_separation_multiplier."),
    _base_multiplier("left_wheel_radius_multiplier", "diff_drive: its left_wheel_radius_multiplier."),
    _base_multiplier("right_wheel_radius_multiplier", "diff_drive: its right_wheel_radius_multiplier."),
    ParamSpec("odometry.delay_steps", 0,
              "The pose published at a step is the measurement of this many steps earlier, stamped with its own "
              "time: a pose source's latency.", minimum=0, maximum=100),
    ParamSpec("localization_topic", "",
              "If set, the measured pose goes here (nav_msgs/Odometry) and odom carries wheel odometry "
              "integrated from the encoders with base.* geometry, as diff_drive_controller publishes it.",
              read_only=True),
), "lockstep_timeout"), cross_checks=(
    _equal_lengths("slip.", _STEP_FIELDS),
    _equal_lengths("slip.patches.", _PATCH_FIELDS),
    CrossCheck("slip.step_times are in increasing order.", _check_steps_sorted),
    CrossCheck("With a perturbation (amplitude > 0), slip.perturbation.end > slip.perturbation.start.",
               _check_perturbation),
    CrossCheck("slip.patches.edge_width is at most twice every patch radius.", _check_patch_rims),
    _equal_lengths("physics.disks.", _DISK_FIELDS),
    _equal_lengths("physics.rectangles.", _RECTANGLE_FIELDS),
    CrossCheck("plant mujoco: no injected slip (slip.*); with a physics.robot preset, robot.* is its geometry and "
               "the custom physics.* robot values stay at their defaults; the physics configuration is valid. "
               "plant kinematic: no physics terrain.", _check_physics),
    CrossCheck("duration >= control_period, and control_period is a whole number of nanoseconds.", _check_period),
    CrossCheck(f"Without lockstep, control_period / realtime_factor >= {1.0 / MAX_RATE:g} s.",
               _check_free_running_period),
    CrossCheck("joints names four distinct, non-empty joints.", _check_joint_count),
    CrossCheck("input.joints is empty or an order of the four joints.",
               lambda v: [] if not v["input.joints"] or sorted(v["input.joints"]) == sorted(v["joints"]) else
               ["input.joints: must list the four joints of joints, each once"]),
    CrossCheck("Each startup.wait_for item is 'topic:count'.",
               lambda v: [f"startup.wait_for: {item!r} is not 'topic:count'" for item in v["startup.wait_for"]
                          if not _is_topic_count(item)]),
))


def _is_topic_count(item: str) -> bool:
    topic, _, count = item.rpartition(":")
    return bool(topic) and count.isdigit()


SKID_STEER_SIM_DEFAULTS = SKID_STEER_SIM.defaults()


def plant_config(values: Mapping[str, Any]) -> PlantConfig:
    """The plant ``plant`` names: a :class:`PlantConfig`, or a :class:`PhysicsPlantConfig` for mujoco."""
    config = PlantConfig(
        geometry=SkidSteerGeometry(values["robot.wheel_radius"], values["robot.track_width"],
                                   values["robot.wheelbase"]),
        limits=ActuatorLimits(values["limits.max_wheel_speed"], values["limits.max_wheel_accel"],
                              values["limits.motor_time_constant"]),
        noise=SensorNoise(values["noise.position_std"], values["noise.yaw_std"], values["noise.speed_std"],
                          values["noise.yaw_rate_std"], values["noise.encoder_std"], values["noise.seed"]),
        initial_pose=Pose2D(values["initial_pose.x"], values["initial_pose.y"], values["initial_pose.yaw"]),
        max_substep=values["max_substep"],
    )
    if values["plant"] != "mujoco":
        return config
    preset = values["physics.robot"]
    if preset == "custom":
        body = RobotBody(values["physics.body_mass"], tuple(values["physics.body_inertia"]),
                         values["physics.wheel_mass"], values["physics.wheel_inertia"], values["physics.com_height"])
        servo = WheelServo(values["physics.servo.gain"], values["physics.servo.max_torque"])
    else:
        body, servo = PRESETS[preset].body, PRESETS[preset].servo
    floor = Friction(values["physics.floor.sliding"], values["physics.floor.torsional"],
                     values["physics.floor.rolling"])
    terrain = Terrain(floor, _physics_patches(values), values["physics.slope"], values["physics.slope_direction"])
    return PhysicsPlantConfig(**{f.name: getattr(config, f.name) for f in dataclasses.fields(config)},
                              body=body, servo=servo, terrain=terrain,
                              noslip_iterations=values["physics.noslip_iterations"])


def slip_field(values: Mapping[str, Any]) -> SlipField:
    steps = tuple(SlipStep(t, left, right, sigma) for t, left, right, sigma in zip(
        *(values["slip." + name] for name in _STEP_FIELDS)))
    perturbation = None
    if values["slip.perturbation.amplitude"] > 0.0:
        perturbation = Perturbation(values["slip.perturbation.start"], values["slip.perturbation.end"],
                                    values["slip.perturbation.amplitude"], values["slip.perturbation.frequency"],
                                    values["slip.perturbation.seed"])
    patches = tuple(OilPatch(cx, cy, radius, longitudinal, lateral, values["slip.patches.edge_width"])
                    for cx, cy, radius, longitudinal, lateral in zip(
                        *(values["slip.patches." + name] for name in _PATCH_FIELDS)))
    return SlipField(SlipSchedule(steps, perturbation), patches)


# --------------------------------------------------------------------------- recorder

CONTRACT_TOPICS = [
    "/reference", "/reference/path", "/odom", "/joint_states", "/slip_estimate", "/wheel_cmd",
    "/tracker/error", "/tracker/cmd_twist", "/sim/slip_truth", "/clock", "/sim/done",
]

BAG_RECORDER = NodeSchema("bag_recorder", (
    ParamSpec("output", "wmr_run", "rosbag2 directory to create (must not exist unless overwrite is true).",
              read_only=True),
    ParamSpec("overwrite", False, "Replace an existing output directory.", read_only=True),
    ParamSpec("topics", list(CONTRACT_TOPICS), "Topics to record (types are discovered from the graph).",
              list_kind="str_list", read_only=True),
    ParamSpec("compression", "zstd", "MCAP chunk compression.", choices=("none", "zstd"), read_only=True),
    ParamSpec("stop_topic", "/sim/done", "Finish the bag when a message arrives here ('' disables).",
              read_only=True),
    _duration("drain_time", 0.5, "After the stop message, keep recording for this long (wall clock).",
              read_only=True),
    _duration("discovery_timeout", 10.0,
              "Warn about topics still without a publisher after this long (wall clock).", positive=True,
              read_only=True),
), cross_checks=(
    CrossCheck("topics lists at least one topic.",
               lambda v: [] if v["topics"] else ["topics: must list at least one topic"]),
    CrossCheck("output is not empty.", lambda v: [] if v["output"] else ["output: must not be empty"]),
))

SCHEMAS = {schema.node: schema for schema in
           (REFERENCE_GENERATOR, SLIP_OBSERVER, TRACKER, SKID_STEER_SIM, BAG_RECORDER)}
