"""The ``--live*`` flags as parsed and what ``open_live`` hands the live view, with a stand-in for the server."""

from __future__ import annotations

import argparse

import pytest

from colony.commands import live_flags
from colony.commands.live_flags import add_live_flags, live_speed, open_live
from colony.errors import ConfigError
from colony.logs.live import DEFAULT_HOST, DEFAULT_PORT

SCENE = object()  # open_live hands the scene on untouched


class FakeView:
    """Records what open_live asked of the live view; ``subscribed`` is what waiting for a client returns."""

    made: list[FakeView] = []
    subscribed = True

    def __init__(self, scene, *, host, port, mcap, overwrite):
        self.scene, self.host, self.port, self.mcap, self.overwrite = scene, host, port, mcap, overwrite
        self.url = f"ws://{host}:{port}"
        self.waited: list[float] = []
        FakeView.made.append(self)

    def wait_for_client(self, timeout_s):
        self.waited.append(timeout_s)
        return self.subscribed


@pytest.fixture
def views(monkeypatch):
    monkeypatch.setattr(FakeView, "made", [])
    monkeypatch.setattr(live_flags, "LiveView", FakeView)
    return FakeView.made


def _parsed(argv, *, simulated=True, force_flag=True):
    parser = argparse.ArgumentParser(prog="test")
    if force_flag:
        parser.add_argument("--force", action="store_true")
    add_live_flags(parser, simulated=simulated)
    return parser.parse_args(argv)


def test_live_alone_serves_this_machine_at_the_default_port_and_starts_at_once(views, capsys):
    args = _parsed(["--live"])
    view = open_live(args, SCENE, prog="colony record")
    assert views == [view] and view.scene is SCENE
    assert (view.host, view.port, view.mcap, view.overwrite) == (DEFAULT_HOST, DEFAULT_PORT, None, False)
    assert view.waited == [] and live_speed(args) == 1.0
    out, err = capsys.readouterr()
    assert out == f"colony record: live view at ws://{DEFAULT_HOST}:{DEFAULT_PORT}: in Foxglove, Open connection, " \
                  "Foxglove WebSocket, this URL\n" and err == ""


def test_each_live_option_reaches_the_view_and_port_zero_is_kept(views, tmp_path, capsys):
    alongside = tmp_path / "live.mcap"
    args = _parsed(["--live", "--live-host", "0.0.0.0", "--live-port", "0", "--live-mcap", str(alongside),
                    "--live-wait", "2.5", "--live-speed", "4"])
    view = open_live(args, SCENE, prog="p")
    assert (view.host, view.port, view.mcap, view.overwrite) == ("0.0.0.0", 0, str(alongside), False)
    assert view.waited == [2.5] and live_speed(args) == 4.0
    assert capsys.readouterr().err == ""  # a client subscribed in time


def test_a_wait_no_client_ends_says_so_and_the_run_starts_anyway(views, monkeypatch, capsys):
    monkeypatch.setattr(FakeView, "subscribed", False)
    view = open_live(_parsed(["--live", "--live-wait", "1.5"]), SCENE, prog="colony render")
    assert view is views[0] and view.waited == [1.5]
    assert capsys.readouterr().err == "colony render: no Foxglove client subscribed within 1.5 s; starting anyway\n"


def test_an_existing_live_mcap_is_refused_unless_force_which_overwrites_it(views, tmp_path):
    alongside = tmp_path / "live.mcap"
    alongside.write_bytes(b"recorded")
    with pytest.raises(ConfigError, match=r"^--live-mcap '.*live\.mcap' exists; give --force"):
        open_live(_parsed(["--live", "--live-mcap", str(alongside)]), SCENE, prog="p")
    with pytest.raises(ConfigError, match="exists"):  # a command without --force never overwrites
        open_live(_parsed(["--live", "--live-mcap", str(alongside)], force_flag=False), SCENE, prog="p")
    assert views == [] and alongside.read_bytes() == b"recorded"
    view = open_live(_parsed(["--live", "--live-mcap", str(alongside), "--force"]), SCENE, prog="p")
    assert view.overwrite is True and view.mcap == str(alongside)


def test_without_live_no_view_opens_and_each_option_is_refused_by_its_flag(views):
    assert open_live(_parsed([]), SCENE, prog="p") is None
    assert open_live(_parsed([], simulated=False), SCENE, prog="p") is None  # no --live-speed attribute at all
    for flag, value in (("--live-host", "h"), ("--live-port", "1"), ("--live-mcap", "m.mcap"), ("--live-wait", "1"),
                        ("--live-speed", "2")):
        with pytest.raises(ConfigError, match=f"^{flag} sets up the live view; give --live too$"):
            open_live(_parsed([flag, value]), SCENE, prog="p")
    assert views == []


def test_a_link_has_no_live_speed_and_goes_at_its_own_pace(views):
    with pytest.raises(SystemExit):
        _parsed(["--live", "--live-speed", "2"], simulated=False)
    args = _parsed(["--live"], simulated=False)
    assert not hasattr(args, "live_speed") and live_speed(args) == 1.0
    assert open_live(args, SCENE, prog="p") is views[0]


@pytest.mark.parametrize("argv", [["--live-port", "-1"], ["--live-port", "65536"], ["--live-wait", "0"],
                                  ["--live-speed", "0"], ["--live-speed", "-2"]])
def test_out_of_range_values_are_refused_by_the_parser(argv, capsys):
    with pytest.raises(SystemExit):
        _parsed(["--live", *argv])
    assert argv[0] in capsys.readouterr().err


def test_the_port_range_ends_are_accepted():
    assert _parsed(["--live-port", "65535"]).live_port == 65535 and _parsed(["--live-port", "0"]).live_port == 0
    assert _parsed([]).live_port is None and _parsed([]).live_host is None and _parsed([]).live is False
