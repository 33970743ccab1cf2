"""The physics plant: a MuJoCo skid-steer robot whose slip comes from contact friction.

It has the kinematic plant's interface (:class:`~.plant.SkidSteerPlant`): built from a config,
``measurement``, ``true_pose``, ``step(command, dt_ns)`` in integer nanoseconds, and the same
measurement meanings. A control step of ``dt`` is ``n = ceil(dt / max_substep)`` MuJoCo steps
of ``dt / n``. Within it each side's servo target follows the command the way the kinematic
plant's wheels do (:class:`~.plant.ActuatorLimits`: saturation at ``max_wheel_speed``, a ramp at
``max_wheel_accel``, the first-order lag), evaluated at the middle of each MuJoCo step; the
servo then has to turn the wheel against the ground with its limited torque.

Measurements, over the last control step like the kinematic plant's: the pose (base_link's
position and heading, optionally with the same seeded noise :class:`~.plant.SensorNoise`); the
body twist from the pose change (forward and lateral speed along the heading at the middle of
the step, where a constant-curvature chord points; the yaw rate as the heading change over the
step); encoder speeds as the mean of each side's two wheel-angle increments over the step.

True slip (evaluation only), over the same step, from the same quantities without noise:

* a wheel's slip ``s = 1 - v / (r w)``: ``w`` its mean angular speed, ``v`` the mean ground speed
  of its contact point along the wheel's heading, which for a rigid chassis is the side's
  ``v - omega b / 2`` (left) or ``v + omega b / 2`` (right) with the body's forward speed ``v``
  and yaw rate ``omega`` (the chassis' small pitch rate is left out); s_L and s_R are the means
  over each side's two wheels, :func:`wheel_slip` gives the singular cases;
* the sideslip angle from the body's mean forward and lateral speed, :func:`body_sigma`, with
  the kinematic plant's sign: its model moves the body sideways at ``-sigma v``.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from .geometry import Pose2D, quaternion_to_yaw, wrap_angle
from .kinematics import Slip, WheelSpeeds
from .physics_config import Friction, PhysicsPlantConfig
from .physics_model import mjcf, pair_friction
from .plant import NOISE_DRAWS, MeasuredValues, PlantMeasurement, WheelMotion, check_step, clamp_command, with_noise
from .slip import MAX_WHEEL_SLIP, MIN_WHEEL_SLIP, WHEEL_JOINTS, SlipField, contact_points
from .timebase import NS_PER_S

SLIP_SPEED_FLOOR = 1e-3
"""m/s. Below it a speed counts as zero in the slip definitions (one millimetre per second:
encoder quantisation and contact creep of a standing robot are of this order)."""


def wheel_slip(ground_speed: float, rolling_speed: float) -> float:
    """``1 - ground_speed / rolling_speed`` (both m/s, ``rolling_speed = r w``), clipped to the
    kinematic plant's range [MIN_WHEEL_SLIP, MAX_WHEEL_SLIP].

    Singular cases: a wheel that hardly turns (``|r w| < SLIP_SPEED_FLOOR``) has slip 0 while the
    ground under it stands still too, and MIN_WHEEL_SLIP (-1, braking: the ground passes faster than
    the wheel rolls) while it slides; the kinematic model ``v = r w (1 - s)`` describes no slip of a
    locked sliding wheel, so the floor of its range stands for it.
    """
    if abs(rolling_speed) < SLIP_SPEED_FLOOR:
        return 0.0 if abs(ground_speed) < SLIP_SPEED_FLOOR else MIN_WHEEL_SLIP
    return min(max(1.0 - ground_speed / rolling_speed, MIN_WHEEL_SLIP), MAX_WHEEL_SLIP)


def body_sigma(forward: float, lateral: float) -> float:
    """sigma = tan(alpha) of a body moving at ``forward``, ``lateral`` (m/s, base_link axes).

    alpha = atan2(-sgn(v_x) v_y, |v_x|) lies in [-pi/2, pi/2], so that ``lateral = -sigma forward``
    as in the kinematic model, also when reversing. Singular cases: a body slower than
    SLIP_SPEED_FLOOR (standing, turning on the spot) has sigma 0; one sliding purely sideways has
    alpha = +-pi/2, whose tangent is a finite 1.6e16.
    """
    if math.hypot(forward, lateral) < SLIP_SPEED_FLOOR:
        return 0.0
    alpha = math.atan2(-math.copysign(1.0, forward) * lateral, abs(forward))
    return math.tan(alpha)


class PhysicsPlant:
    """The simulated robot on MuJoCo. Deterministic: equal configs give bit-identical runs.

    Raises:
        ValueError: when ``slip_field`` injects slip (slip comes from the terrain here).
    """

    def __init__(self, config: PhysicsPlantConfig, slip_field: SlipField) -> None:
        if slip_field.patches or slip_field.schedule.steps or slip_field.schedule.perturbation is not None:
            raise ValueError("the physics plant takes no injected slip (slip.* steps, perturbation, patches): its "
                             "slip comes from the terrain's friction (physics.*)")
        self.config = config
        self.slip_field = slip_field
        self.model = mujoco.MjModel.from_xml_string(mjcf(config))
        self.data = mujoco.MjData(self.model)
        model = self.model
        joints = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{w}_wheel_joint") for w in WHEEL_JOINTS]
        self._wheel_qpos = [int(model.jnt_qposadr[j]) for j in joints]
        self._pairs = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_PAIR, f"{w}_contact") for w in WHEEL_JOINTS]
        self._substep_ns = config.max_substep * NS_PER_S
        self._rng = np.random.default_rng(config.noise.seed)
        limits = config.limits
        self._ideal_wheels = limits.motor_time_constant == 0.0 and math.isinf(limits.max_wheel_accel)
        terrain = config.terrain
        half_l = 0.5 * config.geometry.wheelbase
        half_b = 0.5 * config.geometry.track_width
        # A patch farther than this from base_link touches no wheel.
        robot_reach = math.hypot(half_l, half_b)
        self._patch_reach = [(p.center_x, p.center_y, p.reach + robot_reach) for p in terrain.patches]
        self._pair_friction: list[Friction | None] = [None] * 4
        self.time_ns = 0
        self._target_left = 0.0
        self._target_right = 0.0
        self._yaw = config.initial_pose.yaw
        self._set_friction()
        mujoco.mj_forward(model, self.data)
        # MjData's arrays are fixed views: fetched once, they save a binding call per use.
        self._qpos_view = self.data.qpos
        self._ctrl = self.data.ctrl
        self._timestep = config.max_substep
        # The state as Python floats, read once per control step (numpy element access costs more).
        self._qpos: list[float] = self._qpos_view.tolist()
        self._angles = self._wheel_angles()
        self._measured: MeasuredValues
        self._true_slip: Slip
        self._last: PlantMeasurement | None = None
        self._measure(0.0, 0.0, 0.0, (0.0, 0.0, 0.0, 0.0))

    @property
    def measurement(self) -> PlantMeasurement:
        """The latest measurement (the initial one before the first step)."""
        if self._last is None:
            x, y, yaw, forward, lateral, yaw_rate, encoder_left, encoder_right = self._measured
            angles = self._angles
            self._last = PlantMeasurement(self.time_ns, Pose2D(x, y, yaw), forward, lateral, yaw_rate, encoder_left,
                                          encoder_right, 0.5 * (angles[0] + angles[1]), 0.5 * (angles[2] + angles[3]),
                                          self._true_slip)
        return self._last

    @property
    def measured(self) -> MeasuredValues:
        """The latest measurement's values (see :data:`~.plant.MeasuredValues`)."""
        return self._measured

    @property
    def true_pose(self) -> Pose2D:
        """Noise-free pose of base_link, for evaluation."""
        return Pose2D(self._qpos[0], self._qpos[1], self._yaw)

    def true_values(self) -> tuple[float, float, float, float, float, float]:
        """The noise-free pose and the slip measured over the last step, ``(x, y, yaw, left,
        right, sigma)``, for evaluation."""
        return (self._qpos[0], self._qpos[1], self._yaw, *self._true_slip)

    def step(self, command: WheelSpeeds, dt_ns: int) -> PlantMeasurement:
        """Hold ``command`` (rad/s per side) for ``dt_ns`` nanoseconds and measure.

        Raises:
            ValueError: for a non-positive step or a non-finite command.
        """
        check_step(command, dt_ns)
        self.advance(command.left, command.right, dt_ns)
        return self.measurement

    def advance(self, cmd_left: float, cmd_right: float, dt_ns: int) -> MeasuredValues:
        """:meth:`step` for a caller that has checked its finite command and positive step, without
        building the measurement's records: the measured values."""
        limits = self.config.limits
        cmd_left = clamp_command(cmd_left, limits.max_wheel_speed)
        cmd_right = clamp_command(cmd_right, limits.max_wheel_speed)
        dt = dt_ns / NS_PER_S
        count = max(1, math.ceil(dt_ns / self._substep_ns - 1e-9))
        h = dt / count
        model, data = self.model, self.data
        if h != self._timestep:
            model.opt.timestep = self._timestep = h
        x0, y0 = self._qpos[0], self._qpos[1]
        yaw0 = self._yaw
        ctrl = self._ctrl
        if self._ideal_wheels:
            ctrl[:] = (cmd_left, cmd_left, cmd_right, cmd_right)
            if not self._patch_reach:
                mujoco.mj_step(model, data, count)
            else:
                for _ in range(count):
                    self._set_friction()
                    mujoco.mj_step(model, data)
            self._target_left, self._target_right = cmd_left, cmd_right
        else:
            left = WheelMotion.under(self._target_left, cmd_left, limits)
            right = WheelMotion.under(self._target_right, cmd_right, limits)
            for k in range(count):
                middle = (k + 0.5) * h
                target_left = left.speed(middle)
                target_right = right.speed(middle)
                ctrl[:] = (target_left, target_left, target_right, target_right)
                if self._patch_reach:
                    self._set_friction()
                mujoco.mj_step(model, data)
            self._target_left, self._target_right = left.speed(dt), right.speed(dt)
        self.time_ns += dt_ns
        self._qpos = qpos = self._qpos_view.tolist()
        self._update_yaw()
        angles = self._wheel_angles()
        wheel_rates = tuple((a - b) / dt for a, b in zip(angles, self._angles))
        self._angles = angles
        dx = qpos[0] - x0
        dy = qpos[1] - y0
        middle_yaw = 0.5 * (yaw0 + self._yaw)
        c, s = math.cos(middle_yaw), math.sin(middle_yaw)
        self._measure((c * dx + s * dy) / dt, (c * dy - s * dx) / dt, (self._yaw - yaw0) / dt, wheel_rates)
        return self._measured

    def _wheel_angles(self) -> tuple[float, ...]:
        qpos = self._qpos
        return tuple(qpos[i] for i in self._wheel_qpos)

    def _update_yaw(self) -> None:
        """Heading kept continuous (unwrapped), as the kinematic plant's."""
        q = self._qpos
        self._yaw += wrap_angle(quaternion_to_yaw(q[4], q[5], q[6], q[3]) - self._yaw)

    def _set_friction(self) -> None:
        """Write the terrain's friction under each wheel into its contact pair (only on a change)."""
        terrain = self.config.terrain
        if not terrain.patches:
            return
        qpos = self.data.qpos
        x, y = float(qpos[0]), float(qpos[1])
        near = any((x - cx) ** 2 + (y - cy) ** 2 < reach * reach for cx, cy, reach in self._patch_reach)
        if near:
            yaw = quaternion_to_yaw(float(qpos[4]), float(qpos[5]), float(qpos[6]), float(qpos[3]))
            frictions = [terrain.friction_at(px, py) for px, py in contact_points(x, y, yaw, self.config.geometry)]
        else:
            frictions = [terrain.floor] * 4
        for index, friction in enumerate(frictions):
            if friction != self._pair_friction[index]:
                self.model.pair_friction[self._pairs[index]] = pair_friction(friction)
                self._pair_friction[index] = friction

    def _measure(self, forward: float, lateral: float, yaw_rate: float, wheel_rates: tuple[float, ...]) -> None:
        geometry = self.config.geometry
        r = geometry.wheel_radius
        half_turn = 0.5 * geometry.track_width * yaw_rate
        ground_left, ground_right = forward - half_turn, forward + half_turn
        self._true_slip = Slip(
            0.5 * (wheel_slip(ground_left, r * wheel_rates[0]) + wheel_slip(ground_left, r * wheel_rates[1])),
            0.5 * (wheel_slip(ground_right, r * wheel_rates[2]) + wheel_slip(ground_right, r * wheel_rates[3])),
            body_sigma(forward, lateral),
        )
        encoder_left = 0.5 * (wheel_rates[0] + wheel_rates[1])
        encoder_right = 0.5 * (wheel_rates[2] + wheel_rates[3])
        values: MeasuredValues = (self._qpos[0], self._qpos[1], self._yaw, forward, lateral, yaw_rate, encoder_left,
                                  encoder_right)
        noise = self.config.noise
        if noise.enabled:
            # The kinematic plant's noise and draw order, so that a seed means the same noise on both plants.
            noisy = with_noise(values, noise.stds, self._rng.standard_normal(NOISE_DRAWS))
            values = tuple(float(v) for v in noisy)  # type: ignore[assignment]
        self._measured = values
        self._last = None
