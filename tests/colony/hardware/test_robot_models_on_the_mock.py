"""Mock robots with physics of their own: per-robot models, arenas, the routine, one control period."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from colony.errors import ConfigError
from colony.hardware.arena import ARENAS, Arena, load_arena
from colony.hardware.env import hardware_env
from colony.hardware.mock_models import resolve_models
from colony.hardware.physics import SimPhysics
from colony.hardware.routine import calibration_routine
from colony.sim.robot import RobotSpec
from colony.sim.robot_model import RobotModel, preset
from firmware_protocol.host.link import LinkConfig


def test_the_bench_arena_faces_its_east_wall_three_and_a_half_cells_away():
    bench = ARENAS["bench"]
    assert bench.wall_ahead == pytest.approx(3.5)
    assert bench.poses(3).tolist() == [[5.5, 4.5, 0.0]] * 3
    assert Arena.from_json(bench.to_json()) == bench


def test_an_arena_file_is_read_and_bad_ones_are_refused_naming_the_problem(tmp_path):
    good = tmp_path / "room.toml"
    good.write_text('start = [2.5, 2.5, 90.0]\nmap = """\n#####\n#...#\n#...#\n#...#\n#####\n"""\n')
    room = load_arena(good)
    assert room.name == "room" and room.start[2] == pytest.approx(math.pi / 2) and room.wall_ahead == pytest.approx(1.5)
    walled = tmp_path / "walled.toml"
    walled.write_text('start = [0.5, 0.5, 0]\nmap = """\n###\n#.#\n###\n"""\n')
    with pytest.raises(ConfigError, match="solid cell"):
        load_arena(walled)
    with pytest.raises(ConfigError, match="lacks start"):
        Arena.from_json({"map": "###\n#.#\n###\n"})
    with pytest.raises(ConfigError, match="neither a built-in arena"):
        load_arena(tmp_path / "absent.toml")


def test_the_routine_ramps_steps_spins_and_comes_back_to_rest():
    routine = calibration_routine(0.02, wall_cells=3.5)
    speeds, kinds = routine.speeds(), routine.kinds()
    assert len(speeds) == len(kinds) == routine.cycles().sum()
    assert np.all(speeds[kinds == "rest"] == 0) and np.all(speeds[-1] == 0)
    ramp = speeds[kinds == "ramp"][:100, 0]
    assert np.all(np.diff(ramp) > 0) and ramp[0] < 0.01 and ramp[-1] == pytest.approx(0.4)
    spins = speeds[kinds == "spin"]
    assert np.all(spins[:, 0] == -spins[:, 1]) and {np.sign(spins[0, 0]), np.sign(spins[-1, 0])} == {-1.0, 1.0}
    segments = routine.to_json()["segments"]
    assert segments[1]["first_step"] == segments[0]["steps"]
    with pytest.raises(ConfigError, match="needs at least"):
        calibration_routine(0.02, wall_cells=0.5)
    # Last, the full-speed spins, one each way, each long enough to settle through the lag, then rest.
    top = speeds[kinds == "top"]
    assert np.all(np.abs(top) == RobotSpec().max_wheel_speed) and np.all(top[:, 0] == -top[:, 1])
    assert {top[0, 0], top[-1, 0]} == {2.0, -2.0} and np.flatnonzero(kinds == "top").min() > np.flatnonzero(
        kinds == "step").max()
    assert len(top) == 2 * round(3.0 / 0.02) and np.all(kinds[-30:] == "rest")
    assert routine.cycles().sum() * 0.02 < 50  # the whole routine
    assert np.abs(calibration_routine(0.02, wall_cells=3.5, top_speed=1.5).speeds()).max() == 1.5


def test_models_go_round_the_robots_and_drawn_ones_are_the_seeds():
    models = resolve_models("worn,ir-sensors", 3)
    assert [m.name for m in models] == ["worn", "ir-sensors", "worn"]
    drawn = resolve_models("worn", 4, seed=5, vary=True)
    assert drawn == resolve_models("worn", 4, seed=5, vary=True) != resolve_models("worn", 4, seed=6, vary=True)
    assert len({m.wheel_gain for m in drawn}) == 4
    with pytest.raises(ConfigError, match="preset"):
        resolve_models("rusty", 2)


def _drive(model, ticks=40):
    physics = SimPhysics(ARENAS["bench"].world, ARENAS["bench"].poses(2), RobotSpec(dt=0.02), robot_model=model)
    for _ in range(ticks):
        physics.advance(np.array([[50.0, 50.0], [20.0, -20.0]]))
    return physics


def test_the_ideal_model_is_the_simulator_bit_for_bit():
    ideal, plain = _drive((RobotModel.ideal(),) * 2), _drive(None)
    assert np.array_equal(ideal.poses(), plain.poses())
    assert np.array_equal(ideal.wheel_travel_mm(), plain.wheel_travel_mm())
    assert np.array_equal(ideal.ranges_mm(), plain.ranges_mm())


def test_a_worn_robots_odometry_counts_what_its_wheels_did():
    worn = preset("worn")
    physics = _drive((worn, worn), ticks=100)
    travel = physics.wheel_travel_mm()[0]
    # 100 ticks of 50 mm/s commanded: the gains, the lag and the latency take some of the 100 mm away.
    assert 0.6 * 100 * worn.wheel_gain[1] < travel[1] < 100 * worn.wheel_gain[1]
    assert travel[0] > travel[1]  # the left wheel's gain is the larger
    assert physics.distance[0] * 100 == pytest.approx(travel.mean(), rel=1e-6)


def test_a_mock_robot_runs_a_model_files_latency_converted_to_its_ticks(tmp_path):
    stated = preset("worn").replace(latency_cycles=1, period_s=0.1)  # one cycle of 0.1 s: five 0.02 s ticks
    stated.save(tmp_path / "worn.toml")
    models = resolve_models(str(tmp_path / "worn.toml"), 2)
    converted = _drive(models, ticks=60)
    counted = _drive((preset("worn").replace(latency_cycles=5),) * 2, ticks=60)
    assert converted.swarm.robot_models[0].latency_cycles == 5
    assert np.array_equal(converted.wheel_travel_mm(), counted.wheel_travel_mm())
    with pytest.raises(ConfigError, match="cycles of 0.03 s, but it runs in steps of 0.02 s"):
        _drive((stated.replace(period_s=0.03),) * 2)


def test_a_model_list_of_another_length_is_refused():
    with pytest.raises(ConfigError, match="3 models for 2 robots"):
        SimPhysics(ARENAS["bench"].world, ARENAS["bench"].poses(2), robot_model=(RobotModel.ideal(),) * 3)


def test_the_hardware_env_steps_at_the_link_period_or_holds_when_told():
    link = SimpleNamespace(config=LinkConfig(period_s=0.02))
    assert hardware_env(link).robot.dt == 0.02
    with pytest.raises(ConfigError, match=r"robot.dt = 0.1 s but the link cycles every 0.02 s.*resample='hold'"):
        hardware_env(link, robot=RobotSpec(dt=0.1))
    assert hardware_env(link, robot=RobotSpec(dt=0.1), resample="hold").cycles_per_step == 5
    with pytest.raises(ConfigError, match="whole number"):
        hardware_env(link, robot=RobotSpec(dt=0.05), resample="hold")
    with pytest.raises(ConfigError, match="resample"):
        hardware_env(link, robot=RobotSpec(dt=0.1), resample="linear")


def test_the_routines_json_rebuilds_every_cycles_kind_and_speeds():
    routine = calibration_routine(0.02, wall_cells=3.5)
    data = routine.to_json()
    assert data["name"] == "calibrate" and data["period_s"] == 0.02
    kinds = np.empty(int(routine.cycles().sum()), dtype=object)
    speeds = routine.speeds()
    for segment in data["segments"]:
        first, steps = segment["first_step"], segment["steps"]
        kinds[first:first + steps] = segment["kind"]
        end = (segment.get("left_end", segment["left"]), segment.get("right_end", segment["right"]))
        assert speeds[first + steps - 1] == pytest.approx(end)
    assert kinds.tolist() == routine.kinds().tolist()
    # Approach at 0.5 cells/s, then the last half cell at 0.2, stopping 0.05 cells from the robot's body touching.
    approach = [s for s in data["segments"] if s["kind"] == "approach"]
    travelled = sum(s["steps"] * 0.02 * s["left"] for s in approach)
    assert travelled == pytest.approx(3.5 - 0.25 - 0.05, abs=0.02)
    assert calibration_routine(0.02, wall_cells=3.5, radius=0.1).speeds().shape[0] > len(speeds)


@pytest.mark.parametrize(("data", "phrase"), [
    ([1, 2], "must be a table"),
    ({"map": "###\n#.#\n###\n", "start": [1.5, 1.5]}, "three numbers"),
    ({"map": "###\n#.#\n###\n", "start": [1.5, True, 0]}, "three numbers"),
    ({"map": 7, "start": [1.5, 1.5, 0]}, "map must be text"),
    ({"map": "###\n#x#\n###\n", "start": [1.5, 1.5, 0]}, "unexpected character"),
    ({"start": [1.5, 1.5, 0]}, "lacks map"),
])
def test_a_malformed_arena_is_refused_naming_what_is_wrong(data, phrase):
    with pytest.raises(ConfigError, match=phrase):
        Arena.from_json(data)


def test_an_arena_start_must_be_three_finite_numbers():
    world = ARENAS["bench"].world
    with pytest.raises(ConfigError, match="3 finite numbers"):
        Arena("x", world, (5.5, 4.5))  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="3 finite numbers"):
        Arena("x", world, (5.5, float("nan"), 0.0))
    assert Arena.from_json({"map": "####\n#..#\n####\n", "start": [1.5, 1.5, 0]}).name == "custom"
    assert Arena("x", world, (5.5, 4.5, math.pi / 2)).wall_ahead == pytest.approx(3.5)
