"""The drive policy: a robot is driven on a fresh reading of a cycle in which the link drives it, else it stands still."""

from types import SimpleNamespace

import numpy as np

from colony.hardware.calibration import Calibration
from colony.hardware.drive import Drive
from colony.sim.robot import RobotSpec
from firmware_protocol.host.link import RobotStatus

SPEC = RobotSpec()
CAL = Calibration(100.0)


def cycle(fresh, status):
    ranges = np.tile(np.arange(1, 8, dtype=np.float64) * 50.0, (len(fresh), 1))  # 50..350 mm
    return SimpleNamespace(fresh=np.array(fresh), status=list(status), ranges_mm=ranges)


class Recorder:
    def __init__(self):
        self.seen = []

    def act(self, observations):
        self.seen.append(np.array(observations))
        return np.full((len(observations), 2), 9.0, dtype=np.float32)  # beyond the wheels' limit


def test_only_fresh_readings_of_driven_robots_reach_the_controller():
    enabled, stale, watchdog = RobotStatus.ENABLED, RobotStatus.STALE, RobotStatus.WATCHDOG
    drive = Drive.of(cycle([True, False, True, True], [enabled, enabled, watchdog, stale]), CAL, SPEC)
    np.testing.assert_array_equal(drive.valid, [True, False, False, True])
    np.testing.assert_array_equal(drive.driven, [True, True, False, True])
    np.testing.assert_array_equal(drive.fresh, [True, False, True, True])
    assert np.isnan(drive.readings[[1, 2]]).all()
    np.testing.assert_allclose(drive.readings[0], np.arange(1, 8) * 0.5)  # mm to cells
    controller = Recorder()
    speeds = drive.act(controller, SPEC)
    assert len(controller.seen) == 1 and controller.seen[0].shape == (2, 7) and np.isfinite(controller.seen[0]).all()
    # Driven robots at the wheels' limit, the others told to stand still.
    np.testing.assert_array_equal(speeds, [[2, 2], [0, 0], [0, 0], [2, 2]])


def test_no_valid_robot_means_no_controller_call_and_every_robot_still():
    drive = Drive.of(cycle([False, True], [RobotStatus.ENABLED, RobotStatus.OFFLINE]), CAL, SPEC)
    controller = Recorder()
    np.testing.assert_array_equal(drive.act(controller, SPEC), np.zeros((2, 2)))
    assert controller.seen == [] and np.isnan(drive.readings).all()
    np.testing.assert_array_equal(drive.speeds(np.ones((2, 2)), SPEC), np.zeros((2, 2)))
