"""``colony gap`` on robots it reaches as real ones (--interface/--channel, --serial), its figures and refusals.

Behind the transport ``colony gap`` opens to real robots stand mock robots, placed at the start
poses it prints in the world it builds; the poses it dead-reckons from their odometry are checked
against where the mock robots really are.
"""

from __future__ import annotations

import json
import math
import uuid

import numpy as np
import pytest

import colony.hardware.gap as hardware_gap
import colony.sim.swarm as swarm
import firmware_protocol.host.link as link_module
import firmware_protocol.transport as transport
from colony import cli
from colony.commands import gap as gap_command
from colony.hardware.calibration import Calibration
from colony.hardware.mock import simulated_colony
from colony.sim.robot_model import RobotModel
from firmware_protocol import SCHEMA_HASH
from firmware_protocol.mock import FaultPlan

CURVE = (0.6, 1.0)
"""The test controller's wheel speeds, world units/s: a left curve, so a turn's sign and size both show."""


class Curve:
    """A controller that always curves left, and notes where the mock robots truly are at each decision."""

    period_s = 0.1

    def __init__(self, robots: Robots) -> None:
        self.robots = robots

    def act(self, readings: np.ndarray) -> np.ndarray:
        if self.robots.mock is not None:  # the simulators call it too, before the robots run
            self.robots.truth.append(self.robots.mock.physics.poses())
            self.robots.readings.append(np.array(readings))
        return np.tile(np.array(CURVE, np.float32), (len(readings), 1))


class Robots:
    """Mock robots behind the CAN or serial transport ``colony gap`` opens, and what it gave and measured."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.mock = None
        self.model: tuple[RobotModel, ...] | None = None
        self.faults = None
        self.mock_options: dict = {}
        self.links: list = []
        self.cell_mm = 100.0
        self.truth: list[np.ndarray] = []
        self.readings: list[np.ndarray] = []
        self.opened: dict = {}
        self.sampled: np.ndarray | None = None
        draw, measure = swarm.random_poses, hardware_gap.metrics
        real_can, real_serial = transport.CanTransport, transport.SerialTransport
        links = self.links

        class Link(link_module.Link):
            def __init__(self, *args, **options):
                super().__init__(*args, **options)
                links.append(self)

        def start_poses(world, n, rng, **options):
            self.world, self.start = world, draw(world, n, rng, **options)
            return self.start

        def metrics(poses, *rest, **options):
            self.sampled = poses.copy()  # the last call is the robots' run
            return measure(poses, *rest, **options)

        def can(**options):
            self.opened = {"can": options}
            self._start(options["robot_ids"]).serve_can(options["channel"])
            self.mock.start()
            return real_can(**options)

        def serial(ports, *, robot_ids):
            self.opened = {"serial": ports}
            shared = self._start(robot_ids).serve_serial(shared=True)
            self.mock.start()
            return real_serial(shared, robot_ids=robot_ids)

        monkeypatch.setattr(swarm, "random_poses", start_poses)
        monkeypatch.setattr(hardware_gap, "metrics", metrics)
        monkeypatch.setattr(transport, "CanTransport", can)
        monkeypatch.setattr(transport, "SerialTransport", serial)
        monkeypatch.setattr(link_module, "Link", Link)
        monkeypatch.setattr(gap_command, "_controller", lambda name: Curve(self))

    def _start(self, ids):
        self.mock = simulated_colony(self.world, robot_ids=ids, poses=self.start, robot_model=self.model,
                                     faults=self.faults, calibration=Calibration(self.cell_mm), watchdog_s=2.0,
                                     **self.mock_options)
        return self.mock

    def stop(self):
        if self.mock is not None:
            self.mock.stop()


@pytest.fixture
def robots(monkeypatch):
    robots = Robots(monkeypatch)
    yield robots
    robots.stop()


def _check_dead_reckoning(robots: Robots, decisions: int) -> None:
    sampled, truth = robots.sampled, np.array(robots.truth)
    assert sampled.shape == (decisions + 1, 2, 3) and len(truth) == decisions
    np.testing.assert_array_equal(sampled[0], robots.start)
    # Each decision's reckoned pose is where the robot was then, give or take the cycles a busy host lags by.
    np.testing.assert_allclose(sampled[:decisions, :, :2], truth[:, :, :2], atol=0.15)
    # At the end the robots stand still: the reckoned poses are where they stopped.
    end = robots.mock.physics.poses()
    np.testing.assert_allclose(sampled[-1, :, :2], end[:, :2], atol=0.03)
    np.testing.assert_allclose(np.angle(np.exp(1j * (sampled[-1, :, 2] - end[:, 2]))), 0.0, atol=0.02)
    turned = np.angle(np.exp(1j * (end[:, 2] - robots.start[:, 2])))
    assert np.all(np.abs(turned) > 0.5)  # they turned, so the turn's sign and size both counted


def test_real_robots_on_can_are_dead_reckoned_from_odometry_in_the_cells_of_cell_mm(robots, tmp_path, capsys):
    robots.cell_mm = 80.0
    robots.faults = FaultPlan(drop=0.2, seed=3)  # a fifth of the robots' frames lost: readings go missing
    channel = f"colony-gap-{uuid.uuid4().hex}-0"
    out = tmp_path / "gap.json"
    assert cli.main(["gap", "--interface", "virtual", "--channel", channel, "--bitrate", "500000", "--robots", "3,5",
                     "--rate", "20", "--world", "empty", "--seed", "2", "--seconds", "1.5", "--sim-runs", "1",
                     "--cell-mm", "80", "--out", str(out)]) == 0
    assert robots.opened == {"can": {"interface": "virtual", "channel": channel, "bitrate": 500000,
                                     "robot_ids": (3, 5)}}
    _check_dead_reckoning(robots, decisions=15)
    printed = capsys.readouterr().out
    for robot, (x, y, heading) in zip((3, 5), robots.start):
        assert f"robot {robot} starts at x {x:.2f}, y {y:.2f} cells, heading {math.degrees(heading):.0f} deg" in printed
    figures = json.loads(out.read_text())
    # The distance is the robots' own, in cells of --cell-mm: what the mock robots travelled.
    np.testing.assert_allclose(figures["per_robot"]["distance"], robots.mock.physics.distance, atol=0.03)
    assert figures["means"]["robots"] == {key: pytest.approx(np.mean(values))
                                          for key, values in figures["per_robot"].items()}
    assert {k: v for k, v in figures.items() if k not in ("means", "prediction_error", "per_robot", "missing_share")} \
        == {"controller": "rule", "period_s": 0.1, "rate_hz": 20.0, "seconds": 1.5, "robots": [3, 5],
            "world": "empty", "seed": 2, "model": None, "mock_robot_model": None}
    assert set(figures["means"]) == set(figures["prediction_error"]) | {"robots"} == {"ideal simulator", "robots"}
    # The link ran at --rate: two cycles a decision (and a few to stand still at the end).
    counters = robots.links[0].counters
    assert 30 <= counters.cycles < 45 and counters.reports_missing > 0
    assert figures["missing_share"] == counters.reports_missing / (2 * counters.cycles)
    assert (f"robots' link: {counters.reports_missing} readings missing ({100 * figures['missing_share']:.1f}% of "
            "robot-cycles") in printed
    _check_rows(figures, printed)
    # A missing reading reaches the controller as nothing in range, never as a wall at zero.
    readings = np.array(robots.readings)
    assert np.isfinite(readings).all() and readings.min() > 0 and readings.max() == 5.0


def test_real_robots_on_serial_are_dead_reckoned_with_the_models_wheel_base(robots, tmp_path, capsys):
    wide = RobotModel(wheel_base_wu=0.7)  # the spec's wheel base is 0.5: the same speeds turn the robot less
    robots.model = (wide, wide)
    model = tmp_path / "wide.toml"
    wide.save(model)
    out = tmp_path / "gap.json"
    assert cli.main(["gap", "--serial", "/dev/robot-a", "--serial", "/dev/robot-b", "--robots", "1-2", "--model",
                     str(model), "--world", "empty", "--seconds", "1.5", "--sim-runs", "1", "--out", str(out)]) == 0
    assert robots.opened == {"serial": ["/dev/robot-a", "/dev/robot-b"]}
    _check_dead_reckoning(robots, decisions=15)
    figures = json.loads(out.read_text())
    assert figures["model"] == str(model) and set(figures["prediction_error"]) == {"ideal simulator",
                                                                                  "calibrated simulator"}
    _check_rows(figures, capsys.readouterr().out)


def _check_rows(figures: dict, printed: str) -> None:
    """Each simulator's printed row ends in its prediction errors as the JSON has them (never stuck: n/a)."""
    for name, error in figures["prediction_error"].items():
        row = next(line for line in printed.splitlines() if line.strip().startswith(name))
        means = figures["means"][name]
        assert row.split()[-6:] == [f"{means['distance']:.2f}", f"{means['cells']:.1f}", f"{means['stuck_s']:.1f}",
                                    f"{100 * error['distance']:+.1f}%,", f"{100 * error['cells']:+.1f}%,", "n/a"]


def _refused(argv, capsys) -> str:
    assert cli.main(["gap", "--seconds", "0.2", "--sim-runs", "1", "--world", "empty", *argv]) == 2
    return capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["--mock", "can", "--robot-model-vary"], "--robot-model-vary draws each robot from a --robot-model; give one"),
    (["--mock", "can", "--controller", "random"], "colony gap compares a deterministic controller"),
    (["--interface", "socketcan"], "say where the robots are"),
    (["--channel", "can0"], "say where the robots are"),
    ([], "say where the robots are"),
    (["--interface", "virtual", "--channel", "x", "--robot-model", "worn"], "it needs --mock can|serial"),
    (["--serial", "/dev/null", "--robot-model-vary", "--robot-model", "worn"], "it needs --mock can|serial"),
    (["--mock", "can", "--robots", "0-2"], "--robots"),
    (["--mock", "can", "--robots", "31-32"], "--robots"),
])
def test_refusals_name_the_problem(argv, message, capsys):
    assert message in _refused(argv, capsys)


def test_an_existing_out_is_refused_before_the_run_and_replaced_with_force(tmp_path, capsys):
    out = tmp_path / "gap.json"
    out.write_text("kept\n")
    err = _refused(["--mock", "can", "--robots", "1", "--out", str(out)], capsys)
    assert "exists" in err and out.read_text() == "kept\n" and "starts at" not in capsys.readouterr().out
    assert cli.main(["gap", "--mock", "can", "--robots", "31", "--seconds", "0.2", "--sim-runs", "1", "--world",
                     "empty", "--watchdog-s", "2", "--out", str(out), "--force"]) == 0
    assert json.loads(out.read_text())["robots"] == [31]


def test_a_period_no_whole_number_of_rate_periods_is_refused_with_a_rate_that_fits(tmp_path, capsys):
    from colony.control.mlp import MLPController

    rng = np.random.default_rng(0)
    net = tmp_path / "net.npz"
    MLPController(rng.normal(size=(8, 10)), rng.normal(size=(11, 2)), period_s=0.03).save(net)
    err = _refused(["--mock", "can", "--controller", str(net)], capsys)
    assert ("the controller's period 0.03 s is not a whole number of --rate periods (0.02 s); "
            "choose --rate 2/0.03 Hz") in err
    err = _refused(["--mock", "can", "--controller", str(net), "--rate", "40"], capsys)
    assert "(0.025 s); choose --rate 1/0.03 Hz" in err
    fast = tmp_path / "fast.npz"
    MLPController(rng.normal(size=(8, 10)), rng.normal(size=(11, 2)), period_s=0.005).save(fast)
    err = _refused(["--mock", "can", "--controller", str(fast)], capsys)  # a quarter of a cycle: one cycle fits
    assert "period 0.005 s is not a whole number of --rate periods (0.02 s); choose --rate 1/0.005 Hz" in err


@pytest.mark.parametrize("argv, line", [
    (["--interface", "virtual", "--channel", "unused", "--bitrate", "250000"], "of 250000 bit/s"),
    (["--mock", "can", "--rate", "200"], "of 1000000 bit/s"),
    (["--mock", "serial", "--rate", "200"], "on one serial port loads"),
    (["--serial", "/dev/robots", "--rate", "200"], "on one serial port loads"),
    ([arg for n in range(8) for arg in ("--serial", f"/dev/robot-{n}")] + ["--rate", "2000"],
     "on each robot's own serial port (one robot's traffic) loads"),
    (["--serial", "/dev/robot-1", "--serial", "/dev/robot-2", "--robots", "1-2", "--rate", "20000"],
     "on each robot's own serial port"),
])
def test_a_rate_the_robots_line_cannot_carry_is_refused_before_any_run(argv, line, robots, capsys):
    # Eight robots: at 250 kbit/s a cycle takes 37.8 ms of the bus budget, at 1 Mbit/s 8.8 ms; one shared serial
    # port at 1 Mbaud 6.9 ms, a port per robot 0.84 ms.
    assert cli.main(["gap", "--seconds", "0.2", "--sim-runs", "1", "--world", "empty", *argv]) == 2
    out, err = capsys.readouterr()
    assert "colony gap: error: the robots' link: a period of" in err and line in err and "lowest allowed period" in err
    assert "starts at" not in out and robots.opened == {}


def test_a_serial_line_carries_a_rate_the_can_bus_would_not(robots, capsys):
    # 130 Hz (7.7 ms) for eight robots: over a 1 Mbit/s CAN bus's budget (8.8 ms), within a 1 Mbaud port's (6.9 ms).
    serial = [arg for n in range(8) for arg in ("--serial", f"/dev/robot-{n}")]
    assert cli.main(["gap", *serial, "--rate", "130", "--seconds", "0.1", "--sim-runs", "1", "--world", "empty"]) == 0
    assert robots.opened == {"serial": [f"/dev/robot-{n}" for n in range(8)]}
    assert robots.links[0].config.robot_ids == tuple(range(1, 9))


def test_a_robot_of_another_schema_is_refused_as_a_hardware_error(robots, capsys):
    robots.mock_options = {"schema_hashes": {2: SCHEMA_HASH ^ 1}}
    channel = f"colony-gap-{uuid.uuid4().hex}-0"
    assert cli.main(["gap", "--interface", "virtual", "--channel", channel, "--robots", "1-2", "--seconds", "0.2",
                     "--sim-runs", "1", "--world", "empty"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("colony gap: error: the robots' link failed: ") and "robot 2" in err


def test_one_seed_gives_one_world_start_and_simulator_noise_each_run_its_own(monkeypatch, tmp_path, capsys):
    calls = []
    simulate = hardware_gap.simulate

    def spy(world, controller, poses, seconds, *, rng, **options):
        calls.append((world, poses.copy(), options, rng.bit_generator.state["state"]["state"]))
        calls[-1] += (simulate(world, controller, poses, seconds, rng=rng, **options),)
        return calls[-1][-1]

    monkeypatch.setattr(hardware_gap, "simulate", spy)
    model = tmp_path / "worn.toml"
    from colony.sim.robot_model import preset
    preset("worn").replace(period_s=0.02).save(model)

    def run(seed):
        calls.clear()
        out = tmp_path / f"gap-{seed}-{len(list(tmp_path.iterdir()))}.json"
        assert cli.main(["gap", "--mock", "can", "--robots", "1-2", "--model", str(model), "--seed", str(seed),
                         "--seconds", "0.3", "--sim-runs", "2", "--watchdog-s", "2", "--out", str(out)]) == 0
        return list(calls), json.loads(out.read_text())

    first, figures = run(0)
    assert [c[2]["step_s"] for c in first] == [0.1, 0.1, 0.02, 0.02]
    assert [c[2].get("robot_model") is None for c in first] == [True, True, False, False]
    assert len({c[3] for c in first}) == 4  # each run draws its noise anew
    world, poses = first[0][0], first[0][1]
    assert all(c[0] is world and np.array_equal(c[1], poses) for c in first)
    for name, runs in (("ideal simulator", first[:2]), ("calibrated simulator", first[2:])):
        assert figures["means"][name] == {key: pytest.approx(np.mean([r[-1].means()[key] for r in runs]))
                                          for key in ("distance", "cells", "stuck_s")}
    again, _ = run(0)
    assert [c[3] for c in again] == [c[3] for c in first] and np.array_equal(again[0][1], poses)
    assert np.array_equal(again[0][0].solid, world.solid)
    other, _ = run(1)  # --seed is the world's, the start poses' and the noise's
    assert not np.array_equal(other[0][0].solid, world.solid) and not np.array_equal(other[0][1], poses)
    assert not {c[3] for c in other} & {c[3] for c in first}


def test_a_map_file_is_the_world(tmp_path, monkeypatch, capsys):
    from colony.sim.world import World

    worlds = []
    draw = swarm.random_poses
    monkeypatch.setattr(swarm, "random_poses", lambda world, *a, **k: worlds.append(world) or draw(world, *a, **k))
    path = tmp_path / "room.txt"
    path.write_text("#######\n#.....#\n#..#..#\n#.....#\n#######\n")
    assert cli.main(["gap", "--mock", "can", "--robots", "1", "--world", str(path), "--seconds", "0.2",
                     "--sim-runs", "1", "--watchdog-s", "2"]) == 0
    assert np.array_equal(worlds[0].solid, World.load(path).solid)
    assert f"world {path} (seed 0)" in capsys.readouterr().out


def test_the_defaults_are_the_ones_the_help_states(capsys):
    from colony.cli import _parser

    args = vars(_parser().parse_args(["gap"]))
    stated = {"controller": "rule", "model": None, "mock": None, "interface": None, "channel": None,
              "bitrate": 1_000_000, "serial": None, "robot_model": None, "robot_model_vary": False, "robots": None,
              "world": "maze", "seed": 0, "seconds": 60.0, "rate": 50.0, "cell_mm": 100.0, "watchdog_s": 0.1,
              "sim_runs": 5, "out": None, "force": False}
    assert {key: args[key] for key in stated} == stated
    with pytest.raises(SystemExit):
        _parser().parse_args(["gap", "--help"])
    shown = " ".join(capsys.readouterr().out.split())
    for text in ("(default: rule)", "(default 1000000)", "(default: maze)", "(default 0)", "(default 60)",
                 "(default 50)", "(default 100)", "(default 0.1)", "(default 5)", "(default: 1-8)"):
        assert text in shown


def test_mock_robots_get_the_hidden_models_start_poses_cells_and_watchdog_and_are_measured_where_they_are(
        monkeypatch, capsys):
    import colony.hardware.mock as mock_module
    from colony.hardware.mock_models import resolve_models

    made, sampled, starts = [], [], []
    build, measure, draw = mock_module.simulated_colony, hardware_gap.metrics, swarm.random_poses
    monkeypatch.setattr(mock_module, "simulated_colony",
                        lambda *a, **k: made.append((a, k, build(*a, **k))) or made[-1][2])
    monkeypatch.setattr(hardware_gap, "metrics",
                        lambda poses, *a, **k: sampled.append(poses.copy()) or measure(poses, *a, **k))
    monkeypatch.setattr(swarm, "random_poses", lambda *a, **k: starts.append(draw(*a, **k)) or starts[-1])
    assert cli.main(["gap", "--mock", "can", "--robot-model", "worn", "--robot-model-vary", "--robots", "1-2",
                     "--seed", "3", "--cell-mm", "80", "--watchdog-s", "1.5", "--world", "empty", "--seconds", "0.5",
                     "--sim-runs", "1"]) == 0
    (world,), options, mock = made[0]
    assert options["robot_model"] == resolve_models("worn", 2, seed=3, vary=True)
    assert options["robot_model"][0] != options["robot_model"][1]  # each robot drew its own
    assert options["seed"] == 3 and options["watchdog_s"] == 1.5 and options["calibration"].cell_mm == 80
    assert options["robot_ids"] == (1, 2) and np.array_equal(options["poses"], starts[0]) and world.name == "empty"
    robots = sampled[-1]  # the last measured run is the robots': their own poses, from the start to where they stopped
    assert np.isfinite(robots).all() and np.array_equal(robots[0], starts[0])
    np.testing.assert_allclose(robots[-1], mock.physics.poses(), atol=0.05)
