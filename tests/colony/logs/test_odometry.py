"""Dead reckoning from wheel odometry: arcs, turns in place, gaps and restarts."""

import numpy as np
import pytest

from colony.logs.odometry import DeadReckoning, OdomStart


def _reckoning(robots=1):
    # 100 mm a world unit, wheels 0.5 units apart, top speed 2 units/s (200 mm/s).
    return DeadReckoning(robots, wheel_base=0.5, mm_per_unit=100.0, max_speed_mm_s=200.0)


def test_equal_wheels_drive_straight_ahead_in_the_odom_frame():
    reckoning = _reckoning()
    for k in range(11):
        pose = reckoning.update(np.array([[10.0 * k, 10.0 * k]]), 0.1 * k)
    np.testing.assert_allclose(pose, [[1.0, 0.0, 0.0]], atol=1e-12)  # 100 mm = 1 unit along +x


def test_opposite_wheels_turn_in_place_counter_clockwise_when_the_right_wheel_leads():
    reckoning = _reckoning()
    quarter_mm = np.pi / 2 * 0.25 * 100.0  # each wheel's arc for a quarter turn about the centre
    reckoning.update(np.array([[0.0, 0.0]]), 0.0)
    pose = reckoning.update(np.array([[-quarter_mm, quarter_mm]]), 1.0)
    np.testing.assert_allclose(pose, [[0.0, 0.0, np.pi / 2]], atol=1e-12)


@pytest.mark.parametrize("turns, end", [(0.25, (2.0, 2.0)), (0.5, (0.0, 4.0)), (0.75, (-2.0, 2.0))])
def test_a_constant_arc_ends_where_the_circle_says(turns, end):
    reckoning = _reckoning()
    radius, steps = 2.0, 400  # units; an arc to the left about (0, 2), in small steps
    left, right = ((radius - 0.25) * 2 * np.pi * turns * 100.0, (radius + 0.25) * 2 * np.pi * turns * 100.0)
    for k in range(steps + 1):
        pose = reckoning.update(np.array([[left * k / steps, right * k / steps]]), 0.05 * k)
    np.testing.assert_allclose(pose[0, :2], end, atol=1e-4)
    assert np.isclose(np.angle(np.exp(1j * (pose[0, 2] - 2 * np.pi * turns))), 0.0, atol=1e-9)


def test_the_heading_stays_within_minus_pi_and_pi_over_many_turns():
    reckoning = _reckoning()
    turn_mm = np.pi * 0.25 * 100.0  # each wheel's arc for half a turn in place
    headings = [reckoning.update(np.array([[-turn_mm * k / 3, turn_mm * k / 3]]), 0.5 * k)[0, 2] for k in range(40)]
    assert all(-np.pi <= h < np.pi for h in headings)
    np.testing.assert_allclose(np.cos(headings), np.cos(np.pi / 3 * np.arange(40)), atol=1e-9)


def test_one_robots_missing_reading_does_not_hold_the_others_back():
    reckoning = _reckoning(2)
    reckoning.update(np.array([[0.0, 0.0], [0.0, 0.0]]), 0.0)
    pose = reckoning.update(np.array([[20.0, 20.0], [np.nan, 1.0]]), 0.1)
    np.testing.assert_allclose(pose, [[0.2, 0.0, 0.0], [0.0, 0.0, 0.0]], atol=1e-12)


def test_a_gap_in_the_readings_brings_its_travel_with_the_next_one():
    reckoning = _reckoning()
    reckoning.update(np.array([[0.0, 0.0]]), 0.0)
    assert (reckoning.update(np.array([[np.nan, np.nan]]), 0.1) == 0).all()
    pose = reckoning.update(np.array([[30.0, 30.0]]), 0.2)  # 30 mm in 0.2 s: drivable
    np.testing.assert_allclose(pose, [[0.3, 0.0, 0.0]], atol=1e-12)


def test_nothing_moves_before_the_first_reading_and_a_restart_of_the_odometry_moves_nothing():
    reckoning = _reckoning(2)
    first = reckoning.update(np.array([[5000.0, 5000.0], [np.nan, np.nan]]), 0.0)
    np.testing.assert_array_equal(first, np.zeros((2, 3)))  # the first reading is the odom frame's origin
    reckoning.update(np.array([[5010.0, 5010.0], [0.0, 0.0]]), 0.02)
    # Robot 0 reboots: its odometry counts from zero again, a jump no robot drives in 20 ms.
    pose = reckoning.update(np.array([[2.0, 2.0], [4.0, 4.0]]), 0.04)
    np.testing.assert_allclose(pose[0], [0.1, 0.0, 0.0], atol=1e-12)  # the 10 mm before it, nothing of the jump
    np.testing.assert_allclose(pose[1], [0.04, 0.0, 0.0], atol=1e-12)
    pose = reckoning.update(np.array([[6.0, 6.0], [4.0, 4.0]]), 0.06)  # and from the new count on it moves again
    np.testing.assert_allclose(pose[0], [0.14, 0.0, 0.0], atol=1e-12)


@pytest.mark.parametrize("elapsed_s", [0.02, 1.0])
def test_the_largest_drivable_step_counts_and_just_beyond_it_does_not(elapsed_s):
    limit_mm = 2 * 200.0 * (elapsed_s + 0.1)  # twice top speed over the time since, plus the slack
    now_s = 1.8e9  # host clock times, s since the epoch
    for travel, moved in ((limit_mm - 1e-3, True), (limit_mm + 1e-3, False)):
        reckoning = _reckoning()
        reckoning.update(np.array([[0.0, 0.0]]), now_s)
        pose = reckoning.update(np.array([[travel, travel]]), now_s + elapsed_s)
        assert bool(pose[0, 0] > 0) is moved


def test_an_odom_frame_is_placed_at_a_first_reading_taken_standing_still_and_once():
    nan = [np.nan, np.nan]
    start = OdomStart(np.array([True, True, True, False]))
    # Step 0: robots 0 and 3 read (3's start is not known); 1 and 2 have no odometry yet.
    assert start.placed(np.array([[0, 0], nan, nan, [0, 0]])) == (0,)
    start.commanded(np.array([[1, 1], [0, 0], [0.0, -0.5], [1, 1]]))  # robot 2 is told to turn
    assert start.placed(np.array([[3, 3], [7, 7], [1, -1], [3, 3]])) == (1,)  # a first reading counts from boot
    start.commanded(np.array([[0, 0], [np.nan, np.nan], [0, 0], [0, 0]]))
    assert start.placed(np.array([[3, 3], [7, 7], [1, -1], [3, 3]])) == ()  # each robot once, at its first
    assert start.refused.tolist() == [False, False, True, False]
    later = OdomStart(np.array([True, True]))
    later.commanded(np.array([[np.nan, np.nan], [0.3, 0.3]]))  # a speed not known may have moved it
    later.commanded(np.zeros((2, 2)))  # standing still since does not bring it back
    assert later.placed(np.array([[0.0, 0.0], [0.0, 0.0]])) == () and later.refused.tolist() == [True, True]
