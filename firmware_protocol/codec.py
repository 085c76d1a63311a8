"""Payload bytes of a message and back, compiled once from the schema table.

A payload is the same on CAN and serial: the layout's fields packed little-endian from bit 0.
Physical fields pass through :mod:`~firmware_protocol.scaling`; sentinel codes, enums, flags and
reserved bits are checked on decode, so a payload decodes to one message or raises
:class:`DecodeError`, never to a wrong value.
"""

from __future__ import annotations

from collections import Counter

from .errors import DecodeError, EncodeError
from .messages import Message, message_type
from .scaling import OutOfRange, from_code, to_code
from .schema import LAYOUTS, MessageLayout, Role
from .vocabulary import MessageKind, RangeSentinel

__all__ = ["encode_payload", "decode_payload"]


class _Plan:
    """Per-layout shift, mask and check of every field, precomputed for the hot path."""

    __slots__ = ("layout", "name", "length", "type", "encode_steps", "decode_steps", "reserved_mask")

    def __init__(self, layout: MessageLayout):
        self.layout = layout
        self.name = layout.name
        self.length = layout.length
        self.type = message_type(layout.kind)
        self.encode_steps = tuple(
            (f, f.role is Role.PHYSICAL, f.start, (1 << f.wire.bits) - 1) for f in layout.values
        )
        steps = []
        for f in layout.values:
            mask = (1 << f.wire.bits) - 1
            sign = 1 << (f.wire.bits - 1) if f.wire.signed else 0
            sentinels = {int(s): s for s in f.sentinels}
            allowed = 0
            if f.role is Role.FLAGS:
                for member in f.choices:
                    allowed |= int(member)
            steps.append((f, f.role, f.start, mask, sign, sentinels, f.choices, ~allowed & mask))
        self.decode_steps = tuple(steps)
        reserved = 0
        for f in layout.fields:
            if f.role is Role.RESERVED:
                reserved |= ((1 << f.wire.bits) - 1) << f.start
        self.reserved_mask = reserved


_PLANS = tuple(_Plan(item) for item in LAYOUTS)


def encode_payload(
    message: Message,
    *,
    policy: OutOfRange = OutOfRange.RAISE,
    saturated: Counter[str] | None = None,
) -> bytes:
    """Return the payload bytes of ``message``.

    Args:
        message: any message of :mod:`~firmware_protocol.messages`.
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
    return packed.to_bytes(plan.length, "little")


def decode_payload(kind: MessageKind | int, robot_id: int, data: bytes | bytearray | memoryview) -> Message:
    """Return the message of ``kind`` from ``robot_id`` that payload ``data`` carries.

    Raises:
        DecodeError: ``kind`` is unknown, the length differs from the layout, a field holds a
            value its enum, flags or reserved bits forbid, or the robot id is out of range.
    """
    if type(kind) is not MessageKind:
        try:
            kind = MessageKind(kind)
        except ValueError:
            raise DecodeError(f"no message has kind code {kind!r}") from None
    plan = _PLANS[kind]
    if len(data) != plan.length:
        raise DecodeError(f"{plan.name} payload must be {plan.length} bytes, got {len(data)}")
    packed = int.from_bytes(data, "little")
    if packed & plan.reserved_mask:
        raise DecodeError(f"{plan.name} has reserved bits set: {bytes(data).hex()}")
    values = []
    for f, role, start, mask, sign, sentinels, choices, forbidden in plan.decode_steps:
        code = (packed >> start) & mask
        if role is Role.PHYSICAL:
            if code in sentinels:
                values.append(sentinels[code])
                continue
            if code & sign:
                code -= mask + 1
            values.append(from_code(code, f))
        elif role is Role.COUNT:
            values.append(code)
        elif role is Role.FLAGS:
            if code & forbidden:
                raise DecodeError(f"{plan.name}.{f.name} = {code:#x} sets bits {choices.__name__} does not define")
            values.append(choices(code))
        else:
            try:
                values.append(choices(code))
            except ValueError:
                raise DecodeError(f"{plan.name}.{f.name} = {code} is no {choices.__name__} value") from None
    try:
        return plan.type._from_values(robot_id, tuple(values))
    except EncodeError as err:
        raise DecodeError(f"{plan.name} from robot {robot_id!r}: {err}") from None

