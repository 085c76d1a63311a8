"""A test's own end of a mock colony's wire: write raw frames or bytes, read what the robots say.

The safety table writes to the virtual CAN bus or the pseudo-terminal itself, so every frame it
makes up (corrupt ones too) reaches the firmware exactly as written. A reader thread drains what
the robots send, so the mock never stalls on a full terminal.
"""

from __future__ import annotations

import os
import threading
import time
import uuid

import can
import numpy as np

from firmware_protocol.mock import MockColony
from firmware_protocol.wire.can_codec import decode_can, encode_can
from firmware_protocol.wire.cobs import cobs_encode
from firmware_protocol.wire.crc import crc16, crc8
from firmware_protocol.wire.messages import Command, Message, Release
from firmware_protocol.wire.schema import PROTOCOL_VERSION, can_id, checksum_input
from firmware_protocol.wire.serial_frame import SerialDecoder, encode_frame
from firmware_protocol.wire.vocabulary import CommandFlags, MessageKind

from constant_physics import ConstantPhysics

WAIT_S = 20.0
"""Generous bound for what a loaded machine delivers late."""


def eventually(predicate, timeout_s: float = WAIT_S) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.005)
    return bool(predicate())


class RecordingPhysics(ConstantPhysics):
    """ConstantPhysics that keeps every (R, 2) speed array the mock applied."""

    def __init__(self, num_robots: int = 8, dt_s: float = 0.01):
        super().__init__(num_robots, dt_s)
        self.speeds: list[np.ndarray] = []
        self._lock = threading.Lock()

    def advance(self, speeds_mm_s: np.ndarray) -> None:
        with self._lock:
            self.speeds.append(np.array(speeds_mm_s, dtype=np.float64))
        super().advance(speeds_mm_s)

    def history(self) -> np.ndarray:
        """(T, R, 2) every speed applied so far."""
        with self._lock:
            return np.array(self.speeds) if self.speeds else np.zeros((0, self.num_robots, 2))


def serial_frame(kind: int, robot_id: int, payload: bytes, *, version: int = PROTOCOL_VERSION, good_crc: bool = True,
                 frame_seq: int = 0) -> bytes:
    """A serial frame built by hand (any kind, length, version), with a good or a wrong CRC-16."""
    raw = bytes((version, kind, robot_id)) + frame_seq.to_bytes(2, "little") + payload
    crc = crc16(raw) ^ (0 if good_crc else 0x1234)
    return cobs_encode(raw + crc.to_bytes(2, "big")) + b"\x00"


def with_crc8(arbitration_id: int, payload: bytes) -> bytes:
    """``payload`` with its last byte the CRC-8 a Command or Release on ``arbitration_id`` needs."""
    return payload[:-1] + bytes((crc8(checksum_input(arbitration_id, payload)),))


class Wire:
    """The test's end of the mock's CAN bus or shared serial line."""

    def __init__(self, mock: MockColony, wire: str):
        self.mock, self.wire = mock, wire
        self.received: list[Message] = []
        self._stop = threading.Event()
        if wire == "can":
            channel = f"safety-{uuid.uuid4().hex}"
            mock.serve_can(channel)
            self.bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
        else:
            (path,) = mock.serve_serial(shared=True)
            self.fd = os.open(path, os.O_RDWR | os.O_NOCTTY)
            self._decoder = SerialDecoder(mock.robot_ids)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._frame_seq = 0

    def __enter__(self) -> Wire:
        self.mock.start()
        self._reader.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._reader.join(2.0)
        self.mock.stop()
        if self.wire == "can":
            self.bus.shutdown()
        else:
            os.close(self.fd)

    def _read(self) -> None:
        while not self._stop.is_set():
            if self.wire == "can":
                frame = self.bus.recv(0.02)
                if frame is not None:
                    try:
                        self.received.append(decode_can(frame.arbitration_id, frame.data, is_fd=frame.is_fd))
                    except Exception:  # noqa: BLE001 - not the robots' business here
                        pass
            else:
                import select

                ready, _, _ = select.select([self.fd], [], [], 0.02)
                if ready:
                    try:
                        self.received.extend(self._decoder.feed(os.read(self.fd, 4096)))
                    except OSError:
                        return

    # --- writing ----------------------------------------------------------------------------

    def unit(self, message: Message) -> object:
        """The wire unit of a valid message: (id, data) on CAN, frame bytes on serial."""
        if self.wire == "can":
            return encode_can(message)
        self._frame_seq = (self._frame_seq + 1) & 0xFFFF
        return encode_frame(message, frame_seq=self._frame_seq)

    def send(self, *units: object) -> None:
        """Put units on the wire as they are: (arbitration_id, data) pairs on CAN, bytes on serial."""
        if self.wire == "can":
            for arbitration_id, data in units:
                self.bus.send(can.Message(arbitration_id=arbitration_id, data=bytes(data), is_extended_id=False))
        else:
            import select

            view = memoryview(b"".join(units))
            deadline = time.monotonic() + WAIT_S
            while view:  # a mock whose I/O thread died reads nothing: fail, do not block for ever
                assert self.mock.failure is None and time.monotonic() < deadline, self.mock.failure
                if select.select([], [self.fd], [], 0.05)[1]:
                    view = view[os.write(self.fd, view[:1024]):]

    def message(self, *messages: Message) -> None:
        self.send(*(self.unit(m) for m in messages))

    def release_and_drive(self, robot_id: int, seq: int, speeds=(100.0, 100.0)) -> list[object]:
        """Release ``robot_id`` with its current boot id and session and drive it; return the units sent."""
        state = self.mock.robot_state(robot_id)
        units = [
            self.unit(Release(robot_id, state.boot_id, state.session, seq)),
            self.unit(Command(robot_id, seq, speeds, CommandFlags.ENABLE)),
        ]
        self.send(*units)
        assert eventually(lambda: self.mock.robot_state(robot_id).speed_mm_s.any()), self.mock.robot_state(robot_id)
        return units

    def frames_seen(self, robot_id: int) -> int:
        return self.mock.robot_state(robot_id).counters.frames

    def settle(self, robot_id: int, frames: int) -> None:
        """Wait until ``robot_id``'s firmware has counted ``frames`` frames."""
        assert eventually(lambda: self.frames_seen(robot_id) >= frames), (self.frames_seen(robot_id), frames)


STOP_ID = can_id(MessageKind.EMERGENCY_STOP, 0)
