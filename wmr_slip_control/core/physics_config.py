"""What the physics plant is built from: the robot's masses and motors, the terrain's friction.

The configuration is plain data (no MuJoCo import), so that the parameter schema, the scenario
reader and the offline simulator can hold it; :func:`build_plant` picks the plant a
configuration describes and imports MuJoCo only for the physics one.

Friction is a property of the tyre/surface pair, so each surface (the floor, every patch) carries
the coefficients of a wheel on it, in MuJoCo's units: ``sliding`` (Coulomb mu, dimensionless),
``torsional`` (m: the torque about the contact normal per newton of normal force, about mu times
the contact patch's radius) and ``rolling`` (m: rolling resistance torque per newton, the
rolling-resistance coefficient C_rr times the wheel radius). The default values and where they
come from: docs/physics.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from .geometry import Pose2D
from .kinematics import SkidSteerGeometry, WheelSpeeds
from .plant import ActuatorLimits, MeasuredValues, PlantConfig, PlantMeasurement, SkidSteerPlant
from .slip import SlipField

MAX_NOSLIP_ITERATIONS = 100
"""More noslip iterations than this change nothing the solver's tolerance can see."""
MAX_SLOPE = math.radians(60.0)
"""rad: steeper than any ground a wheeled robot is driven on (and than atan(mu) for every surface
here)."""


def _positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be positive and finite, got {value!r}")


def _non_negative(name: str, value: float) -> None:
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f"{name} must be >= 0 and finite, got {value!r}")


@dataclass(frozen=True)
class Friction:
    """Tyre-on-surface friction, MuJoCo's triple.

    Attributes:
        sliding: Coulomb coefficient mu (dimensionless).
        torsional: torque about the contact normal per unit normal force, m.
        rolling: rolling-resistance torque per unit normal force, m.
    """

    sliding: float
    torsional: float = 0.0
    rolling: float = 0.0

    def __post_init__(self) -> None:
        for name in ("sliding", "torsional", "rolling"):
            _non_negative(f"friction {name}", getattr(self, name))

    def blend(self, other: Friction, weight: float) -> Friction:
        """``self`` moved by ``weight`` (0 to 1) towards ``other``, coefficient by coefficient."""
        if weight >= 1.0:
            return other
        return Friction(self.sliding + weight * (other.sliding - self.sliding),
                        self.torsional + weight * (other.torsional - self.torsional),
                        self.rolling + weight * (other.rolling - self.rolling))


SURFACES = {
    "dry_concrete": Friction(0.8, 0.003, 0.0006),
    "wet_grass": Friction(0.35, 0.0015, 0.0025),
    "oil_on_concrete": Friction(0.15, 0.0006, 0.0006),
    "ice": Friction(0.08, 0.0003, 0.0003),
}
"""Named surfaces for a 0.05 m rubber wheel (reasoning and ranges: docs/physics.md)."""


PATCH_SHAPES = ("disk", "rectangle")


@dataclass(frozen=True)
class FrictionPatch:
    """A region of the floor with its own friction.

    A ``disk`` of radius ``half_x`` around the centre, or a ``rectangle`` of half-lengths
    ``half_x`` and ``half_y`` along its own axes, turned by ``yaw`` (rad) in odom. Across a rim of
    ``edge_width`` (m) centred on the boundary the friction goes over from the surface around it
    to the patch's as a half cosine, so that a wheel crossing it sees a smooth change.
    """

    shape: str
    center_x: float
    center_y: float
    half_x: float
    friction: Friction
    half_y: float = 0.0
    yaw: float = 0.0
    edge_width: float = 0.05

    def __post_init__(self) -> None:
        if self.shape not in PATCH_SHAPES:
            raise ValueError(f"patch shape must be one of {', '.join(PATCH_SHAPES)}, got {self.shape!r}")
        for name in ("center_x", "center_y", "yaw"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"patch {name} must be finite, got {getattr(self, name)!r}")
        _positive("patch half_x", self.half_x)
        if self.shape == "rectangle":
            _positive("rectangle patch half_y", self.half_y)
        _non_negative("patch edge_width", self.edge_width)
        smallest = self.half_x if self.shape == "disk" else min(self.half_x, self.half_y)
        if self.edge_width > 2.0 * smallest:
            raise ValueError(f"patch edge_width {self.edge_width:g} m is more than twice its smallest half size "
                             f"{smallest:g} m")

    @property
    def reach(self) -> float:
        """Distance from the centre beyond which the patch acts nowhere, m."""
        size = self.half_x if self.shape == "disk" else math.hypot(self.half_x, self.half_y)
        return size + 0.5 * self.edge_width

    def signed_distance(self, px: float, py: float) -> float:
        """Distance of (px, py) from the boundary, negative inside, m (exact for a disk; for a
        rectangle exact outside and the distance to the nearest side inside)."""
        dx = px - self.center_x
        dy = py - self.center_y
        if self.shape == "disk":
            return math.hypot(dx, dy) - self.half_x
        c = math.cos(self.yaw)
        s = math.sin(self.yaw)
        qx = abs(c * dx + s * dy) - self.half_x
        qy = abs(-s * dx + c * dy) - self.half_y
        return math.hypot(max(qx, 0.0), max(qy, 0.0)) + min(max(qx, qy), 0.0)

    def weight(self, px: float, py: float) -> float:
        """How much of the patch's friction acts at (px, py): 1 inside the rim, 0 outside."""
        distance = self.signed_distance(px, py)
        half_edge = 0.5 * self.edge_width
        if distance <= -half_edge:
            return 1.0
        if distance >= half_edge:
            return 0.0
        return 0.5 * (1.0 + math.cos(math.pi * (distance + half_edge) / self.edge_width))


@dataclass(frozen=True)
class Terrain:
    """The ground: the floor's friction, patches on it and a uniform slope.

    The slope tilts gravity instead of the floor, so that odom stays the floor's plane: ``slope``
    (rad) is the floor's inclination, ``slope_direction`` (rad, in odom) the heading that points
    downhill. Where patches overlap, the later one lies on top.
    """

    floor: Friction = SURFACES["dry_concrete"]
    patches: tuple[FrictionPatch, ...] = ()
    slope: float = 0.0
    slope_direction: float = 0.0
    gravity: float = 9.81

    def __post_init__(self) -> None:
        if not (math.isfinite(self.slope) and 0.0 <= self.slope <= MAX_SLOPE):
            raise ValueError(f"slope must lie in [0, {MAX_SLOPE:g}] rad, got {self.slope!r}")
        if not math.isfinite(self.slope_direction):
            raise ValueError(f"slope_direction must be finite, got {self.slope_direction!r}")
        _positive("gravity", self.gravity)

    def friction_at(self, px: float, py: float) -> Friction:
        """The friction a wheel touching the floor at (px, py) meets."""
        friction = self.floor
        for patch in self.patches:
            weight = patch.weight(px, py)
            if weight > 0.0:
                friction = friction.blend(patch.friction, weight)
        return friction

    @property
    def gravity_vector(self) -> tuple[float, float, float]:
        """Gravity in odom (m/s^2): the downhill component along ``slope_direction``."""
        along = self.gravity * math.sin(self.slope)
        return (along * math.cos(self.slope_direction), along * math.sin(self.slope_direction),
                -self.gravity * math.cos(self.slope))


@dataclass(frozen=True)
class RobotBody:
    """Masses and inertias. The chassis is one rigid body, its centre of mass on the vertical
    through base_link, ``com_height`` above the wheel axles; each wheel is a rigid disc on its axle.

    Attributes:
        body_mass: chassis mass without the wheels, kg.
        body_inertia: chassis principal moments about its centre of mass (roll, pitch, yaw axes), kg m^2.
        com_height: chassis centre of mass above the axle plane, m.
        wheel_mass: one wheel, kg.
        wheel_inertia: one wheel about its axle, kg m^2 (its moments about the other two axes are taken
            as half of it, a thin disc).
    """

    body_mass: float
    body_inertia: tuple[float, float, float]
    wheel_mass: float
    wheel_inertia: float
    com_height: float = 0.0

    def __post_init__(self) -> None:
        _positive("body_mass", self.body_mass)
        _positive("wheel_mass", self.wheel_mass)
        _positive("wheel_inertia", self.wheel_inertia)
        if len(self.body_inertia) != 3:
            raise ValueError(f"body_inertia needs three principal moments, got {self.body_inertia!r}")
        for moment in self.body_inertia:
            _positive("body_inertia moment", moment)
        a, b, c = self.body_inertia
        if a + b < c or b + c < a or a + c < b:
            raise ValueError(f"body_inertia {self.body_inertia!r} violates the triangle inequality of a rigid body")
        if not (math.isfinite(self.com_height) and abs(self.com_height) <= 10.0):
            raise ValueError(f"com_height must be finite, within 10 m of the axles, got {self.com_height!r}")

    @property
    def total_mass(self) -> float:
        return self.body_mass + 4.0 * self.wheel_mass


@dataclass(frozen=True)
class WheelServo:
    """Each wheel's motor: a velocity servo ``torque = gain (target - wheel speed)``, clipped at
    ``max_torque``.

    Attributes:
        gain: N m s/rad.
        max_torque: N m at the wheel.
    """

    gain: float
    max_torque: float

    def __post_init__(self) -> None:
        _positive("servo gain", self.gain)
        _positive("servo max_torque", self.max_torque)


@dataclass(frozen=True)
class RobotPreset:
    """A robot the physics plant can be: its geometry, masses, motors and motor limits."""

    geometry: SkidSteerGeometry
    body: RobotBody
    servo: WheelServo
    limits: ActuatorLimits


def _box_inertia(mass: float, length: float, width: float, height: float) -> tuple[float, float, float]:
    return (mass * (width ** 2 + height ** 2) / 12.0, mass * (length ** 2 + height ** 2) / 12.0,
            mass * (length ** 2 + width ** 2) / 12.0)


PRESETS = {
    # The paper's robot (Section 5.3): 3 kg in all, l = 0.2 m, b = 2 d = 0.2 m; r = 0.05 m as the
    # kinematic plant assumes. The chassis is taken as a uniform 0.25 x 0.2 x 0.08 m box of 2.6 kg, the
    # wheels as 0.1 kg discs; a small geared DC motor's 0.5 N m stall torque per wheel (above the
    # 0.3 N m that mu = 0.8 lets a 0.75 kg wheel load transmit, so the wheels can spin).
    "paper": RobotPreset(
        SkidSteerGeometry(0.05, 0.2, 0.2),
        RobotBody(2.6, _box_inertia(2.6, 0.25, 0.2, 0.08), 0.1, 0.5 * 0.1 * 0.05 ** 2, 0.0),
        WheelServo(gain=0.2, max_torque=0.5),
        ActuatorLimits(max_wheel_speed=150.0, max_wheel_accel=600.0),
    ),
    # Clearpath Husky A200: husky/husky husky_description/urdf/husky_macro.urdf.xacro, commit 04fdadc
    # (inertial 46.034 kg, Ixx 0.6022, Iyy 1.7386, Izz 2.0296 kg m^2, centre of mass 0.062 m above
    # base_link, which lies wheel_vertical_offset = 0.033 m below the axles; wheelbase 0.512 m,
    # wheel_radius 0.1651 m; the hardware's max_speed 1.0 m/s and max_accel 5.0 m/s^2, 6.06 rad/s and
    # 30.3 rad/s^2 at the wheel) and wheel.urdf.xacro (2.637 kg, 0.04411 kg m^2 about the axle); the
    # track 0.555 m as config/robots/husky_a200.yaml. Torque: 20 N m, above the 18.3 N m that mu = 0.8
    # lets a 14.1 kg wheel load transmit, so the wheels can spin, as the paper robot's.
    "husky": RobotPreset(
        SkidSteerGeometry(0.1651, 0.555, 0.512),
        RobotBody(46.034, (0.6022, 1.7386, 2.0296), 2.637, 0.04411, 0.029),
        WheelServo(gain=20.0, max_torque=20.0),
        ActuatorLimits(max_wheel_speed=1.0 / 0.1651, max_wheel_accel=5.0 / 0.1651, motor_time_constant=0.05),
    ),
}
"""Robots with cited or derived physical values; ``paper`` is the default of the schema."""


@dataclass(frozen=True)
class PhysicsPlantConfig(PlantConfig):
    """A :class:`~.plant.PlantConfig` for the MuJoCo plant: the same geometry, motor limits,
    noise, start pose and sub-step (the physics time step is the control step split into equal
    steps no longer than ``max_substep``), plus the bodies, the servos and the ground.

    Attributes:
        noslip_iterations: MuJoCo's noslip post-solver (0: off). A few iterations remove the creep
            of the soft friction under static loads at several times the cost (docs/physics.md).
        friction_time_constant: s, MuJoCo's ``solreffriction`` time constant of the wheel contacts
            (physics_model explains the default).
    """

    body: RobotBody = PRESETS["paper"].body
    servo: WheelServo = PRESETS["paper"].servo
    terrain: Terrain = Terrain()
    noslip_iterations: int = 0
    friction_time_constant: float = 0.5

    def __post_init__(self) -> None:
        super().__post_init__()
        _positive("friction_time_constant", self.friction_time_constant)
        if not 0 <= self.noslip_iterations <= MAX_NOSLIP_ITERATIONS:
            raise ValueError(f"noslip_iterations must lie in [0, {MAX_NOSLIP_ITERATIONS}], "
                             f"got {self.noslip_iterations!r}")


class Plant(Protocol):
    """What the simulator and the node use of a plant, kinematic or physical."""

    time_ns: int
    slip_field: SlipField

    @property
    def measurement(self) -> PlantMeasurement: ...

    @property
    def measured(self) -> MeasuredValues: ...

    @property
    def true_pose(self) -> Pose2D: ...

    def true_values(self) -> tuple[float, float, float, float, float, float]: ...

    def step(self, command: WheelSpeeds, dt_ns: int) -> PlantMeasurement: ...

    def advance(self, cmd_left: float, cmd_right: float, dt_ns: int) -> MeasuredValues: ...


def build_plant(config: PlantConfig, slip_field: SlipField) -> Plant:
    """The plant ``config`` describes: the physics one for a :class:`PhysicsPlantConfig`
    (``slip_field`` must then be empty: its slip comes from friction), else the kinematic one."""
    if isinstance(config, PhysicsPlantConfig):
        from .physics import PhysicsPlant
        return PhysicsPlant(config, slip_field)
    return SkidSteerPlant(config, slip_field)
