"""What both message builders share: each robot's diagnostic status, the occupancy grid, the scene's checks."""

import numpy as np
import pytest

from colony.errors import ConfigError
from colony.logs.link_view import LINK_FIELDS, link_statuses
from colony.logs.steps import Scene, diagnostics, occupancy, odom_placements, quaternion
from colony.sim.world import World
from firmware_protocol.wire.vocabulary import HealthFlags

STATUSES = link_statuses()


def _row(status, health=0, counters=()):
    row = np.zeros(len(LINK_FIELDS))
    row[0] = STATUSES.index(status) if isinstance(status, str) else status
    row[1] = int(health)
    row[2:2 + len(counters)] = counters
    return row


@pytest.mark.parametrize("status, level", [
    ("enabled", 0), ("stale", 1), ("rejoined", 1), ("unknown", 1), ("offline", 2), ("rebooted", 2),
    ("watchdog", 2), ("stopped", 2), ("fault", 2), ("incompatible", 2),
])
def test_each_link_status_has_its_level_and_is_the_message(status, level):
    scene = Scene(robot_ids=(7,), link_statuses=STATUSES)
    (d,) = diagnostics(scene, _row(status)[None])
    assert (d.level, d.name, d.message, d.hardware_id) == (level, "robot_7", status, "7")
    assert dict(d.values)["status"] == status and dict(d.values)["health"] == "ok"


def test_health_flags_raise_the_level_and_are_named_and_the_counters_are_values():
    scene = Scene(robot_ids=(1, 2, 3), link_statuses=STATUSES)
    counters = np.arange(1, len(LINK_FIELDS) - 1)
    link = np.stack([_row("enabled", HealthFlags.LOW_BATTERY, counters), _row("enabled", HealthFlags.MOTOR_FAULT),
                     _row("stale", HealthFlags.LOW_BATTERY | HealthFlags.BUS_ERROR)])
    battery, motor, both = diagnostics(scene, link)
    assert (battery.level, battery.message) == (1, "enabled (LOW_BATTERY)")
    assert (motor.level, motor.message) == (2, "enabled (MOTOR_FAULT)")
    assert both.level == 1 and dict(both.values)["health"] == "LOW_BATTERY, BUS_ERROR"
    assert [k for k, _ in battery.values] == ["status", "health", *LINK_FIELDS[2:]]
    assert [v for _, v in battery.values][2:] == [str(c) for c in counters]


@pytest.mark.parametrize("code", [-1, len(STATUSES)])
def test_a_status_code_the_recording_does_not_name_is_told_as_its_code(code):
    (d,) = diagnostics(Scene(robot_ids=(1,), link_statuses=STATUSES), _row(code)[None])
    assert d.message == f"code {code}" and d.level == 2


def test_the_occupancy_grid_starts_at_the_bottom_row_and_the_quaternion_turns_about_z():
    solid = np.ones((4, 5), bool)  # a world's border is solid; inside, free cells at (row 1, col 1) and (2, 3)
    solid[1, 1] = solid[2, 3] = False
    grid = occupancy(World(solid)).reshape(4, 5)  # row 0 is the bottom row
    assert grid[1, 1] == grid[2, 3] == 0 and (grid == 0).sum() == 2 and set(grid.ravel()) == {0, 100}
    np.testing.assert_allclose(quaternion(np.pi / 2), (0, 0, np.sqrt(0.5), np.sqrt(0.5)))


@pytest.mark.parametrize("ids, scale", [((), 1.0), ((1, 1), 1.0), ((1,), 0.0), ((1,), float("nan"))])
def test_a_scene_refuses_no_or_repeated_robots_and_a_unit_that_is_no_length(ids, scale):
    with pytest.raises(ConfigError):
        Scene(robot_ids=ids, metres_per_unit=scale)


@pytest.mark.parametrize(("dead_reckoned", "poses", "phrase"), [
    (False, ((1.0, 2.0, 0.0),), "a scene of true poses has none"),
    (True, ((1.0, 2.0, 0.0),) * 2, "lists 2 poses for 1 robots"),
    (True, ((1.0, np.nan, 0.0),), "robot 7's start pose must be x, y, heading"),
    (True, ((1.0, 2.0),), "robot 7's start pose must be x, y, heading"),
])
def test_a_scene_refuses_start_poses_it_cannot_place(dead_reckoned, poses, phrase):
    with pytest.raises(ConfigError, match=phrase):
        Scene(robot_ids=(7,), dead_reckoned=dead_reckoned, start_poses=poses)


def test_an_odom_frame_is_placed_at_the_start_pose_in_metres():
    scene = Scene(robot_ids=(4, 9), metres_per_unit=0.05, dead_reckoned=True, start_poses=((2.0, 4.0, 1.5), None))
    assert scene.placed and not Scene(robot_ids=(4,), dead_reckoned=True, start_poses=(None,)).placed
    (placement,) = odom_placements(scene, (0,), 123)
    assert (placement.time_ns, placement.parent, placement.child) == (123, "map", "robot_4/odom")
    assert (placement.x_m, placement.y_m, placement.heading) == pytest.approx((0.1, 0.2, 1.5))
    with pytest.raises(ConfigError, match="robot 9 has no start pose"):
        odom_placements(scene, (1,), 0)
