"""Each part of the robot model measured through the Swarm and the envs, against closed forms and the ideal core."""

import math

import numpy as np
import pytest

import colony
from colony import RobotSpec, Swarm, make_world
from colony.controllers import RuleController
from colony.errors import ConfigError
from colony.sim import model_kernels
from colony.sim.robot_model import RobotModel, preset

SPEC = RobotSpec()
SIZE = 40
WORLD = make_world("empty", SIZE)
MIDDLE = SPEC.num_sensors // 2  # the sensor that looks along the heading


def drive(model, commands, start=(10.5, 20.5, 0.0), rng=None):
    """(T, 3) poses and (T,) distances of one robot in open space under (T, 2) commands."""
    swarm = Swarm(WORLD, np.array([start]), robot_model=model, rng=rng)
    poses, travelled = [], []
    for command in commands:
        travelled.append(swarm.step(np.array([command]))[0])
        poses.append(swarm.poses[0].copy())
    return np.array(poses), np.array(travelled)


def steady(left, right, steps=30):
    return np.tile([left, right], (steps, 1)).astype(np.float64)


def test_a_gain_of_a_half_halves_the_distance():
    _, ideal = drive(None, steady(1.5, 1.5))
    _, half = drive(RobotModel(wheel_gain=0.5), steady(1.5, 1.5))
    assert half.sum() == pytest.approx(ideal.sum() / 2, rel=1e-12) and ideal.sum() == pytest.approx(4.5)


def test_latency_of_two_cycles_delays_the_motion_exactly_two_steps():
    commands = np.random.default_rng(1).uniform(-2, 2, (25, 2))
    ideal_poses, ideal = drive(None, commands)
    late_poses, late = drive(RobotModel(latency_cycles=2), commands)
    assert (late[:2] == 0).all() and (late_poses[:2, :2] == [10.5, 20.5]).all()
    assert late[2:] == pytest.approx(ideal[:-2], abs=1e-12)
    assert late_poses[2:] == pytest.approx(ideal_poses[:-2], abs=1e-9)


def test_a_latency_stated_at_another_period_runs_converted_to_the_swarms_step():
    commands = np.random.default_rng(2).uniform(-2, 2, (60, 2))
    fine = RobotSpec(dt=0.02)

    def run(model, spec):
        swarm = Swarm(WORLD, np.array([(10.5, 20.5, 0.0)]), spec, robot_model=model)
        return np.array([swarm.step(np.array([c]))[0] for c in commands]), swarm.robot_models[0]

    stated, converted = run(RobotModel(latency_cycles=1, period_s=0.1, wheel_gain=0.9), fine)
    counted, _ = run(RobotModel(latency_cycles=5, wheel_gain=0.9), fine)  # the same latency, counted in 0.02 s steps
    assert converted.latency_cycles == 5 and (stated[:5] == 0).all() and stated[5] > 0
    assert np.array_equal(stated, counted)
    same, _ = run(RobotModel(latency_cycles=1, period_s=0.1, wheel_gain=0.9), SPEC)  # at its own period: as stated
    assert np.array_equal(same, run(RobotModel(latency_cycles=1, wheel_gain=0.9), SPEC)[0])
    with pytest.raises(ConfigError, match="cycles of 0.1 s, but it runs in steps of 0.03 s"):
        Swarm(WORLD, np.array([(10.5, 20.5, 0.0)]), RobotSpec(dt=0.03),
              robot_model=RobotModel(latency_cycles=1, period_s=0.1))
    with pytest.raises(ConfigError, match="cycles of 0.02 s, but it runs in steps of 0.03 s"):
        colony.parallel_env(num_robots=2, robot_model=RobotModel(latency_cycles=1, period_s=0.02),
                            robot=RobotSpec(dt=0.03))


def test_a_lagging_wheel_follows_the_first_order_response():
    tau = 0.3
    _, travelled = drive(RobotModel(lag_s=tau), steady(1.0, 1.0))
    t = SPEC.dt * np.arange(1, 31)
    assert travelled == pytest.approx((1.0 - np.exp(-t / tau)) * SPEC.dt, abs=1e-12)


def test_the_dead_band_stills_small_commands_only():
    model = RobotModel(dead_band_wu_s=0.15)
    assert drive(model, steady(0.1, -0.14))[1].sum() == 0.0
    assert drive(model, steady(0.2, 0.2))[1] == pytest.approx(np.full(30, 0.02), abs=1e-15)
    assert drive(model, steady(0.15, 0.15))[1] == pytest.approx(np.full(30, 0.015), abs=1e-15)  # at the band: moves
    drift = drive(RobotModel(wheel_offset_wu_s=0.1), steady(0.0, 0.0, 3))[1]  # no band: the offset acts on 0
    assert drift == pytest.approx(np.full(3, 0.01), abs=1e-15)


def test_an_offset_on_one_wheel_turns_a_straight_command():
    poses, _ = drive(RobotModel(wheel_offset_wu_s=(0.1, 0.0)), steady(1.0, 1.0, 5))
    # omega = (right - left) / wheel_base = -0.1 / 0.5 per second
    assert poses[:, 2] == pytest.approx(-0.2 * SPEC.dt * np.arange(1, 6), abs=1e-12)


def test_the_speed_limit_clips_each_wheel():
    _, travelled = drive(RobotModel(speed_limit_wu_s=(1.0, 0.5)), steady(2.0, 2.0, 3))
    assert travelled == pytest.approx(np.full(3, 0.75 * SPEC.dt), abs=1e-12)


def test_the_effective_wheel_base_slows_turning():
    poses, _ = drive(RobotModel(wheel_base_wu=1.0), steady(-1.0, 1.0, 4))
    assert poses[:, 2] == pytest.approx(2.0 / 1.0 * SPEC.dt * np.arange(1, 5), abs=1e-12)
    assert (poses[:, :2] == pytest.approx(np.array([[10.5, 20.5]] * 4), abs=1e-12))


def facing_wall(distances, model=None, rng=None):
    """A swarm of robots each ``distances[i]`` from the east wall, facing it (no interaction)."""
    d = np.asarray(distances, dtype=np.float64)
    poses = np.column_stack([(SIZE - 1) - d, np.linspace(2.5, SIZE - 2.5, len(d)), np.zeros(len(d))])
    return Swarm(WORLD, poses, robot_model=model, rng=rng)


def test_readings_follow_the_response_curve():
    model = RobotModel(response_distance_wu=(0.0, 1.0, 3.0, 5.0), response_reading_wu=(0.5, 1.0, 2.0, 2.5))
    d = np.linspace(0.05, 6.0, 60)
    true = facing_wall(d).sense()
    read = facing_wall(d, model).sense()
    assert read == pytest.approx(np.interp(true.astype(np.float64), model.response_distance_wu,
                                           model.response_reading_wu), abs=1e-6)
    assert read.dtype == np.float32
    short = RobotModel(response_distance_wu=(1.0, 2.0, 3.0), response_reading_wu=(1.5, 2.0, 2.2))
    ends = facing_wall([0.4, 0.9, 1.5, 3.5, 4.5], short).sense()[:, MIDDLE]
    assert ends.tolist() == pytest.approx([1.5, 1.5, 1.75, 2.2, 2.2], abs=1e-6)  # flat beyond both ends


def test_the_dead_zone_reads_as_its_edge_and_the_ceiling_as_nothing_seen():
    model = RobotModel(dead_zone_wu=0.3, ceiling_wu=2.0)
    d = np.array([0.1, 0.2, 0.5, 1.9, 2.1, 3.0])
    read = facing_wall(d, model).sense()[:, MIDDLE]
    assert read.tolist() == pytest.approx([0.3, 0.3, 0.5, 1.9, SPEC.max_range, SPEC.max_range], abs=1e-6)


def test_noise_has_the_model_s_spread_and_no_bias():
    sd = 0.1
    swarm = facing_wall(np.full(2000, 2.5), RobotModel(noise_sd_wu=sd), rng=np.random.default_rng(3))
    true = facing_wall(np.full(2000, 2.5)).sense()
    errors = np.concatenate([swarm.sense() - true for _ in range(3)]).ravel()
    n = errors.size
    assert abs(errors.mean()) < 4 * sd / math.sqrt(n)
    assert abs(errors.std() / sd - 1) < 0.03
    beyond = (np.abs(errors) > 2 * sd).mean()  # Gaussian tails: 4.55% beyond two standard deviations
    assert abs(beyond - 0.0455) < 4 * math.sqrt(0.0455 * 0.9545 / n)
    assert np.corrcoef(errors[:-1], errors[1:])[0, 1] < 0.03  # neighbouring readings independent


def test_dropouts_come_at_their_rate_and_read_nothing_seen():
    p = 0.2
    swarm = facing_wall(np.full(1000, 2.5), RobotModel(dropout_probability=p), rng=np.random.default_rng(9))
    true = facing_wall(np.full(1000, 2.5)).sense()
    readings = np.stack([swarm.sense() for _ in range(4)])
    lost = readings == SPEC.max_range
    rate, n = lost.mean(), lost.size
    assert abs(rate - p) < 4 * math.sqrt(p * (1 - p) / n)
    assert (readings[~lost] == np.broadcast_to(true, readings.shape)[~lost]).all()
    assert not (lost[0] == lost[1]).all()  # each sensing draws afresh


def test_noise_and_dropouts_are_drawn_independently():
    sd, p = 0.1, 0.3
    swarm = facing_wall(np.full(1000, 2.5), RobotModel(noise_sd_wu=sd, dropout_probability=p),
                        rng=np.random.default_rng(12))
    true = facing_wall(np.full(1000, 2.5)).sense()
    readings = np.stack([swarm.sense() for _ in range(3)])
    kept = readings != SPEC.max_range
    errors = (readings - true)[kept]
    assert abs(kept.mean() - (1 - p)) < 0.02
    assert abs(errors.mean()) < 4 * sd / math.sqrt(errors.size) and abs(errors.std() / sd - 1) < 0.04


def test_a_noisy_model_needs_a_generator():
    with pytest.raises(ConfigError, match="seeded numpy.random.Generator"):
        facing_wall([1.0], RobotModel(noise_sd_wu=0.1))
    with pytest.raises(ConfigError, match="sequence of 2"):
        facing_wall([1.0, 2.0], [preset("worn")] * 3)


def test_each_robot_runs_its_own_model():
    models = [preset("worn").replace(noise_sd_wu=0.0), RobotModel(wheel_gain=0.5), RobotModel(),
              preset("ir-sensors").replace(noise_sd_wu=0.0, dropout_probability=0.0)]
    world = make_world("maze", 30, seed=2)
    poses = colony.random_poses(world, 4, np.random.default_rng(0))
    rule = RuleController()
    together = Swarm(world, poses, robot_model=models)
    alone = [Swarm(world, poses[i:i + 1], robot_model=models[i]) for i in range(4)]
    for _ in range(100):
        together.step(rule.act(together.sense()))
        for swarm in alone:
            swarm.step(rule.act(swarm.sense()))
    assert np.array_equal(together.poses, np.concatenate([s.poses for s in alone]))
    assert together.robot_models == tuple(models)


def test_the_ideal_model_is_bit_identical_to_no_model():
    world = make_world("maze", 40, seed=5)
    poses = colony.random_poses(world, 50, np.random.default_rng(1))
    actions = np.random.default_rng(2).uniform(-2.5, 2.5, (80, 50, 2))
    runs = []
    for model in (None, RobotModel.ideal(), [RobotModel(name=str(i)) for i in range(50)]):
        swarm = Swarm(world, poses, robot_model=model, interact=True)
        seen = [(swarm.sense(), swarm.step(a), swarm.poses.copy()) for a in actions]
        runs.append(seen)
        assert swarm.model_state is None
    for other in runs[1:]:
        assert all(np.array_equal(a, b) for x, y in zip(runs[0], other) for a, b in zip(x, y))


def test_the_env_with_the_ideal_model_is_bit_identical_and_draws_nothing_more():
    def episode(**kwargs):
        env = colony.parallel_env(num_robots=6, max_cycles=40, sensor_noise=0.05, **kwargs)
        obs, _ = env.reset(seed=11)
        rule, seen = RuleController(), []
        while env.agents:
            obs, rewards, *_ = env.step(dict(zip(env.agents, rule.act(np.stack([obs[a] for a in env.agents])))))
            seen.append((np.stack(list(obs.values())), list(rewards.values())))
        return seen, env._np_random.random()

    plain, after = episode()
    for kwargs in ({"robot_model": "ideal"}, {"robot_model": "ideal", "randomise_robot_model": True}):
        seen, after_model = episode(**kwargs)
        assert after_model == after
        assert all(np.array_equal(a[0], b[0]) and a[1] == b[1] for a, b in zip(plain, seen))


def rollout(seed, **kwargs):
    env = colony.parallel_env(num_robots=5, max_cycles=60, **kwargs)
    obs, _ = env.reset(seed=seed)
    rule, seen = RuleController(), []
    while env.agents:
        obs, *_ = env.step(dict(zip(env.agents, rule.act(np.stack([obs[a] for a in env.agents])))))
        seen.append(np.stack(list(obs.values())))
    return np.stack(seen), env.swarm.poses.copy()


def test_the_same_seed_gives_the_same_run_with_noise_and_dropouts():
    models = {"robot_model": ["worn", "ir-sensors", "ir-sensors", "worn", "ideal"]}
    first, second, other = rollout(4, **models), rollout(4, **models), rollout(5, **models)
    assert np.array_equal(first[0], second[0]) and np.array_equal(first[1], second[1])
    assert not np.array_equal(first[0], other[0])


def test_randomised_models_are_drawn_per_robot_and_episode_from_the_seed():
    env = colony.vector_env(num_robots=3, num_worlds=2, max_cycles=2, robot_model="worn",
                            randomise_robot_model=True)
    env.reset(seed=2)
    first = [m for swarm in env._swarms for m in swarm.robot_models]
    assert len(set(first)) == 6 and preset("worn") not in first
    for _ in range(3):
        env.step(np.zeros((6, 2)))
    later = [m for swarm in env._swarms for m in swarm.robot_models]
    assert not set(later) & set(first)  # the next episodes drew again
    env.reset(seed=2)
    assert [m for swarm in env._swarms for m in swarm.robot_models] == first


def test_serial_and_parallel_kernels_give_the_same_run():
    model = preset("worn").replace(**{k: getattr(preset("ir-sensors"), k) for k in (
        "response_distance_wu", "response_reading_wu", "dead_zone_wu", "ceiling_wu", "dropout_probability")})
    world = make_world("maze", 64, seed=0)
    poses = colony.random_poses(world, 800, np.random.default_rng(0))
    assert model_kernels._SENSE.choice(800) == "parallel" or colony.get_threads() == 1
    runs = []
    for budget in (1, 2):
        with colony.threads.budget(budget):
            swarm = Swarm(world, poses, robot_model=model, rng=np.random.default_rng(6))
            rule, seen = RuleController(), []
            for _ in range(30):
                readings = swarm.sense()
                seen.append((readings, swarm.step(rule.act(readings))))
            runs.append((seen, swarm.poses.copy()))
    assert np.array_equal(runs[0][1], runs[1][1])
    assert all(np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) for a, b in zip(runs[0][0], runs[1][0]))


def test_placing_robots_starts_their_wheels_at_rest():
    swarm = Swarm(WORLD, np.array([[10.5, 20.5, 0.0]]), robot_model=RobotModel(lag_s=0.5, latency_cycles=1))
    for _ in range(10):
        swarm.step(np.array([[1.0, 1.0]]))
    swarm.set_poses(np.array([[10.5, 10.5, 0.0]]))
    assert swarm.step(np.array([[1.0, 1.0]]))[0] == 0.0  # the command in flight was dropped
    assert swarm.step(np.array([[1.0, 1.0]]))[0] == pytest.approx(-math.expm1(-0.2) * SPEC.dt, abs=1e-12)


def test_the_forward_functions_are_the_swarm_s_equations():
    model = preset("worn").replace(noise_sd_wu=0.0)
    commands = np.random.default_rng(3).uniform(-2, 2, (40, 2))
    poses, _ = drive(model, commands)
    assert np.array_equal(model_kernels.wheel_motion(model, commands, start=(10.5, 20.5, 0.0)), poses)
    wheels = model_kernels.actuator_response(model, commands)
    assert (wheels[0] == 0).all()  # a cycle late
    ir = preset("ir-sensors")
    d = np.linspace(0.05, 6.0, 50)
    true = facing_wall(d).sense()[:, MIDDLE]
    exact = ir.replace(noise_sd_wu=0.0, dropout_probability=0.0)
    expected = facing_wall(d, exact).sense()[:, MIDDLE]
    assert model_kernels.sensor_response(ir, true.astype(np.float64)) == pytest.approx(expected, abs=1e-6)
    noisy = model_kernels.sensor_response(ir, np.full(20000, 2.0), rng=np.random.default_rng(0))
    lost = noisy == SPEC.max_range
    assert abs(lost.mean() - ir.dropout_probability) < 0.005
    assert abs(noisy[~lost].std() - ir.noise_sd_wu) < 0.005
