"""collect_from_robots.py --routine calibrate, --robot-model and one control period."""

import numpy as np
import pytest

from colony import load_dataset
from colony.control.mlp import MLPController
from colony.hardware.routine import calibration_routine
from tools.collect_from_robots import main
from tools.collect_options import controller_cycles


def test_the_routine_drives_the_mock_robots_from_the_arena_and_its_recording_says_so(firmware, tmp_path, capsys):
    out = tmp_path / "cal.cds"
    assert main(["--mock", "can", "--mock-firmware", firmware, "--robots", "1-2", "--robot-model", "worn", "--routine",
                 "calibrate", "--steps", "150",
                 "--out", str(out), "--quiet", "--mock-watchdog-s", "2"]) == 0
    recorded = load_dataset(out)
    meta = recorded.metadata
    assert meta["control_period_s"] == meta["robot"]["dt"] == pytest.approx(0.02) and meta["rate_hz"] == 50
    assert meta["controller"] == "routine:calibrate" and meta["arena"]["name"] == "bench"
    assert meta["mock_robot_model"] == "worn" and meta["routine"]["segments"][1]["kind"] == "approach"
    assert meta["start_poses"] == {"1": [5.5, 4.5, 0.0], "2": [5.5, 4.5, 0.0]}  # the mock put both at the arena's start
    script = calibration_routine(0.02, wall_cells=3.5).speeds()[:150]
    for robot in (1, 2):
        rows = recorded.robot == robot
        valid = recorded.valid[rows]
        np.testing.assert_allclose(recorded.actions[rows][valid], script[valid], atol=1e-6)
        # The worn robot starts at the arena's start and drives straight at the wall: readings ahead fall.
        ahead = recorded.observations[rows][valid][:, 3]
        assert ahead[0] == pytest.approx(3.5, abs=0.1) and ahead[-1] < ahead[0] - 0.3


@pytest.mark.parametrize(("argv", "phrase"), [
    (["--mock", "can", "--routine", "calibrate", "--controller", "random"], "drop --controller random"),
    (["--serial", "/dev/null", "--robot-model", "worn", "--steps", "5"], "it needs --mock"),
    (["--mock", "can", "--robot-model-vary", "--steps", "5"], "give one"),
    (["--mock", "can", "--map", "nowhere", "--steps", "5"], "neither a built-in arena"),
    (["--mock", "can", "--robot-model", "rusty", "--steps", "5"], "preset"),
])
def test_routine_and_model_options_are_checked(argv, phrase, tmp_path, capsys):
    assert main([*argv, "--out", str(tmp_path / "x.cds"), "--quiet"]) == 2
    assert phrase in capsys.readouterr().err
    assert not (tmp_path / "x.cds").exists()


def test_a_controller_of_another_period_is_refused_unless_told_to_hold(tmp_path, capsys):
    net = tmp_path / "net.npz"
    rng = np.random.default_rng(0)
    MLPController(rng.normal(size=(8, 10)), rng.normal(size=(11, 2)), period_s=0.1).save(net)
    out = tmp_path / "held.cds"
    args = ["--mock", "can", "--robots", "1-2", "--controller", str(net), "--steps", "40", "--out", str(out),
            "--quiet", "--mock-watchdog-s", "2"]
    assert main(args) == 2
    assert "trained at a 0.1 s period but --rate 50 Hz runs a 0.02 s one; give --resample hold" in capsys.readouterr().err
    assert main([*args, "--resample", "hold"]) == 0
    recorded = load_dataset(out)
    assert recorded.metadata["control_period_s"] == pytest.approx(0.1) and recorded.metadata["resample"] == "hold"
    assert recorded.metadata["robot"]["dt"] == pytest.approx(0.02)
    for robot in (1, 2):
        rows = (recorded.robot == robot) & recorded.valid
        steps, actions = recorded.step[rows], recorded.actions[rows]
        for block in np.unique(steps // 5):
            held = actions[steps // 5 == block]
            assert np.all(held == held[0])  # one decision held over its five cycles


def test_controller_cycles():
    assert controller_cycles(None, 0.02, None) == 1
    assert controller_cycles(0.02, 0.02, None) == 1
    assert controller_cycles(0.1, 0.02, "hold") == 5
    with pytest.raises(ValueError, match="whole number"):
        controller_cycles(0.05, 0.02, "hold")
    with pytest.raises(ValueError, match="--rate 10"):
        controller_cycles(0.1, 0.03, None)
