"""Conversions between ROS messages and core types. Every message field the package uses is
read or written here, and only here:

``nav_msgs/msg/Odometry`` on ``/odom`` (plant) and ``/reference`` (reference generator)
    ``header.stamp`` measurement time; ``header.frame_id`` ``odom``; ``child_frame_id``
    ``base_link``; ``pose.pose.position.x/y`` (m) and ``pose.pose.orientation`` (yaw only);
    ``twist.twist.linear.x`` forward speed M (m/s), ``twist.twist.linear.y`` lateral speed
    (m/s, /odom only), ``twist.twist.angular.z`` yaw rate (rad/s). On /odom the twist is in
    ``base_link`` and is the mean over the last step; on /reference it is (v_r, omega_r).
``sensor_msgs/msg/JointState`` on ``/joint_states`` (plant) and ``/wheel_cmd`` (tracker)
    ``header.stamp``; ``name`` the wheel joints; ``position`` wheel angles (rad, /joint_states
    only); ``velocity`` wheel speeds (rad/s): encoder means over the last step on
    /joint_states, commands on /wheel_cmd. A side's speed is the mean of its joints' values.
``geometry_msgs/msg/Vector3Stamped``
    ``/slip_estimate`` and ``/sim/slip_truth``: ``vector.x`` s_L, ``vector.y`` s_R,
    ``vector.z`` alpha (rad, ``sigma = tan(alpha)``). ``/tracker/error``: x_e (m), y_e (m),
    theta_e (rad).
``geometry_msgs/msg/AccelStamped`` on ``/reference/rates`` (reference generator)
    ``header`` the stamp and frame of the /reference it goes with; ``accel.linear.x`` dv_r/dt
    (m/s^2) and ``accel.angular.z`` domega_r/dt (rad/s^2), the rates the tracker's
    ``reference_feedforward`` takes.
``geometry_msgs/msg/TwistStamped`` on ``/tracker/cmd_twist``
    ``twist.linear.x`` v (m/s) and ``twist.angular.z`` omega (rad/s) after saturation.
``rosgraph_msgs/msg/Clock`` on ``/clock``: ``clock``.
``nav_msgs/msg/Path`` on ``/reference/path``: ``poses[].pose`` and their stamps.

The readers live in :mod:`wmr_slip_control.messages` (no ROS import, shared with the offline
tools) and are re-exported here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from builtin_interfaces.msg import Time
from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry, Path
from sensor_msgs.msg import JointState

from ..core.geometry import Pose2D, yaw_to_quaternion
from ..core.kinematics import BodyTwist, Slip, WheelSpeeds
from ..core.observer import SlipEstimate
from ..core.plant import PlantMeasurement
from ..core.timebase import NS_PER_S
from ..core.tracker import TrackingError
from ..core.trajectories import ReferenceRates, ReferenceSample
from ..messages import (
    checked_rates,
    observer_input,
    pose_of,
    reference_of,
    side_speeds,
    slip_of,
    to_ns,
)

__all__ = [
    "checked_rates", "error_vector", "joint_state", "observer_input", "odometry", "pose_of", "reference_odometry",
    "reference_of", "reference_path", "reference_rates", "side_speeds", "slip_of", "slip_vector", "to_ns", "to_time",
    "twist_stamped", "wheel_command", "wheel_odometry",
]


def to_time(stamp_ns: int) -> Time:
    return Time(sec=stamp_ns // NS_PER_S, nanosec=stamp_ns % NS_PER_S)


def _set_pose(msg: Odometry, x: float, y: float, yaw: float) -> None:
    position = msg.pose.pose.position
    position.x, position.y = x, y
    q = msg.pose.pose.orientation
    q.x, q.y, q.z, q.w = yaw_to_quaternion(yaw)


def odometry(m: PlantMeasurement, odom_frame: str, base_frame: str) -> Odometry:
    msg = Odometry()
    msg.header.stamp = to_time(m.stamp_ns)
    msg.header.frame_id = odom_frame
    msg.child_frame_id = base_frame
    _set_pose(msg, m.pose.x, m.pose.y, m.pose.yaw)
    msg.twist.twist.linear.x = m.forward_speed
    msg.twist.twist.linear.y = m.lateral_speed
    msg.twist.twist.angular.z = m.yaw_rate
    return msg


def wheel_odometry(stamp_ns: int, pose: Pose2D, twist: BodyTwist, odom_frame: str, base_frame: str) -> Odometry:
    """What a diff_drive_controller publishes: the pose integrated from the wheels and their twist."""
    msg = Odometry()
    msg.header.stamp = to_time(stamp_ns)
    msg.header.frame_id = odom_frame
    msg.child_frame_id = base_frame
    _set_pose(msg, pose.x, pose.y, pose.yaw)
    msg.twist.twist.linear.x = twist.v
    msg.twist.twist.angular.z = twist.omega
    return msg


def reference_odometry(sample: ReferenceSample, stamp_ns: int, frame: str) -> Odometry:
    msg = Odometry()
    msg.header.stamp = to_time(stamp_ns)
    msg.header.frame_id = frame
    _set_pose(msg, sample.x, sample.y, sample.yaw)
    msg.twist.twist.linear.x = sample.v
    msg.twist.twist.angular.z = sample.omega
    return msg


def reference_rates(rates: ReferenceRates, stamp_ns: int, frame: str) -> AccelStamped:
    msg = AccelStamped()
    msg.header.stamp = to_time(stamp_ns)
    msg.header.frame_id = frame
    msg.accel.linear.x = rates.dv
    msg.accel.angular.z = rates.domega
    return msg


def reference_path(samples: Sequence[tuple[int, ReferenceSample]], frame: str) -> Path:
    msg = Path()
    msg.header.frame_id = frame
    if samples:
        msg.header.stamp = to_time(samples[0][0])
    for stamp_ns, sample in samples:
        pose = PoseStamped()
        pose.header.stamp = to_time(stamp_ns)
        pose.header.frame_id = frame
        pose.pose.position.x, pose.pose.position.y = sample.x, sample.y
        q = pose.pose.orientation
        q.x, q.y, q.z, q.w = yaw_to_quaternion(sample.yaw)
        msg.poses.append(pose)
    return msg


def joint_state(stamp_ns: int, names: Sequence[str], positions: Sequence[float] | None,
                velocities: Sequence[float]) -> JointState:
    msg = JointState()
    msg.header.stamp = to_time(stamp_ns)
    msg.name = list(names)
    if positions is not None:
        msg.position = [float(p) for p in positions]
    msg.velocity = [float(v) for v in velocities]
    return msg


def wheel_command(stamp_ns: int, wheels: WheelSpeeds, left: Sequence[str], right: Sequence[str]) -> JointState:
    return joint_state(stamp_ns, [*left, *right], None,
                       [wheels.left] * len(left) + [wheels.right] * len(right))


def slip_vector(stamp_ns: int, frame: str, slip: Slip | SlipEstimate) -> Vector3Stamped:
    msg = Vector3Stamped()
    msg.header.stamp = to_time(stamp_ns)
    msg.header.frame_id = frame
    msg.vector.x, msg.vector.y, msg.vector.z = slip.left, slip.right, math.atan(slip.sigma)
    return msg


def error_vector(stamp_ns: int, frame: str, error: TrackingError) -> Vector3Stamped:
    msg = Vector3Stamped()
    msg.header.stamp = to_time(stamp_ns)
    msg.header.frame_id = frame
    msg.vector.x, msg.vector.y, msg.vector.z = error.x, error.y, error.yaw
    return msg


def twist_stamped(stamp_ns: int, frame: str, twist: BodyTwist) -> TwistStamped:
    msg = TwistStamped()
    msg.header.stamp = to_time(stamp_ns)
    msg.header.frame_id = frame
    msg.twist.linear.x = twist.v
    msg.twist.angular.z = twist.omega
    return msg
