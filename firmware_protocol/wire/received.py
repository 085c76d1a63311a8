"""What a public decoder accepts, checked once at its entry: bytes-like data and int kinds and ids.

``bytes(x)`` would take an int as a length (``bytes(7)`` is seven zero bytes, a valid all-zero
Command; ``bytes(10**8)`` allocates 100 MB) and a list of ints as bytes, and ``True`` passes every
``in range`` test as 1. So decoders read only what these functions hand back, and the framing
layers beneath a public decoder trust its types.
"""

from __future__ import annotations

import reprlib

from firmware_protocol.errors import DecodeTypeError

__all__ = ["BytesLike", "received_bytes", "received_int"]

BytesLike = bytes | bytearray | memoryview
"""The data types every decoder takes."""
_BYTES_LIKE = (bytes, bytearray, memoryview)
_SHORT = reprlib.Repr()
_SHORT.maxstring = _SHORT.maxother = 40
_SHORT.maxlist = _SHORT.maxtuple = 4


def received_bytes(data: object, what: str) -> bytes:
    """Return ``data`` as bytes if it is bytes, bytearray or memoryview (a view's bytes, whatever its format).

    Raises:
        DecodeTypeError: ``data`` is anything else; the message names ``what`` and the value.
    """
    if type(data) is bytes:
        return data
    if isinstance(data, _BYTES_LIKE):
        return bytes(data)
    raise DecodeTypeError(
        f"{what} must be bytes, bytearray or memoryview, got {type(data).__name__} {_SHORT.repr(data)}; "
        "pass the received bytes themselves"
    )


def received_int(value: object, what: str) -> int:
    """Return ``value`` if it is an int (a bool or a numpy integer is not).

    Raises:
        DecodeTypeError: ``value`` is anything else; the message names ``what`` and the value.
    """
    if type(value) is int or (isinstance(value, int) and not isinstance(value, bool)):
        return int(value)
    raise DecodeTypeError(f"{what} must be an int, got {type(value).__name__} {_SHORT.repr(value)}")
