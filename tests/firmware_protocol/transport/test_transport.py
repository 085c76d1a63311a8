"""Back-to-back tests of every transport against the mock's side of the wire."""

import os
import time

import can
import numpy as np
import pytest
import serial

from firmware_protocol import (
    CanTransport,
    Command,
    DropReason,
    EmergencyStop,
    Heartbeat,
    Odometry,
    RobotState,
    SensorHigh,
    SensorLow,
    SensorReport,
    SerialTransport,
    SerialDecoder,
    TransportError,
    encode_can,
    encode_frame,
)
from firmware_protocol.mock.robot_firmware import CanFrame
from firmware_protocol.mock.media import PtySerialMedium, CanBusMedium
from firmware_protocol.transport import CAN_ERR_BUSOFF

from wires import WIRES, unique_channel

IDS = (1, 2, 3)
RANGES = np.array([10, 20, 30, 40, 50, 60, 70], np.float32)


@pytest.fixture(params=WIRES)
def pair(request):
    """Return (host transport, mock-side medium) connected back to back."""
    wire = request.param
    if wire.startswith("can"):
        channel, fd = unique_channel(), wire == "can_fd"
        medium = CanBusMedium(IDS, channel, fd=fd)
        host = CanTransport(interface="virtual", channel=channel, fd=fd, robot_ids=IDS)
    else:
        medium = PtySerialMedium(IDS, shared=wire == "serial")
        host = SerialTransport(medium.paths, robot_ids=IDS)
    yield host, medium
    host.close()
    medium.close()


def collect_peer(medium, count, timeout_s=5.0):
    """(port, message) of what the host sent, as the robots' side decodes it (serial: across chunks)."""
    got, deadline, decoders = [], time.monotonic() + timeout_s, {}
    while len(got) < count and time.monotonic() < deadline:
        for port, unit in medium.receive(0.05):
            if isinstance(unit, CanFrame):
                got.extend((port, message) for message in medium.host_messages(unit))
            else:
                got.extend((port, message) for message in decoders.setdefault(port, SerialDecoder()).feed(unit))
    return got


def robot_units(medium, message):
    """The frames a robot sends for ``message``, ready for ``medium.write``."""
    if isinstance(medium, CanBusMedium):
        wires = [encode_can(part) for part in (message.halves() if type(message) is SensorReport and not medium.fd else [message])]
        return [medium.frame(message.robot_id, CanFrame(i, d, medium.fd and len(d) > 8)) for i, d in wires]
    return [medium.frame(message.robot_id, encode_frame(message, frame_seq=0))]


def collect_host(host, count, timeout_s=5.0):
    got, deadline = [], time.monotonic() + timeout_s
    while len(got) < count and time.monotonic() < deadline:
        message = host.recv(0.05)
        if message is not None:
            got.append(message)
    return got


def test_host_messages_reach_the_robots(pair):
    host, medium = pair
    commands = [Command(robot_id, 40 + robot_id, (robot_id * 10.0, -5.0)) for robot_id in IDS]
    host.send_all([*commands, EmergencyStop()])
    ports = 1 if getattr(medium, "shared", True) else len(IDS)
    got = collect_peer(medium, len(IDS) + ports)
    assert sorted((m for _, m in got if type(m) is Command), key=lambda m: m.robot_id) == commands
    assert sum(type(m) is EmergencyStop for _, m in got) == ports
    if ports > 1:
        assert all(port == IDS.index(m.robot_id) for port, m in got if type(m) is Command)
    assert host.counters.frames_sent == len(IDS) + ports


def test_robot_messages_reach_the_host_as_decoded_not_assembled(pair):
    host, medium = pair
    messages = [Heartbeat(2, RobotState.IDLE, boot_id=5), Odometry(3, 4, (1.0, -2.0)), SensorReport(1, 9, RANGES)]
    medium.write((f.port, f.wire) for m in messages for f in robot_units(medium, m))
    split = isinstance(medium, CanBusMedium) and not medium.fd
    expected = messages[:2] + (list(messages[2].halves()) if split else [messages[2]])
    got = collect_host(host, len(expected))
    if not getattr(medium, "shared", True):  # one port per robot: no order across ports
        order = [m.robot_id for m in expected]
        got = sorted(got, key=lambda m: order.index(m.robot_id))
    assert got == expected
    assert [type(m) for m in got[2:]] == ([SensorLow, SensorHigh] if split else [SensorReport])
    assert host.counters.decoded == len(expected)


def test_recv_returns_none_after_its_timeout(pair):
    host, _ = pair
    started = time.monotonic()
    assert host.recv(0.05) is None
    assert time.monotonic() - started >= 0.045


def test_a_closed_transport_refuses_work_and_closes_once(pair):
    host, _ = pair
    host.close()
    host.close()
    with pytest.raises(TransportError, match="closed"):
        host.send(EmergencyStop())
    with pytest.raises(TransportError, match="closed"):
        host.recv(0.0)


def test_can_counts_foreign_extended_and_error_frames():
    channel = unique_channel()
    with can.Bus(interface="virtual", channel=channel) as peer, CanTransport(
        interface="virtual", channel=channel, robot_ids=IDS
    ) as host:
        peer.send(can.Message(arbitration_id=0x0C0 + 9, data=bytes(8), is_extended_id=False))
        peer.send(can.Message(arbitration_id=0x0C1, data=bytes(8), is_extended_id=True))
        peer.send(can.Message(arbitration_id=0x004, is_error_frame=True, is_extended_id=False))
        assert host.recv(0.2) is None
        counters = host.counters
        assert counters.dropped[DropReason.FOREIGN_ROBOT] == 1 and counters.dropped[DropReason.EXTENDED_ID] == 1
        assert counters.bus_errors == 1 and counters.frames_received == 3


def test_a_bus_off_error_frame_raises_transport_error():
    channel = unique_channel()
    with can.Bus(interface="virtual", channel=channel) as peer, CanTransport(interface="virtual", channel=channel) as host:
        peer.send(can.Message(arbitration_id=CAN_ERR_BUSOFF, is_error_frame=True, is_extended_id=False))
        with pytest.raises(TransportError, match="bus-off"):
            host.recv(1.0)


def test_listeners_see_both_directions_and_a_bus_log_is_written(tmp_path):
    channel = unique_channel()
    reader, path = can.BufferedReader(), tmp_path / "bus.asc"
    with can.Bus(interface="virtual", channel=channel) as peer:
        host = CanTransport(interface="virtual", channel=channel, listeners=[reader, can.Logger(path)])
        host.send(Command(1, 3, (1.0, 2.0)))
        peer.send(can.Message(arbitration_id=0x0C1, data=bytes(8), is_extended_id=False))
        host.recv(1.0)
        host.close()
    frames = [reader.get_message(0) for _ in range(2)]
    assert [(f.arbitration_id, f.is_rx) for f in frames] == [(0x021, False), (0x0C1, True)]
    text = path.read_text()
    assert " 21 " in text.replace("021", "21") and "C1" in text.upper()


def test_a_failing_listener_does_not_keep_the_remaining_frames_off_the_bus():
    class FailingLog(can.Listener):
        def on_message_received(self, msg):
            raise OSError("disk full")

    channel = unique_channel()
    with can.Bus(interface="virtual", channel=channel) as peer:
        with CanTransport(interface="virtual", channel=channel, listeners=[FailingLog()]) as host:
            with pytest.raises(TransportError, match="bus log"):
                host.send_all([Command(robot_id, 1, (0.0, 0.0)) for robot_id in IDS])
            assert host.counters.frames_sent == len(IDS)
        assert [peer.recv(1.0).arbitration_id for _ in IDS] == [0x021, 0x022, 0x023]


def test_one_failing_serial_port_does_not_keep_the_others_from_being_written():
    def unplugged(data):
        raise serial.SerialException("unplugged")

    medium = PtySerialMedium(IDS, shared=False)
    with SerialTransport(medium.paths, robot_ids=IDS) as host:
        host._ports[0].port.write = unplugged
        with pytest.raises(TransportError, match="unplugged"):
            host.send_all([Command(robot_id, 1, (0.0, 0.0)) for robot_id in IDS])
        got = collect_peer(medium, len(IDS) - 1)
        assert sorted(m.robot_id for _, m in got) == [2, 3] and host.counters.frames_sent == 2
    medium.close()


def test_opening_a_missing_interface_or_port_is_a_transport_error():
    with pytest.raises(TransportError, match="no-such-interface") as excinfo:
        CanTransport(interface="no-such-interface", channel="x")
    assert isinstance(excinfo.value.__cause__, can.CanError)
    with pytest.raises(ValueError, match="interface and a channel"):
        CanTransport()
    with pytest.raises(TransportError, match="/dev/no-such-tty") as excinfo:
        SerialTransport(["/dev/no-such-tty"])
    assert isinstance(excinfo.value.__cause__, serial.SerialException)


def test_serial_needs_one_port_or_one_per_robot():
    with pytest.raises(ValueError, match="3 ports for 8 robots"):
        SerialTransport(["loop://"] * 3)


@pytest.mark.parametrize("shape", ["alone", "path", "open port"])
def test_one_shared_serial_port_may_be_given_alone(shape, tmp_path):
    import os
    import pathlib
    import pty

    controller, device = pty.openpty()  # a real tty path, as /dev/pts/N
    try:
        path = os.ttyname(device)
        given = {"alone": path, "path": pathlib.Path(path), "open port": serial.Serial(path, timeout=0)}[shape]
        with SerialTransport(given, robot_ids=IDS) as host:
            assert host.shared and len(host._ports) == 1
            assert os.read(controller, 16) == b"\x00"  # the delimiter it writes on open reached the port
    finally:
        os.close(controller)
        os.close(device)


@pytest.mark.parametrize("ports", [b"/dev/pts/1", []])
def test_serial_refuses_bytes_and_no_port(ports):
    with pytest.raises(ValueError, match="a port, a URL, or a non-empty list"):
        SerialTransport(ports)


def test_serial_writes_a_delimiter_on_open_and_works_over_a_polled_url():
    port = serial.serial_for_url("loop://", timeout=0)
    with SerialTransport([port], robot_ids=IDS) as host:
        assert port.read(port.in_waiting) == b"\x00"
        report = SensorReport(2, 77, RANGES)
        host.send(report)
        assert host.recv(1.0) == report


def test_serial_noise_is_dropped_and_frame_gaps_are_counted():
    medium = PtySerialMedium(IDS)
    with SerialTransport(medium.paths, robot_ids=IDS) as host:
        beat = Heartbeat(1, RobotState.IDLE)
        medium.write([(0, encode_frame(beat, frame_seq=0)), (0, medium.bus_error()), (0, encode_frame(beat, frame_seq=3))])
        assert collect_host(host, 2) == [beat, beat]
        assert host.counters.dropped[DropReason.FRAMING] == 1 and host.frame_gaps == 2
        assert host.counters.frame_gaps == 2
    medium.close()


def test_a_hung_up_serial_line_raises_transport_error():
    medium = PtySerialMedium(IDS)
    with SerialTransport(medium.paths, robot_ids=IDS) as host:
        medium.hang_up()
        with pytest.raises(TransportError, match="serial read"):
            for _ in range(20):
                host.recv(0.05)
    medium.close()


def test_transports_leave_no_file_descriptors_open():
    before = set(os.listdir("/proc/self/fd"))
    for _ in range(20):
        medium = PtySerialMedium(IDS, shared=False)
        SerialTransport(medium.paths, robot_ids=IDS).close()
        medium.close()
    assert set(os.listdir("/proc/self/fd")) <= before
