"""The --live flags: refused without --live, a port in use and a missing extra said plainly."""

import socket
import sys

import pytest

pytest.importorskip("foxglove")

from colony.cli import main as colony_main  # noqa: E402
from colony.errors import MissingExtraError, OutputError  # noqa: E402
from colony.logs.live import DEFAULT_HOST, LiveView, simulator_scene  # noqa: E402
from colony.sim.robot import RobotSpec  # noqa: E402
from colony.sim.worldgen import make_world  # noqa: E402


@pytest.mark.parametrize("flag", [["--live-port", "0"], ["--live-host", "0.0.0.0"], ["--live-wait", "1"],
                                  ["--live-speed", "2"], ["--live-mcap", "x.mcap"]])
def test_a_live_option_without_live_is_refused_before_anything_is_written(flag, tmp_path, capsys):
    out = tmp_path / "run.cds"
    assert colony_main(["record", "--steps", "2", "--out", str(out), *flag]) == 2
    assert f"{flag[0]} sets up the live view; give --live too" in capsys.readouterr().err
    assert not out.exists()


def test_the_collection_tool_refuses_a_live_option_without_live(capsys):
    from tools.collect_from_robots import main

    assert main(["--mock", "can", "--steps", "2", "--live-port", "0"]) == 2
    assert "--live-port sets up the live view; give --live too" in capsys.readouterr().err


def test_the_live_view_listens_on_this_machine_by_default_and_a_taken_port_is_refused():
    scene = simulator_scene(make_world("empty", 8), 1, RobotSpec())
    with LiveView(scene, port=0) as view:
        assert view.host == DEFAULT_HOST == "127.0.0.1" and view.url == f"ws://127.0.0.1:{view.port}"
        with socket.create_connection(("127.0.0.1", view.port), timeout=30):
            pass  # it listens
        with pytest.raises(OutputError, match=rf"cannot start the live view on 127.0.0.1:{view.port}: .*0 picks a free one"):
            LiveView(scene, port=view.port)


def test_a_missing_foxglove_sdk_says_the_command_that_installs_it_from_a_checkout(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "foxglove", None)  # import foxglove now raises ImportError
    with pytest.raises(MissingExtraError, match=r"pip install -e '\.\[logs\]'"):
        LiveView(simulator_scene(make_world("empty", 8), 1, RobotSpec()), port=0)
    recording = tmp_path / "r.cds"
    assert colony_main(["record", "--steps", "2", "--robots", "1", "--out", str(recording)]) == 0
    assert colony_main(["export", str(recording), "--to", "mcap", "--out", str(tmp_path / "r.mcap")]) == 2
    assert "pip install -e '.[logs]'" in capsys.readouterr().err and not (tmp_path / "r.mcap").exists()


def test_a_missing_ros2_support_says_the_command_that_installs_it(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "mcap_ros2.writer", None)
    recording = tmp_path / "r.cds"
    assert colony_main(["record", "--steps", "2", "--robots", "1", "--out", str(recording)]) == 0
    assert colony_main(["export", str(recording), "--to", "mcap", "--schema", "ros2",
                        "--out", str(tmp_path / "r.mcap")]) == 2
    assert "ROS 2 MCAP output needs mcap-ros2-support: pip install -e '.[logs]'" in capsys.readouterr().err
    assert not (tmp_path / "r.mcap").exists()
