"""The protocol's checksums.

- CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final XOR): serial frames and
  the schema hash.
- CRC-8/AUTOSAR (poly 0x2F, init 0xFF, no reflection, final XOR 0xFF): the command payload's own
  check. Its Hamming distance is 4 up to 119 data bits, beyond the 72 it covers here, and its
  final XOR keeps a payload of zeros from checking to zero.
"""

from __future__ import annotations

__all__ = ["crc16", "CRC16_INIT", "crc8", "CRC8_INIT", "CRC8_XOR"]

CRC16_INIT = 0xFFFF
"""Initial register value; ``crc16(b"123456789") == 0x29B1`` is the catalogue check value."""
CRC8_INIT = 0xFF
CRC8_XOR = 0xFF
"""``crc8(b"123456789") == 0xDF`` is the catalogue check value of CRC-8/AUTOSAR."""
_CRC8_POLY = 0x2F


def _table16() -> tuple[int, ...]:
    rows = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
        rows.append(crc & 0xFFFF)
    return tuple(rows)


def _table8() -> tuple[int, ...]:
    rows = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ _CRC8_POLY) if crc & 0x80 else (crc << 1)
        rows.append(crc & 0xFF)
    return tuple(rows)


_TABLE = _table16()
_TABLE8 = _table8()


def crc16(data: bytes | bytearray | memoryview, crc: int = CRC16_INIT) -> int:
    """Return the CRC-16/CCITT-FALSE of ``data``, continuing from ``crc`` to checksum in pieces."""
    table = _TABLE
    for byte in data:
        crc = ((crc << 8) & 0xFF00) ^ table[(crc >> 8) ^ byte]
    return crc


def crc8(data: bytes | bytearray | memoryview) -> int:
    """Return the CRC-8/AUTOSAR of ``data``."""
    table = _TABLE8
    crc = CRC8_INIT
    for byte in data:
        crc = table[crc ^ byte]
    return crc ^ CRC8_XOR
