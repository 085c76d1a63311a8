"""colony export --to mcap: a simulated, a mock-robot and an older robot recording, in both schemas,
read back message for message and compared with the recording value for value."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("foxglove")
pytest.importorskip("mcap_ros2")

from colony import load_dataset  # noqa: E402
from colony.cli import main as colony_main  # noqa: E402
from colony.logs.link_view import LINK_FIELDS  # noqa: E402
from colony.logs.odometry import DeadReckoning  # noqa: E402
from colony.sim.robot import RobotSpec  # noqa: E402
from colony.sim.world import World  # noqa: E402

from mcap_read import read_mcap  # noqa: E402

OLD = Path(__file__).parent / "golden" / "robots_v3.cds"  # written by b386678's collection tool (format 3)
SCHEMAS = {
    "foxglove": {"scan": "foxglove.LaserScan", "pose": "foxglove.PoseInFrame", "wheels": "foxglove.JointStates",
                 "tf": "foxglove.FrameTransforms", "map": "foxglove.Grid", "diagnostics": "colony.DiagnosticArray"},
    "ros2": {"scan": "sensor_msgs/msg/LaserScan", "pose": "geometry_msgs/msg/PoseStamped",
             "wheels": "sensor_msgs/msg/JointState", "tf": "tf2_msgs/msg/TFMessage",
             "map": "nav_msgs/msg/OccupancyGrid", "diagnostics": "diagnostic_msgs/msg/DiagnosticArray"},
}


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "sim.cds"
    assert colony_main(["record", "--robots", "3", "--steps", "6", "--size", "12", "--seed", "4", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def mock_run(tmp_path_factory):
    """A mock-robot recording, the world the mock robots' physics ran in, and the physics' wheel travel
    (mm) and true poses (cells) after every tick, the placed poses first."""
    import colony.hardware.mock as mock_module
    from tools.collect_from_robots import main

    made, ticks, build = [], [], mock_module.simulated_colony

    def watched(*args, **kwargs):
        mock = build(*args, **kwargs)
        physics, advance = mock.physics, mock.physics.advance
        ticks.append((physics.wheel_travel_mm().copy(), physics.poses()))

        def ticked(speeds):
            advance(speeds)
            ticks.append((physics.wheel_travel_mm().copy(), physics.poses()))

        physics.advance = ticked
        made.append(mock)
        return mock

    out = tmp_path_factory.mktemp("robots") / "robots.cds"
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(mock_module, "simulated_colony", watched)
        assert main(["--mock", "can", "--steps", "25", "--robots", "1,2", "--out", str(out), "--quiet"]) == 0
    (mock,) = made
    return out, mock.physics.swarm.world, ticks


@pytest.fixture(scope="module")
def mock_robots(mock_run):
    return mock_run[0]


def _check_map(messages, schemas, names, world, scale, stamp):
    """One occupancy grid of ``world`` on /map, in metres, row 0 the bottom row (as Grid and OccupancyGrid read it)."""
    (log_time, grid), = messages["/map"]
    assert schemas["/map"] == names["map"] and log_time == grid["stamp"] == stamp and grid["frame"] == "map"
    assert (grid["width"], grid["height"]) == (world.cols, world.rows)
    assert np.float32(grid["cell"]) == np.float32(world.cell_size * scale)
    np.testing.assert_array_equal(np.frombuffer(grid["data"], np.uint8).reshape(world.rows, world.cols),
                                  np.where(world.solid, 100, 0))


def _export(recording, schema, tmp_path, capsys):
    out = tmp_path / f"{recording.stem}-{schema}.mcap"
    assert colony_main(["export", str(recording), "--to", "mcap", "--schema", schema, "--out", str(out)]) == 0
    printed, err = capsys.readouterr()
    assert "keeps no map" not in err and "/tf_static" not in err  # both recordings exported here keep theirs
    messages, schemas, metadata = read_mcap(out)
    assert f"to {out} ({sum(map(len, messages.values()))} messages, {schema} schemas)" in printed  # counts all
    return messages, schemas, metadata


def _by_robot(data):
    """{robot: row indices in step order}, the steps in order."""
    order = np.lexsort((data.robot, data.step))
    return {int(r): order[data.robot[order] == r] for r in np.unique(data.robot)}, np.unique(data.step)


def _check_common(data, messages, schemas, names, scale, times_ns, poses, pose_topic, pose_frame):
    """Scans, wheel speeds, poses and transforms: one message per robot per step, value for value."""
    rows, steps = _by_robot(data)
    first, last = np.float32(np.deg2rad(-45)), np.float32(np.deg2rad(45))
    for robot, mine in rows.items():
        scans = messages[f"/robot_{robot}/scan"]
        assert schemas[f"/robot_{robot}/scan"] == names["scan"] and len(scans) == len(steps) == len(mine)
        for (log_time, scan), row in zip(scans, mine):
            assert log_time == scan["stamp"] == times_ns[row]
            assert scan["frame"] == f"robot_{robot}/base_link"
            # REP 103: counter-clockwise from the right-most ray, 7 rays 15 degrees apart.
            assert np.float32(scan["first"]) == first and np.float32(scan["last"]) == last
            if "increment" in scan:  # ROS 2's LaserScan says more
                assert np.float32(scan["increment"]) == np.float32(np.deg2rad(15))
                assert scan["range_min"] == scan["time_increment"] == scan["scan_time"] == 0
                assert scan["range_max"] == np.float32(5.0 * scale) and scan["intensities"] == []
            expected = (data.observations[row].astype(np.float64) * scale).astype(np.float32)
            np.testing.assert_array_equal(np.asarray(scan["ranges"], dtype=np.float32), expected)
        wheels = messages[f"/robot_{robot}/wheel_speeds"]
        assert schemas[f"/robot_{robot}/wheel_speeds"] == names["wheels"] and len(wheels) == len(mine)
        for (log_time, message), row in zip(wheels, mine):
            assert log_time == message["stamp"] == times_ns[row] and message["names"] == ["left_wheel", "right_wheel"]
            assert message.get("frame", f"robot_{robot}/base_link") == f"robot_{robot}/base_link"
            np.testing.assert_array_equal(message["velocity"], data.actions[row].astype(np.float64) * scale)
        pose_messages = messages[pose_topic(robot)]
        assert schemas[pose_topic(robot)] == names["pose"] and len(pose_messages) == len(mine)
        for k, ((log_time, pose), row) in enumerate(zip(pose_messages, mine)):
            assert log_time == pose["stamp"] == times_ns[row] and pose["frame"] == pose_frame(robot)
            x, y, heading = poses[robot][k]
            np.testing.assert_allclose([pose["x"], pose["y"], pose["z"]], [x * scale, y * scale, 0.0], rtol=0, atol=1e-12)
            assert math.isclose(math.remainder(pose["heading"] - heading, 2 * math.pi), 0.0, abs_tol=1e-9)
    transforms = messages["/tf"]
    assert schemas["/tf"] == names["tf"] and len(transforms) == len(steps)
    for k, (log_time, message) in enumerate(transforms):
        assert [(parent, child) for _, parent, child, *_ in message["transforms"]] == [
            (pose_frame(r), f"robot_{r}/base_link") for r in rows]
        for (stamp, _, _, x, y, heading), robot in zip(message["transforms"], rows):
            assert stamp == log_time == times_ns[rows[robot][k]]
            np.testing.assert_allclose([x, y], np.asarray(poses[robot][k][:2]) * scale, rtol=0, atol=1e-12)
            assert math.isclose(math.remainder(heading - poses[robot][k][2], 2 * math.pi), 0.0, abs_tol=1e-9)


@pytest.mark.parametrize("schema", ["foxglove", "ros2"])
def test_a_simulated_recording_reads_back_message_for_message(simulated, schema, tmp_path, capsys):
    data = load_dataset(simulated)
    messages, schemas, metadata = _export(simulated, schema, tmp_path, capsys)
    names = SCHEMAS[schema]
    times_ns = np.round(data.step * RobotSpec().dt * 1e9).astype(np.int64)  # the timeline: step x dt
    rows, steps = _by_robot(data)
    poses = {robot: data.poses[mine] for robot, mine in rows.items()}  # true poses, on the map
    _check_common(data, messages, schemas, names, 1.0, times_ns, poses,
                  pose_topic=lambda r: f"/robot_{r}/pose", pose_frame=lambda r: "map")
    world = World.from_text(data.metadata["world_map"], cell_size=data.metadata["cell_size"])
    _check_map(messages, schemas, names, world, 1.0, 0)
    assert "/diagnostics" not in messages  # no link in a simulation
    assert set(messages) == {"/map", "/tf"} | {f"/robot_{r}/{c}" for r in range(3) for c in ("scan", "pose", "wheel_speeds")}
    assert json.loads(metadata["colony"]["recording"])["world_map"] == data.metadata["world_map"]


def _dead_reckoned(data):
    rows, _ = _by_robot(data)
    spec, cell_mm = RobotSpec(), float(data.metadata["cell_mm"])
    reckoning = DeadReckoning(len(rows), wheel_base=spec.wheel_base, mm_per_unit=cell_mm,
                              max_speed_mm_s=spec.max_wheel_speed * cell_mm)
    times = data.times if data.times is not None else data.step / data.metadata["rate_hz"]
    ids = list(rows)
    steps = np.stack([rows[r] for r in ids], axis=1)  # (T, R) row indices
    out = np.stack([reckoning.update(data.odometry[k], float(times[k[0]])) for k in steps])
    return {robot: out[:, i] for i, robot in enumerate(ids)}


@pytest.mark.parametrize("schema", ["foxglove", "ros2"])
def test_a_mock_robot_recording_reads_back_with_dead_reckoned_poses_and_diagnostics(mock_run, schema, tmp_path,
                                                                                    capsys):
    mock_robots, world, _ = mock_run
    data = load_dataset(mock_robots)
    messages, schemas, _ = _export(mock_robots, schema, tmp_path, capsys)
    names = SCHEMAS[schema]
    times_ns = np.round(data.times * 1e9).astype(np.int64)  # the host's clock
    poses = _dead_reckoned(data)
    assert any(np.abs(p[-1, :2]).max() > 0.1 for p in poses.values())  # the robots drove
    _check_common(data, messages, schemas, names, data.metadata["cell_mm"] / 1000, times_ns, poses,
                  pose_topic=lambda r: f"/robot_{r}/pose_dead_reckoned", pose_frame=lambda r: f"robot_{r}/odom")
    # The map the mock robots ran in, once, with the first step, in the recording's cells of cell_mm.
    _check_map(messages, schemas, names, world, data.metadata["cell_mm"] / 1000, times_ns.min())
    rows, steps = _by_robot(data)
    diagnostics = messages["/diagnostics"]
    assert schemas["/diagnostics"] == names["diagnostics"] and len(diagnostics) == len(steps)
    statuses = data.metadata["link_statuses"]
    for k, (log_time, message) in enumerate(diagnostics):
        assert [s[1] for s in message["status"]] == [f"robot_{r}" for r in rows]
        for (level, _, text, hardware_id, values), robot in zip(message["status"], rows):
            link = data.link[rows[robot][k]]
            assert log_time == message["stamp"] == times_ns[rows[robot][k]] and hardware_id == str(robot)
            assert values["status"] == text == statuses[int(link[0])] == "enabled" and level == 0
            assert values["health"] == "ok"
            assert {name: values[name] for name in LINK_FIELDS[2:]} == {
                name: str(int(v)) for name, v in zip(LINK_FIELDS[2:], link[2:])}
            assert values["cycles"] == str(k + 1)


def _compose(start, pose):
    """``pose`` (x, y, heading) in the frame at ``start`` (x, y, heading), in start's frame."""
    c, s = np.cos(start[2]), np.sin(start[2])
    return np.array([start[0] + c * pose[0] - s * pose[1], start[1] + s * pose[0] + c * pose[1], start[2] + pose[2]])


def _true_at(ticks, row, travel_mm):
    """The mock's true pose of physics row ``row`` at the tick whose wheel travel a reading of ``travel_mm`` shows
    (the wire rounds it to whole mm; a robot that did not move since has the same pose)."""
    errors = [np.abs(travel[row] - travel_mm).max() for travel, _ in ticks]
    best = int(np.argmin(errors))
    assert errors[best] <= 1.0, f"no tick of the mock shows wheel travel {travel_mm}"
    return ticks[best][1][row]


@pytest.mark.parametrize("schema", ["foxglove", "ros2"])
def test_the_static_transform_puts_each_dead_reckoned_pose_where_the_mock_robot_is(mock_run, schema, tmp_path,
                                                                                  capsys):
    mock_robots, _, ticks = mock_run
    data = load_dataset(mock_robots)
    messages, schemas, _ = _export(mock_robots, schema, tmp_path, capsys)
    scale = data.metadata["cell_mm"] / 1000
    placed = ticks[0][1]  # where the mock put robots 1 and 2 (physics rows 0 and 1)
    assert data.metadata["start_poses"] == {"1": placed[0].tolist(), "2": placed[1].tolist()}
    first_ns = int(np.round(data.times.min() * 1e9))
    (log_time, message), = messages["/tf_static"]  # both robots' odometry came with the first cycle
    assert schemas["/tf_static"] == SCHEMAS[schema]["tf"] and log_time == first_ns
    starts = {}
    assert len(message["transforms"]) == 2
    for (stamp, parent, child, x, y, heading), robot, pose in zip(message["transforms"], (1, 2), placed):
        assert (stamp, parent, child) == (first_ns, "map", f"robot_{robot}/odom")
        np.testing.assert_allclose([x, y], pose[:2] * scale, rtol=0, atol=1e-12)
        assert math.isclose(math.remainder(heading - pose[2], 2 * math.pi), 0.0, abs_tol=1e-9)
        starts[robot] = np.array([x, y, heading])
    rows, _ = _by_robot(data)
    drove = 0.0
    for row, robot in enumerate((1, 2)):
        for k, (index, (_, pose)) in enumerate(zip(rows[robot], messages[f"/robot_{robot}/pose_dead_reckoned"])):
            on_map = _compose(starts[robot], [pose["x"], pose["y"], pose["heading"]])
            true = _true_at(ticks, row, data.odometry[index])
            # Exact where it was placed; then integration, and the wire's whole mm: 1 mm of a wheel over the
            # 50 mm wheel base turns 0.02 rad.
            near_cells, near_rad = (1e-9, 1e-9) if k == 0 else (0.02, 0.03)
            np.testing.assert_allclose(on_map[:2] / scale, true[:2], rtol=0, atol=near_cells)
            assert abs(math.remainder(on_map[2] - true[2], 2 * math.pi)) <= near_rad
            drove = max(drove, float(np.hypot(*(true[:2] - placed[row][:2]))))
    assert drove > 0.1  # the robots drove away from where they were placed


@pytest.mark.parametrize("schema", ["foxglove", "ros2"])
def test_a_robot_recording_of_format_3_exports_on_a_timeline_of_its_rate(schema, tmp_path, capsys):
    data = load_dataset(OLD)
    assert data.metadata["format_version"] == 3 and data.times is None and data.link is None
    out = tmp_path / "old.mcap"
    assert colony_main(["export", str(OLD), "--to", "mcap", "--schema", schema, "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "no host times: step k is placed at k / rate_hz (50.0 Hz)" in err
    assert "the recording keeps no map (world 'mock:maze'): the export has no /map" in err
    assert ("the recording (format version 3) keeps no start poses: the export writes no transform from map to "
            "any robot's odom frame (no /tf_static)") in err
    messages, schemas, _ = read_mcap(out)
    assert "/map" not in messages and "/tf_static" not in messages
    times_ns = np.round(data.step / 50.0 * 1e9).astype(np.int64)
    _check_common(data, messages, schemas, SCHEMAS[schema], data.metadata["cell_mm"] / 1000, times_ns,
                  _dead_reckoned(data), pose_topic=lambda r: f"/robot_{r}/pose_dead_reckoned",
                  pose_frame=lambda r: f"robot_{r}/odom")
    assert "/diagnostics" not in messages  # an older recording has no link column


def test_the_export_refuses_a_schema_without_mcap_and_an_existing_output(simulated, tmp_path, capsys):
    assert colony_main(["export", str(simulated), "--to", "parquet", "--schema", "ros2",
                        "--out", str(tmp_path / "x.parquet")]) == 2
    assert "--schema chooses an MCAP file's message types; it goes with --to mcap" in capsys.readouterr().err
    assert not (tmp_path / "x.parquet").exists()
    out = tmp_path / "taken.mcap"
    out.write_bytes(b"mine")
    assert colony_main(["export", str(simulated), "--to", "mcap", "--out", str(out)]) == 2
    assert "exists; give --force" in capsys.readouterr().err and out.read_bytes() == b"mine"
    assert colony_main(["export", str(simulated), "--to", "mcap", "--out", str(out), "--force"]) == 0
    assert out.read_bytes()[:8] == b"\x89MCAP0\r\n"
