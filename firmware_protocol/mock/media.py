"""The mock colony's side of the wire: a python-can bus (virtual or UDP multicast), or pseudo-terminal pairs.

A medium reads the host's frames, says which robots hear each message, encodes the robots'
messages into wire units (CAN frames or serial frame bytes) and writes them. It does no policy:
the fault injector sits between encoding and writing.
"""

from __future__ import annotations

import abc
import os
import select
import time
import tty
from collections.abc import Iterable, Sequence
from typing import Any, ClassVar

import can

from firmware_protocol.wire.can_codec import CanDecoder, to_can_message
from firmware_protocol.wire.messages import Command, EmergencyStop, Message, SensorReport
from firmware_protocol.wire.schema import BROADCAST_ID
from firmware_protocol.wire.serial_frame import FRAME_DELIMITER, SerialDecoder, encode_frame
from firmware_protocol.transport.can_bus import CAN_ERR_BUSOFF
from firmware_protocol.mock.faults import OutgoingFrame

__all__ = ["Medium", "CanBusMedium", "PtySerialMedium"]

_CAN_ERR_CTRL = 0x04
_MAX_DRAIN = 256
_WRITE_STALL_S = 0.05
_NOISE = b"\x55" * 7 + FRAME_DELIMITER
"""Line noise: COBS says 84 bytes follow but 6 do, so the host drops exactly one frame (FRAMING)."""
_FROM_HOST = (Command, EmergencyStop)
"""What the host sends the robots; everything else on a bus is another robot's."""


class Medium(abc.ABC):
    """One mock colony's connection to the host."""

    serial: ClassVar[bool]
    """True for a byte stream (pseudo-terminals), False for CAN frames."""

    def __init__(self, robot_ids: Sequence[int]):
        self.robot_ids = tuple(robot_ids)
        self.overruns = 0

    @abc.abstractmethod
    def receive(self, timeout_s: float) -> list[tuple[int, Message, Any]]:
        """Wait up to ``timeout_s`` for the host; return (port, message, wire unit) of all that came.

        The wire unit is what a robot's firmware receives: the ``can.Message``, or the serial
        frame's bytes with their delimiter.
        """

    @abc.abstractmethod
    def encode(self, message: Message) -> list[OutgoingFrame]:
        """Return the wire frames that carry one robot message."""

    @abc.abstractmethod
    def frame(self, message: Message, wire: Any) -> OutgoingFrame:
        """Return a frame a firmware encoded itself (``(id, data, fd)`` on CAN, bytes on serial) ready to write."""

    @abc.abstractmethod
    def write(self, units: Iterable[tuple[int, Any]]) -> None:
        """Put (port, wire unit) pairs on the wire, in order."""

    @abc.abstractmethod
    def bus_error(self) -> Any:
        """Return the wire unit of one bus error."""

    @abc.abstractmethod
    def hang_up(self) -> None:
        """Fail the wire hard: CAN bus-off, or the serial line gone."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release the bus or terminals."""

    def recipients(self, port: int, message: Message) -> tuple[int, ...]:
        """Return the robots that hear ``message`` arriving on ``port``."""
        if message.robot_id == BROADCAST_ID:
            return self.robot_ids
        return (message.robot_id,) if message.robot_id in self.robot_ids else ()


class CanBusMedium(Medium):
    """A python-can bus: ``virtual`` (one process) or ``udp_multicast`` (across processes) on
    ``channel``; classic CAN splits sensor reports in halves.

    Only the host's frames (commands, emergency stops) reach the firmware: on a bus that echoes
    a sender's own frames (``udp_multicast`` on one machine does) the robots' frames are ignored.
    ``bus_options`` go to ``can.Bus`` (for ``udp_multicast``: ``port``).
    """

    serial = False

    def __init__(
        self, robot_ids: Sequence[int], channel: str, *, fd: bool = False, interface: str = "virtual",
        **bus_options: Any,
    ):
        super().__init__(robot_ids)
        self.fd = fd
        if interface == "virtual":
            protocol = can.CanProtocol.CAN_FD if fd else can.CanProtocol.CAN_20
            bus_options = {"receive_own_messages": False, "protocol": protocol, **bus_options}
        else:
            bus_options = {"fd": fd, **bus_options}
        self.bus = can.Bus(interface=interface, channel=channel, **bus_options)
        self._decoder = CanDecoder(robot_ids)

    def receive(self, timeout_s: float) -> list[tuple[int, Message, Any]]:
        frame = self.bus.recv(timeout_s)
        out: list[tuple[int, Message, Any]] = []
        drained = 0
        while frame is not None and drained < _MAX_DRAIN:
            drained += 1
            message = self._decoder.decode_message(frame)
            if message is None and _is_stop_identifier(frame):
                message = EmergencyStop()  # whatever its payload: a stop is always safe
            if type(message) in _FROM_HOST:
                out.append((0, message, frame))  # type: ignore[arg-type]
            frame = self.bus.recv(0)
        return out

    def frame(self, message: Message, wire: Any) -> OutgoingFrame:
        arbitration_id, data, fd = wire
        return OutgoingFrame(message, can.Message(
            arbitration_id=arbitration_id, data=data, is_extended_id=False, is_fd=fd, bitrate_switch=fd,
        ))

    def encode(self, message: Message) -> list[OutgoingFrame]:
        if type(message) is SensorReport and not self.fd:
            return [OutgoingFrame(half, to_can_message(half)) for half in message.halves()]
        return [OutgoingFrame(message, to_can_message(message))]

    def write(self, units: Iterable[tuple[int, Any]]) -> None:
        for _, frame in units:
            self.bus.send(frame)

    def bus_error(self) -> can.Message:
        return can.Message(arbitration_id=_CAN_ERR_CTRL, is_error_frame=True, is_extended_id=False, data=bytes(8))

    def hang_up(self) -> None:
        self.bus.send(
            can.Message(arbitration_id=CAN_ERR_BUSOFF, is_error_frame=True, is_extended_id=False, data=bytes(8))
        )

    def close(self) -> None:
        self.bus.shutdown()


def _is_stop_identifier(frame: can.Message) -> bool:
    return frame.arbitration_id == 0 and not (frame.is_extended_id or frame.is_remote_frame or frame.is_error_frame)


class PtySerialMedium(Medium):
    """Pseudo-terminal pairs: one shared by all robots, or one per robot (``ports[i]`` is robot i's).

    The host opens :attr:`paths`; the mock keeps both ends open until :meth:`close`.
    """

    serial = True

    def __init__(self, robot_ids: Sequence[int], *, shared: bool = True):
        super().__init__(robot_ids)
        self.shared = shared
        count = 1 if shared else len(self.robot_ids)
        self._masters: list[int] = []
        self._slaves: list[int] = []
        self.paths: list[str] = []
        try:
            for _ in range(count):
                master, slave = os.openpty()
                self._masters.append(master)
                self._slaves.append(slave)
                tty.setraw(slave)
                os.set_blocking(master, False)
                self.paths.append(os.ttyname(slave))
        except BaseException:
            self.close()
            raise
        owners = [self.robot_ids] if shared else [(robot_id,) for robot_id in self.robot_ids]
        self._decoders = [SerialDecoder(ids) for ids in owners]
        self._port_of = {robot_id: 0 if shared else i for i, robot_id in enumerate(self.robot_ids)}
        self._frame_seq = dict.fromkeys(self.robot_ids, 0)
        self._broken = [False] * count
        self._hung_up = False

    def receive(self, timeout_s: float) -> list[tuple[int, Message, Any]]:
        if self._hung_up:
            time.sleep(timeout_s)
            return []
        ready, _, _ = select.select(self._masters, [], [], timeout_s)
        out: list[tuple[int, Message, Any]] = []
        for port, master in enumerate(self._masters):
            if master not in ready:
                continue
            try:
                data = os.read(master, 4096)
            except (BlockingIOError, InterruptedError):
                continue
            except OSError:  # EIO: no process holds the terminal side open
                continue
            # The host's frames are canonical: encoding a decoded one gives back the bytes it sent.
            out.extend(
                (port, frame.message, encode_frame(frame.message, frame_seq=frame.frame_seq))
                for frame in self._decoders[port].feed_frames(data)
            )
        return out

    def recipients(self, port: int, message: Message) -> tuple[int, ...]:
        if self.shared:
            return super().recipients(port, message)
        owner = self.robot_ids[port]
        return (owner,) if message.robot_id in (BROADCAST_ID, owner) else ()

    def encode(self, message: Message) -> list[OutgoingFrame]:
        robot_id = message.robot_id
        seq = self._frame_seq[robot_id]
        self._frame_seq[robot_id] = (seq + 1) & 0xFFFF
        return [OutgoingFrame(message, encode_frame(message, frame_seq=seq), self._port_of[robot_id])]

    def frame(self, message: Message, wire: Any) -> OutgoingFrame:
        return OutgoingFrame(message, bytes(wire), self._port_of[message.robot_id])

    def write(self, units: Iterable[tuple[int, Any]]) -> None:
        if self._hung_up:
            return
        chunks: dict[int, list[bytes]] = {}
        for port, data in units:
            chunks.setdefault(port, []).append(data)
        for port, parts in chunks.items():
            self._write_port(port, b"".join(parts))

    def _write_port(self, port: int, data: bytes) -> None:
        if self._broken[port]:
            data = FRAME_DELIMITER + data
            self._broken[port] = False
        master = self._masters[port]
        view = memoryview(data)
        deadline = time.monotonic() + _WRITE_STALL_S
        while view:
            try:
                written = os.write(master, view)
                view = view[written:]
                continue
            except BlockingIOError:
                pass
            except OSError:
                break
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                break
            select.select([], [master], [], remaining)
        if view:
            # The host is not reading: the line drops the rest, and the next write resynchronises.
            self.overruns += 1
            self._broken[port] = True

    def bus_error(self) -> bytes:
        return _NOISE

    def hang_up(self) -> None:
        self._hung_up = True
        for fd in self._masters:
            os.close(fd)
        self._masters = []

    def close(self) -> None:
        for fd in self._masters + self._slaves:
            try:
                os.close(fd)
            except OSError:
                pass
        self._masters, self._slaves = [], []
