"""The MJCF model of a four-wheel skid-steer robot, generated from a :class:`PhysicsPlantConfig`.

* ``base_link``: a free body whose origin lies on the axle plane, midway between the four wheel
  centres; its mass and principal inertia are given explicitly (not from geoms), its centre of mass
  ``com_height`` above that origin. Its box geom is for viewers only and collides with nothing.
* four wheels (``WHEEL_JOINTS`` order), each a hinge about the body's y axis at (+-l/2, +-b/2) with
  a sphere of the wheel radius as its collision shape: one contact point per wheel, directly below
  the axle on flat ground, the point the slip definition speaks of. A sphere fixed to its axle
  cannot roll sideways, so lateral motion at the contact is sliding, as for a tyre.
* contacts: one explicit contact pair per wheel and the floor (nothing else collides, so the
  wheels never touch each other); the plant writes the terrain's friction under each wheel into
  its pair as the wheel moves. ``condim`` is 6 (sliding, torsional, rolling) when any surface has
  rolling resistance, 4 when only torsional friction, else 3; the friction cone is elliptic (a
  wheel's grip is one circle for driving and side forces).
* friction's reference time constant ``friction_time_constant``: MuJoCo's convex soft contact
  lets a sliding contact push itself off the ground; with friction stabilised at the default 0.02 s
  a robot turning on the spot hops, off the ground about half of the time, and turns at less than
  half the Coulomb rate. At 0.5 s the hopping is gone and the turn rate
  equals the rigid-body Coulomb value (docs/physics.md); the price is creep under a static load
  (a robot held on a 20 degree slope moves about 6 cm/s; ``noslip_iterations`` removes it at
  several times the cost) and less than mu g of deceleration for a body that slides freely below
  about 2 m/s.
* actuators: a velocity servo per wheel, ``gain (target - speed)`` clipped at ``max_torque``;
  ``implicitfast`` integrates the servo's damping implicitly, which keeps a stiff servo stable at
  a millisecond step.
* gravity: tilted by the slope (:attr:`Terrain.gravity_vector`), the floor is the plane z = 0.
"""

from __future__ import annotations

import math

from .physics_config import Friction, PhysicsPlantConfig
from .slip import WHEEL_JOINTS


def wheel_offsets(config: PhysicsPlantConfig) -> tuple[tuple[float, float], ...]:
    """Each wheel centre's (x, y) in base_link, m, in :data:`WHEEL_JOINTS` order."""
    half_l = 0.5 * config.geometry.wheelbase
    half_b = 0.5 * config.geometry.track_width
    return ((half_l, half_b), (-half_l, half_b), (half_l, -half_b), (-half_l, -half_b))


def contact_dimension(config: PhysicsPlantConfig) -> int:
    terrain = config.terrain
    surfaces = [terrain.floor, *(patch.friction for patch in terrain.patches)]
    if any(f.rolling > 0.0 for f in surfaces):
        return 6
    return 4 if any(f.torsional > 0.0 for f in surfaces) else 3


def pair_friction(friction: Friction) -> tuple[float, float, float, float, float]:
    """A contact pair's five coefficients: sliding in both tangent directions, torsional, rolling
    about both tangent axes."""
    return (friction.sliding, friction.sliding, friction.torsional, friction.rolling, friction.rolling)


def _vector(*values: float) -> str:
    return " ".join(repr(float(v)) for v in values)


def mjcf(config: PhysicsPlantConfig) -> str:
    """The model as an MJCF string (deterministic: equal configs give equal text)."""
    geometry = config.geometry
    body = config.body
    r = geometry.wheel_radius
    x, y, yaw = config.initial_pose
    floor = config.terrain.floor
    condim = contact_dimension(config)
    wheel_side = 0.5 * body.wheel_inertia
    half_box = (0.5 * geometry.wheelbase, 0.4 * geometry.track_width, 0.5 * r)
    wheels = []
    pairs = []
    actuators = []
    for name, (wx, wy) in zip(WHEEL_JOINTS, wheel_offsets(config)):
        wheels.append(
            f'<body name="{name}_wheel" pos="{_vector(wx, wy, 0.0)}">'
            f'<joint name="{name}_wheel_joint" type="hinge" axis="0 1 0"/>'
            f'<inertial pos="0 0 0" mass="{body.wheel_mass!r}" '
            f'diaginertia="{_vector(wheel_side, body.wheel_inertia, wheel_side)}"/>'
            f'<geom name="{name}_tyre" type="sphere" size="{r!r}" contype="0" conaffinity="0"/>'
            "</body>")
        pairs.append(f'<pair name="{name}_contact" geom1="{name}_tyre" geom2="floor" condim="{condim}" '
                     f'friction="{_vector(*pair_friction(floor))}" '
                     f'solreffriction="{_vector(config.friction_time_constant, 1.0)}"/>')
        torque = config.servo.max_torque
        actuators.append(f'<velocity name="{name}_motor" joint="{name}_wheel_joint" kv="{config.servo.gain!r}" '
                         f'forcelimited="true" forcerange="{_vector(-torque, torque)}"/>')
    return (
        '<mujoco model="skid_steer">'
        f'<option timestep="{config.max_substep!r}" integrator="implicitfast" cone="elliptic" '
        f'noslip_iterations="{config.noslip_iterations}" '
        f'gravity="{_vector(*config.terrain.gravity_vector)}"/>'
        "<worldbody>"
        '<geom name="floor" type="plane" size="0 0 1" contype="0" conaffinity="0"/>'
        f'<body name="base_link" pos="{_vector(x, y, r)}" '
        f'quat="{_vector(math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw))}">'
        "<freejoint/>"
        f'<inertial pos="{_vector(0.0, 0.0, body.com_height)}" mass="{body.body_mass!r}" '
        f'diaginertia="{_vector(*body.body_inertia)}"/>'
        f'<geom name="chassis" type="box" size="{_vector(*half_box)}" contype="0" conaffinity="0" mass="0"/>'
        + "".join(wheels) +
        "</body></worldbody>"
        "<contact>" + "".join(pairs) + "</contact>"
        "<actuator>" + "".join(actuators) + "</actuator>"
        "</mujoco>"
    )
