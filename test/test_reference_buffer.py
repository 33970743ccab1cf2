"""core/reference_buffer.py: the reference at an odometry stamp."""

import math

import pytest

from wmr_slip_control.core.reference_buffer import RatesBuffer, ReferenceBuffer, interpolate
from wmr_slip_control.core.trajectories import ReferenceRates, ReferenceSample, TrajectorySpec

MS = 1_000_000


def test_a_held_stamp_gives_its_sample_exactly():
    buffer = ReferenceBuffer(10, 0)
    sample = ReferenceSample(1.0, 2.0, 0.3, 1.8, 1.2)
    buffer.put(10 * MS, sample)
    assert buffer.at(10 * MS) is sample and buffer.exact(10 * MS) is sample
    assert buffer.exact(11 * MS) is None


def test_between_two_stamps_the_sample_is_interpolated():
    buffer = ReferenceBuffer(10, 0)
    buffer.put(0, ReferenceSample(0.0, 0.0, 0.0, 1.0, 0.0))
    buffer.put(10 * MS, ReferenceSample(1.0, 2.0, 0.2, 2.0, 1.0))
    assert buffer.at(2 * MS) == pytest.approx((0.2, 0.4, 0.04, 1.2, 0.2), abs=1e-15)


def test_yaw_is_interpolated_along_the_shorter_arc():
    # From 3.0 to -3.0 rad the short way crosses pi: half way is pi (or -pi), not 0.
    mid = interpolate(ReferenceSample(0, 0, 3.0, 0, 0), ReferenceSample(0, 0, -3.0, 0, 0), 0.5)
    assert abs(abs(mid.yaw) - math.pi) < 1e-12


def test_on_a_circle_interpolating_100_hz_samples_is_accurate_to_v_omega_dt_squared():
    circle = TrajectorySpec(kind="circle", speed=1.8, yaw_rate=1.2).build()
    buffer = ReferenceBuffer(1000, 0)
    for k in range(200):
        buffer.put(k * 10 * MS, circle.sample(k * 0.01))
    for t_ms in (3, 517, 1234, 1985):
        got, want = buffer.at(t_ms * MS), circle.sample(t_ms / 1000)
        assert math.hypot(got.x - want.x, got.y - want.y) < 1.8 * 1.2 * 0.01**2
        assert abs(got.yaw - want.yaw) < 1e-12  # yaw is linear in t on a circle


def test_after_the_newest_it_holds_within_the_bound_and_before_the_oldest_there_is_nothing():
    buffer = ReferenceBuffer(10, 15 * MS)
    newest = ReferenceSample(1.0, 0.0, 0.0, 1.0, 0.0)
    buffer.put(0, ReferenceSample(0.0, 0.0, 0.0, 1.0, 0.0))
    buffer.put(10 * MS, newest)
    assert buffer.at(25 * MS) is newest
    assert buffer.at(26 * MS) is None
    assert buffer.at(-1) is None


def test_the_oldest_sample_is_forgotten_beyond_the_capacity_and_out_of_order_puts_are_sorted():
    buffer = ReferenceBuffer(3, 0)
    for stamp in (30, 10, 20, 40):
        buffer.put(stamp * MS, ReferenceSample(stamp, 0.0, 0.0, 0.0, 0.0))
    assert len(buffer) == 3
    assert buffer.at(10 * MS) is None
    assert buffer.at(25 * MS).x == pytest.approx(25.0)
    buffer.put(30 * MS, ReferenceSample(-1.0, 0.0, 0.0, 0.0, 0.0))
    assert buffer.exact(30 * MS).x == -1.0 and len(buffer) == 3


def test_rates_are_held_exactly_interpolated_linearly_and_held_after_the_newest():
    buffer = RatesBuffer(4, max_hold_ns=20)
    buffer.put(0, ReferenceRates(0.0, 1.0))
    buffer.put(100, ReferenceRates(1.0, -1.0))
    assert buffer.exact(100) == ReferenceRates(1.0, -1.0) and buffer.exact(50) is None
    assert buffer.at(25) == ReferenceRates(0.25, 0.5)
    assert buffer.at(120) == ReferenceRates(1.0, -1.0) and buffer.at(121) is None
