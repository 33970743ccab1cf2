"""Reading the topic contract's messages into core types, without ROS.

rclpy messages (in the nodes) and rosbags messages (in the offline tools) expose the same field
names, so these readers serve both; the fields are documented in
:mod:`wmr_slip_control.nodes.convert`, which also builds the messages the nodes publish.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Sequence
from typing import Any

from .core.bounds import MAX_SPEED, MAX_WHEEL_SPEED, MAX_YAW_RATE
from .core.geometry import Pose2D, quaternion_to_yaw, unit_quaternion
from .core.kinematics import BodyTwist, Slip, WheelSpeeds
from .core.observer import ObserverInput
from .core.timebase import NS_PER_S
from .core.trajectories import ReferenceRates, ReferenceSample

MAX_POSITION = 1.0e7
"""m. Beyond any REP-105 frame on Earth (UTM northings reach 1e7 m); a larger coordinate is a
corrupt message, and squaring it would overflow the maths."""
MAX_ACCEL = 1.0e3
"""m/s^2. A reference's dv_r/dt beyond this is a corrupt message, not a trajectory."""
MAX_YAW_ACCEL = 1.0e3
"""rad/s^2. Likewise for domega_r/dt."""
MAX_SIDESLIP = math.pi / 4.0
"""rad. |sigma| = |tan(alpha)| <= 1 is the range the observer estimates and the law is built for."""


class MessageError(ValueError):
    """A message the nodes must not act on; the one-line text names the field and the reason."""


def to_ns(stamp: Any) -> int:
    """Nanoseconds of a ``builtin_interfaces/Time``."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def stamp_ns(msg: Any) -> int:
    return to_ns(msg.header.stamp)


def pose_of(msg: Any) -> Pose2D:
    """The planar pose of a ``nav_msgs/Odometry``."""
    p = msg.pose.pose.position
    q = msg.pose.pose.orientation
    return Pose2D(float(p.x), float(p.y), quaternion_to_yaw(q.x, q.y, q.z, q.w))


def reference_of(msg: Any) -> ReferenceSample:
    """A ``/reference`` message: pose, ``twist.linear.x`` v_r, ``twist.angular.z`` omega_r."""
    pose = pose_of(msg)
    twist = msg.twist.twist
    return ReferenceSample(pose.x, pose.y, pose.yaw, float(twist.linear.x), float(twist.angular.z))


def side_speeds(msg: Any, left: Sequence[str], right: Sequence[str]) -> WheelSpeeds | None:
    """Mean velocity of each side's joints of a ``sensor_msgs/JointState``, or ``None`` if a
    joint or its velocity is missing."""
    names = list(msg.name)
    velocities = list(msg.velocity)
    if len(velocities) != len(names):
        return None
    index = {name: i for i, name in enumerate(names)}
    try:
        left_values = [float(velocities[index[name]]) for name in left]
        right_values = [float(velocities[index[name]]) for name in right]
    except KeyError:
        return None
    return WheelSpeeds(sum(left_values) / len(left_values), sum(right_values) / len(right_values))


def slip_of(msg: Any) -> Slip:
    """A slip ``geometry_msgs/Vector3Stamped``: x s_L, y s_R, z alpha (sigma = tan(alpha))."""
    v = msg.vector
    return Slip(float(v.x), float(v.y), math.tan(v.z))


def _bounded(what: str, value: float, bound: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise MessageError(f"{what} is {value!r}")
    if abs(value) > bound:
        raise MessageError(f"{what} = {value:.6g} is beyond +-{bound:g}")
    return value


def checked_pose(msg: Any) -> Pose2D:
    """:func:`pose_of`, for a message the nodes act on: finite, bounded position and a unit
    quaternion (normalised within :data:`~.core.geometry.QUATERNION_NORM_TOLERANCE`).

    Raises:
        MessageError: naming the field.
    """
    p = msg.pose.pose.position
    q = msg.pose.pose.orientation
    x = _bounded("position.x", p.x, MAX_POSITION)
    y = _bounded("position.y", p.y, MAX_POSITION)
    try:
        unit = unit_quaternion(float(q.x), float(q.y), float(q.z), float(q.w))
    except ValueError as exc:
        raise MessageError(str(exc)) from None
    return Pose2D(x, y, quaternion_to_yaw(*unit))


def checked_twist(msg: Any) -> tuple[BodyTwist, float]:
    """The body twist of a ``nav_msgs/Odometry`` (forward speed and yaw rate) and its lateral
    speed (m/s), bounded like :func:`checked_reference`'s."""
    t = msg.twist.twist
    return (BodyTwist(_bounded("twist.linear.x", t.linear.x, MAX_SPEED),
                      _bounded("twist.angular.z", t.angular.z, MAX_YAW_RATE)),
            _bounded("twist.linear.y", t.linear.y, MAX_SPEED))


def checked_reference(msg: Any) -> ReferenceSample:
    """:func:`reference_of` with the checks of :func:`checked_pose` and bounded v_r, omega_r."""
    pose = checked_pose(msg)
    twist = msg.twist.twist
    return ReferenceSample(pose.x, pose.y, pose.yaw, _bounded("twist.linear.x", twist.linear.x, MAX_SPEED),
                           _bounded("twist.angular.z", twist.angular.z, MAX_YAW_RATE))


def checked_rates(msg: Any) -> ReferenceRates:
    """A ``/reference/rates`` ``geometry_msgs/AccelStamped``: ``accel.linear.x`` dv_r/dt within
    :data:`MAX_ACCEL`, ``accel.angular.z`` domega_r/dt within :data:`MAX_YAW_ACCEL`."""
    accel = msg.accel
    return ReferenceRates(_bounded("accel.linear.x (dv_r/dt)", accel.linear.x, MAX_ACCEL),
                          _bounded("accel.angular.z (domega_r/dt)", accel.angular.z, MAX_YAW_ACCEL))


def checked_slip(msg: Any) -> Slip:
    """:func:`slip_of` for slip ratios in [-1, 1] and a sideslip within :data:`MAX_SIDESLIP`."""
    v = msg.vector
    return Slip(_bounded("vector.x (s_L)", v.x, 1.0), _bounded("vector.y (s_R)", v.y, 1.0),
                math.tan(_bounded("vector.z (alpha)", v.z, MAX_SIDESLIP)))


def checked_side_speeds(msg: Any, left: Sequence[str], right: Sequence[str]) -> WheelSpeeds:
    """:func:`side_speeds` for a message the nodes act on.

    Raises:
        MessageError: a joint missing or named twice, velocities not one per name, or a
            non-finite or out-of-range speed.
    """
    names = list(msg.name)
    velocities = list(msg.velocity)
    if len(velocities) != len(names):
        raise MessageError(f"{len(velocities)} velocities for {len(names)} joint names")
    index: dict[str, int] = {}
    for i, name in enumerate(names):
        if name in index:
            raise MessageError(f"joint {name!r} is named twice")
        index[name] = i

    def side(joints: Sequence[str]) -> float:
        total = 0.0
        for joint in joints:
            if joint not in index:
                raise MessageError(f"joint {joint!r} is missing")
            total += _bounded(f"velocity of {joint}", velocities[index[joint]], MAX_WHEEL_SPEED)
        return total / len(joints)

    return WheelSpeeds(side(left), side(right))


def checked_observer_input(odom: Any, wheels: WheelSpeeds) -> ObserverInput:
    """:func:`observer_input` with the checks of :func:`checked_pose` and a bounded forward speed."""
    pose = checked_pose(odom)
    return ObserverInput(stamp_ns(odom), pose.x, pose.y, pose.yaw,
                         _bounded("twist.linear.x", odom.twist.twist.linear.x, MAX_SPEED), wheels.left, wheels.right)


def observer_input(odom: Any, wheels: WheelSpeeds) -> ObserverInput:
    """The observer's input from an odometry message and the paired wheel speeds."""
    pose = pose_of(odom)
    return ObserverInput(stamp_ns(odom), pose.x, pose.y, pose.yaw, float(odom.twist.twist.linear.x),
                         wheels.left, wheels.right)


def message_class_of(msgtype: str) -> Any:
    """The installed Python message class of ``pkg/msg/Name`` (importing it, not ROS itself)."""
    package, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)
