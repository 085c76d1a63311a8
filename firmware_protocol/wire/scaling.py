"""Physical value to wire integer and back: the one rounding rule and the out-of-range policy.

A physical value ``v`` becomes ``x = (v - offset) / scale`` in IEEE double, then rounds half away
from zero: ``2.5 -> 3``, ``-2.5 -> -3``, ``2.4999999999999996 -> 2``. The C source implements the
same steps in the same order, so both sides send the same integer for the same double.

Out of range means the rounded integer would leave ``[min_code, max_code]``, that is
``x >= max_code + 0.5`` or ``x <= min_code - 0.5``. Under :attr:`OutOfRange.SATURATE` the
integer is clamped to the limit and the field is counted; under :attr:`OutOfRange.RAISE` an
:class:`EncodeError` names the field, the value and the limits. NaN and infinity are refused
with an :class:`EncodeError` under both policies, before anything is encoded.
"""

from __future__ import annotations

import enum
import math
from collections import Counter

from firmware_protocol.errors import EncodeError
from firmware_protocol.wire.schema import Field

__all__ = ["OutOfRange", "round_half_away", "to_code", "from_code"]


class OutOfRange(enum.Enum):
    """What the encoder does with a finite value beyond the wire limits."""

    RAISE = "raise"
    """Raise :class:`EncodeError`; the default, for tests and tools."""
    SATURATE = "saturate"
    """Clamp to the nearest limit and count it under ``"<Message>.<field>"``; for control loops."""


def round_half_away(x: float) -> int:
    """Round ``x`` to the nearest integer, halves away from zero; exact for every finite double."""
    whole = math.trunc(x)
    rest = x - whole
    if rest >= 0.5:
        return whole + 1
    if rest <= -0.5:
        return whole - 1
    return whole


def to_code(
    value: float,
    field: Field,
    policy: OutOfRange,
    saturated: Counter[str] | None,
    message: str,
) -> int:
    """Return the wire integer of physical ``value`` for ``field`` of ``message``.

    Raises:
        EncodeError: ``value`` is NaN or infinite, or out of range under ``OutOfRange.RAISE``.
    """
    if not math.isfinite(value):
        raise EncodeError(f"{message}.{field.name} must be finite, got {value!r}")
    x = (value - field.offset) / field.scale
    if x >= field.max_code + 0.5 or x <= field.min_code - 0.5:
        if policy is OutOfRange.RAISE:
            raise EncodeError(
                f"{message}.{field.name} = {value!r} {field.unit} is outside the wire range "
                f"[{field.min_value:g}, {field.max_value:g}]; clip it or encode with OutOfRange.SATURATE"
            )
        if saturated is not None:
            saturated[f"{message}.{field.name}"] += 1
        return field.max_code if x > 0 else field.min_code
    return round_half_away(x)


def from_code(code: int, field: Field) -> float:
    """Return the physical value of wire integer ``code`` for ``field``."""
    return code * field.scale + field.offset
