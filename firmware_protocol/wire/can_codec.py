"""Messages on classic CAN and CAN FD: 11-bit identifiers, exact payload lengths.

The pure functions :func:`encode_can` and :func:`decode_can` raise; :class:`CanDecoder` wraps
the decoder for a receive loop, delivering messages of its colony and counting everything else
by :class:`DropReason`. :func:`to_can_message` and :class:`CanDecoder.decode_message` speak
python-can's :class:`can.Message`, always with ``is_extended_id=False``.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable

import can

from firmware_protocol.wire.codec import decode_known, encode_payload
from firmware_protocol.errors import ChecksumError, DecodeError, UnknownMessageError
from firmware_protocol.wire.messages import Message
from firmware_protocol.wire.received import BytesLike, received_bytes, received_int
from firmware_protocol.wire.scaling import OutOfRange
from firmware_protocol.wire.schema import BROADCAST_ID, COLONY_ROBOT_IDS, LAYOUTS, ROBOT_ID_BITS, MAX_ROBOT_ID, can_id, checked_robot_ids
from firmware_protocol.wire.vocabulary import DropReason, MessageKind

__all__ = ["CLASSIC_MAX_LENGTH", "encode_can", "decode_can", "to_can_message", "CanDecoder"]

CLASSIC_MAX_LENGTH = 8
_KIND_COUNT = len(LAYOUTS)
_KINDS = tuple(MessageKind)


def encode_can(
    message: Message,
    *,
    policy: OutOfRange = OutOfRange.RAISE,
    saturated: Counter[str] | None = None,
) -> tuple[int, bytes]:
    """Return ``(arbitration_id, data)`` of ``message``: an 11-bit identifier and its exact payload.

    A :class:`SensorReport` needs CAN FD (16 bytes); on classic CAN send its ``halves()``.

    Raises:
        EncodeError: see :func:`~firmware_protocol.wire.codec.encode_payload`.
    """
    data = encode_payload(message, policy=policy, saturated=saturated)
    return can_id(message.kind, message.robot_id), data


class _LengthError(DecodeError):
    """The payload length does not fit the identifier's layout or the frame format."""


def _received(arbitration_id: object, data: object) -> tuple[int, bytes]:
    return received_int(arbitration_id, "CAN identifier"), received_bytes(data, "CAN data")


def _identify(arbitration_id: int, payload: bytes, is_fd: bool) -> MessageKind:
    """Return the kind ``arbitration_id`` names, once the payload length fits it and the frame format."""
    if not 0 <= arbitration_id < 1 << 11:
        raise UnknownMessageError(f"CAN identifier {arbitration_id!r} is not an 11-bit identifier")
    kind_code, robot_id = arbitration_id >> ROBOT_ID_BITS, arbitration_id & MAX_ROBOT_ID
    if kind_code >= _KIND_COUNT:
        raise UnknownMessageError(f"CAN identifier {arbitration_id:#05x} names no message (kind code {kind_code})")
    kind = _KINDS[kind_code]
    if (kind is MessageKind.EMERGENCY_STOP) != (robot_id == BROADCAST_ID):
        raise UnknownMessageError(f"CAN identifier {arbitration_id:#05x} names no message (robot id {robot_id})")
    item = LAYOUTS[kind]
    if not is_fd and len(payload) > CLASSIC_MAX_LENGTH:
        raise _LengthError(f"classic CAN frame {arbitration_id:#05x} carries {len(payload)} bytes, at most 8")
    if item.fd_only and not is_fd:
        raise _LengthError(f"{item.name} (identifier {arbitration_id:#05x}) is sent on CAN FD only")
    if len(payload) != item.length:
        raise _LengthError(f"{item.name} payload must be {item.length} bytes, got {len(payload)}")
    return kind


def decode_can(arbitration_id: int, data: BytesLike, *, is_fd: bool = False) -> Message:
    """Return the message an 11-bit CAN frame carries.

    Raises:
        DecodeTypeError: ``arbitration_id`` is not an int or ``data`` is not bytes-like.
        UnknownMessageError: the identifier belongs to no message (kind code unused, an
            emergency stop's identifier with robot bits, or a robot message with robot id 0).
        DecodeError: the length differs from the layout, an FD-only message came on classic
            CAN, classic CAN carried over 8 bytes, or a field value is invalid.
        ChecksumError: a command's CRC-8 does not match its identifier and bytes.
    """
    arbitration_id, payload = _received(arbitration_id, data)
    return decode_known(_identify(arbitration_id, payload, is_fd), arbitration_id & MAX_ROBOT_ID, payload)


def to_can_message(
    message: Message,
    *,
    policy: OutOfRange = OutOfRange.RAISE,
    saturated: Counter[str] | None = None,
) -> can.Message:
    """Return ``message`` as a :class:`can.Message`; FD-only kinds get ``is_fd=True, bitrate_switch=True``."""
    arbitration_id, data = encode_can(message, policy=policy, saturated=saturated)
    fd = LAYOUTS[message.kind].fd_only
    return can.Message(
        arbitration_id=arbitration_id, data=data, is_extended_id=False, is_fd=fd, bitrate_switch=fd,
    )


class CanDecoder:
    """Decodes received CAN frames for one colony, ignoring and counting what it cannot deliver.

    Args:
        robot_ids: the colony's robot ids; frames of other robots are dropped as FOREIGN_ROBOT.
            The emergency stop (robot id 0) is always delivered.

    Attributes:
        dropped: frames discarded, by :class:`DropReason`.
        decoded: frames delivered.
    """

    def __init__(self, robot_ids: Iterable[int] = COLONY_ROBOT_IDS):
        ids = checked_robot_ids(robot_ids)
        self.robot_ids = ids | {BROADCAST_ID}
        self.dropped: Counter[DropReason] = Counter()
        self.decoded = 0

    def decode(
        self,
        arbitration_id: int,
        data: BytesLike,
        *,
        is_fd: bool = False,
        is_extended_id: bool = False,
    ) -> Message | None:
        """Return the frame's message, or None after counting why it was dropped.

        Raises:
            DecodeTypeError: ``arbitration_id`` is not an int or ``data`` is not bytes-like (a
                caller's mistake, not a frame to count).
        """
        arbitration_id, payload = _received(arbitration_id, data)
        if is_extended_id:
            self.dropped[DropReason.EXTENDED_ID] += 1
            return None
        try:
            kind = _identify(arbitration_id, payload, is_fd)
            robot_id = arbitration_id & MAX_ROBOT_ID
            if robot_id not in self.robot_ids:
                self.dropped[DropReason.FOREIGN_ROBOT] += 1
                return None
            message = decode_known(kind, robot_id, payload)
        except UnknownMessageError:
            self.dropped[DropReason.UNKNOWN_ID] += 1
            return None
        except _LengthError:
            self.dropped[DropReason.LENGTH] += 1
            return None
        except ChecksumError:
            self.dropped[DropReason.CHECKSUM] += 1
            return None
        except DecodeError:
            self.dropped[DropReason.INVALID] += 1
            return None
        self.decoded += 1
        return message

    def decode_message(self, frame: can.Message) -> Message | None:
        """Return the message of a received :class:`can.Message`, or None after counting the drop."""
        if frame.is_remote_frame or frame.is_error_frame:
            self.dropped[DropReason.REMOTE_FRAME] += 1
            return None
        return self.decode(
            frame.arbitration_id, frame.data, is_fd=frame.is_fd, is_extended_id=frame.is_extended_id,
        )
