"""The live view: a WebSocket client subscribes (Foxglove WebSocket protocol) and decodes what a
simulated run, mock robots through the collection tool and hardware_env(live=...) stream."""

import threading
import time

import numpy as np
import pytest

pytest.importorskip("foxglove")
pytest.importorskip("websockets")

from colony import load_dataset  # noqa: E402
from colony.cli import main as colony_main  # noqa: E402
from colony.sim.world import World  # noqa: E402

from foxglove_client import FoxgloveClient  # noqa: E402
from mcap_read import read_mcap  # noqa: E402

BOUND_S = 60.0
"""How long any event may take on a loaded machine before the test fails."""


class Background:
    """A command's main(argv) on a thread; its printed live-view URL found in pytest's captured stdout."""

    def __init__(self, main, argv, capsys):
        self.capsys = capsys
        self.printed = ""
        self.status = None
        self.error = None
        self.thread = threading.Thread(target=self._run, args=(main, argv), daemon=True)
        self.thread.start()

    def _run(self, main, argv):
        try:
            self.status = main(argv)
        except BaseException as err:  # handed to the test, which fails with it
            self.error = err

    def url(self):
        deadline = time.monotonic() + BOUND_S
        while time.monotonic() < deadline:
            self.printed += self.capsys.readouterr().out
            for word in self.printed.split():
                if word.startswith("ws://"):
                    return word.rstrip(":")
            if self.error is not None or not self.thread.is_alive():
                raise AssertionError(f"the command ended before its live view started: {self.error!r} {self.printed!r}")
            time.sleep(0.01)  # polling the captured output, not waiting for the event itself
        raise AssertionError(f"no live view URL printed within {BOUND_S} s: {self.printed!r}")

    def join(self):
        self.thread.join(BOUND_S)
        assert not self.thread.is_alive(), f"the command did not end within {BOUND_S} s"
        if self.error is not None:
            raise self.error
        return self.status


def _subscribed(url, topics):
    client = FoxgloveClient(url, timeout_s=BOUND_S)
    client.wait_for_channels(set(topics))
    for topic in topics:
        client.subscribe(topic)
    return client


def test_a_live_simulated_run_is_received_and_decoded_and_matches_its_recording(tmp_path, capsys):
    out, alongside = tmp_path / "run.cds", tmp_path / "live.mcap"
    run = Background(colony_main, ["record", "--robots", "2", "--steps", "60", "--size", "12", "--out", str(out),
                                   "--live", "--live-port", "0", "--live-wait", str(BOUND_S), "--live-speed", "5",
                                   "--live-mcap", str(alongside)], capsys)
    client = _subscribed(run.url(), ["/robot_1/scan", "/map"])
    log_time, scan = client.next_message("/robot_1/scan")
    _, grid = client.next_message("/map")
    client.close()
    assert run.join() == 0
    data = load_dataset(out)
    step = round(log_time / 1e9 / 0.1)  # the timeline is step x dt
    row = np.flatnonzero((data.robot == 1) & (data.step == step))[0]
    assert scan.frame_id == "robot_1/base_link" and np.isclose(scan.start_angle, -np.pi / 4)
    np.testing.assert_array_equal(np.asarray(scan.ranges, np.float32), data.observations[row])
    assert grid.column_count == 12 and len(grid.data) == 144
    # What was streamed is in the MCAP file alongside: every step of both robots, the map once.
    messages, _, _ = read_mcap(alongside)
    assert len(messages["/robot_1/scan"]) == len(messages["/robot_0/scan"]) == 60
    assert [t for t, _ in messages["/robot_1/scan"]].count(log_time) == 1
    assert len(messages["/map"]) >= 1


def test_live_mock_robots_are_received_and_decoded_with_their_diagnostics(tmp_path, capsys):
    from tools.collect_from_robots import main

    out = tmp_path / "robots.cds"
    run = Background(main, ["--mock", "can", "--steps", "75", "--robots", "1,2", "--out", str(out), "--quiet",
                            "--live", "--live-port", "0", "--live-wait", str(BOUND_S)], capsys)
    client = _subscribed(run.url(), ["/robot_2/scan", "/diagnostics", "/map", "/tf_static"])
    log_time, scan = client.next_message("/robot_2/scan")
    _, diagnostics = client.next_message("/diagnostics")
    _, grid = client.next_message("/map")
    _, placed = client.next_message("/tf_static")
    client.close()
    assert run.join() == 0
    data = load_dataset(out)
    # The odom frames where the mock placed the robots (the recording's start_poses), in metres.
    scale = data.metadata["cell_mm"] / 1000
    assert [(t.parent_frame_id, t.child_frame_id) for t in placed.transforms] == [
        ("map", "robot_1/odom"), ("map", "robot_2/odom")]
    for transform, robot in zip(placed.transforms, ("1", "2")):
        x, y, heading = data.metadata["start_poses"][robot]
        assert (transform.translation.x, transform.translation.y) == pytest.approx((x * scale, y * scale), abs=1e-12)
        assert 2 * np.arctan2(transform.rotation.z, transform.rotation.w) == pytest.approx(heading, abs=1e-12)
    world = World.from_text(data.metadata["world_map"])  # the mock robots' map, as the recording keeps it
    assert grid.column_count == world.cols and grid.frame_id == "map"
    np.testing.assert_array_equal(np.frombuffer(grid.data, np.uint8), np.where(world.solid, 100, 0).ravel())
    row = np.flatnonzero((data.robot == 2) & (np.round(data.times * 1e9).astype(np.int64) == log_time))[0]
    expected = (data.observations[row].astype(np.float64) * data.metadata["cell_mm"] / 1000).astype(np.float32)
    np.testing.assert_array_equal(np.asarray(scan.ranges, np.float32), expected)
    assert [s["name"] for s in diagnostics["status"]] == ["robot_1", "robot_2"]
    assert {s["message"] for s in diagnostics["status"]} == {"enabled"}


def test_hardware_env_live_streams_scans_and_a_dead_reckoned_pose_that_follows_the_robot():
    from colony.hardware.env import hardware_env
    from colony.hardware.mock import serve, simulated_colony
    from colony.logs.live import LiveView, robots_scene
    from colony.sim.robot import RobotSpec
    from firmware_protocol.host.link import Link, LinkConfig

    mock = simulated_colony("empty", robot_ids=(1, 2), seed=5, watchdog_s=2.0)
    link = Link(serve(mock, "can"), LinkConfig(robot_ids=(1, 2), hello_timeout_s=5.0))
    view = LiveView(robots_scene((1, 2), RobotSpec(), 100.0), port=0)
    env = hardware_env(link, max_cycles=40, live=view)
    try:
        assert env.live_view is view
        client = _subscribed(view.url, ["/robot_1/scan", "/robot_1/pose_dead_reckoned"])
        assert view.wait_for_client(BOUND_S)
        start = mock.physics.poses()[0].copy()
        env.reset()
        _, scan = client.next_message("/robot_1/scan")
        assert scan.frame_id == "robot_1/base_link" and len(scan.ranges) == 7
        done = False
        while not done:  # a left curve, then truncation's stand-still cycles
            *_, truncations, _ = env.step({"robot_0": np.array([0.8, 1.2], np.float32),
                                           "robot_1": np.zeros(2, np.float32)})
            done = all(truncations.values())
        end = mock.physics.poses()[0]
        # Every cycle's pose was streamed (reset's, 40 steps, the stand-still ones): the last is at rest.
        poses = [client.next_message("/robot_1/pose_dead_reckoned")[1] for _ in range(link.counters.cycles)]
        pose = poses[-1]
        client.close()
    finally:
        env.close()
        mock.stop()
    assert pose is not None and pose.frame_id == "robot_1/odom"
    # The odom frame is where the robot stood at its first reading: placed there, the dead-reckoned
    # pose lands where the simulated robot is (cells; the scene's metres are tenths of a cell here).
    x, y = pose.pose.position.x / 0.1, pose.pose.position.y / 0.1
    heading = 2 * np.arctan2(pose.pose.orientation.z, pose.pose.orientation.w)
    c, s = np.cos(start[2]), np.sin(start[2])
    assert np.hypot(x, y) > 0.3  # it drove
    np.testing.assert_allclose([start[0] + c * x - s * y, start[1] + s * x + c * y], end[:2], atol=0.03)
    assert abs(np.angle(np.exp(1j * (start[2] + heading - end[2])))) < 0.03



def test_colony_render_live_streams_what_its_mcap_alongside_holds(tmp_path, capsys):
    alongside = tmp_path / "render.mcap"
    run = Background(colony_main, ["render", "--robots", "2", "--steps", "40", "--size", "12", "--out",
                                   str(tmp_path / "pictures"), "--live", "--live-port", "0", "--live-wait",
                                   str(BOUND_S), "--live-speed", "5", "--live-mcap", str(alongside)], capsys)
    client = _subscribed(run.url(), ["/robot_0/scan", "/robot_0/pose"])
    log_time, scan = client.next_message("/robot_0/scan")
    _, pose = client.next_message("/robot_0/pose")
    client.close()
    assert run.join() == 0 and (tmp_path / "pictures" / "maze.png").exists()
    messages, _, _ = read_mcap(alongside)
    assert len(messages["/robot_0/scan"]) == 40  # one per step, the readings each action was chosen from
    saved = dict(messages["/robot_0/scan"])[log_time]
    np.testing.assert_array_equal(np.asarray(scan.ranges, np.float32), np.asarray(saved["ranges"], np.float32))
    assert pose.frame_id == "map" and 0 < pose.pose.position.x < 12 and 0 < pose.pose.position.y < 12


def test_a_client_that_joins_late_still_gets_the_map():
    from colony.logs.live import LiveView, SimulatorLive, simulator_scene
    from colony.sim.robot import RobotSpec
    from colony.sim.worldgen import make_world

    world = make_world("maze", 10, seed=1)
    with LiveView(simulator_scene(world, 1, RobotSpec()), port=0) as view:
        live = SimulatorLive(view, speed=None)
        step = np.zeros((1, 7), np.float32), np.zeros((1, 2)), np.array([[1.5, 1.5, 0.0]])
        for k in range(3):  # the map went out with step 0, before anyone listened
            live.log_step(k, *step)
        client = _subscribed(view.url, ["/map"])
        deadline = time.monotonic() + BOUND_S
        k = 3
        while not client.has("/map") and time.monotonic() < deadline:
            live.log_step(k, *step)  # the map goes out again with the step after the subscription came in
            k += 1
            client.pump(0.05)
        log_time, grid = client.next_message("/map")
        client.close()
    assert log_time == 0 and grid.column_count == 10  # the map as of the run's start
    np.testing.assert_array_equal(np.frombuffer(grid.data, np.uint8).reshape(10, 10), np.where(world.solid, 100, 0))


def test_a_client_that_joins_late_still_gets_the_odom_frames_placed():
    from colony.logs.live import LiveView, robots_scene
    from colony.logs.steps import StepRows
    from colony.sim.robot import RobotSpec
    from colony.sim.worldgen import make_world

    scene = robots_scene((3, 4), RobotSpec(), 100.0, make_world("empty", 8, seed=0),
                         start_poses=np.array([[1.5, 2.5, 0.3], [4.0, 4.0, -2.0]]))

    def rows(k, placed=()):
        return StepRows(time_ns=k * 10**8, step=k, ranges=np.zeros((2, 7), np.float32),
                        speeds=np.zeros((2, 2), np.float32), poses=np.zeros((2, 3)), placed=placed)

    with LiveView(scene, port=0) as view:
        view.log(rows(0, placed=(0,)))  # robot 3 is placed before anyone listens; robot 4 never is
        client = _subscribed(view.url, ["/tf_static"])
        deadline = time.monotonic() + BOUND_S
        k = 1
        while not client.has("/tf_static") and time.monotonic() < deadline:
            view.log(rows(k))  # sent again with the step after the subscription came in
            k += 1
            client.pump(0.05)
        log_time, placed = client.next_message("/tf_static")
        client.close()
    (transform,) = placed.transforms
    assert log_time == 0 and transform.timestamp.seconds == transform.timestamp.nanos == 0  # as of when placed
    assert (transform.parent_frame_id, transform.child_frame_id) == ("map", "robot_3/odom")
    assert (transform.translation.x, transform.translation.y) == pytest.approx((0.15, 0.25), abs=1e-12)
    assert 2 * np.arctan2(transform.rotation.z, transform.rotation.w) == pytest.approx(0.3, abs=1e-12)
