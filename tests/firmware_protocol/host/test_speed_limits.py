"""The host's speed limiter (speed_limits.SpeedLimiter) on its own: the max speed, the ramp, zero for robots not driven."""

import numpy as np

from firmware_protocol.host.speed_limits import SpeedLimiter

YES, NO = np.array([True]), np.array([False])


def test_a_robot_driven_from_the_first_call_ramps_up_from_zero():
    limiter = SpeedLimiter(1, max_speed_mm_s=300, ramp_mm_s_per_ms=20)
    speeds, cut = limiter.limit(np.array([[250.0, -250.0]]), driven=YES, from_zero=NO, interval_ms=5)
    np.testing.assert_array_equal(speeds, [[100.0, -100.0]])
    assert cut == 1


def test_a_sub_millisecond_interval_allows_only_its_share_of_the_ramp():
    limiter = SpeedLimiter(1, max_speed_mm_s=300, ramp_mm_s_per_ms=20)
    speeds, _ = limiter.limit(np.array([[50.0, 50.0]]), driven=YES, from_zero=NO, interval_ms=0.5)
    np.testing.assert_array_equal(speeds, [[10.0, 10.0]])
    speeds, _ = limiter.limit(np.array([[50.0, 50.0]]), driven=YES, from_zero=NO, interval_ms=0.0)
    np.testing.assert_array_equal(speeds, [[10.0, 10.0]])  # no time, no change
    speeds, _ = limiter.limit(np.array([[50.0, 50.0]]), driven=YES, from_zero=NO, interval_ms=-3.0)
    np.testing.assert_array_equal(speeds, [[10.0, 10.0]])  # a clock step back allows nothing either


def test_robots_not_driven_get_exactly_zero_and_are_not_counted_as_cut():
    limiter = SpeedLimiter(2, max_speed_mm_s=300, ramp_mm_s_per_ms=20)
    driven = np.array([True, False])
    speeds, cut = limiter.limit(np.array([[40.0, 40.0], [40.0, -40.0]]), driven=driven, from_zero=np.zeros(2, bool), interval_ms=20)
    np.testing.assert_array_equal(speeds, [[40.0, 40.0], [0.0, 0.0]])
    assert cut == 0
    # Driven again (released but not confirmed: from zero) it ramps up from zero.
    speeds, _ = limiter.limit(np.array([[40.0, 40.0], [500.0, 500.0]]), driven=np.ones(2, bool), from_zero=np.array([False, True]), interval_ms=20)
    np.testing.assert_array_equal(speeds, [[40.0, 40.0], [300.0, 300.0]])
