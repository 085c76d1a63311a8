"""A recording's bytes taken apart and put back together, as someone editing a ``.cds`` file would (format version 3).

:func:`split` gives the header and each chunk's (index, rows, payload); :func:`join` writes chunks
in any order with every checksum recomputed as if they had been written so; :func:`rechain`
recomputes a file's checksums in place.
"""

from __future__ import annotations

import struct
import zlib

HEAD = 20
"""Bytes of a chunk before its payload: magic, index, previous CRC, rows, length."""


def split(raw: bytes) -> tuple[bytes, list[tuple[int, int, bytes]], bytes]:
    """The header (with its CRC), the chunks as (index, rows, payload), and what follows them (the footer)."""
    (meta_len,) = struct.unpack_from("<I", raw, 10)
    at = 14 + meta_len + 4
    header, chunks = raw[:at], []
    while raw[at : at + 4] == b"CHNK":
        index, _, rows, size = struct.unpack_from("<IIII", raw, at + 4)
        chunks.append((index, rows, raw[at + HEAD : at + HEAD + size]))
        at += HEAD + size + 4
    return header, chunks, raw[at:]


def join(header: bytes, chunks: list[tuple[int, int, bytes]], *, footer: bool = True, total: int | None = None,
         count: int | None = None) -> bytes:
    """``header`` then ``chunks`` as given (their indexes kept), each chained to the one before it in the file,
    then a footer (of ``total`` rows and ``count`` chunks, by default those written) unless ``footer`` is False."""
    previous = struct.unpack_from("<I", header, len(header) - 4)[0]
    out = [header]
    for index, rows, payload in chunks:
        fields = struct.pack("<IIII", index, previous, rows, len(payload))
        previous = zlib.crc32(payload, zlib.crc32(fields))
        out.append(b"CHNK" + fields + payload + struct.pack("<I", previous))
    if footer:
        fields = struct.pack("<QII", sum(r for _, r, _ in chunks) if total is None else total,
                             len(chunks) if count is None else count, previous)
        out.append(b"DONE" + fields + struct.pack("<I", zlib.crc32(fields)))
    return b"".join(out)


def rechain(raw: bytes) -> bytes:
    """``raw`` with every checksum after the header recomputed (chunks kept in file order, a footer kept if present)."""
    header, chunks, rest = split(raw)
    return join(header, chunks, footer=rest.startswith(b"DONE"))
