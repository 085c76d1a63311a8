"""The colony side of the bridge: simulated physics for mock robots and the hardware env."""

import warnings
from types import SimpleNamespace

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from colony import RobotSpec, World
from colony.errors import ConfigError
from colony.hardware import Calibration, SimPhysics
from colony.hardware.env import hardware_env
from colony.hardware.mock import serve, simulated_colony
from firmware_protocol.host.link import Link, LinkConfig


def test_sim_physics_speaks_millimetres_and_stalls_against_walls():
    world = World.from_text("#######\n#.....#\n#.....#\n#######\n")
    spec = RobotSpec(dt=0.02)
    physics = SimPhysics(world, np.array([[1.5, 1.5, 0.0], [5.99, 2.5, 0.0]]), spec, calibration=Calibration(100.0))
    assert physics.dt_s == 0.02 and physics.num_robots == 2
    # Robot 0 faces 4.5 cells of free space east: 450 mm.
    assert physics.ranges_mm()[0, 3] == pytest.approx(450.0, abs=1e-3)
    for _ in range(10):
        physics.advance(np.array([[100.0, 100.0], [150.0, 150.0]]))
    travel = physics.wheel_travel_mm()
    assert travel[0].tolist() == pytest.approx([20.0, 20.0])  # 100 mm/s for 0.2 s
    assert travel[1].tolist() == [0.0, 0.0]  # nose against the east wall: stalled, no odometry
    assert physics.poses()[0, 0] == pytest.approx(1.7)
    assert physics.distance[0] == pytest.approx(0.2)


def test_sim_physics_counts_the_wheels_of_a_pivot_in_place():
    world = World.from_text("#####\n#...#\n#...#\n#####\n")
    physics = SimPhysics(world, np.array([[2.5, 1.5, 0.0]]), RobotSpec(dt=0.02), calibration=Calibration(100.0))
    for _ in range(10):
        physics.advance(np.array([[-100.0, 100.0]]))
    assert physics.wheel_travel_mm()[0].tolist() == pytest.approx([-20.0, 20.0])
    assert physics.poses()[0, 2] != 0.0 and physics.distance[0] == 0.0


def test_calibration_round_trips_and_caps_ranges():
    cal = Calibration(cell_mm=50.0)
    spec = RobotSpec()
    assert cal.speeds_to_mm_s(np.array([[1.0, -2.0]])).tolist() == [[50.0, -100.0]]
    assert cal.speeds_from_mm_s(np.array([[50.0, -100.0]])).tolist() == [[1.0, -2.0]]
    ranges = cal.ranges_from_mm(np.array([[25.0, 4093.0, np.nan]]), spec)
    assert ranges[0, 0] == pytest.approx(0.5) and ranges[0, 1] == spec.max_range and np.isnan(ranges[0, 2])
    with pytest.raises(ValueError, match="cell_mm"):
        Calibration(cell_mm=0)


def test_a_cell_size_whose_top_speed_no_command_carries_is_refused_up_front():
    spec = RobotSpec()
    Calibration(cell_mm=32767 / spec.max_wheel_speed).check_top_speed(spec)
    too_big = Calibration(cell_mm=20000.0)
    with pytest.raises(ConfigError, match=r"Calibration.cell_mm = 20000 .* 40000 mm/s.* at most 16383.5"):
        too_big.check_top_speed(spec)
    with pytest.raises(ConfigError, match="cell_mm = 20000"):
        hardware_env(SimpleNamespace(config=LinkConfig()), calibration=too_big)


@pytest.fixture(params=["can", "serial"])
def colony_link(request):
    # A long watchdog: these tests are not about it, and a stalled VM must not latch the robots.
    mock = simulated_colony("maze", seed=3, watchdog_s=2.0)
    transport = serve(mock, request.param)
    link = Link(transport, LinkConfig(hello_timeout_s=5.0))
    yield mock, link
    link.stop()
    mock.stop()


def test_hardware_env_passes_the_parallel_api_test(colony_link):
    _, link = colony_link
    env = hardware_env(link, max_cycles=25)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(env, num_cycles=25)
    env.close()
    env.close()  # safe twice
    for call in (lambda: env.step(dict.fromkeys(env.possible_agents, (0.0, 0.0))), env.reset):
        with pytest.raises(ConfigError, match="closed"):
            call()


def test_hardware_env_matches_the_mock_robots_physics(colony_link):
    mock, link = colony_link
    env = hardware_env(link, max_cycles=40)
    obs, infos = env.reset()
    assert env.agents == [f"robot_{i}" for i in range(8)]
    assert [infos[a]["robot_id"] for a in env.agents] == list(range(1, 9))
    total = np.zeros(8)
    # Near top speed, where a cycle that spans two physics ticks travels almost 2 v dt.
    forward = {a: np.array([1.9, 1.9], np.float32) for a in env.agents}
    while env.agents:
        obs, rewards, terms, truncs, infos = env.step(forward)
        total += [rewards[a] for a in rewards]
    assert all(infos[a]["fresh"] for a in infos)
    for agent, robot_id in zip(infos, range(1, 9)):  # what each robot says of itself
        diagnostics = infos[agent]["diagnostics"]
        assert (diagnostics["robot_id"], diagnostics["unique_id"]) == (robot_id, mock.unique_ids[robot_id])
        assert diagnostics["protocol_version"] == 3 and diagnostics["crc_failures"] == 0
    # Truncation stops the robots and its last step reports where they stopped: the physics is at
    # rest now, so rewards and readings are compared with it at the same instant, exactly.
    assert not mock.applied_speeds_mm_s().any()
    # They did drive: 40 cycles at 1.9 cells/s is 1.5 cells; a robot whose report is late stands
    # still for a cycle, so a loaded machine drives less, but never nothing.
    assert total.max() > 0.3
    # Rewards come from odometry (1 mm on the wire); the simulated robots travelled the same distance.
    np.testing.assert_allclose(total, mock.physics.distance, atol=0.01)
    # The readings are the physics' readings (mm on the wire, 1 mm resolution), in cells.
    truth = np.minimum(mock.physics.ranges_mm() / 100.0, 5.0)
    got = np.stack([obs[a] for a in obs])
    np.testing.assert_allclose(got, truth, atol=0.011)


def test_odometry_reward_survives_dropped_frames():
    from firmware_protocol.mock import FaultPlan

    mock = simulated_colony("empty", seed=4, watchdog_s=2.0, faults=FaultPlan(drop=0.05, seed=4))
    link = Link(serve(mock, "can"), LinkConfig(hello_timeout_s=5.0))
    try:
        env = hardware_env(link, max_cycles=60)
        env.reset()
        total = np.zeros(8)
        fast = {a: np.array([1.8, 1.8], np.float32) for a in env.agents}
        for _ in range(env.max_cycles - 1):  # mid-episode, before truncation's stand-still cycle
            _, rewards, *_ = env.step(fast)
            total += list(rewards.values())
        # A dropped odometry frame only delays the count; the catch-up step is not thrown away.
        np.testing.assert_allclose(total, mock.physics.distance, atol=0.1)
    finally:
        link.stop()
        mock.stop()


def test_a_silent_robot_is_flagged_not_zero_filled(colony_link):
    mock, link = colony_link
    env = hardware_env(link, max_cycles=60)
    obs, _ = env.reset()
    still = {a: np.zeros(2, np.float32) for a in env.agents}
    for _ in range(3):
        obs, *_ = env.step(still)
    before = obs["robot_2"].copy()
    mock.silence(3)
    others_fresh = dict.fromkeys(env.agents, False)
    for _ in range(10):
        obs, _, _, _, infos = env.step(still)
        others_fresh = {a: seen or infos[a]["fresh"] for a, seen in others_fresh.items()}
    assert infos["robot_2"]["fresh"] is False
    assert infos["robot_2"]["status"] in ("stale", "offline")
    assert infos["robot_2"]["age"] >= 5
    np.testing.assert_array_equal(obs["robot_2"], before)  # held, flagged, never zeros
    # The others kept reporting (on a loaded machine one report may miss its deadline, so not every cycle).
    assert all(seen for a, seen in others_fresh.items() if a != "robot_2")


def test_a_rebooted_robot_is_not_driven_until_reset(colony_link):
    mock, link = colony_link
    env = hardware_env(link, max_cycles=400)
    env.reset()
    go = {a: np.array([0.5, 0.5], np.float32) for a in env.agents}
    for _ in range(60):  # long enough for odometry far beyond any one step
        *_, infos = env.step(go)
    before = infos["robot_4"]["distance"]
    assert mock.physics.wheel_travel_mm()[4].max() > 20
    mock.reboot(5)
    statuses, others_driven = [], False
    for _ in range(30):
        *_, infos = env.step(go)
        statuses.append(infos["robot_4"]["status"])
        applied = mock.applied_speeds_mm_s()
        # A robot that missed one report is held still for a cycle, so ask for any, not all.
        others_driven |= bool(np.abs(np.delete(applied, 4, axis=0)).sum() > 0)
    assert "rebooted" in statuses
    # The odometry reset to zero is not read as a leap backwards or forwards.
    assert before <= infos["robot_4"]["distance"] <= before + 0.1
    assert mock.applied_speeds_mm_s()[4].tolist() == [0.0, 0.0]
    assert others_driven
    env.reset()
    driven_again = False
    for _ in range(10):
        *_, infos = env.step(go)
        driven_again |= bool(np.abs(mock.applied_speeds_mm_s()[4]).sum() > 0)
    assert infos["robot_4"]["status"] in ("enabled", "stale")
    assert driven_again


def test_truncation_stops_the_robots_and_a_new_episode_waits_for_new_readings(colony_link):
    mock, link = colony_link
    env = hardware_env(link, max_cycles=5)
    env.reset()
    go = {a: np.array([0.5, 0.5], np.float32) for a in env.agents}
    while env.agents:
        env.step(go)
    assert not mock.applied_speeds_mm_s().any()  # at once, not when a watchdog trips
    mock.silence(3)
    obs, infos = env.reset()
    assert np.isnan(obs["robot_2"]).all() and infos["robot_2"]["fresh"] is False  # not last episode's
    assert all(np.isfinite(obs[a]).all() for a in env.agents if a != "robot_2")  # this episode's readings
    assert infos["robot_0"]["sensor_stale"] is False and infos["robot_0"]["bumper"] is False


def test_hardware_env_is_reachable_as_colony_hardware_env_without_importing_can_eagerly():
    import subprocess
    import sys

    code = ("import sys, colony; assert 'can' not in sys.modules; "
            "from colony.hardware.env import hardware_env; assert colony.hardware_env is hardware_env")
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("wire", ["can", "serial"])
def test_a_robot_whose_reading_is_stale_is_not_driven_blind(wire):
    # The link would still drive it: it is only STALE (never OFFLINE in this test); only the env holds it still.
    mock = simulated_colony("empty", seed=5, watchdog_s=2.0)
    link = Link(serve(mock, wire), LinkConfig(hello_timeout_s=5.0, offline_after_s=60.0))
    try:
        env = hardware_env(link, max_cycles=100)
        env.reset()
        go = {a: np.array([0.5, 0.5], np.float32) for a in env.agents}
        for _ in range(3):
            env.step(go)
        mock.silence(3)  # hears and obeys every command, reports nothing
        for _ in range(8):
            *_, infos = env.step(go)
        assert infos["robot_2"]["fresh"] is False and infos["robot_2"]["status"] in ("enabled", "stale")
        assert mock.robot_state(3).commands_received > 0
        assert mock.applied_speeds_mm_s()[2].tolist() == [0.0, 0.0]
    finally:
        link.stop()
        mock.stop()


@pytest.mark.parametrize("wire", ["can", "serial"])
def test_a_faulty_robot_shows_its_health_in_the_infos_and_is_never_driven(wire, firmware):
    from firmware_protocol import HealthFlags

    mock = simulated_colony("empty", seed=5, watchdog_s=2.0, firmware=firmware)
    link = Link(serve(mock, wire), LinkConfig(hello_timeout_s=5.0))
    try:
        env = hardware_env(link, max_cycles=400)
        env.reset()
        go = {a: np.array([0.5, 0.5], np.float32) for a in env.agents}
        mock.inject_health(3, HealthFlags.MOTOR_FAULT)
        mock.inject_health(6, HealthFlags.LOW_BATTERY)
        for _ in range(40):
            *_, infos = env.step(go)
            if infos["robot_2"]["status"] == "fault" and infos["robot_5"]["health"]:
                break
        assert infos["robot_2"]["status"] == "fault" and infos["robot_2"]["health"] == ("MOTOR_FAULT",)
        assert infos["robot_5"]["health"] == ("LOW_BATTERY",) and infos["robot_0"]["health"] == ()
        env.reset()  # re-enables every robot; robot 3's hardware still reports the fault
        for _ in range(10):
            *_, infos = env.step(go)
            assert not mock.applied_speeds_mm_s()[2].any()
        assert infos["robot_2"]["status"] == "fault" and infos["robot_5"]["status"] in ("enabled", "stale")
    finally:
        link.stop()
        mock.stop()


def test_the_mock_places_its_robots_where_mock_start_poses_says_drawn_as_they_always_were():
    from colony.hardware.mock import mock_start_poses, mock_world
    from colony.sim.swarm import random_poses

    mock = simulated_colony("maze", robot_ids=(1, 2, 3), seed=7)
    # The pose stream is the second of the seed's three, as before start poses were recorded.
    expected = random_poses(mock_world("maze", 7), 3, np.random.default_rng(np.random.SeedSequence(7).spawn(3)[1]))
    np.testing.assert_array_equal(mock.physics.poses(), expected)
    np.testing.assert_array_equal(mock_start_poses(mock.physics.swarm.world, 3, 7), expected)
    assert not np.array_equal(mock_start_poses(mock.physics.swarm.world, 3, 8), expected)
