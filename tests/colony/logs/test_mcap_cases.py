"""The MCAP export's edge cases on recordings made by hand: a robot missing a step, another robot
geometry and cell size, the metadata a timeline needs, and what cannot be exported."""

from dataclasses import asdict

import numpy as np
import pytest

pytest.importorskip("foxglove")
pytest.importorskip("mcap_ros2")

from colony.errors import ConfigError, DatasetError  # noqa: E402
from colony.export.mcap_file import write_mcap  # noqa: E402
from colony.learning.dataset import Dataset  # noqa: E402
from colony.sim.robot import RobotSpec  # noqa: E402
from colony.sim.world import World  # noqa: E402

from mcap_read import read_mcap  # noqa: E402

SPEC = RobotSpec(max_range=3.0, sensor_spacing_deg=10.0, dt=0.25)


def _simulated(robots, steps, *, drop=None, cell_size=0.5):
    """Rows of robots x steps (the row (robot, step) ``drop`` left out), a 5x4 world of ``cell_size``."""
    pairs = [(r, k) for k in range(steps) for r in robots if (r, k) != drop]
    n = len(pairs)
    solid = np.ones((4, 5), bool)
    solid[1:3, 1:4] = False
    world = World(solid, cell_size=cell_size)
    return Dataset(
        observations=np.arange(n * 7, dtype=np.float32).reshape(n, 7) / 10,
        actions=np.arange(n * 2, dtype=np.float32).reshape(n, 2) / 4,
        robot=np.array([r for r, _ in pairs]), step=np.array([k for _, k in pairs]), valid=np.ones(n, bool),
        metadata={"source": "sim", "num_sensors": 7, "num_actions": 2, "robot": asdict(SPEC),
                  "world_map": world.to_text(), "cell_size": cell_size},
        poses=np.column_stack([np.full(n, 1.2), np.full(n, 0.8), np.linspace(0, 1, n)]),
    )


@pytest.mark.parametrize("schema", ["foxglove", "ros2"])
def test_a_robot_without_a_row_at_a_step_shows_no_reading_there(schema, tmp_path):
    data = _simulated((3, 5), 3, drop=(5, 1))
    count = write_mcap(data, tmp_path / "gap.mcap", schema=schema)
    messages, _, _ = read_mcap(tmp_path / "gap.mcap")
    assert count == sum(map(len, messages.values()))
    scans = [scan for _, scan in messages["/robot_5/scan"]]
    assert len(scans) == 3 and np.isnan(scans[1]["ranges"]).all()  # NaN, never zeros or another robot's
    np.testing.assert_array_equal(np.asarray(scans[2]["ranges"], np.float32), data.observations[-1])
    times = [t for t, _ in messages["/robot_3/scan"]]
    assert times == [0, 250_000_000, 500_000_000]  # step x dt of the recorded robot


@pytest.mark.parametrize("schema", ["foxglove", "ros2"])
def test_the_recorded_robot_and_world_set_the_scan_angles_and_the_grid(schema, tmp_path):
    write_mcap(_simulated((0,), 2, cell_size=0.5), tmp_path / "one.mcap", schema=schema)
    messages, _, _ = read_mcap(tmp_path / "one.mcap")
    (_, scan), _ = messages["/robot_0/scan"]
    assert np.float32(scan["first"]) == np.float32(np.deg2rad(-30)) and np.float32(scan["last"]) == np.float32(np.deg2rad(30))
    if schema == "ros2":
        assert np.float32(scan["increment"]) == np.float32(np.deg2rad(10)) and scan["range_max"] == 3.0
    (_, grid), = messages["/map"]
    assert (grid["width"], grid["height"], grid["cell"]) == (5, 4, 0.5)


def _robots(**metadata):
    n = 4
    return Dataset(np.ones((n, 7), np.float32), np.zeros((n, 2), np.float32), np.array([1, 2, 1, 2]),
                   np.array([0, 0, 1, 1]), np.ones(n, bool),
                   {"source": "hardware", "num_sensors": 7, "num_actions": 2, **metadata},
                   odometry=np.zeros((n, 2)))


def test_what_cannot_be_exported_is_refused_saying_why(tmp_path):
    out = tmp_path / "x.mcap"
    with pytest.raises(ConfigError, match="unknown MCAP schema 'rosbag'; choose one of foxglove, ros2"):
        write_mcap(_simulated((0,), 1), out, schema="rosbag")
    empty = _simulated((0,), 1)
    empty = Dataset(empty.observations[:0], empty.actions[:0], empty.robot[:0], empty.step[:0], empty.valid[:0],
                    empty.metadata)
    with pytest.raises(ConfigError, match="no rows"):
        write_mcap(empty, out)
    joined = Dataset.concatenate([_simulated((0,), 1), _simulated((0,), 1)])
    with pytest.raises(ConfigError, match="one recording, not several"):
        write_mcap(joined, out)
    with pytest.raises(DatasetError, match="needs cell_mm"):
        write_mcap(_robots(rate_hz=50.0), out)
    with pytest.raises(DatasetError, match="needs rate_hz"):
        write_mcap(_robots(cell_mm=100.0), out)
    bad_robot = _simulated((0,), 1)
    with pytest.raises(DatasetError, match="robot parameters are not valid"):
        write_mcap(Dataset(bad_robot.observations, bad_robot.actions, bad_robot.robot, bad_robot.step, bad_robot.valid,
                           {**bad_robot.metadata, "robot": {**asdict(SPEC), "max_range": -1.0}}), out)
    assert not out.exists()


@pytest.mark.parametrize("schema", ["foxglove", "ros2"])
def test_a_robot_recording_of_a_calibration_arena_exports_the_arena_as_the_map(schema, tmp_path):
    from colony.hardware.arena import ARENAS

    bench = ARENAS["bench"]  # real robots on the bench: the recording keeps the arena, not a world_map
    write_mcap(_robots(cell_mm=50.0, rate_hz=50.0, arena=bench.to_json()), tmp_path / "bench.mcap",
               schema=schema)
    messages, _, _ = read_mcap(tmp_path / "bench.mcap")
    (_, grid), = messages["/map"]
    assert (grid["width"], grid["height"], np.float32(grid["cell"])) == (10, 9, np.float32(0.05))
    np.testing.assert_array_equal(np.frombuffer(grid["data"], np.uint8).reshape(9, 10),
                                  np.where(bench.world.solid, 100, 0))
    # Every robot starts the routine at the arena's start: there its odom frame lies, in metres.
    (_, placed), = messages["/tf_static"]
    x, y, heading = bench.start
    assert [t[1:] for t in placed["transforms"]] == [
        ("map", f"robot_{r}/odom", pytest.approx(x * 0.05), pytest.approx(y * 0.05), pytest.approx(heading, abs=1e-12))
        for r in (1, 2)]
    with pytest.raises(DatasetError, match="the recording's arena lacks start"):
        write_mcap(_robots(cell_mm=50.0, rate_hz=50.0, arena={"map": bench.world.to_text()}), tmp_path / "x.mcap")


def test_the_map_note_says_when_a_robot_recording_keeps_no_map():
    from colony.export.mcap_file import map_note

    assert map_note(_robots(cell_mm=50.0, world="physical")) == (
        "the recording keeps no map (world 'physical'): the export has no /map; each robot's dead-reckoned pose "
        "is in its own odom frame")
    assert map_note(_simulated((0,), 1)) is None


def _placed_robots(odometry, actions, **metadata):
    """Robots 1 and 2 over three steps with these (3, 2, 2) odometry readings and speeds, placed at known poses."""
    n = 6
    return Dataset(np.ones((n, 7), np.float32), np.asarray(actions, np.float32).reshape(n, 2),
                   np.array([1, 2] * 3), np.repeat([0, 1, 2], 2), np.ones(n, bool),
                   {"source": "hardware", "num_sensors": 7, "num_actions": 2, "cell_mm": 100.0, "rate_hz": 10.0,
                    "start_poses": {"1": [2.0, 3.0, 0.5], "2": [4.0, 1.0, -1.0]}, **metadata},
                   odometry=np.asarray(odometry, np.float64).reshape(n, 2))


@pytest.mark.parametrize("schema", ["foxglove", "ros2"])
def test_an_odom_frame_is_placed_at_the_first_odometry_reading_of_a_robot_that_stood_still(schema, tmp_path):
    from colony.export.mcap_file import placement_note

    nan = [np.nan, np.nan]
    # Robot 2's first odometry comes at step 2; it was told to stand still till then: placed at step 2.
    still = _placed_robots([[[0, 0], nan], [[5, 5], nan], [[9, 9], [0, 0]]],
                           [[[1, 1], [0, 0]], [[1, 1], [0, 0]], [[0, 0], [1, 1]]])
    assert placement_note(still) is None
    write_mcap(still, tmp_path / "still.mcap", schema=schema)
    messages, _, _ = read_mcap(tmp_path / "still.mcap")
    first, later = messages["/tf_static"]
    assert (first[0], later[0]) == (0, 200_000_000)  # step k at k / rate_hz
    assert [t[:3] for t in first[1]["transforms"]] == [(0, "map", "robot_1/odom")]
    # Each message holds every odom frame placed so far, each as of when it was placed (as tf2's static broadcaster).
    assert [t[:3] for t in later[1]["transforms"]] == [(0, "map", "robot_1/odom"), (200_000_000, "map", "robot_2/odom")]
    np.testing.assert_allclose([t[3:] for t in later[1]["transforms"]], [[0.2, 0.3, 0.5], [0.4, 0.1, -1.0]], atol=1e-12)
    # Robot 2 was told to move before its first odometry reading: its odom frame is not where it was placed.
    moved = _placed_robots([[[0, 0], nan], [[5, 5], nan], [[9, 9], [0, 0]]],
                           [[[1, 1], [0, 0]], [[1, 1], [0.5, 0]], [[0, 0], [1, 1]]])
    write_mcap(moved, tmp_path / "moved.mcap", schema=schema)
    messages, _, _ = read_mcap(tmp_path / "moved.mcap")
    (_, only), = messages["/tf_static"]
    assert [t[2] for t in only["transforms"]] == ["robot_1/odom"]
    assert placement_note(moved) == (
        "robot 2: no start pose recorded, no odometry, or commanded to move before the first odometry reading (the "
        "odom frame is not where the robot was placed): no /tf_static transform for it; each robot's dead-reckoned "
        "pose stays in its own odom frame")


def test_start_poses_a_recording_does_not_keep_are_not_invented(tmp_path):
    from colony.export.mcap_file import placement_note

    zeros = np.zeros((3, 2, 2))
    partial = _placed_robots(zeros, zeros, start_poses={"1": [2.0, 3.0, 0.5]})  # robot 2's is not known
    write_mcap(partial, tmp_path / "partial.mcap")
    messages, _, _ = read_mcap(tmp_path / "partial.mcap")
    (_, only), = messages["/tf_static"]
    assert [t[2] for t in only["transforms"]] == ["robot_1/odom"]
    assert placement_note(partial).startswith("robot 2: no start pose recorded")
    none = _placed_robots(zeros, zeros, start_poses=None)
    world = World(np.pad(np.zeros((2, 3), bool), 1, constant_values=True))
    none = Dataset(none.observations, none.actions, none.robot, none.step, none.valid,
                   {**{k: v for k, v in none.metadata.items() if k != "start_poses"}, "world_map": world.to_text()},
                   odometry=none.odometry)
    write_mcap(none, tmp_path / "none.mcap")
    messages, _, _ = read_mcap(tmp_path / "none.mcap")
    assert "/tf_static" not in messages and "/tf" in messages
    assert placement_note(none) == (
        "the recording (format version None) keeps no start poses: the export writes no transform from map to any "
        "robot's odom frame (no /tf_static); each robot's dead-reckoned pose stays in its own odom frame, apart "
        "from /map")
    assert placement_note(_simulated((0,), 1)) is None  # true poses are on the map already
    with pytest.raises(DatasetError, match=r"robot 2's start pose in the recording must be \[x, y, heading\]"):
        write_mcap(_placed_robots(zeros, zeros, start_poses={"2": [1.0, "north", 0.0]}), tmp_path / "x.mcap")
    with pytest.raises(DatasetError, match="start_poses must map robot ids"):
        write_mcap(_placed_robots(zeros, zeros, start_poses=[[1.0, 2.0, 0.0]]), tmp_path / "x.mcap")
