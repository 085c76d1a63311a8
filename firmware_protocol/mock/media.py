"""The mock colony's side of the wire: a python-can bus (virtual or UDP multicast), or pseudo-terminal pairs.

A medium only routes wire units: it reads whatever the host put on the wire (every CAN frame
with an 11-bit identifier, or the serial bytes as they came, in chunks) and says which robots
hear it (CAN: every robot hears every frame and filters by identifier; a shared line: every
robot hears every chunk; one line per robot: its owner). The robots' firmware decodes what it
hears itself. What a firmware sends goes on the wire as it is; the medium decodes it with the
Python codec only to tell the fault injector which robot and seq it carries.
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

from firmware_protocol.errors import DecodeError, UsageError
from firmware_protocol.mock.faults import OutgoingFrame
from firmware_protocol.mock.robot_firmware import CanFrame, WireUnit
from firmware_protocol.transport.can_bus import CAN_ERR_BUSOFF
from firmware_protocol.wire.can_codec import decode_can
from firmware_protocol.wire.messages import Message
from firmware_protocol.wire.serial_frame import FRAME_DELIMITER, SerialDecoder, decode_frame

__all__ = ["Medium", "CanBusMedium", "PtySerialMedium"]

_CAN_ERR_CTRL = 0x04
_MAX_DRAIN = 256
_WRITE_STALL_S = 0.05
_NOISE = b"\x55" * 7 + FRAME_DELIMITER
"""Line noise: COBS says 84 bytes follow but 6 do, so the host drops exactly one frame (FRAMING)."""


class Medium(abc.ABC):
    """One mock colony's connection to the host."""

    serial: ClassVar[bool]
    """True for a byte stream (pseudo-terminals), False for CAN frames."""

    def __init__(self, robot_ids: Sequence[int]):
        self.robot_ids = tuple(robot_ids)
        self.overruns = 0

    @property
    @abc.abstractmethod
    def wire(self) -> str:
        """What the firmware speaks on it: "can", "can_fd" or "serial"."""

    @abc.abstractmethod
    def receive(self, timeout_s: float) -> list[tuple[int, WireUnit]]:
        """Wait up to ``timeout_s`` for the host; return (port, wire unit) of all that came, in order."""

    @abc.abstractmethod
    def recipients(self, port: int) -> tuple[int, ...]:
        """Return the robots that hear what arrives on ``port``."""

    @abc.abstractmethod
    def host_messages(self, unit: WireUnit) -> list[Message]:
        """The messages the Python codec finds in a unit the host sent (whole serial frames only), for counting."""

    @abc.abstractmethod
    def frame(self, robot_id: int, unit: WireUnit) -> OutgoingFrame:
        """Return a wire unit a robot's firmware sent, ready to write, with the message it carries."""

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


class CanBusMedium(Medium):
    """A python-can bus: ``virtual`` (one process) or ``udp_multicast`` (across processes) on ``channel``.

    Every data frame with an 11-bit identifier reaches every robot's firmware (as a CAN
    controller without acceptance filter would pass it), corrupt or not; extended, remote and
    error frames do not (the controller drops them). ``bus_options`` go to ``can.Bus`` (for
    ``udp_multicast``: ``port``).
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

    @property
    def wire(self) -> str:
        return "can_fd" if self.fd else "can"

    def receive(self, timeout_s: float) -> list[tuple[int, WireUnit]]:
        frame = self.bus.recv(timeout_s)
        out: list[tuple[int, WireUnit]] = []
        while frame is not None:
            if not (frame.is_extended_id or frame.is_remote_frame or frame.is_error_frame):
                out.append((0, CanFrame(frame.arbitration_id, bytes(frame.data), bool(frame.is_fd))))
            if len(out) >= _MAX_DRAIN:
                break  # the rest next time: a frame taken off the bus is never dropped
            frame = self.bus.recv(0)
        return out

    def recipients(self, port: int) -> tuple[int, ...]:
        return self.robot_ids

    def host_messages(self, unit: WireUnit) -> list[Message]:
        assert isinstance(unit, CanFrame)
        try:
            return [decode_can(unit.arbitration_id, unit.data, is_fd=unit.fd)]
        except DecodeError:
            return []

    def frame(self, robot_id: int, unit: WireUnit) -> OutgoingFrame:
        if not isinstance(unit, CanFrame):
            raise UsageError(f"robot {robot_id}'s firmware sent {type(unit).__name__} on CAN, not a CanFrame")
        message = decode_can(unit.arbitration_id, unit.data, is_fd=unit.fd)
        return OutgoingFrame(message, can.Message(
            arbitration_id=unit.arbitration_id, data=unit.data, is_extended_id=False, is_fd=unit.fd,
            bitrate_switch=unit.fd,
        ))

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
        self._port_of = {robot_id: 0 if shared else i for i, robot_id in enumerate(self.robot_ids)}
        self._broken = [False] * count
        self._hung_up = False

    @property
    def wire(self) -> str:
        return "serial"

    def receive(self, timeout_s: float) -> list[tuple[int, WireUnit]]:
        if self._hung_up:
            time.sleep(timeout_s)
            return []
        ready, _, _ = select.select(self._masters, [], [], timeout_s)
        out: list[tuple[int, WireUnit]] = []
        for port, master in enumerate(self._masters):
            if master not in ready:
                continue
            try:
                data = os.read(master, 4096)
            except (BlockingIOError, InterruptedError):
                continue
            except OSError:  # EIO: no process holds the terminal side open
                continue
            if data:
                out.append((port, data))
        return out

    def recipients(self, port: int) -> tuple[int, ...]:
        return self.robot_ids if self.shared else (self.robot_ids[port],)

    def host_messages(self, unit: WireUnit) -> list[Message]:
        assert isinstance(unit, bytes)
        return SerialDecoder().feed(unit[: unit.rfind(0) + 1])

    def frame(self, robot_id: int, unit: WireUnit) -> OutgoingFrame:
        if not isinstance(unit, bytes) or not unit.endswith(FRAME_DELIMITER):
            raise UsageError(f"robot {robot_id}'s firmware sent {unit!r:.40} on serial, not one frame with its delimiter")
        return OutgoingFrame(decode_frame(unit[:-1]).message, unit, self._port_of[robot_id])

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
