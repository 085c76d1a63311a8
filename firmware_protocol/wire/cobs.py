"""Consistent Overhead Byte Stuffing: removes every 0x00 from a frame so 0x00 can delimit frames.

A frame of n bytes grows by one byte, plus one per full run of 254 non-zero bytes; the
decoder rejects zero bytes and code bytes that overrun the frame.
"""

from __future__ import annotations

from firmware_protocol.errors import DecodeError
from firmware_protocol.wire.received import BytesLike, received_bytes

__all__ = ["cobs_encode", "cobs_decode", "unstuff", "cobs_max_encoded_length"]


def cobs_max_encoded_length(length: int) -> int:
    """Return the longest COBS encoding of ``length`` bytes, excluding the 0x00 delimiter."""
    return length + 1 + length // 254


def cobs_encode(data: bytes | bytearray | memoryview) -> bytes:
    """Return ``data`` COBS-encoded, without the trailing 0x00 delimiter."""
    out = bytearray()
    block = bytearray()
    for byte in bytes(data):
        if byte:
            block.append(byte)
            if len(block) == 254:
                out.append(255)
                out += block
                block.clear()
        else:
            out.append(len(block) + 1)
            out += block
            block.clear()
    out.append(len(block) + 1)
    out += block
    return bytes(out)


def cobs_decode(encoded: BytesLike) -> bytes:
    """Return the bytes that ``encoded`` (one frame, delimiter removed) stands for.

    Raises:
        DecodeTypeError: ``encoded`` is not bytes, bytearray or memoryview.
        DecodeError: the input is empty, contains 0x00, or a code byte overruns the frame.
    """
    return unstuff(received_bytes(encoded, "a COBS frame"))


def unstuff(encoded: bytes) -> bytes:
    """:func:`cobs_decode` for a framing layer that has checked the type already."""
    if not encoded:
        raise DecodeError("COBS frame is empty")
    out = bytearray()
    index = 0
    end = len(encoded)
    while index < end:
        code = encoded[index]
        if code == 0:
            raise DecodeError(f"COBS frame contains 0x00 at offset {index}")
        block_end = index + code
        if block_end > end:
            raise DecodeError(f"COBS code {code} at offset {index} runs past the frame end ({end} bytes)")
        block = encoded[index + 1 : block_end]
        if 0 in block:
            raise DecodeError(f"COBS frame contains 0x00 inside the block at offset {index}")
        out += block
        index = block_end
        if code != 255 and index < end:
            out.append(0)
    return bytes(out)
