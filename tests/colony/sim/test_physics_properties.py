"""Property tests of the step rule over random worlds, poses and actions."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from colony import RobotSpec, Swarm, World, random_poses

SPEC = RobotSpec(max_wheel_speed=4.0, dt=0.2, max_range=6.0)


@st.composite
def scenarios(draw):
    rows = draw(st.integers(4, 12))
    cols = draw(st.integers(4, 12))
    grid = draw(arrays(np.bool_, (rows, cols), elements=st.booleans()))
    grid[1, 1] = False
    world = World(grid)
    seed = draw(st.integers(0, 2**32 - 1))
    n = draw(st.integers(1, 12))
    steps = draw(st.integers(1, 15))
    return world, seed, n, steps


def cells_on_segment(world, a, b, samples=400):
    t = np.linspace(0.0, 1.0, samples)[:, None]
    points = a[None, :] + t * (b - a)[None, :]
    return world.is_free(points[:, 0], points[:, 1])


@settings(max_examples=60, deadline=None)
@given(scenarios())
def test_robots_stay_free_inside_and_never_cross_solid(scenario):
    world, seed, n, steps = scenario
    rng = np.random.default_rng(seed)
    swarm = Swarm(world, random_poses(world, n, rng), SPEC)
    for _ in range(steps):
        before = swarm.poses.copy()
        actions = rng.uniform(-6.0, 6.0, size=(n, 2))  # beyond the limit on purpose
        travelled = swarm.step(actions)
        after = swarm.poses
        assert world.is_free(after[:, 0], after[:, 1]).all()
        assert ((after[:, 0] > 0) & (after[:, 0] < world.width)).all()
        assert ((after[:, 1] > 0) & (after[:, 1] < world.height)).all()
        assert (travelled >= 0).all()
        assert (travelled <= SPEC.max_step + 1e-12).all()
        chord = np.hypot(*(after[:, :2] - before[:, :2]).T)
        assert (chord <= travelled + 1e-12).all()
        for i in range(n):
            assert cells_on_segment(world, before[i, :2], after[i, :2]).all()


@settings(max_examples=60, deadline=None)
@given(scenarios())
def test_readings_end_at_the_first_solid_cell(scenario):
    world, seed, n, _ = scenario
    rng = np.random.default_rng(seed)
    swarm = Swarm(world, random_poses(world, n, rng), SPEC)
    readings = swarm.sense().astype(np.float64)
    assert ((readings >= 0) & (readings <= SPEC.max_range)).all()
    poses = swarm.poses
    angles = poses[:, 2:3] + SPEC.sensor_angles[None, :]
    for i in range(n):
        for k in range(SPEC.num_sensors):
            direction = np.array([np.cos(angles[i, k]), np.sin(angles[i, k])])
            origin = poses[i, :2]
            r = readings[i, k]
            # Everything short of the reading is free ...
            assert cells_on_segment(world, origin, origin + direction * max(r - 1e-4, 0.0)).all()
            # ... and, unless capped, just beyond it lies a solid cell.
            if r < SPEC.max_range - 1e-4:
                tip = origin + direction * (r + 1e-4)
                near = tip[None, :] + 2e-4 * np.array([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1]])
                assert not world.is_free(near[:, 0], near[:, 1]).all()


@settings(max_examples=40, deadline=None)
@given(scenarios())
def test_interacting_discs_never_come_to_overlap(scenario):
    world, seed, n, steps = scenario
    spec = RobotSpec(max_wheel_speed=4.0, dt=0.2, max_range=6.0, radius=0.2)
    rng = np.random.default_rng(seed)
    try:
        poses = random_poses(world, n, rng, min_separation=2 * spec.radius)
    except ValueError:
        return  # no room for that many discs in this world
    swarm = Swarm(world, poses, spec, interact=True)
    for _ in range(steps):
        swarm.step(rng.uniform(-6.0, 6.0, size=(n, 2)))
        p = swarm.poses[:, :2]
        gaps = np.hypot(*(p[:, None] - p[None, :]).transpose(2, 0, 1))
        np.fill_diagonal(gaps, np.inf)
        assert gaps.min() >= 2 * spec.radius - 1e-12
        assert world.is_free(p[:, 0], p[:, 1]).all()
