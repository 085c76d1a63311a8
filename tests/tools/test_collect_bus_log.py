"""The collection tool's --bus-log in every format python-can writes, read back through colony.dbc."""

import itertools
import uuid
from pathlib import Path

import can
import cantools
import numpy as np
import pytest

import firmware_protocol
from colony import load_dataset
from tools.collect_from_robots import main

DATABASE = cantools.database.load_file(Path(firmware_protocol.__file__).parent / "colony.dbc")
BLOCKED, NO_ECHO, LONGEST = 4094, 4095, 4093


def decoded_frames(log):
    """{(kind, robot, seq): signals} of every frame in ``log``, decoded by cantools."""
    frames = {}
    for frame in can.LogReader(str(log)):
        if frame.is_error_frame:
            continue
        message = DATABASE.get_message_by_frame_id(frame.arbitration_id)
        signals = DATABASE.decode_message(frame.arbitration_id, bytes(frame.data), decode_choices=False)
        kind, robot = message.name.split("_")[0], frame.arbitration_id & 0x1F
        if "seq" in signals:
            frames[(kind, robot, int(signals["seq"]))] = signals
    return frames


@pytest.mark.parametrize("suffix", [".asc", ".blf", ".log", ".csv"])
def test_the_bus_log_decodes_to_the_recorded_rows(suffix, tmp_path, capsys, monkeypatch):
    # Unique ids ending in many digits: a log writer that takes them for a channel number must not fail.
    unique = itertools.count(0xA, 0x10)
    monkeypatch.setattr(uuid, "uuid4", lambda: uuid.UUID(int=(next(unique) << 32) | 0x99999999))
    log, out = tmp_path / f"bus{suffix}", tmp_path / "x.cds"
    assert main(["--mock", "can", "--steps", "30", "--out", str(out), "--bus-log", str(log), "--quiet",
                 "--mock-watchdog-s", "2"]) == 0
    assert "error" not in capsys.readouterr().err
    data, frames = load_dataset(out), decoded_frames(log)
    cell_mm, top = data.metadata["cell_mm"], data.metadata["robot"]["max_range"]
    compared = 0
    for robot, step, valid, observed, action in zip(data.robot, data.step, data.valid, data.observations,
                                                   data.actions):
        # The commands of the next cycle carry the wheel speeds chosen from this row.
        command = frames[("Command", robot, step + 1)] if step + 1 < 30 else None
        if command is not None:
            np.testing.assert_allclose([command["left_speed_mm_s"], command["right_speed_mm_s"]],
                                       action * cell_mm, atol=0.51)
        if not valid:
            continue
        low, high = frames[("SensorLow", robot, step)], frames[("SensorHigh", robot, step)]
        codes = np.array([{**low, **high}[f"range_{i}_mm"] for i in range(7)], dtype=float)
        mm = np.where(codes == BLOCKED, 0.0, np.where(codes == NO_ECHO, LONGEST, codes))
        np.testing.assert_allclose(observed, np.minimum(mm / cell_mm, top), rtol=1e-6)
        compared += 1
    assert compared == data.valid.sum() > 0  # every valid row was checked against its frames


def test_a_silent_bus_says_no_heartbeat_whatever_the_log_format(tmp_path, capsys):
    log = tmp_path / "bus.blf"
    silent = ["--interface", "virtual", "--channel", f"colony-silent-{uuid.uuid4().hex}"]
    assert main([*silent, "--steps", "5", "--out", str(tmp_path / "x.cds"), "--bus-log", str(log), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "no heartbeat" in err and "closed file" not in err
    assert list(tmp_path.iterdir()) == []  # nothing written: no robot answered
