"""A mock robot's end of the wire: wire units in, host messages out, and what it refuses counted.

:class:`FirmwareWire` is the part of :class:`~firmware_protocol.mock.firmware.MockRobotFirmware`
that knows frames and not rules: it turns a ``CanFrame`` or a chunk of serial bytes (cut
anywhere) into the emergency stops and the host's messages addressed to this robot, decoded with
the Python codec, and encodes the robot's replies for its wire ("can": a sensor report in two
classic frames; "can_fd"; "serial": COBS frames with a frame counter). It counts what it
receives into the firmware's counters as ``c/colony_firmware.c`` does, each frame once by the
first check it fails (``frames``, ``crc_failures``, ``length_failures``, ``overruns``,
``unknown_stops``); the table of what is counted where is in ``docs/bridge.md`` ("Robot
firmware: the rules", "What it counts"). Every other rule (latch, session, release, freshness,
limits, timers) is the state machine's.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

from firmware_protocol.errors import ChecksumError, DecodeError
from firmware_protocol.mock.robot_firmware import CanFrame, WireUnit
from firmware_protocol.wire.can_codec import decode_can, encode_can
from firmware_protocol.wire.cobs import unstuff
from firmware_protocol.wire.codec import decode_known
from firmware_protocol.wire.crc import crc16
from firmware_protocol.wire.messages import Message, SensorReport
from firmware_protocol.wire.schema import MAX_ROBOT_ID, PROTOCOL_VERSION
from firmware_protocol.wire.serial_frame import CRC_LENGTH, HEADER_LENGTH, MAX_FRAME_LENGTH, encode_frame
from firmware_protocol.wire.vocabulary import MessageKind, StopReason

__all__ = ["FirmwareWire", "StopFrame"]

# The kinds a host sends a robot: the only messages FirmwareWire.receive passes on.
_HOST_KINDS = frozenset({MessageKind.COMMAND, MessageKind.RELEASE, MessageKind.SECURE_COMMAND, MessageKind.SECURE_RELEASE})
_STOP_REASONS = frozenset(int(reason) for reason in StopReason)
_KIND_BITS = 5


@dataclass(frozen=True, slots=True)
class StopFrame:
    """A frame with the emergency stop's identity, already counted: latch, whatever it says (rule 1).

    Args:
        payload: the bytes it carried (one byte of a ``StopReason`` when it is a known stop).
    """

    payload: bytes


class FirmwareWire:
    """One robot's receiver and encoder for one wire.

    Args:
        robot_id: the robot's id, 1..31 (checked by the firmware).
        wire: "can", "can_fd" or "serial" (checked by the firmware's settings).
        counts: the firmware's counters by :class:`FirmwareCounters` field name, updated in place.
    """

    def __init__(self, robot_id: int, wire: str, counts: dict[str, int]):
        self.robot_id = robot_id
        self.wire = wire
        self._counts = counts
        self._rx = bytearray()
        self._rx_overflow = False
        self._frame_seq = 0

    def reset(self) -> None:
        """Forget a serial frame half received (a boot); the serial frame counter runs on."""
        self._rx.clear()
        self._rx_overflow = False

    def note_overrun(self, count: int = 1) -> None:
        """The receive queue before the firmware dropped ``count`` frames."""
        self._counts["overruns"] += count

    def receive(self, unit: WireUnit) -> Iterator[Message | StopFrame]:
        """The stops and this robot's host messages in ``unit``, in wire order, each counted as it is reached.

        Lazy on purpose: a frame is counted only when the one before it has been handled, so the
        counters a reply carries are the firmware's at that frame.
        """
        if isinstance(unit, CanFrame):
            return self._from_can(unit)
        return self._from_serial(bytes(unit))

    def encode(self, message: Message) -> list[WireUnit]:
        """``message`` as this wire carries it: one frame (two classic CAN frames for a sensor report)."""
        if self.wire == "serial":
            seq = self._frame_seq
            self._frame_seq = (seq + 1) & 0xFFFF
            return [encode_frame(message, frame_seq=seq)]
        if type(message) is SensorReport and self.wire == "can":
            return [CanFrame(*encode_can(half), False) for half in message.halves()]
        return [CanFrame(*encode_can(message), self.wire == "can_fd")]

    # --- receiving --------------------------------------------------------------------------

    def _from_can(self, frame: CanFrame) -> Iterator[Message | StopFrame]:
        ident = frame.arbitration_id
        if ident == 0:
            yield self._stop(frame.data)
            return
        if not 0 < ident < 1 << 11 or ident & MAX_ROBOT_ID != self.robot_id or (ident >> _KIND_BITS) not in _HOST_KINDS:
            return
        self._counts["frames"] += 1
        try:
            message = decode_can(ident, frame.data, is_fd=frame.fd)
        except ChecksumError:
            self._counts["crc_failures"] += 1
            return
        except DecodeError:
            self._counts["length_failures"] += 1
            return
        yield message

    def _from_serial(self, data: bytes) -> Iterator[Message | StopFrame]:
        start = 0
        while start <= len(data):
            end = data.find(0, start)
            piece = data[start:] if end < 0 else data[start:end]
            if not self._rx_overflow:
                if len(self._rx) + len(piece) > MAX_FRAME_LENGTH:
                    self._rx.clear()
                    self._rx_overflow = True
                else:
                    self._rx += piece
            if end < 0:
                return
            if self._rx_overflow:
                self._counts["overruns"] += 1
            elif self._rx:
                yield from self._from_frame(bytes(self._rx))
            self._rx.clear()
            self._rx_overflow = False
            start = end + 1

    def _from_frame(self, encoded: bytes) -> Iterator[Message | StopFrame]:
        try:
            raw = unstuff(encoded)
        except DecodeError:
            raw = b""
        if len(raw) < HEADER_LENGTH + CRC_LENGTH:
            self._counts["frames"] += 1
            self._counts["length_failures"] += 1
            return
        body = raw[:-CRC_LENGTH]
        if crc16(body) != int.from_bytes(raw[-CRC_LENGTH:], "big"):
            self._counts["frames"] += 1
            self._counts["crc_failures"] += 1
            return
        version, kind, robot_id = body[0], body[1], body[2]
        payload = body[HEADER_LENGTH:]
        if kind == MessageKind.EMERGENCY_STOP and robot_id in (0, self.robot_id):
            yield self._stop(payload)
            return
        if robot_id != self.robot_id or kind not in _HOST_KINDS:
            return
        self._counts["frames"] += 1
        if version != PROTOCOL_VERSION:  # what this codec speaks, whatever its heartbeats claim
            self._counts["length_failures"] += 1
            return
        try:
            message = decode_known(MessageKind(kind), robot_id, payload)
        except ChecksumError:
            self._counts["crc_failures"] += 1
            return
        except DecodeError:
            self._counts["length_failures"] += 1
            return
        yield message

    def _stop(self, payload: bytes) -> StopFrame:
        self._counts["frames"] += 1
        if len(payload) != 1 or payload[0] not in _STOP_REASONS:
            self._counts["unknown_stops"] += 1
        return StopFrame(bytes(payload))
