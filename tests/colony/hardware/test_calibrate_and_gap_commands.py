"""``colony calibrate`` and ``colony gap`` end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest
from calibration_run import record_routine

from colony import cli
from colony.commands.calibrate import at_step
from colony.control.mlp import MLPController
from colony.hardware.arena import load_arena
from colony.hardware.mock_models import resolve_models
from colony.sim.robot_model import RobotModelDistribution, preset


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    worn = preset("worn")
    return record_routine(tmp_path_factory.mktemp("cal") / "cal.cds", load_arena("bench"),
                          (worn, worn.replace(wheel_gain=(0.9, 0.85))), seed=1)


def test_calibrate_writes_the_pooled_and_each_robots_model_a_report_and_plots(recording, tmp_path, capsys):
    out = tmp_path / "fit.toml"
    assert cli.main(["calibrate", str(recording), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "2 robots, 2446 cycles each at 0.02 s, arena bench" in printed
    assert "robot 1: odometry rms" in printed and "pooled: odometry rms" in printed and "wheel_gain = 0.92 ±" in printed
    pooled = RobotModelDistribution.load(tmp_path / "fit.control.toml")
    # --out counts latency in the simulator's 0.1 s steps: the fitted two 0.02 s cycles round to none.
    assert pooled.mean.latency_cycles == 2 and RobotModelDistribution.load(out).mean.latency_cycles == 0
    # Each file says which period its latency counts, so whatever loads it at another step converts it.
    assert pooled.mean.period_s == 0.02 and RobotModelDistribution.load(out).mean.period_s == 0.1
    assert RobotModelDistribution.load(tmp_path / "fit.robot-1.toml").mean.period_s == 0.02
    assert pooled.mean.speed_limit_wu_s == pytest.approx((1.8, 1.6), abs=0.02)
    assert RobotModelDistribution.load(out).mean.wheel_gain == pooled.mean.wheel_gain
    assert RobotModelDistribution.load(out).standard_error == pooled.standard_error  # randomisation draws from them
    second = RobotModelDistribution.load(tmp_path / "fit.robot-2.toml")
    assert second.mean.wheel_gain == pytest.approx((0.9, 0.85), abs=0.02)
    assert pooled.standard_error["wheel_gain"][0] > 0
    report = json.loads((tmp_path / "fit.fit.json").read_text())
    assert report["period_s"] == 0.02 and set(report["robots"]) == {"1", "2"}
    assert (tmp_path / "fit.residuals.png").read_bytes()[:4] == b"\x89PNG"
    # The file is a robot model the mock robots (and the simulator) take.
    assert resolve_models(str(tmp_path / "fit.control.toml"), 2)[0] == pooled.mean
    assert cli.main(["calibrate", str(recording), "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err


def test_calibrate_converts_to_a_step_a_whole_ratio_away_and_refuses_another(recording, tmp_path, capsys):
    fitted = RobotModelDistribution(preset("worn").replace(latency_cycles=2), {"lag_s": 0.01})
    fine = at_step(fitted, 0.02, 0.01)
    assert (fine.mean.latency_cycles, fine.mean.period_s) == (4, 0.01) and fine.standard_error["lag_s"] == (0.01, 0.01)
    coarse = at_step(fitted, 0.02, 0.1)
    assert (coarse.mean.latency_cycles, coarse.mean.period_s) == (0, 0.1)
    assert at_step(fitted, 0.02, 0.02).mean == fitted.mean.replace(period_s=0.02)
    assert cli.main(["calibrate", str(recording), "--out", str(tmp_path / "odd.toml"), "--step-s", "0.03"]) == 2
    err = capsys.readouterr().err
    assert "--step-s 0.03 is neither a whole multiple nor a whole fraction of the recording's 0.02 s" in err
    assert "give --step-s 0.04" in err and not (tmp_path / "odd.toml").exists()


def test_calibrate_refuses_a_recording_of_no_routine(tmp_path, capsys):
    plain = tmp_path / "plain.cds"
    assert cli.main(["record", "--steps", "5", "--robots", "2", "--out", str(plain)]) == 0
    capsys.readouterr()
    assert cli.main(["calibrate", str(plain), "--out", str(tmp_path / "m.toml")]) == 2
    assert "not of the calibration routine" in capsys.readouterr().err


def test_gap_reports_each_simulator_beside_the_robots(tmp_path, capsys):
    model = tmp_path / "worn.toml"
    preset("worn").replace(period_s=0.1).save(model)  # one cycle of 0.1 s: five of the robots' 0.02 s
    out = tmp_path / "gap.json"
    assert cli.main(["gap", "--model", str(model), "--mock", "can", "--robot-model", "worn", "--robots", "1-2",
                     "--seconds", "2", "--sim-runs", "1", "--watchdog-s", "2", "--world", "empty", "--out",
                     str(out)]) == 0
    printed = capsys.readouterr().out
    assert "worn.toml's latency, 1 cycle of 0.1 s, runs as 5 cycles of the robots' 0.02 s" in printed
    for row in ("ideal simulator", "calibrated simulator", "robots"):
        assert row in printed
    figures = json.loads(out.read_text())
    means = figures["means"]
    assert set(means) == {"ideal simulator", "calibrated simulator", "robots"}
    assert means["robots"]["distance"] > 0 and len(figures["per_robot"]["distance"]) == 2
    robots, ideal = means["robots"]["distance"], means["ideal simulator"]["distance"]
    assert figures["prediction_error"]["ideal simulator"]["distance"] == pytest.approx((ideal - robots) / robots)
    # Worn robots are slower than ideal ones; the calibrated simulator knows it.
    assert means["calibrated simulator"]["distance"] < ideal


def test_gap_refuses_a_hidden_model_for_real_robots_and_an_odd_period(tmp_path, capsys):
    assert cli.main(["gap", "--serial", "/dev/null", "--robot-model", "worn", "--seconds", "1"]) == 2
    assert "needs --mock" in capsys.readouterr().err
    net = tmp_path / "net.npz"
    rng = np.random.default_rng(0)
    MLPController(rng.normal(size=(8, 10)), rng.normal(size=(11, 2)), period_s=0.03).save(net)
    assert cli.main(["gap", "--controller", str(net), "--mock", "can", "--seconds", "1"]) == 2
    assert "not a whole number of --rate periods" in capsys.readouterr().err
    odd = tmp_path / "odd.toml"
    preset("worn").replace(period_s=0.03).save(odd)
    assert cli.main(["gap", "--model", str(odd), "--mock", "can", "--seconds", "1"]) == 2
    assert "cycles of 0.03 s, but it runs in steps of 0.02 s" in capsys.readouterr().err


def test_a_weights_file_keeps_its_period_and_an_old_one_is_the_simulators(tmp_path):
    rng = np.random.default_rng(1)
    net = MLPController(rng.normal(size=(8, 10)), rng.normal(size=(11, 2)), period_s=0.02)
    net.save(tmp_path / "a.npz")
    assert MLPController.load(tmp_path / "a.npz").period_s == 0.02
    assert MLPController(rng.normal(size=(8, 10)), rng.normal(size=(11, 2))).period_s == 0.1
    with pytest.raises(ValueError, match="period_s"):
        MLPController(rng.normal(size=(8, 10)), rng.normal(size=(11, 2)), period_s=0.0)
