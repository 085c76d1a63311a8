"""The serial transport: COBS frames over pyserial ports, one shared port or one port per robot.

Any pyserial port or URL works (``/dev/ttyUSB0``, ``socket://host:port``, ``loop://``,
``rfc2217://host:port``). A port given open is owned by the transport from then on. On opening,
the transport writes one 0x00 to every port so its first frame is not glued to line noise.
Ports that have a file descriptor are waited on with ``select``; others are polled every
millisecond. ``frame_seq`` counts frames per port; the numbers missing from a robot's received
``frame_seq`` are counted as ``frame_gaps`` (also in :attr:`SerialTransport.counters`); a frame
that arrives late or twice is no gap.
"""

from __future__ import annotations

import os
import select
import threading
import time
from collections import deque
from collections.abc import Iterable, Sequence
from typing import cast

import serial

from firmware_protocol.errors import SettingError, TransportError
from firmware_protocol.wire.messages import Message
from firmware_protocol.wire.schema import BROADCAST_ID, COLONY_ROBOT_IDS
from firmware_protocol.wire.sequence import GapCounter
from firmware_protocol.wire.serial_frame import FRAME_DELIMITER, SerialDecoder, encode_frame
from firmware_protocol.transport.base import Transport, TransportCounters, merged_drops

__all__ = ["SerialTransport"]

_POLL_S = 0.001
_DRIVER_ERRORS = (serial.SerialException, OSError, ValueError)


class _Port:
    """One open port with its decoder and transmit frame counter."""

    __slots__ = ("name", "port", "decoder", "frame_seq", "lock", "writing", "fileno")

    def __init__(self, name: str, port: serial.SerialBase, robot_ids: Iterable[int]):
        self.name = name
        self.port = port
        self.decoder = SerialDecoder(robot_ids)
        self.frame_seq = 0
        self.lock = threading.RLock()
        self.writing = False
        try:
            self.fileno: int | None = port.fileno()
        except (AttributeError, OSError, ValueError, serial.SerialException):
            self.fileno = None

    def write(self, data: bytes) -> None:
        with self.lock:
            # A write interrupted by a signal handler's write leaves half a frame: start anew.
            prefix = FRAME_DELIMITER if self.writing else b""
            self.writing = True
            try:
                self.port.write(prefix + data)
            except _DRIVER_ERRORS as err:
                raise TransportError(f"serial write to {self.name} failed: {err}") from err
            finally:
                self.writing = False

    def next_frame_seq(self) -> int:
        seq = self.frame_seq
        self.frame_seq = (seq + 1) & 0xFFFF
        return seq


class SerialTransport(Transport):
    """Moves messages over serial ports.

    Args:
        ports: one port shared by every robot (a path, a pyserial URL or an open
            ``serial.SerialBase``, alone or in a one-item list), or one per robot (``ports[i]``
            talks to ``robot_ids[i]``), each of those kinds.
        baudrate: line rate of ports opened here.
        robot_ids: the colony's robot ids.
        write_timeout_s: how long a write may block before it fails.

    Raises:
        TransportError: a port cannot be opened (missing device, permission, bad URL).
        ValueError: the number of ports is neither 1 nor ``len(robot_ids)``.
    """

    def __init__(
        self,
        ports: str | serial.SerialBase | Sequence[str | serial.SerialBase],
        *,
        baudrate: int = 1_000_000,
        robot_ids: Iterable[int] = COLONY_ROBOT_IDS,
        write_timeout_s: float = 1.0,
    ):
        super().__init__()
        ids = tuple(robot_ids)
        if isinstance(ports, (str, os.PathLike, serial.SerialBase)):  # one shared port
            ports = [os.fspath(ports) if isinstance(ports, os.PathLike) else ports]
        if isinstance(ports, bytes) or len(ports) == 0:
            raise SettingError(f"ports must be a port, a URL, or a non-empty list of them, got {ports!r}")
        if len(ports) != 1 and len(ports) != len(ids):
            raise SettingError(
                f"give one shared port or one port per robot: {len(ports)} ports for {len(ids)} robots {ids}"
            )
        self.robot_ids = ids
        self.shared = len(ports) == 1
        self._ports: list[_Port] = []
        self._pending: deque[Message] = deque()
        self._received = 0
        self._sent = 0
        self._frame_gaps = {robot_id: GapCounter() for robot_id in ids}  # fixed keys: read across threads
        try:
            for index, item in enumerate(ports):
                owners = ids if self.shared else (ids[index],)
                name, port = self._open(item, baudrate, write_timeout_s)
                self._ports.append(_Port(name, port, owners))
            for entry in self._ports:
                entry.write(FRAME_DELIMITER)
        except BaseException:
            self._close()
            self._closed = True
            raise
        self._by_robot = {robot_id: self._ports[0 if self.shared else i] for i, robot_id in enumerate(ids)}
        self._filenos = [entry.fileno for entry in self._ports]
        self._selectable = all(fileno is not None for fileno in self._filenos)

    @staticmethod
    def _open(item: str | serial.SerialBase, baudrate: int, write_timeout_s: float) -> tuple[str, serial.SerialBase]:
        if isinstance(item, serial.SerialBase):
            name = str(item.port)
            try:
                if not item.is_open:
                    item.open()
                item.timeout = 0
                item.write_timeout = write_timeout_s
            except _DRIVER_ERRORS as err:
                raise TransportError(f"cannot use serial port {name}: {err}") from err
            return name, item
        try:
            port = serial.serial_for_url(item, baudrate=baudrate, timeout=0, write_timeout=write_timeout_s)
        except _DRIVER_ERRORS as err:
            raise TransportError(f"cannot open serial port {item}: {err}") from err
        return str(item), port

    @property
    def port_names(self) -> tuple[str, ...]:
        """The ports in use, in the order given."""
        return tuple(entry.name for entry in self._ports)

    @property
    def frame_gaps(self) -> int:
        """Frames missing from the robots' ``frame_seq`` sequences, as far as seen."""
        return sum(counter.missing for counter in self._frame_gaps.values())

    @property
    def counters(self) -> TransportCounters:
        """Snapshot of the traffic counters and the decoders' drops."""
        decoded = sum(entry.decoder.decoded for entry in self._ports)
        dropped = merged_drops(entry.decoder.dropped for entry in self._ports)
        return TransportCounters(
            frames_sent=self._sent, frames_received=decoded + sum(dropped.values()), decoded=decoded,
            dropped=dropped, frame_gaps=self.frame_gaps,
        )

    def _send_all(self, messages: tuple[Message, ...]) -> None:
        chunks: dict[int, list[bytes]] = {}
        for message in messages:
            targets = self._ports if message.robot_id == BROADCAST_ID else (self._target(message.robot_id),)
            for entry in targets:
                chunks.setdefault(id(entry), []).append(encode_frame(message, frame_seq=entry.next_frame_seq()))
        first: TransportError | None = None
        for entry in self._ports:
            frames = chunks.get(id(entry))
            if frames:
                try:
                    entry.write(b"".join(frames))
                except TransportError as err:  # one robot's port failing must not silence the others
                    first = first or err
                    continue
                self._sent += len(frames)
        if first is not None:
            raise first

    def _target(self, robot_id: int) -> _Port:
        try:
            return self._by_robot[robot_id]
        except KeyError:
            raise SettingError(f"robot {robot_id} is not on this transport (robots {self.robot_ids})") from None

    def _recv(self, timeout_s: float | None) -> Message | None:
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while not self._pending:
            remaining = None if deadline is None else deadline - time.monotonic()
            if remaining is not None and remaining <= 0:
                self._read_ready(0.0)
                break
            self._read_ready(remaining)
        return self._pending.popleft() if self._pending else None

    def _read_ready(self, wait_s: float | None) -> bool:
        """Read what the ports hold, waiting up to ``wait_s`` for the first byte; True if bytes came."""
        if self._selectable:
            try:
                ready, _, _ = select.select(cast("list[int]", self._filenos), [], [], wait_s)  # all set: selectable
            except (OSError, ValueError) as err:
                raise TransportError(f"waiting on serial ports {self.port_names} failed: {err}") from err
            entries = [entry for entry in self._ports if entry.fileno in ready]
        else:
            entries = self._poll(wait_s)
        got = False
        for entry in entries:
            try:
                data = entry.port.read(max(1, entry.port.in_waiting))
            except _DRIVER_ERRORS as err:
                raise TransportError(f"serial read from {entry.name} failed: {err}") from err
            if data:
                got = True
                for frame in entry.decoder.feed_frames(data):
                    self._count_frame_seq(frame.message.robot_id, frame.frame_seq)
                    self._pending.append(frame.message)
        return got

    def _poll(self, wait_s: float | None) -> list[_Port]:
        deadline = None if wait_s is None else time.monotonic() + wait_s
        while True:
            try:
                ready = [entry for entry in self._ports if entry.port.in_waiting]
            except _DRIVER_ERRORS as err:
                raise TransportError(f"polling serial ports {self.port_names} failed: {err}") from err
            if ready or (deadline is not None and time.monotonic() >= deadline):
                return ready
            time.sleep(_POLL_S)

    def _count_frame_seq(self, robot_id: int, frame_seq: int) -> None:
        counter = self._frame_gaps.get(robot_id)
        if counter is not None:
            counter.observe(frame_seq)

    def _close(self) -> None:
        first: BaseException | None = None
        for entry in self._ports:
            try:
                entry.port.close()
            except _DRIVER_ERRORS as err:
                first = first or err
        if first is not None:
            raise TransportError(f"closing serial ports failed: {first}") from first

