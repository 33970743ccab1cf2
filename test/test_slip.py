"""Slip schedule, seeded perturbation, oil patches and the per-wheel slip field."""

import math

import pytest

from wmr_slip_control.core.kinematics import SkidSteerGeometry, Slip
from wmr_slip_control.core.slip import (
    MAX_WHEEL_SLIP,
    WHEEL_JOINTS,
    OilPatch,
    Perturbation,
    SlipField,
    SlipSchedule,
    SlipStep,
    contact_points,
)
from wmr_slip_control.params.scenario import load_scenario

GEOMETRY = SkidSteerGeometry(wheel_radius=0.05, track_width=0.2, wheelbase=0.2)
WIDE = SkidSteerGeometry(wheel_radius=0.05, track_width=0.3, wheelbase=0.5)


# --- time schedule ---------------------------------------------------------------------------

def test_schedule_steps_take_effect_at_their_time():
    schedule = SlipSchedule(steps=(SlipStep(2.0, 0.1, 0.2, 0.05), SlipStep(5.0, 0.3, -0.2)))
    assert schedule.at(0.0) == Slip(0.0, 0.0, 0.0)
    assert schedule.at(1.999999) == Slip(0.0, 0.0, 0.0)
    assert schedule.at(2.0) == Slip(0.1, 0.2, 0.05)
    assert schedule.at(4.999999) == Slip(0.1, 0.2, 0.05)
    # The later step replaces the earlier one, including sigma (default 0).
    assert schedule.at(5.0) == Slip(0.3, -0.2, 0.0)
    assert schedule.at(1e6) == Slip(0.3, -0.2, 0.0)


def paper_schedule() -> SlipSchedule:
    """The slip of the shipped paper scenarios (config/scenarios/paper_circle.yaml)."""
    return load_scenario("paper_circle").slip.schedule


def test_the_paper_scenarios_slip_steps_to_04_at_20_s():
    schedule = paper_schedule()
    for t in (0.0, 10.0, 19.999):
        assert schedule.at(t) == Slip(0.0, 0.0, 0.0)
    for t in (20.0, 25.0, 31.999, 35.0, 100.0):
        assert schedule.at(t) == Slip(0.4, 0.4, 0.0)


def test_the_paper_scenarios_slip_is_perturbed_by_at_most_005_between_32_and_35_s():
    schedule = paper_schedule()
    values = [schedule.at(32.0 + k * 1e-3) for k in range(3000)]
    deviations = [(v.left - 0.4, v.right - 0.4) for v in values]
    assert max(max(abs(l), abs(r)) for l, r in deviations) <= 0.05 + 1e-15
    # Three full periods at 1 Hz: both sides reach +-0.05 to within the 1 ms sampling.
    for side in (0, 1):
        assert max(d[side] for d in deviations) > 0.0499
        assert min(d[side] for d in deviations) < -0.0499


def test_perturbation_is_zero_outside_its_window():
    p = Perturbation(start=3.0, end=5.0, amplitude=0.2, frequency=2.0, seed=4)
    for t in (0.0, 2.999999, 5.0, 5.5, 1e3):
        assert p.at(t) == (0.0, 0.0)
    # At the start the value is A sin(phase) per side.
    assert p.at(3.0) == pytest.approx((0.2 * math.sin(p.phases[0]), 0.2 * math.sin(p.phases[1])))


def test_perturbation_is_a_sine_of_the_stated_frequency_and_bounded_by_its_amplitude():
    p = Perturbation(start=1.0, end=4.0, amplitude=0.2, frequency=2.0, seed=4)
    for k in range(3000):
        t = 1.0 + k * 1e-3
        left, right = p.at(t)
        assert abs(left) <= 0.2 and abs(right) <= 0.2
        arg = 2.0 * math.pi * 2.0 * (t - 1.0)
        assert left == pytest.approx(0.2 * math.sin(arg + p.phases[0]), abs=1e-12)
        assert right == pytest.approx(0.2 * math.sin(arg + p.phases[1]), abs=1e-12)


def test_perturbation_is_deterministic_for_a_seed_and_differs_between_seeds_and_sides():
    a = Perturbation(32.0, 35.0, 0.05, seed=11)
    b = Perturbation(32.0, 35.0, 0.05, seed=11)
    c = Perturbation(32.0, 35.0, 0.05, seed=12)
    assert a.phases == b.phases
    assert all(0.0 <= phi < 2.0 * math.pi for phi in a.phases)
    times = [32.0 + 0.1 * k for k in range(30)]
    assert [a.at(t) for t in times] == [b.at(t) for t in times]
    assert max(abs(a.at(t)[0] - c.at(t)[0]) for t in times) > 0.01
    assert max(abs(a.at(t)[0] - a.at(t)[1]) for t in times) > 0.01


def test_schedule_adds_the_perturbation_on_top_of_the_step():
    p = Perturbation(1.0, 2.0, 0.1, seed=3)
    schedule = SlipSchedule(steps=(SlipStep(0.5, 0.2, 0.3, 0.1),), perturbation=p)
    d_left, d_right = p.at(1.25)
    assert schedule.at(1.25) == pytest.approx((0.2 + d_left, 0.3 + d_right, 0.1))
    assert schedule.at(2.0) == Slip(0.2, 0.3, 0.1)


# --- oil patch -------------------------------------------------------------------------------

def test_oil_patch_coverage_is_one_inside_zero_outside_and_half_at_the_rim():
    patch = OilPatch(center_x=1.0, center_y=-2.0, radius=0.5, longitudinal=0.6, edge_width=0.1)
    assert patch.coverage(1.0, -2.0) == 1.0
    assert patch.coverage(1.0 + 0.45, -2.0) == 1.0  # inner edge radius - w/2
    assert patch.coverage(1.0, -2.0 - 0.55) == 0.0  # outer edge radius + w/2
    assert patch.coverage(5.0, 5.0) == 0.0
    # At the nominal radius the half cosine is 0.5 (1 + cos(pi/2)) = 0.5, in every direction.
    for angle in (0.0, 1.0, 2.5, -2.0):
        px, py = 1.0 + 0.5 * math.cos(angle), -2.0 + 0.5 * math.sin(angle)
        assert patch.coverage(px, py) == pytest.approx(0.5, abs=1e-12)
    # A quarter into the rim: 0.5 (1 + cos(pi/4)).
    assert patch.coverage(1.0 + 0.475, -2.0) == pytest.approx(0.5 * (1 + math.cos(math.pi / 4)), abs=1e-12)


def test_oil_patch_coverage_falls_monotonically_and_continuously_across_the_rim():
    patch = OilPatch(center_x=0.0, center_y=0.0, radius=0.5, longitudinal=0.6, edge_width=0.1)
    step = 1e-5
    distances = [0.4 + k * step for k in range(20001)]  # 0.4 .. 0.6 m, across both edges
    values = [patch.coverage(d, 0.0) for d in distances]
    assert all(b <= a for a, b in zip(values, values[1:]))
    # The half cosine's slope is at most pi / (2 w) = 15.7 per metre, so a 1e-5 m move
    # changes the coverage by at most 1.6e-4: no jump anywhere, including the edges.
    assert max(a - b for a, b in zip(values, values[1:])) <= math.pi / (2 * 0.1) * step * (1 + 1e-6)
    assert values[0] == 1.0 and values[-1] == 0.0


# --- contact points and slip field -------------------------------------------------------------

def test_contact_points_sit_at_half_wheelbase_and_half_track_rotated_by_yaw():
    assert WHEEL_JOINTS == ("front_left", "rear_left", "front_right", "rear_right")
    body = ((0.25, 0.15), (-0.25, 0.15), (0.25, -0.15), (-0.25, -0.15))
    for point, expected in zip(contact_points(0.0, 0.0, 0.0, WIDE), body, strict=True):
        assert point == pytest.approx(expected, abs=1e-15)
    # yaw = pi/2: body forward is world +y, body left is world -x.
    points = contact_points(1.0, 2.0, 0.5 * math.pi, WIDE)
    for (px, py), (f, l) in zip(points, body):
        assert (px, py) == pytest.approx((1.0 - l, 2.0 + f), abs=1e-12)
    yaw = -2.2
    points = contact_points(-3.0, 0.5, yaw, WIDE)
    for (px, py), (f, l) in zip(points, body):
        assert px == pytest.approx(-3.0 + f * math.cos(yaw) - l * math.sin(yaw), abs=1e-12)
        assert py == pytest.approx(0.5 + f * math.sin(yaw) + l * math.cos(yaw), abs=1e-12)


def test_a_patch_under_the_two_left_wheels_slips_only_the_left_side():
    # Left contacts at (+-0.1, 0.1): 0.1 m from the centre, inside 0.12 - 0.01. Right contacts at
    # (+-0.1, -0.1): 0.224 m away, beyond 0.13.
    patch = OilPatch(0.0, 0.1, 0.12, longitudinal=0.6, lateral=0.2, edge_width=0.02)
    slip = SlipField(patches=(patch,)).side_slip(0.0, 0.0, 0.0, 0.0, GEOMETRY)
    assert slip.left == pytest.approx(0.6)
    assert slip.right == 0.0
    # sigma is the mean over four wheels: (0.2 + 0.2 + 0 + 0) / 4.
    assert slip.sigma == pytest.approx(0.1)


def test_a_patch_under_the_front_left_wheel_alone_gives_half_the_left_slip():
    patch = OilPatch(0.1, 0.1, 0.05, longitudinal=0.6, lateral=0.2, edge_width=0.02)
    slip = SlipField(patches=(patch,)).side_slip(0.0, 0.0, 0.0, 0.0, GEOMETRY)
    # Side slip = mean of front and rear wheel: (0.6 + 0) / 2; sigma = 0.2 / 4.
    assert slip.left == pytest.approx(0.3)
    assert slip.right == 0.0
    assert slip.sigma == pytest.approx(0.05)
    # Turned by pi about the origin the rear-right contact, body (-0.1, -0.1), is at world (0.1, 0.1):
    # the same patch now slips the right side only.
    points = contact_points(0.0, 0.0, math.pi, GEOMETRY)
    assert [patch.coverage(px, py) for px, py in points] == [0.0, 0.0, 0.0, 1.0]
    slip = SlipField(patches=(patch,)).side_slip(0.0, 0.0, 0.0, math.pi, GEOMETRY)
    assert slip.left == 0.0
    assert slip.right == pytest.approx(0.3)


def test_lateral_slip_is_the_mean_over_the_four_wheels_plus_the_schedule():
    # Three wheels on different patches with different lateral slip; fourth on bare floor.
    patches = (
        OilPatch(0.1, 0.1, 0.03, longitudinal=0.1, lateral=0.4, edge_width=0.0),
        OilPatch(-0.1, 0.1, 0.03, longitudinal=0.1, lateral=-0.2, edge_width=0.0),
        OilPatch(0.1, -0.1, 0.03, longitudinal=0.1, lateral=0.6, edge_width=0.0),
    )
    schedule = SlipSchedule(steps=(SlipStep(0.0, 0.05, 0.02, 0.03),))
    slip = SlipField(schedule, patches).side_slip(1.0, 0.0, 0.0, 0.0, GEOMETRY)
    assert slip.sigma == pytest.approx(0.03 + (0.4 - 0.2 + 0.6 + 0.0) / 4)
    # Longitudinal: left wheels 0.15, 0.15; right wheels 0.12, 0.02.
    assert slip.left == pytest.approx(0.15)
    assert slip.right == pytest.approx(0.07)


def test_wheel_slip_is_clipped_before_averaging():
    # Schedule 0.5 + patch 0.9 = 1.4 on the two left wheels -> clipped to 0.99 each.
    patch = OilPatch(0.0, 0.1, 0.12, longitudinal=0.9, edge_width=0.02)
    schedule = SlipSchedule(steps=(SlipStep(0.0, 0.5, 0.5),))
    slip = SlipField(schedule, (patch,)).side_slip(0.0, 0.0, 0.0, 0.0, GEOMETRY)
    assert slip.left == pytest.approx(MAX_WHEEL_SLIP)
    assert slip.right == pytest.approx(0.5)


def test_slip_field_without_patches_is_the_schedule():
    schedule = paper_schedule()
    field = SlipField(schedule)
    for t in (0.0, 20.0, 33.3):
        assert field.side_slip(t, 5.0, -3.0, 1.0, GEOMETRY) == schedule.at(t)


# --- validation ------------------------------------------------------------------------------

@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(time=-1.0, left=0.0, right=0.0), "slip step time"),
        (dict(time=math.nan, left=0.0, right=0.0), "slip step time"),
        (dict(time=0.0, left=1.0, right=0.0), "slip step left"),
        (dict(time=0.0, left=math.nan, right=0.0), "slip step left"),
        (dict(time=0.0, left=0.0, right=-1.5), "slip step right"),
        (dict(time=0.0, left=0.0, right=0.0, sigma=1.5), "slip step sigma"),
    ],
)
def test_slip_step_rejects_out_of_range_values(kwargs, field):
    with pytest.raises(ValueError, match=field):
        SlipStep(**kwargs)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(start=-1.0, end=2.0, amplitude=0.05), "perturbation start"),
        (dict(start=3.0, end=3.0, amplitude=0.05), "perturbation end"),
        (dict(start=3.0, end=math.nan, amplitude=0.05), "perturbation end"),
        (dict(start=0.0, end=1.0, amplitude=-0.05), "perturbation amplitude"),
        (dict(start=0.0, end=1.0, amplitude=1.5), "perturbation amplitude"),
        (dict(start=0.0, end=1.0, amplitude=0.05, frequency=-1.0), "perturbation frequency"),
        (dict(start=0.0, end=1.0, amplitude=0.05, frequency=math.inf), "perturbation frequency"),
    ],
)
def test_perturbation_rejects_out_of_range_values(kwargs, field):
    with pytest.raises(ValueError, match=field):
        Perturbation(**kwargs)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(center_x=math.nan), "center_x"),
        (dict(center_y=math.inf), "center_y"),
        (dict(radius=0.0), "radius"),
        (dict(radius=math.nan), "radius"),
        (dict(edge_width=-0.01), "edge_width"),
        (dict(edge_width=1.5), "edge_width"),  # wider than the patch's diameter (2 * 0.5)
        (dict(longitudinal=1.0), "longitudinal"),
        (dict(longitudinal=-1.1), "longitudinal"),
        (dict(lateral=1.2), "lateral"),
    ],
)
def test_oil_patch_rejects_out_of_range_values(kwargs, field):
    base = dict(center_x=0.0, center_y=0.0, radius=0.5, longitudinal=0.5)
    with pytest.raises(ValueError, match=field):
        OilPatch(**{**base, **kwargs})


def test_schedule_rejects_steps_out_of_time_order():
    with pytest.raises(ValueError, match="time order"):
        SlipSchedule(steps=(SlipStep(5.0, 0.1, 0.1), SlipStep(2.0, 0.2, 0.2)))
