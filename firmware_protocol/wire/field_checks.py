"""The checks a message constructor makes of its fields, each raising EncodeError naming the field.

Robot ids, exact unsigned counts, enum and flag members (undefined flag bits refused), finite
float32 vectors and range masks. :mod:`~firmware_protocol.wire.messages` calls them from every
constructor; the decoder bypasses them for values it has already checked.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable
from typing import TypeVar

import numpy as np
import numpy.typing as npt

from firmware_protocol.errors import EncodeError
from firmware_protocol.wire.schema import MAX_ROBOT_ID, is_robot_id

__all__ = ["FLOAT32_MAX", "check_robot_id", "checked_count", "checked_member", "checked_vector",
           "checked_masks", "checked_ranges", "frozen"]

FLOAT32_MAX = float(np.finfo(np.float32).max)
"""Largest magnitude a float32 vector element may have, in its unit."""

Choice = TypeVar("Choice", bound=enum.IntEnum | enum.IntFlag)
Real = TypeVar("Real", bound=np.floating)


def check_robot_id(owner: str, robot_id: object) -> None:
    """Raise unless ``robot_id`` is an int in 1..31 (not a bool)."""
    if not is_robot_id(robot_id):
        raise EncodeError(f"{owner}.robot_id must be an int in 1..{MAX_ROBOT_ID}, got {robot_id!r}")


def checked_count(owner: str, name: str, value: object, bits: int) -> int:
    """Return ``value`` if it is an int (not a bool) in 0..2**bits - 1."""
    if type(value) is not int or not 0 <= value < (1 << bits):
        raise EncodeError(f"{owner}.{name} must be an int in 0..{(1 << bits) - 1}, got {value!r}")
    return value


_FORBIDDEN_BITS: dict[type[enum.Enum], int] = {}


def _forbidden_bits(choices: type[enum.Enum]) -> int:
    """The bits no member of a flag class defines (0 for an enum), remembered per class."""
    forbidden = _FORBIDDEN_BITS.get(choices)
    if forbidden is None:
        forbidden = 0
        if issubclass(choices, enum.IntFlag):
            allowed = 0
            for member in choices:
                allowed |= int(member)
            forbidden = ~allowed
        _FORBIDDEN_BITS[choices] = forbidden
    return forbidden


def checked_member(owner: str, name: str, value: object, choices: type[Choice]) -> Choice:
    """Return ``value`` as a member of ``choices``; an int is converted, a flag's undefined bits refused."""
    forbidden = _forbidden_bits(choices)
    if type(value) is choices and not int(value) & forbidden:
        return value
    if isinstance(value, bool) or not isinstance(value, int):
        raise EncodeError(f"{owner}.{name} must be a {choices.__name__}, got {value!r}")
    try:
        member = choices(value)
    except ValueError:
        raise EncodeError(f"{owner}.{name} = {value!r} is no {choices.__name__} value") from None
    if int(member) & forbidden:
        raise EncodeError(f"{owner}.{name} = {value!r} sets bits no {choices.__name__} defines")
    return member


def checked_vector(owner: str, name: str, values: npt.ArrayLike, length: int, dtype: type[Real]) -> npt.NDArray[Real]:
    """Return ``values`` as a read-only ``(length,)`` array of ``dtype``, each finite and within float32."""
    try:
        wide = np.array(values, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise EncodeError(f"{owner}.{name} must be {length} numbers, got {values!r}") from None
    if wide.shape != (length,):
        raise EncodeError(f"{owner}.{name} must have shape ({length},), got shape {wide.shape}")
    items = wide.tolist()
    if not all(map(math.isfinite, items)) or max(map(abs, items)) > FLOAT32_MAX:
        raise EncodeError(f"{owner}.{name} must be finite float32 values, got {items}")
    return frozen(wide, dtype)


def checked_masks(owner: str, no_echo: object, blocked: object, count: int) -> tuple[int, int]:
    """Return the ``no_echo`` and ``blocked`` masks of ``count`` ranges, which may share no bit."""
    echo_mask = checked_count(owner, "no_echo", no_echo, count)
    blocked_mask = checked_count(owner, "blocked", blocked, count)
    if echo_mask & blocked_mask:
        raise EncodeError(f"{owner}: a range cannot be both no_echo and blocked (bits {echo_mask & blocked_mask:#x})")
    return echo_mask, blocked_mask


def checked_ranges(owner: str, values: Iterable[float], length: int) -> tuple[float, ...]:
    """Return ``length`` finite ranges in mm as a tuple of floats."""
    try:
        ranges = tuple(map(float, values))
    except (TypeError, ValueError):
        raise EncodeError(f"{owner}.range_mm must be {length} numbers, got {values!r}") from None
    if len(ranges) != length or not all(map(math.isfinite, ranges)):
        raise EncodeError(f"{owner}.range_mm must be {length} finite numbers, got {values!r}")
    return ranges


def frozen(values: npt.ArrayLike, dtype: type[Real]) -> npt.NDArray[Real]:
    """Return ``values`` as a read-only array of ``dtype`` (no checks: for values already checked)."""
    array = np.array(values, dtype=dtype)
    array.flags.writeable = False
    return array
