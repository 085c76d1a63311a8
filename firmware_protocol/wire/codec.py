"""Payload bytes of a message and back, compiled once from the schema table.

A payload is the same on CAN and serial: the layout's fields packed little-endian from bit 0.
Physical fields pass through :mod:`~firmware_protocol.wire.scaling`; sentinel codes, enums, flags and
reserved bits are checked on decode, so a payload decodes to one message or raises
:class:`DecodeError`, never to a wrong value. A layout's CHECKSUM byte is computed on encode and
checked first on decode (:class:`ChecksumError`).
"""

from __future__ import annotations

import enum
from collections import Counter

from firmware_protocol.errors import ChecksumError, DecodeError, EncodeError, UnknownMessageError
from firmware_protocol.wire.messages import Message, message_type
from firmware_protocol.wire.received import BytesLike, received_bytes, received_int
from firmware_protocol.wire.scaling import OutOfRange, to_code
from firmware_protocol.wire.crc import crc8
from firmware_protocol.wire.schema import BROADCAST_ID, LAYOUTS, MAX_ROBOT_ID, Field, MessageLayout, Role, can_id, checksum_input
from firmware_protocol.wire.vocabulary import MessageKind, RangeSentinel

__all__ = ["encode_payload", "decode_payload", "decode_known"]


_PHYSICAL, _COUNT, _CHOICE = "physical", "count", "choice"


_DecodeStep = tuple[int, int, int, str, float, float, Field, dict[int, RangeSentinel], int, dict[int, enum.Enum]]
"""start bit, mask, sign bit, tag, scale, offset, field, sentinel by code, forbidden flag bits, member cache."""


class _Plan:
    """Per-layout shift, mask and check of every field, precomputed for the hot path."""

    __slots__ = ("layout", "name", "length", "type", "encode_steps", "decode_steps", "reserved_mask", "checked")

    def __init__(self, layout: MessageLayout):
        self.layout = layout
        self.name = layout.name
        self.length = layout.length
        self.type = message_type(layout.kind)
        self.checked = layout.checksum is not None
        self.encode_steps = tuple(
            (f, f.role is Role.PHYSICAL, f.start, (1 << f.wire.bits) - 1) for f in layout.values
        )
        steps: list[_DecodeStep] = []
        for f in layout.values:
            mask = (1 << f.wire.bits) - 1
            sign = 1 << (f.wire.bits - 1) if f.wire.signed else 0
            sentinels = {int(s): s for s in f.sentinels}
            allowed = 0
            if f.role is Role.FLAGS:
                for member in f.choice_type:
                    allowed |= int(member)
            tag = _PHYSICAL if f.role is Role.PHYSICAL else _COUNT if f.role is Role.COUNT else _CHOICE
            steps.append((f.start, mask, sign, tag, f.scale, f.offset, f, sentinels, ~allowed & mask, {}))
        self.decode_steps = tuple(steps)
        reserved = 0
        for f in layout.fields:
            if f.role is Role.RESERVED:
                reserved |= ((1 << f.wire.bits) - 1) << f.start
        self.reserved_mask = reserved


_PLANS = tuple(_Plan(item) for item in LAYOUTS)
_KIND_BY_CODE = {int(kind): kind for kind in MessageKind}
_BROADCAST = frozenset({BROADCAST_ID})
_ROBOT_IDS = frozenset(range(1, MAX_ROBOT_ID + 1))


def _member(owner: str, f: Field, code: int, forbidden: int) -> enum.Enum:
    choices = f.choice_type
    if f.role is Role.FLAGS:
        if code & forbidden:
            raise DecodeError(f"{owner}.{f.name} = {code:#x} sets bits {choices.__name__} does not define")
        return choices(code)
    try:
        return choices(code)
    except ValueError:
        raise DecodeError(f"{owner}.{f.name} = {code} is no {choices.__name__} value") from None


def encode_payload(
    message: Message,
    *,
    policy: OutOfRange = OutOfRange.RAISE,
    saturated: Counter[str] | None = None,
) -> bytes:
    """Return the payload bytes of ``message``.

    Args:
        message: any message of :mod:`~firmware_protocol.wire.messages`.
        policy: what to do with a physical value beyond the wire limits.
        saturated: counts clamped fields as ``"<Message>.<field>"`` under ``OutOfRange.SATURATE``.

    Raises:
        EncodeError: a value is out of range under ``OutOfRange.RAISE``, or ``message`` is no message.
    """
    try:
        plan = _PLANS[message.kind]
    except (AttributeError, TypeError, IndexError):
        raise EncodeError(f"cannot encode {type(message).__name__}; expected a firmware_protocol message") from None
    if type(message) is not plan.type:
        raise EncodeError(f"cannot encode {type(message).__name__}; expected a firmware_protocol message")
    packed = 0
    for (f, physical, start, mask), value in zip(plan.encode_steps, message._values()):
        if physical and type(value) is not RangeSentinel:
            value = to_code(value, f, policy, saturated, plan.name)
        packed |= (int(value) & mask) << start
    payload = packed.to_bytes(plan.length, "little")
    if plan.checked:
        payload = payload[:-1] + bytes((crc8(checksum_input(can_id(message.kind, message.robot_id), payload)),))
    return payload


def decode_payload(kind: MessageKind | int, robot_id: int, data: BytesLike) -> Message:
    """Return the message of ``kind`` from ``robot_id`` that payload ``data`` carries.

    Raises:
        DecodeTypeError: ``data`` is not bytes, bytearray or memoryview, or ``kind`` or
            ``robot_id`` is not an int (a bool is not).
        UnknownMessageError: ``kind`` names no message.
        DecodeError: the robot id cannot send ``kind``, the length differs from the layout, or a
            field holds a value its enum, flags or reserved bits forbid.
    """
    known = _KIND_BY_CODE.get(received_int(kind, "message kind"))
    if known is None:
        raise UnknownMessageError(f"no message has kind code {kind!r}")
    return decode_known(known, received_int(robot_id, "robot id"), received_bytes(data, "payload data"))


def decode_known(kind: MessageKind, robot_id: int, payload: bytes) -> Message:
    """:func:`decode_payload` for a framing layer that has checked the argument types already."""
    plan = _PLANS[kind]
    if robot_id not in (_BROADCAST if kind == MessageKind.EMERGENCY_STOP else _ROBOT_IDS):
        raise DecodeError(f"{plan.name} cannot come from robot id {robot_id!r}")
    if len(payload) != plan.length:
        raise DecodeError(f"{plan.name} payload must be {plan.length} bytes, got {len(payload)}")
    if plan.checked:
        expected = crc8(checksum_input(can_id(kind, robot_id), payload))
        if payload[-1] != expected:
            raise ChecksumError(
                f"{plan.name} to robot {robot_id} has CRC-8 {payload[-1]:#04x}, its identifier and bytes give {expected:#04x}"
            )
    packed = int.from_bytes(payload, "little")
    if packed & plan.reserved_mask:
        raise DecodeError(f"{plan.name} has reserved bits set: {payload.hex()}")
    values: list[object] = []
    append = values.append
    for start, mask, sign, tag, scale, offset, f, sentinels, forbidden, members in plan.decode_steps:
        code = (packed >> start) & mask
        if tag is _PHYSICAL:
            if code in sentinels:
                append(sentinels[code])
                continue
            if code & sign:
                code -= mask + 1
            append(code * scale + offset)
        elif tag is _COUNT:
            append(code)
        else:
            member = members.get(code)
            if member is None:
                member = members[code] = _member(plan.name, f, code, forbidden)
            append(member)
    try:
        return plan.type._from_values(robot_id, tuple(values))
    except EncodeError as err:
        raise DecodeError(f"{plan.name} from robot {robot_id!r}: {err}") from None

