"""Messages on a byte stream: COBS-encoded frames with CRC-16, delimited by 0x00.

Before COBS a frame is::

    version u8 | kind u8 | robot_id u8 | frame_seq u16 LE | payload (layout length) | CRC-16 BE

The CRC-16/CCITT-FALSE covers everything before it. The payload is the CAN payload of the same
kind; a sensor report travels whole, as kind SENSOR_REPORT. A frame of this version and a known
kind has its length checked before its CRC: a CRC-16 without final XOR also checks a frame with
zero bytes appended (``00 00`` after the CRC), and only the length tells it apart. ``frame_seq`` is the sender's frame
counter, for the link layer to spot lost frames. A transport should write one 0x00 when it opens
the port, so the first frame is not glued to line noise.
"""

from __future__ import annotations

import re
import struct
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass

from firmware_protocol.wire.cobs import cobs_encode, cobs_max_encoded_length, unstuff
from firmware_protocol.wire.codec import decode_known, encode_payload
from firmware_protocol.wire.crc import crc16
from firmware_protocol.errors import ChecksumError, DecodeError, EncodeError, UnknownMessageError, VersionMismatchError
from firmware_protocol.wire.messages import Message
from firmware_protocol.wire.received import BytesLike, received_bytes
from firmware_protocol.wire.scaling import OutOfRange
from firmware_protocol.wire.schema import BROADCAST_ID, COLONY_ROBOT_IDS, LAYOUTS, PROTOCOL_VERSION, checked_robot_ids
from firmware_protocol.wire.vocabulary import DropReason, MessageKind

__all__ = [
    "FRAME_DELIMITER",
    "HEADER_LENGTH",
    "CRC_LENGTH",
    "MAX_FRAME_LENGTH",
    "frame_wire_length",
    "SerialFrame",
    "encode_frame",
    "decode_frame",
    "SerialDecoder",
]

FRAME_DELIMITER = b"\x00"
HEADER_LENGTH = 5
CRC_LENGTH = 2
MAX_FRAME_LENGTH = cobs_max_encoded_length(HEADER_LENGTH + max(item.length for item in LAYOUTS) + CRC_LENGTH)
"""Longest COBS-encoded frame, delimiter excluded: the decoder's buffer cap."""
_HEADER = struct.Struct("<BBBH")
_RUNS = re.compile(b"[^\x00]+")
"""A run of non-zero bytes: all or part of one frame."""
_KIND_COUNT = len(LAYOUTS)


def frame_wire_length(kind: MessageKind) -> int:
    """Return the most bytes a frame of ``kind`` puts on the line, its 0x00 delimiter included."""
    return cobs_max_encoded_length(HEADER_LENGTH + LAYOUTS[kind].length + CRC_LENGTH) + len(FRAME_DELIMITER)


@dataclass(frozen=True, slots=True)
class SerialFrame:
    """A decoded serial frame: the sender's ``frame_seq`` (0..65535) and the message."""

    frame_seq: int
    message: Message


def encode_frame(
    message: Message,
    *,
    frame_seq: int = 0,
    policy: OutOfRange = OutOfRange.RAISE,
    saturated: Counter[str] | None = None,
) -> bytes:
    """Return the wire bytes of ``message``: COBS frame and its trailing 0x00 delimiter.

    Raises:
        EncodeError: ``frame_seq`` is not in 0..65535, or see
            :func:`~firmware_protocol.wire.codec.encode_payload`.
    """
    if type(frame_seq) is not int or not 0 <= frame_seq <= 0xFFFF:
        raise EncodeError(f"frame_seq must be an int in 0..65535, got {frame_seq!r}")
    payload = encode_payload(message, policy=policy, saturated=saturated)
    raw = _HEADER.pack(PROTOCOL_VERSION, message.kind, message.robot_id, frame_seq) + payload
    return cobs_encode(raw + crc16(raw).to_bytes(2, "big")) + FRAME_DELIMITER


class _FramingError(DecodeError):
    """COBS is malformed or the frame is shorter than a header and CRC."""


class _LengthError(DecodeError):
    """The payload length differs from the kind's layout."""


def decode_frame(frame: BytesLike) -> SerialFrame:
    """Return the frame and message of one COBS frame, delimiter removed.

    Raises:
        DecodeTypeError: ``frame`` is not bytes, bytearray or memoryview.
        DecodeError: malformed COBS, too short, or a payload that does not decode.
        ChecksumError: the CRC does not match.
        VersionMismatchError: the frame is of another protocol version.
        UnknownMessageError: the kind code names no message.
    """
    frame_seq, kind, robot_id, payload = _parse(received_bytes(frame, "a serial frame"))
    return SerialFrame(frame_seq, decode_known(kind, robot_id, payload))


def _parse(encoded: bytes) -> tuple[int, MessageKind, int, bytes]:
    if len(encoded) > MAX_FRAME_LENGTH:
        raise _FramingError(f"frame of {len(encoded)} bytes is longer than the largest, {MAX_FRAME_LENGTH}")
    try:
        raw = unstuff(encoded)
    except DecodeError as err:
        raise _FramingError(str(err)) from None
    if len(raw) < HEADER_LENGTH + CRC_LENGTH:
        raise _FramingError(f"frame of {len(raw)} bytes is shorter than header and CRC")
    body = raw[:-CRC_LENGTH]
    version, kind_code, robot_id, frame_seq = _HEADER.unpack_from(body)
    if version == PROTOCOL_VERSION and kind_code < _KIND_COUNT and len(body) - HEADER_LENGTH != LAYOUTS[kind_code].length:
        item = LAYOUTS[kind_code]
        raise _LengthError(f"{item.name} payload must be {item.length} bytes, got {len(body) - HEADER_LENGTH}")
    expected, actual = crc16(body), int.from_bytes(raw[-CRC_LENGTH:], "big")
    if expected != actual:
        raise ChecksumError(f"frame CRC is {actual:#06x}, its bytes give {expected:#06x}")
    if version != PROTOCOL_VERSION:
        raise VersionMismatchError(
            f"frame of protocol version {version}, this host speaks {PROTOCOL_VERSION}",
            expected=PROTOCOL_VERSION, actual=version,
        )
    if kind_code >= _KIND_COUNT:
        raise UnknownMessageError(f"serial frame kind code {kind_code} names no message")
    kind = MessageKind(kind_code)
    if (kind is MessageKind.EMERGENCY_STOP) != (robot_id == BROADCAST_ID):
        raise UnknownMessageError(f"serial frame of kind {kind.name} names robot id {robot_id}")
    payload = body[HEADER_LENGTH:]
    if len(payload) != LAYOUTS[kind].length:
        raise _LengthError(f"{LAYOUTS[kind].name} payload must be {LAYOUTS[kind].length} bytes, got {len(payload)}")
    return frame_seq, kind, robot_id, payload


class SerialDecoder:
    """Streaming frame decoder: bytes in any chunking in, messages of the colony out.

    It resynchronises at the next 0x00 after garbage, never buffers more than
    :data:`MAX_FRAME_LENGTH` bytes, ignores empty frames (repeated delimiters) and counts every
    frame it drops in ``dropped`` by :class:`DropReason`.

    Args:
        robot_ids: the colony's robot ids; frames of other robots are dropped as FOREIGN_ROBOT.
            The emergency stop (robot id 0) is always delivered.
    """

    def __init__(self, robot_ids: Iterable[int] = COLONY_ROBOT_IDS):
        ids = checked_robot_ids(robot_ids)
        self.robot_ids = ids | {BROADCAST_ID}
        self.dropped: Counter[DropReason] = Counter()
        self.decoded = 0
        self._buffer = bytearray()
        self._overflow = False

    @property
    def pending(self) -> int:
        """Bytes held of a frame whose delimiter has not arrived."""
        return len(self._buffer)

    def reset(self) -> None:
        """Forget the partial frame, as after reopening the port; counters are kept."""
        self._buffer.clear()
        self._overflow = False

    def feed(self, chunk: BytesLike) -> list[Message]:
        """Return the messages completed by ``chunk``, in order; raises as :meth:`feed_frames` does."""
        return [frame.message for frame in self.feed_frames(chunk)]

    def feed_frames(self, chunk: BytesLike) -> list[SerialFrame]:
        """Return the frames completed by ``chunk``, in order, with their ``frame_seq``.

        Raises:
            DecodeTypeError: ``chunk`` is not bytes, bytearray or memoryview (a caller's
                mistake, not a frame to count); nothing is buffered.
        """
        data = received_bytes(chunk, "SerialDecoder.feed chunk")
        frames: list[SerialFrame] = []
        end = len(data)
        after = 0  # where the bytes not yet looked at begin
        # Walk the runs of non-zero bytes: memory stays one frame, however long the chunk or its
        # runs of delimiters and garbage are.
        for run in _RUNS.finditer(data):
            start, stop = run.span()
            if start > after:  # a delimiter ends what is pending
                self._end_frame(frames)
            if stop < end and not self._buffer and not self._overflow and stop - start <= MAX_FRAME_LENGTH:
                self._deliver(data[start:stop], frames)  # a whole frame: no copy into the buffer
                after = stop + 1
                continue
            self._extend(data, start, stop)
            after = stop
        if end > after:
            self._end_frame(frames)
        return frames

    def _extend(self, data: bytes, start: int, stop: int) -> None:
        """Add ``data[start:stop]`` to the pending frame, or drop the frame once it is too long."""
        if self._overflow:
            return
        if len(self._buffer) + stop - start > MAX_FRAME_LENGTH:
            self.dropped[DropReason.TOO_LONG] += 1
            self._buffer.clear()
            self._overflow = True
            return
        self._buffer += data[start:stop]

    def _end_frame(self, frames: list[SerialFrame]) -> None:
        """A delimiter came: decode the pending frame, or resynchronise after a dropped one."""
        if self._overflow:
            self.reset()
        elif self._buffer:
            piece = bytes(self._buffer)
            self._buffer.clear()
            self._deliver(piece, frames)

    def _deliver(self, piece: bytes, frames: list[SerialFrame]) -> None:
        frame = self._decode(piece)
        if frame is not None:
            frames.append(frame)

    def _decode(self, piece: bytes) -> SerialFrame | None:
        try:
            frame_seq, kind, robot_id, payload = _parse(piece)
            if robot_id not in self.robot_ids:
                self.dropped[DropReason.FOREIGN_ROBOT] += 1
                return None
            frame = SerialFrame(frame_seq, decode_known(kind, robot_id, payload))
        except ChecksumError:
            reason = DropReason.CHECKSUM
        except _FramingError:
            reason = DropReason.FRAMING
        except VersionMismatchError:
            reason = DropReason.VERSION
        except UnknownMessageError:
            reason = DropReason.UNKNOWN_ID
        except _LengthError:
            reason = DropReason.LENGTH
        except DecodeError:
            reason = DropReason.INVALID
        else:
            self.decoded += 1
            return frame
        self.dropped[reason] += 1
        return None
