"""Motion of the batched core against closed-form differential-drive results."""

import math

import numpy as np
import pytest

from colony import ActionError, ConfigError, RobotSpec, Swarm, World, make_world

SPEC = RobotSpec(wheel_base=0.5, max_wheel_speed=2.0, dt=0.1)


def open_world(size=60):
    return make_world("empty", size)


def run(swarm, actions, steps):
    total = np.zeros(swarm.num_robots)
    for _ in range(steps):
        total += swarm.step(actions)
    return total


def test_straight_line():
    swarm = Swarm(open_world(), np.array([[10.0, 10.0, 0.3]]), SPEC)
    total = run(swarm, np.array([[1.5, 1.5]]), 20)
    x, y, heading = swarm.poses[0]
    assert x == pytest.approx(10.0 + 1.5 * 2.0 * math.cos(0.3), abs=1e-12)
    assert y == pytest.approx(10.0 + 1.5 * 2.0 * math.sin(0.3), abs=1e-12)
    assert heading == pytest.approx(0.3, abs=1e-15)
    assert total[0] == pytest.approx(3.0, abs=1e-12)


def test_rotation_in_place():
    swarm = Swarm(open_world(), np.array([[10.0, 10.0, 0.0]]), SPEC)
    total = run(swarm, np.array([[-1.0, 1.0]]), 5)
    omega = 2.0 / SPEC.wheel_base  # (right - left) / wheel_base
    assert swarm.poses[0, :2] == pytest.approx([10.0, 10.0], abs=1e-12)
    assert swarm.poses[0, 2] == pytest.approx(math.remainder(omega * 0.5, 2 * math.pi), abs=1e-12)
    assert total[0] == 0.0


@pytest.mark.parametrize(("left", "right", "theta0"), [(0.5, 1.0, 0.0), (1.8, -0.4, 2.0), (-1.0, -0.2, -1.0)])
def test_arc_matches_closed_form(left, right, theta0):
    x0, y0 = 30.0, 30.0
    swarm = Swarm(open_world(), np.array([[x0, y0, theta0]]), SPEC)
    steps = 37
    total = run(swarm, np.array([[left, right]]), steps)
    v = (left + right) / 2
    omega = (right - left) / SPEC.wheel_base
    t = steps * SPEC.dt
    radius = v / omega
    x = x0 + radius * (math.sin(theta0 + omega * t) - math.sin(theta0))
    y = y0 - radius * (math.cos(theta0 + omega * t) - math.cos(theta0))
    assert swarm.poses[0, 0] == pytest.approx(x, abs=1e-9)
    assert swarm.poses[0, 1] == pytest.approx(y, abs=1e-9)
    assert swarm.poses[0, 2] == pytest.approx(math.remainder(theta0 + omega * t, 2 * math.pi), abs=1e-9)
    assert total[0] == pytest.approx(abs(v) * t, abs=1e-9)


def test_speeds_are_clipped_to_the_maximum():
    swarm = Swarm(open_world(), np.array([[10.0, 10.0, 0.0]]), SPEC)
    travelled = swarm.step(np.array([[50.0, 50.0]]))
    assert travelled[0] == pytest.approx(SPEC.max_step)
    assert swarm.poses[0, 0] == pytest.approx(10.0 + SPEC.max_step)


def test_move_into_a_solid_cell_is_refused_but_heading_turns():
    world = World.from_text("#####\n#...#\n#####\n")
    # Facing the east wall (x = 4) from 0.1 away; a forward step would end inside it.
    swarm = Swarm(world, np.array([[3.9, 1.5, 0.0]]), SPEC)
    travelled = swarm.step(np.array([[1.0, 1.4]]))
    assert travelled[0] == 0.0
    assert swarm.poses[0, :2] == pytest.approx([3.9, 1.5])
    assert swarm.poses[0, 2] == pytest.approx(0.4 / SPEC.wheel_base * SPEC.dt)


def test_segment_through_a_corner_is_refused():
    # Solid cells at (ix=2, iy=1) and (ix=1, iy=2) touch at corner (2, 2).
    world = World.from_text("#####\n#...#\n##..#\n#.#.#\n#####\n")
    start = np.array([[1.95, 1.95, math.pi / 4]])
    swarm = Swarm(world, start, SPEC)
    assert world.is_free(np.array([2.05]), np.array([2.05]))[0]
    travelled = swarm.step(np.array([[1.5, 1.5]]))
    assert travelled[0] == 0.0
    assert swarm.poses[0, :2] == pytest.approx([1.95, 1.95])


def test_robots_are_independent_in_a_batch():
    world = make_world("maze", 30, seed=2)
    rng = np.random.default_rng(1)
    from colony import random_poses

    poses = random_poses(world, 50, rng)
    actions = rng.uniform(-2, 2, size=(50, 2))
    batch = Swarm(world, poses, SPEC)
    batch.step(actions)
    for i in range(0, 50, 7):
        single = Swarm(world, poses[i : i + 1], SPEC)
        single.step(actions[i : i + 1])
        np.testing.assert_array_equal(single.poses[0], batch.poses[i])


def test_configuration_that_could_tunnel_is_refused():
    with pytest.raises(ConfigError, match="shorter than a cell"):
        Swarm(open_world(), np.array([[5.0, 5.0, 0.0]]), RobotSpec(max_wheel_speed=10.0, dt=0.1))


def test_bad_actions_raise():
    swarm = Swarm(open_world(), np.array([[5.0, 5.0, 0.0]] * 2), SPEC)
    with pytest.raises(ActionError, match=r"shape \(2, 2\)"):
        swarm.step(np.zeros((3, 2)))
    with pytest.raises(ActionError, match=r"actions\[1\]"):
        swarm.step(np.array([[0.0, 0.0], [np.nan, 1.0]]))


def test_poses_must_be_in_free_cells():
    with pytest.raises(ConfigError, match="solid cell"):
        Swarm(open_world(), np.array([[0.5, 5.0, 0.0]]), SPEC)
    with pytest.raises(ConfigError, match=r"shape \(N, 3\)"):
        Swarm(open_world(), np.zeros((2, 2)), SPEC)


def test_interacting_discs_block_each_other():
    spec = RobotSpec(radius=0.3)
    world = open_world(20)
    poses = np.array([[5.0, 5.0, 0.0], [5.7, 5.0, math.pi]])
    swarm = Swarm(world, poses, spec, interact=True)
    # Head-on: both moving 0.2 would leave 0.3 apart < 0.6, so both stay.
    travelled = swarm.step(np.array([[2.0, 2.0], [2.0, 2.0]]))
    assert travelled.tolist() == [0.0, 0.0]
    # They see each other: centre ray of robot 0 hits robot 1's disc at 0.7 - 0.3.
    readings = swarm.sense()
    assert readings[0, 3] == pytest.approx(0.4, abs=1e-6)
    # Moving apart is allowed.
    swarm.step(np.array([[-2.0, -2.0], [-2.0, -2.0]]))
    assert swarm.poses[0, 0] == pytest.approx(4.8) and swarm.poses[1, 0] == pytest.approx(5.9)
    # Without interaction the same robots pass through each other and do not see each other.
    ghost = Swarm(world, poses, spec)
    assert ghost.step(np.array([[2.0, 2.0], [2.0, 2.0]])).tolist() == [pytest.approx(0.2)] * 2
    assert ghost.sense()[0, 3] == pytest.approx(spec.max_range)


def test_swarm_refuses_what_is_not_numbers():
    world = make_world("empty", 10)
    with pytest.raises(ConfigError, match="poses must be numbers"):
        Swarm(world, [["a", "b", "c"]], SPEC)
    with pytest.raises(ConfigError, match="poses must be numbers"):
        Swarm(world, np.array([["5", "5", "0"]]), SPEC)
    swarm = Swarm(world, np.array([[5.0, 5.0, 0.0]]), SPEC)
    for bad in (np.array([["1", "2"]]), [[1 + 1j, 0]], [[None, 0.0]]):
        with pytest.raises(ActionError, match="actions must be numbers"):
            swarm.step(bad)


def test_interacting_swarm_refuses_overlapping_discs():
    world = make_world("empty", 10)
    poses = np.array([[5.0, 5.0, 0.0], [2.0, 2.0, 0.0], [5.1, 5.0, 1.0]])
    with pytest.raises(ConfigError, match=r"robot 0 and robot 2 are 0.1 apart, closer than two radii"):
        Swarm(world, poses, SPEC, interact=True)
    Swarm(world, poses, SPEC)  # discs that do not interact may share a spot
    swarm = Swarm(world, poses[:2], SPEC, interact=True)
    with pytest.raises(ConfigError, match="closer than two radii"):
        swarm.set_poses(np.array([[5.0, 5.0, 0.0], [5.0, 5.2, 0.0]]))
