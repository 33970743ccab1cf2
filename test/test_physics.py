"""The MuJoCo plant: slip that comes from friction, checked against physics, not recorded numbers."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from wmr_slip_control.core.geometry import Pose2D
from wmr_slip_control.core.kinematics import SkidSteerGeometry, WheelSpeeds
from wmr_slip_control.core.physics import SLIP_SPEED_FLOOR, PhysicsPlant, body_sigma, wheel_slip
from wmr_slip_control.core.physics_config import (
    PRESETS,
    SURFACES,
    Friction,
    FrictionPatch,
    PhysicsPlantConfig,
    RobotBody,
    Terrain,
    WheelServo,
    build_plant,
)
from wmr_slip_control.core.physics_model import mjcf
from wmr_slip_control.core.plant import ActuatorLimits, PlantConfig, SensorNoise, SkidSteerPlant
from wmr_slip_control.core.slip import MAX_WHEEL_SLIP, MIN_WHEEL_SLIP, OilPatch, SlipField, SlipSchedule, SlipStep
from wmr_slip_control.params.scenario import load_scenario
from wmr_slip_control.params.schemas import SKID_STEER_SIM, plant_config
from wmr_slip_control.params.spec import ParameterError
from wmr_slip_control.tools.physics_experiments import OIL, oil_on_path, on_physics, with_track

STEP_NS = 10_000_000
G = 9.81


def _plant(**fields) -> PhysicsPlant:
    return PhysicsPlant(PhysicsPlantConfig(**fields), SlipField())


def _run(plant: PhysicsPlant, command: WheelSpeeds, seconds: float) -> list:
    return [plant.step(command, STEP_NS) for _ in range(round(seconds / (STEP_NS / 1e9)))]


# ------------------------------------------------------------------ slip definitions
def test_wheel_slip_is_one_minus_ground_over_rolling_speed_with_defined_singular_cases():
    assert wheel_slip(0.45, 0.5) == pytest.approx(0.1)
    assert wheel_slip(-0.45, -0.5) == pytest.approx(0.1)
    assert wheel_slip(0.0, 0.5) == MAX_WHEEL_SLIP           # spinning on the spot, clipped
    assert wheel_slip(2.0, 0.5) == MIN_WHEEL_SLIP           # the ground passes at four times the rolling speed
    assert wheel_slip(0.0, 0.0) == 0.0                      # standing still
    assert wheel_slip(0.3, 0.1 * SLIP_SPEED_FLOOR) == MIN_WHEEL_SLIP  # a locked wheel sliding


def test_body_sigma_has_the_kinematic_models_sign_forwards_and_backwards():
    for forward in (0.5, -0.5):
        lateral = 0.05
        sigma = body_sigma(forward, lateral)
        assert lateral == pytest.approx(-sigma * forward)   # the kinematic model's w = -sigma M
    assert body_sigma(0.0, 0.0) == 0.0
    assert math.atan(body_sigma(0.0, 0.3)) == pytest.approx(-math.pi / 2)


# ------------------------------------------------------------------ the model
def test_the_model_has_the_configured_masses_inertias_and_geometry():
    preset = PRESETS["husky"]
    plant = _plant(geometry=preset.geometry, body=preset.body, servo=preset.servo, limits=preset.limits)
    model = plant.model
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "base_link")
    assert model.body_mass[base] == pytest.approx(preset.body.body_mass)
    assert sorted(model.body_inertia[base]) == pytest.approx(sorted(preset.body.body_inertia))
    assert model.body_ipos[base][2] == pytest.approx(preset.body.com_height)
    wheels = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{w}_wheel")
              for w in ("front_left", "rear_left", "front_right", "rear_right")]
    assert model.body_mass[wheels] == pytest.approx([preset.body.wheel_mass] * 4)
    assert model.body_inertia[wheels][:, 1] == pytest.approx([preset.body.wheel_inertia] * 4)
    assert sum(model.body_mass) == pytest.approx(preset.body.total_mass)
    g = preset.geometry
    positions = model.body_pos[wheels]
    assert positions[:, 0] == pytest.approx([g.wheelbase / 2, -g.wheelbase / 2] * 2)
    assert positions[:, 1] == pytest.approx([g.track_width / 2] * 2 + [-g.track_width / 2] * 2)


def test_a_standing_robot_rests_on_its_four_wheels_with_its_weight_and_without_sinking_in():
    plant = _plant()
    _run(plant, WheelSpeeds(0.0, 0.0), 1.0)
    model, data = plant.model, plant.data
    assert data.ncon == 4
    force = np.zeros(6)
    normals = []
    for i in range(data.ncon):
        mujoco.mj_contactForce(model, data, i, force)
        normals.append(force[0])
        # MuJoCo's soft contact settles within its impedance width (solimp, 1 mm by default).
        assert -0.001 < data.contact[i].dist <= 0.0
    total_mass = PhysicsPlantConfig().body.total_mass
    assert sum(normals) == pytest.approx(total_mass * G, rel=1e-3)
    assert normals == pytest.approx([total_mass * G / 4] * 4, rel=0.02)


def test_without_friction_a_sliding_robot_keeps_its_kinetic_energy():
    plant = _plant(terrain=Terrain(floor=Friction(0.0)))
    _run(plant, WheelSpeeds(0.0, 0.0), 0.2)
    plant.data.qvel[0] = 0.8
    _run(plant, WheelSpeeds(0.0, 0.0), 2.0)
    assert plant.data.qvel[0] == pytest.approx(0.8, abs=1e-3)
    assert plant.data.ncon == 4


# ------------------------------------------------------------------ physical behaviour
def test_a_straight_run_on_high_friction_hardly_slips_after_the_spin_up():
    plant = _plant(limits=ActuatorLimits(150.0, 600.0))
    measurements = _run(plant, WheelSpeeds(10.0, 10.0), 4.0)
    for m in measurements[200:]:
        assert abs(m.true_slip.left) < 0.02 and abs(m.true_slip.right) < 0.02
        assert abs(m.true_slip.sigma) < 1e-6
        assert m.forward_speed == pytest.approx(0.05 * m.encoder_left, rel=0.02)
    assert abs(plant.true_pose.y) < 1e-6 and abs(plant.true_pose.yaw) < 1e-6


def test_on_a_slope_steeper_than_atan_mu_the_robot_slides_down_on_locked_wheels():
    mu = 0.3
    slope = math.radians(25.0)
    assert slope > math.atan(mu)
    # A stiff servo holding zero: the wheels stay locked (friction torque mu N r is far below 20 N m).
    plant = _plant(terrain=Terrain(floor=Friction(mu), slope=slope), servo=WheelServo(50.0, 20.0))
    measurements = _run(plant, WheelSpeeds(0.0, 0.0), 1.5)
    speeds = np.array([m.forward_speed for m in measurements])
    t = np.arange(1, len(speeds) + 1) * STEP_NS / 1e9
    acceleration = np.polyfit(t[50:], speeds[50:], 1)[0]
    coulomb = G * (math.sin(slope) - mu * math.cos(slope))
    # Friction can hold back no more than mu N; MuJoCo's soft friction (physics_model) gives up to
    # a fifth less while the sliding speed is low.
    assert coulomb * 0.99 < acceleration < coulomb * 1.2
    last = measurements[-1]
    assert abs(last.encoder_left) < 0.05 and abs(last.encoder_right) < 0.05
    assert last.true_slip.left == MIN_WHEEL_SLIP and last.true_slip.right == MIN_WHEEL_SLIP


def test_held_on_a_slope_below_atan_mu_the_robot_creeps_unless_noslip_removes_it():
    slope = math.radians(20.0)   # below atan(0.8) = 38.7 degrees
    creep = {}
    for iterations in (0, 3):
        plant = _plant(servo=WheelServo(50.0, 20.0), terrain=Terrain(slope=slope), noslip_iterations=iterations)
        creep[iterations] = max(abs(m.forward_speed) for m in _run(plant, WheelSpeeds(0.0, 0.0), 2.0)[-50:])
    assert creep[3] < 1e-3 < creep[0] < 0.1   # the soft friction's creep (physics_model), gone with noslip


def test_on_near_zero_friction_the_wheels_spin_and_the_robot_does_not_accelerate():
    plant = _plant(terrain=Terrain(floor=Friction(1e-4)), limits=ActuatorLimits(150.0, 600.0))
    measurements = _run(plant, WheelSpeeds(10.0, 10.0), 1.0)
    assert measurements[-1].encoder_left == pytest.approx(10.0, rel=0.01)
    assert max(abs(m.forward_speed) for m in measurements) < 2e-3
    assert measurements[-1].true_slip.left == pytest.approx(MAX_WHEEL_SLIP)


def test_a_turn_on_the_spot_on_high_friction_skids_at_the_coulomb_rate_below_the_kinematic_one():
    geometry = SkidSteerGeometry(0.05, 0.2, 0.2)
    plant = _plant(geometry=geometry)
    measurements = _run(plant, WheelSpeeds(-10.0, 10.0), 3.0)
    late = measurements[150:]
    yaw_rate = float(np.mean([m.yaw_rate for m in late]))
    rolling = geometry.wheel_radius * float(np.mean([m.encoder_right for m in late]))
    b, l = geometry.track_width, geometry.wheelbase
    # Rigid body, Coulomb friction at four equal loads: the yaw moments of the sliding contacts
    # balance when omega (l^2 + b^2) / 4 = (b / 2) r w.
    assert yaw_rate == pytest.approx(2.0 * b * rolling / (b * b + l * l), rel=0.05)
    assert yaw_rate < 0.6 * 2.0 * rolling / b                      # the no-slip kinematic rate
    # The front wheels skid sideways at omega l / 2 (their contact points move across the wheel).
    front = mujoco.mj_name2id(plant.model, mujoco.mjtObj.mjOBJ_BODY, "front_left_wheel")
    velocity = np.zeros(6)
    mujoco.mj_objectVelocity(plant.model, plant.data, mujoco.mjtObj.mjOBJ_BODY, front, velocity, 1)
    assert abs(velocity[4]) == pytest.approx(yaw_rate * l / 2, rel=0.1)
    truth = late[-1].true_slip
    expected = 1.0 - (yaw_rate * b / 2) / rolling
    assert truth.right == pytest.approx(expected, abs=0.03) and truth.left == pytest.approx(expected, abs=0.03)
    assert truth.sigma == 0.0                                       # a body that does not travel


@pytest.mark.parametrize("preset", ["paper", "husky"])
def test_a_wide_turn_on_dry_ground_turns_as_if_the_track_were_b_plus_l_squared_over_b(preset):
    # Equal loads, Coulomb friction, slow: the sliding contacts' yaw moments balance for an
    # effective track b_eff = (b^2 + l^2) / b (2 b for the paper's square robot; 1.85 b for the
    # Husky, whose diff_drive calibration Clearpath sets to 1.875 b).
    robot = PRESETS[preset]
    g = robot.geometry
    plant = _plant(geometry=g, body=robot.body, servo=robot.servo, limits=robot.limits)
    wheels = WheelSpeeds((0.5 - 0.25 * g.track_width) / g.wheel_radius, (0.5 + 0.25 * g.track_width) / g.wheel_radius)
    late = _run(plant, wheels, 4.0)[-100:]
    yaw_rate = np.mean([m.yaw_rate for m in late])
    rolling = g.wheel_radius * (np.mean([m.encoder_right for m in late]) - np.mean([m.encoder_left for m in late]))
    assert rolling / yaw_rate == pytest.approx((g.track_width ** 2 + g.wheelbase ** 2) / g.track_width, rel=0.02)
    # The truth calls the yaw deficit slip: the inner side is pushed ahead, the outer one held back.
    assert late[-1].true_slip.left < 0.0 < late[-1].true_slip.right


def test_a_wheel_on_a_torque_limit_stalls_in_a_tight_turn():
    # A weak motor: the torque needed to skid the wheels round exceeds it.
    plant = _plant(servo=WheelServo(0.2, 0.1))
    measurements = _run(plant, WheelSpeeds(-10.0, 10.0), 2.0)
    assert abs(plant.data.actuator_force) == pytest.approx([0.1] * 4)
    assert measurements[-1].encoder_right < 2.0 and abs(measurements[-1].yaw_rate) < 0.5


def test_the_wheels_spin_on_a_patch_of_ice_and_grip_again_beyond_it():
    # Starting on ice, the wheels reach their speed long before the body can (mu g = 0.8 m/s^2).
    ice = FrictionPatch("rectangle", 0.0, 0.0, 0.5, SURFACES["ice"], half_y=1.0)
    plant = _plant(terrain=Terrain(patches=(ice,)), limits=ActuatorLimits(150.0, 600.0))
    measurements = _run(plant, WheelSpeeds(10.0, 10.0), 6.0)
    spin_up = [m.true_slip.left for m in measurements[10:40]]
    assert min(spin_up) > 0.3 and measurements[39].pose.x < 0.2
    assert measurements[-1].pose.x > 1.5
    assert max(abs(m.true_slip.left) for m in measurements[-20:]) < 0.02
    assert plant.model.pair_friction[:, 0] == pytest.approx([SURFACES["dry_concrete"].sliding] * 4)


def test_a_patch_blends_its_friction_over_its_rim():
    patch = FrictionPatch("disk", 0.0, 0.0, 1.0, SURFACES["oil_on_concrete"], edge_width=0.2)
    terrain = Terrain(patches=(patch,))
    floor = SURFACES["dry_concrete"]
    assert terrain.friction_at(0.0, 0.0) == patch.friction
    assert terrain.friction_at(1.2, 0.0) == floor
    assert terrain.friction_at(1.0, 0.0).sliding == pytest.approx(0.5 * (floor.sliding + patch.friction.sliding))
    turned = FrictionPatch("rectangle", 0.0, 0.0, 1.0, floor, half_y=0.2, yaw=math.pi / 2, edge_width=0.0)
    assert turned.weight(0.0, 0.9) == 1.0 and turned.weight(0.9, 0.0) == 0.0


# ------------------------------------------------------------------ the plant interface
def test_runs_are_bit_identical_and_noise_is_the_kinematic_plants():
    noise = SensorNoise(position_std=0.001, yaw_std=0.002, speed_std=0.01, encoder_std=0.1, seed=5)
    patch = FrictionPatch("disk", 0.6, 0.0, 0.3, SURFACES["oil_on_concrete"])
    fields = dict(noise=noise, terrain=Terrain(patches=(patch,)), limits=ActuatorLimits(150.0, 600.0, 0.02))
    runs = [_run(_plant(**fields), WheelSpeeds(12.0, 9.0), 1.5) for _ in range(2)]
    assert runs[0] == runs[1]
    kinematic = SkidSteerPlant(PlantConfig(noise=noise), SlipField())
    first = kinematic.step(WheelSpeeds(0.0, 0.0), STEP_NS)
    physical = _plant(noise=noise)
    m = physical.step(WheelSpeeds(0.0, 0.0), STEP_NS)
    true = physical.true_pose
    assert m.pose.x - true.x == pytest.approx(first.pose.x - kinematic.true_pose.x, abs=1e-9)
    assert m.pose.yaw - true.yaw == pytest.approx(first.pose.yaw - kinematic.true_pose.yaw, abs=1e-9)


def test_build_plant_picks_the_plant_from_the_config():
    assert isinstance(build_plant(PlantConfig(), SlipField()), SkidSteerPlant)
    plant = build_plant(PhysicsPlantConfig(initial_pose=Pose2D(1.0, 2.0, 0.5)), SlipField())
    assert isinstance(plant, PhysicsPlant)
    assert plant.measurement.stamp_ns == 0
    assert plant.true_pose == pytest.approx(Pose2D(1.0, 2.0, 0.5))


def test_the_model_text_is_a_function_of_the_config():
    assert mjcf(PhysicsPlantConfig()) == mjcf(PhysicsPlantConfig())
    assert mjcf(PhysicsPlantConfig()) != mjcf(PhysicsPlantConfig(terrain=Terrain(slope=0.1)))


@pytest.mark.parametrize("make, message", [
    (lambda: Friction(-0.1), "friction sliding"),
    (lambda: Friction(0.5, math.nan), "friction torsional"),
    (lambda: FrictionPatch("triangle", 0.0, 0.0, 1.0, Friction(0.1)), "patch shape"),
    (lambda: FrictionPatch("rectangle", 0.0, 0.0, 1.0, Friction(0.1)), "half_y"),
    (lambda: FrictionPatch("disk", 0.0, 0.0, 0.1, Friction(0.1), edge_width=0.5), "edge_width"),
    (lambda: Terrain(slope=1.2), "slope"),
    (lambda: RobotBody(1.0, (1.0, 1.0, 3.0), 0.1, 0.001), "triangle inequality"),
    (lambda: RobotBody(0.0, (1.0, 1.0, 1.0), 0.1, 0.001), "body_mass"),
    (lambda: WheelServo(0.2, -1.0), "max_torque"),
    (lambda: PhysicsPlant(PhysicsPlantConfig(), SlipField(SlipSchedule((SlipStep(1.0, 0.4, 0.4),)))),
     "no injected slip"),
    (lambda: PhysicsPlant(PhysicsPlantConfig(), SlipField(patches=(OilPatch(0.0, 0.0, 1.0, 0.5),))),
     "no injected slip"),
    (lambda: _plant().step(WheelSpeeds(math.nan, 0.0), STEP_NS), "finite"),
    (lambda: _plant().step(WheelSpeeds(0.0, 0.0), 0), "positive"),
])
def test_bad_configurations_and_inputs_are_refused_with_a_clear_message(make, message):
    with pytest.raises(ValueError, match=message):
        make()


# ------------------------------------------------------------------ parameters
@pytest.mark.parametrize("overrides, message", [
    ({"plant": "mujoco", "slip.step_times": [1.0], "slip.step_left": [0.4], "slip.step_right": [0.4],
      "slip.step_sigma": [0.0]}, "takes no injected slip"),
    ({"plant": "mujoco", "slip.perturbation.amplitude": 0.05}, "takes no injected slip"),
    ({"physics.slope": 0.1}, "needs plant mujoco"),
    ({"plant": "mujoco", "physics.robot": "husky"}, "preset husky has robot.wheel_radius 0.1651 m"),
    ({"plant": "mujoco", "physics.body_mass": 5.0}, "physics.body_mass: is used with physics.robot custom only"),
    ({"plant": "mujoco", "physics.robot": "custom", "physics.body_inertia": [1.0, 1.0, 3.0]}, "triangle inequality"),
    ({"plant": "mujoco", "physics.robot": "custom", "physics.body_inertia": [1.0, 1.0]}, "three principal moments"),
    ({"plant": "mujoco", "physics.disks.center_x": [1.0]}, "must have equal lengths"),
    ({"plant": "mujoco", "physics.rectangles.center_x": [0.0], "physics.rectangles.center_y": [0.0],
      "physics.rectangles.half_length": [0.01], "physics.rectangles.half_width": [1.0], "physics.rectangles.yaw": [0.0],
      "physics.rectangles.sliding": [0.1], "physics.rectangles.torsional": [0.0], "physics.rectangles.rolling": [0.0]},
     "edge_width 0.05 m is more than twice"),
    ({"plant": "rigid"}, "one of kinematic, mujoco"),
    ({"plant": "mujoco", "physics.slope": 1.2}, "physics.slope"),
    ({"plant": "mujoco", "physics.floor.sliding": -0.1}, "physics.floor.sliding"),
])
def test_physics_parameters_are_checked_with_one_line_naming_them(overrides, message):
    with pytest.raises(ParameterError, match=message) as caught:
        SKID_STEER_SIM.resolve(overrides)
    assert "\n" not in str(caught.value)


def test_physics_parameters_make_the_physics_config():
    husky = PRESETS["husky"]
    values = SKID_STEER_SIM.resolve({
        "plant": "mujoco", "physics.robot": "husky", "robot.wheel_radius": husky.geometry.wheel_radius,
        "robot.track_width": husky.geometry.track_width, "robot.wheelbase": husky.geometry.wheelbase,
        "physics.disks.center_x": [1.0], "physics.disks.center_y": [2.0], "physics.disks.radius": [0.5],
        "physics.disks.sliding": [0.15], "physics.disks.torsional": [0.0006], "physics.disks.rolling": [0.0006],
        "physics.slope": 0.1, "physics.slope_direction": 1.0})
    config = plant_config(values)
    assert isinstance(config, PhysicsPlantConfig)
    assert config.body == husky.body and config.servo == husky.servo and config.geometry == husky.geometry
    assert config.terrain.patches == (FrictionPatch("disk", 1.0, 2.0, 0.5, SURFACES["oil_on_concrete"]),)
    assert (config.terrain.slope, config.terrain.slope_direction) == (0.1, 1.0)
    assert not isinstance(plant_config(SKID_STEER_SIM.resolve({})), PhysicsPlantConfig)


def test_the_experiments_move_a_scenario_onto_the_physics_plant_and_the_effective_track():
    circle = load_scenario("paper_circle")
    patch = oil_on_path(circle.trajectory, 20.0, 1.0)
    reference = circle.trajectory.build().sample(20.0)
    assert (patch.center_x, patch.center_y, patch.half_x, patch.friction) == (reference.x, reference.y, 1.0, OIL)
    physical = on_physics(circle, (patch,))
    assert isinstance(physical.plant, PhysicsPlantConfig) and physical.slip == SlipField()
    assert physical.plant.terrain.patches == (patch,)
    for name in ("geometry", "limits", "noise", "initial_pose", "max_substep"):
        assert getattr(physical.plant, name) == getattr(circle.plant, name)
    effective = with_track(physical, 0.4)
    assert effective.controller.mapping.geometry.track_width == effective.observer.geometry.track_width == 0.4
    assert effective.plant == physical.plant
