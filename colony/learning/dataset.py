"""Recorded sensor/actuator data: one crash-safe file format for simulation and hardware.

A recording holds one row per robot per step: the sensor vector the controller saw, the
wheel speeds it chose, the robot id, the step index and a validity flag. Rows marked
invalid (a reading that was missing or stale on hardware) keep NaN observations; they are
never zero-filled, and :meth:`Dataset.training_arrays` leaves them out.

File layout (``.cds``, little-endian), written incrementally so that nothing flushed is lost:

=========  ==============================================================================
header     ``b"COLONYDS"``, u16 format version, u32 metadata length, metadata (UTF-8
           JSON), u32 CRC-32 of everything before it
chunk      ``b"CHNK"``, u32 index (0, 1, 2, ...), u32 the previous chunk's CRC (the header's
           for chunk 0), u32 row count, u32 payload length, payload (packed rows), u32 CRC-32
           of everything after the magic; repeated
footer     ``b"DONE"``, u64 total rows, u32 chunk count, u32 the last chunk's CRC (the
           header's if none), u32 CRC-32 of those; written by a clean close
=========  ==============================================================================

That is format versions 3 and 4 (4 is written now; below, what it adds): each chunk names its
place and the chunk before it, so a chunk reordered, duplicated, dropped or taken from another
recording is found where it breaks the chain; the rows before it load, ``metadata["complete"]``
False and ``metadata["incomplete"]`` saying why, and nothing after it is taken as if in order. Versions 1 and 2 (below) had chunks
of ``b"CHNK"``, u32 row count, u32 payload length, payload, u32 CRC-32 and a footer of
``b"DONE"``, u64 total rows, u32 CRC-32: they still load, with ``metadata["order_checked"]``
False and ``metadata["incomplete"]`` unset (their chunks carry nothing to check order by).

A row packs ``robot`` (u32), ``step`` (u32), ``valid`` (u8), ``observations`` (S x f32)
and ``actions`` (A x f32); S and A are in the metadata (``num_sensors``, ``num_actions``).
Versions 2 to 4 add, after them, the optional columns the metadata's ``columns`` list names,
in :data:`COLUMNS` order: ``reward`` (f64), ``pose`` (3 x f64) and ``odometry`` (2 x f64); version 4
(what is written now, version 3's layout) adds the robots' ``time`` (f64, host clock) and ``link``
(``LINK_FIELDS`` x f64) to the columns a recording may declare, so a colony that reads up to
version 3 refuses such a file by its version rather than by an unknown column.
A file whose last chunk is cut short or torn (power loss, SIGKILL) loads up to the last whole
chunk, with ``metadata["complete"] = False``; so does a file whose writer was left by an
exception other than KeyboardInterrupt (no footer). A torn tail is only a tail: a damaged chunk
after which a whole chunk or the footer can still be found (by magic and checksum), or a footer
whose row count disagrees with the chunks, is corruption and raises ``DatasetError`` naming the
chunk, its byte offset and the rows after it, so a flipped length field never drops rows silently.
"""

from __future__ import annotations

import json
import os
import struct
import zlib
from dataclasses import dataclass
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from colony import validate
from colony.errors import ConfigError, DatasetError, OutputError
from colony.files import Staged
from colony.memory import check_memory, format_bytes
from colony.learning.dataset_rows import COLUMNS, Dataset, columns_of, row_dtype

__all__ = ["COLUMNS", "FORMAT_VERSION", "Dataset", "DatasetWriter", "load_dataset", "load_notes", "row_dtype", "write_dataset"]

FORMAT_VERSION = 4
"""The format version written: version 3's chunks (each carries its index and its predecessor's
checksum), with the robots' ``time`` and ``link`` columns among those a recording may declare."""
_READABLE = (1, 2, 3, 4)
_MAGIC = b"COLONYDS"
_CHUNK = b"CHNK"
_DONE = b"DONE"
_REQUIRED_METADATA = ("source", "num_sensors", "num_actions")


def _crc(*parts: bytes) -> int:
    value = 0
    for part in parts:
        value = zlib.crc32(part, value)
    return value


@dataclass(frozen=True, slots=True)
class _Layout:
    """Where a format version keeps a chunk's fields: the bytes before its payload, and its footer's length."""

    head: int
    footer: int
    ordered: bool

    def counts(self, data: bytes, offset: int) -> tuple[int, int]:
        """A chunk's row count and payload length."""
        return struct.unpack_from("<II", data, offset + self.head - 8)


_UNORDERED = _Layout(head=12, footer=16, ordered=False)
"""Versions 1 and 2: ``CHNK``, rows, length; footer ``DONE``, total, CRC."""
_ORDERED = _Layout(head=20, footer=24, ordered=True)
"""Version 3: ``CHNK``, index, previous CRC, rows, length; footer ``DONE``, total, chunks, last CRC, CRC."""


@dataclass(frozen=True, slots=True)
class _Chunk:
    rows: np.ndarray
    index: int | None
    previous: int | None
    crc: int
    end: int


class DatasetWriter:
    """Appends rows to a ``.cds`` file chunk by chunk; each chunk is flushed to disk whole.

    Use as a context manager; ``close`` writes the footer and is safe to call twice. Leaving
    the block by KeyboardInterrupt closes the file as complete (the user chose to stop); any
    other exception calls :meth:`abort`.

    With ``staged=True`` (what the ``colony`` commands use) the rows go to ``<path>.part``, and
    only a clean close, Ctrl-C included, renames it to ``path``: an existing ``path`` is
    replaced by a whole file or not at all. A chunked, append-only recording cannot be held
    back until the end without putting every row at risk, so the rows stay flushed chunk by
    chunk in the ``.part`` file: after SIGKILL, power loss or an exception it holds every
    flushed row and loads like any recording (``complete`` False). A ``.part`` left by an
    earlier run is never overwritten. Without ``staged`` the rows are written at ``path`` itself.

    Raises:
        DatasetError: bad metadata, the file cannot be created, or a ``.part`` file exists.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        metadata: Mapping[str, Any],
        *,
        fsync: bool = False,
        staged: bool = False,
    ) -> None:
        missing = [key for key in _REQUIRED_METADATA if key not in metadata]
        if missing:
            raise DatasetError(
                f"dataset metadata lacks {', '.join(missing)}; give source ('sim' or 'hardware') and "
                "the sensor and actuator counts (see colony.learning.recording.recording_metadata)"
            )
        meta = dict(metadata)
        self.columns = columns_of(meta)
        """The optional columns every :meth:`append` must give, in file order."""
        if self.columns:
            meta["columns"] = list(self.columns)
        meta["format_version"] = version = FORMAT_VERSION
        self.path = Path(path)
        self.partial_path = self.path.with_name(self.path.name + ".part") if staged else self.path
        """Where the rows are written until a clean close (``path`` itself unless staged)."""
        self._dtype = row_dtype(int(meta["num_sensors"]), int(meta["num_actions"]), self.columns)
        self._fsync = fsync
        self.rows = 0
        self._chunks = 0
        self._previous = 0
        try:
            text = json.dumps(meta, sort_keys=True, allow_nan=False).encode("utf-8")
        except (TypeError, ValueError) as err:
            raise DatasetError(f"dataset metadata must be plain JSON data: {err}") from err
        head = _MAGIC + struct.pack("<HI", version, len(text)) + text
        try:
            self._file: BinaryIO | None = open(self.partial_path, "xb" if staged else "wb")  # noqa: SIM115
        except FileExistsError as err:
            raise DatasetError(
                f"{str(self.partial_path)!r} exists: the rows of an earlier run that did not finish; "
                "load it (colony.load_dataset), then move or delete it"
            ) from err
        except OSError as err:
            raise DatasetError(f"cannot create dataset file {str(self.partial_path)!r}: {err}") from err
        self._previous = _crc(head)
        self._write(head + struct.pack("<I", self._previous))

    def _write(self, data: bytes, rows: int = 0, crc: int | None = None) -> None:
        file = self._file
        if file is None:
            raise DatasetError(f"dataset {str(self.path)!r} is closed")
        try:
            file.write(data)
            if crc is not None:  # a chunk: counted as soon as it is in the file, before a slow fsync
                self.rows += rows
                self._chunks += 1
                self._previous = crc
            file.flush()
            if self._fsync:
                os.fsync(file.fileno())
        except OSError as err:  # a full disk: the rows flushed before this chunk are kept
            raise OutputError(f"cannot write {str(self.partial_path)!r}: {err.strerror or err}") from err

    def append(
        self,
        observations: np.ndarray,
        actions: np.ndarray,
        robot: np.ndarray,
        step: np.ndarray | int,
        valid: np.ndarray | None = None,
        **columns: np.ndarray,
    ) -> None:
        """Write one chunk: (R, S) observations, (R, A) actions, (R,) robot ids and steps, and each
        declared optional column by name (``reward=`` (R,), ``pose=`` (R, 3), ``odometry=`` (R, 2), ``time=`` (R,), ``link=`` (R, len(LINK_FIELDS)))."""
        if self._file is None:
            raise DatasetError(f"dataset {str(self.path)!r} is closed")
        if set(columns) != set(self.columns):
            missing, extra = set(self.columns) - set(columns), set(columns) - set(self.columns)
            raise DatasetError(
                f"this recording's columns are {list(self.columns)} (its metadata's 'columns'); "
                + (f"append() lacks {sorted(missing)}" if missing else f"append() got undeclared {sorted(extra)}")
            )
        obs = np.asarray(observations, dtype=np.float32)
        rows = len(obs)
        record = np.zeros(rows, dtype=self._dtype)
        for name, values in (("robot", robot), ("step", step)):
            ints = np.asarray(values)
            if ints.size and (not np.issubdtype(ints.dtype, np.integer) or ints.min() < 0 or ints.max() >= 2**32):
                raise DatasetError(
                    f"{name} values must be integers in [0, 2**32); got {ints.min()!r}..{ints.max()!r}"
                )
        try:
            record["observations"] = obs
            record["actions"] = np.asarray(actions, dtype=np.float32)
            record["robot"] = np.broadcast_to(robot, (rows,))
            record["step"] = np.broadcast_to(step, (rows,))
            record["valid"] = True if valid is None else np.broadcast_to(valid, (rows,))
            for name, values in columns.items():
                record[name] = np.broadcast_to(np.asarray(values, dtype=np.float64), (rows, *COLUMNS[name]))
        except ValueError as err:
            raise DatasetError(f"rows do not match the recording's layout {self._dtype}: {err}") from err
        payload = record.tobytes()
        fields = struct.pack("<IIII", self._chunks, self._previous, rows, len(payload))
        crc = _crc(fields, payload)
        self._write(_CHUNK + fields + payload + struct.pack("<I", crc), rows, crc)

    def close(self) -> None:
        """Write the footer and close the file (idempotent)."""
        if self._file is None:
            return
        fields = struct.pack("<QII", self.rows, self._chunks, self._previous)
        self._write(_DONE + fields + struct.pack("<I", _crc(fields)))
        self._file.close()
        self._file = None
        if self.partial_path != self.path:
            Staged(self.path, self.partial_path).commit(missing_ok=False)

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *exc: object) -> None:
        if exc_type is None or issubclass(exc_type, KeyboardInterrupt):
            self.close()
        else:
            self.abort()

    def abort(self) -> None:
        """Close without the footer: the file loads, marked incomplete (the run did not end well).

        A staged file stays at ``partial_path``: the run did not succeed, so ``path`` is left alone.
        """
        if self._file is not None:
            file, self._file = self._file, None
            try:
                file.close()
            except OSError:  # what a full disk did not take; the error that brought us here says so
                pass


def write_dataset(path: str | os.PathLike[str], dataset: Dataset) -> Path:
    """Write a whole Dataset as one file (metadata must name source, num_sensors, num_actions)."""
    metadata = {**dataset.metadata, "columns": list(dataset.columns)}
    columns = {name: values for name in dataset.columns if (values := dataset.column(name)) is not None}
    with DatasetWriter(path, metadata) as writer:
        writer.append(dataset.observations, dataset.actions, dataset.robot, dataset.step, dataset.valid, **columns)
    return Path(path)


def _chunk_at(data: bytes, offset: int, dtype: np.dtype, layout: _Layout) -> _Chunk | None:
    """The chunk starting at ``offset``, or None unless it is whole and its checksum holds."""
    if data[offset : offset + 4] != _CHUNK or len(data) < offset + layout.head + 4:
        return None
    rows, size = layout.counts(data, offset)
    stop = offset + layout.head + size + 4
    if size != rows * dtype.itemsize or len(data) < stop:
        return None
    payload = data[offset + layout.head : stop - 4]
    crc = struct.unpack_from("<I", data, stop - 4)[0]
    if crc != _crc(data[offset + 4 : offset + layout.head], payload):
        return None
    index, previous = struct.unpack_from("<II", data, offset + 4) if layout.ordered else (None, None)
    return _Chunk(np.frombuffer(payload, dtype=dtype), index, previous, crc, stop)


def _footer_at(data: bytes, offset: int, layout: _Layout) -> tuple[int, int | None, int | None] | None:
    """A whole, checksummed footer at ``offset`` closing ``data``: its total rows, chunk count and
    last chunk's CRC (None before version 3); None if there is none."""
    if len(data) != offset + layout.footer or data[offset : offset + 4] != _DONE:
        return None
    fields = data[offset + 4 : offset + layout.footer - 4]
    if struct.unpack_from("<I", data, offset + layout.footer - 4)[0] != _crc(fields):
        return None
    if layout.ordered:
        total, chunks, last = struct.unpack("<QII", fields)
        return total, chunks, last
    return struct.unpack("<Q", fields)[0], None, None


def _check_torn_tail(path: Path, data: bytes, offset: int, number: int, before: int, dtype: np.dtype,
                     layout: _Layout) -> None:
    """Refuse a bad chunk at ``offset`` unless it is a torn tail, the only damage a crash leaves.

    Any field of a chunk may be the damaged one (a length that claims more bytes than the file
    holds looks like a torn tail), so the rest of the file is searched for whole chunks and a
    footer by their magic and checksums: if one is found, rows were written after the damage.
    """
    following = chunks_after = 0
    at = data.find(_CHUNK, offset + 1)
    while at != -1:
        chunk = _chunk_at(data, at, dtype, layout)
        if chunk is None:
            at = data.find(_CHUNK, at + 1)
            continue
        following += len(chunk.rows)
        chunks_after += 1
        at = data.find(_CHUNK, chunk.end)
    footer = _footer_at(data, len(data) - layout.footer, layout) if len(data) - layout.footer > offset else None
    total = footer[0] if footer is not None else None
    declared = len(data) >= offset + layout.head and data[offset : offset + 4] == _CHUNK
    stop = offset + layout.head + layout.counts(data, offset)[1] + 4 if declared else offset + layout.head
    if chunks_after == 0 and total is None and stop >= len(data):
        return  # cut short or torn at the very end: what a crash leaves
    found = f"{following} rows follow it in {chunks_after} intact chunk(s)"
    if total is not None:
        found += f" and the footer says the file held {total} rows ({total - before - following} in the damaged chunk)"
    raise DatasetError(
        f"{path}: damaged chunk {number} at byte {offset}: {found}; the file is corrupt, not cut short "
        f"({before} rows before it are intact)"
    )


MAX_WIDTH = 1024
"""Most sensors, and most actions, a row may declare (the robots have 7 and 2)."""


def _metadata(path: Path, raw: bytes, version: int) -> tuple[dict[str, Any], np.dtype]:
    """The header's metadata, a JSON table whose sensor and action counts are integers from 1 to MAX_WIDTH
    and whose optional columns (version 2) are among :data:`COLUMNS`."""
    text = validate.text(raw, f"{path}: metadata", error=DatasetError)
    try:
        metadata = json.loads(text)
    except ValueError as err:
        raise DatasetError(f"{path}: metadata is not valid JSON: {err}") from None
    except RecursionError:
        raise DatasetError(f"{path}: metadata is not valid JSON: nested too deeply") from None
    if not isinstance(metadata, dict):
        raise DatasetError(f"{path}: metadata is a {type(metadata).__name__}, not a table")
    missing = [key for key in ("num_sensors", "num_actions") if key not in metadata]
    if missing:
        raise DatasetError(f"{path}: metadata lacks {', '.join(missing)}; the rows cannot be read without it")
    try:
        widths = [validate.integer(metadata[key], key, low=1, high=MAX_WIDTH) for key in ("num_sensors", "num_actions")]
    except ConfigError as err:
        raise DatasetError(f"{path}: metadata {err}") from None
    try:
        columns = columns_of(metadata) if version >= 2 else ()
        if version < 4 and {"time", "link"} & set(columns):
            raise DatasetError(f"columns 'time' and 'link' came with format version 4, not {version}")
    except DatasetError as err:
        raise DatasetError(f"{path}: metadata is not valid: {err}") from None
    return metadata, row_dtype(widths[0], widths[1], columns)


def _read_one(path: Path) -> Dataset:
    with validate.regular_file(path, f"dataset file {str(path)!r}", error=DatasetError) as handle:
        size = os.fstat(handle.fileno()).st_size
        try:
            check_memory(2 * size, f"dataset file {str(path)!r} ({format_bytes(size)}) and its rows")
        except ConfigError as err:
            raise DatasetError(str(err)) from None
        try:
            data = handle.read(size)  # what the file held when opened; a writer still appending is read next time
        except OSError as err:
            raise DatasetError(f"cannot read dataset file {str(path)!r}: {err.strerror or err}") from err
    if not data.startswith(_MAGIC):
        raise DatasetError(f"{path} is not a colony dataset (no {_MAGIC!r} header)")
    if len(data) < len(_MAGIC) + 6:
        raise DatasetError(f"{path}: header is cut short")
    version, meta_len = struct.unpack_from("<HI", data, len(_MAGIC))
    end = len(_MAGIC) + 6 + meta_len
    if len(data) < end + 4 or struct.unpack_from("<I", data, end)[0] != _crc(data[:end]):
        raise DatasetError(f"{path}: header is damaged (checksum mismatch or cut short)")
    if version not in _READABLE:
        raise DatasetError(
            f"{path} has dataset format version {version}; this colony reads versions {_READABLE[0]} to {_READABLE[-1]}"
        )
    metadata, dtype = _metadata(path, data[len(_MAGIC) + 6 : end], version)
    layout = _ORDERED if version >= 3 else _UNORDERED
    offset = end + 4
    chunks: list[np.ndarray] = []
    previous = struct.unpack_from("<I", data, end)[0]  # chunk 0 follows the header
    complete = False
    incomplete: str | None = None
    while offset < len(data):
        rows_read = sum(len(c) for c in chunks)
        if data[offset : offset + 4] == _DONE and len(data) == offset + layout.footer:
            footer = _footer_at(data, offset, layout)
            if footer is not None and layout.ordered and (footer[1] != len(chunks) or footer[2] != previous):
                incomplete = (f"the footer at byte {offset} closes {footer[1]} chunks but follows {len(chunks)}: "
                              f"chunks are missing before it; the {rows_read} rows before it are loaded")
                break
            if footer is None or footer[0] != rows_read:
                raise DatasetError(
                    f"{path}: the footer does not match the {rows_read} rows read; the file was altered"
                )
            complete = True
            break
        if data[offset : offset + 4] == _DONE and len(data) < offset + layout.footer:
            break  # a footer torn by a crash: every chunk before it is whole
        chunk = _chunk_at(data, offset, dtype, layout)
        if chunk is None:
            _check_torn_tail(path, data, offset, len(chunks) + 1, rows_read, dtype, layout)
            break
        if layout.ordered and (chunk.index != len(chunks) or chunk.previous != previous):
            what = (f"chunk {chunk.index} where chunk {len(chunks)} belongs" if chunk.index != len(chunks)
                    else f"chunk {chunk.index} that does not follow chunk {len(chunks) - 1} (from another recording?)"
                    if chunks else "a chunk 0 that does not follow this header (from another recording?)")
            incomplete = (f"found {what} at byte {offset}: chunks reordered, duplicated, missing or mixed; "
                          f"the {rows_read} rows before it are loaded, nothing after it")
            break
        chunks.append(chunk.rows)
        previous = chunk.crc
        offset = chunk.end
    record = np.concatenate(chunks) if chunks else np.zeros(0, dtype=dtype)
    metadata.pop("incomplete", None)  # what a loaded recording said, written again by write_dataset
    metadata["complete"] = complete
    metadata["order_checked"] = layout.ordered
    if incomplete is not None:
        metadata["incomplete"] = incomplete
    return Dataset(
        observations=record["observations"].astype(np.float32),
        actions=record["actions"].astype(np.float32),
        robot=record["robot"].astype(np.int64),
        step=record["step"].astype(np.int64),
        valid=record["valid"].astype(bool),
        metadata=metadata,
        rewards=record["reward"].copy() if "reward" in (dtype.names or ()) else None,
        poses=record["pose"].copy() if "pose" in (dtype.names or ()) else None,
        odometry=record["odometry"].copy() if "odometry" in (dtype.names or ()) else None,
        times=record["time"].copy() if "time" in (dtype.names or ()) else None,
        link=record["link"].copy() if "link" in (dtype.names or ()) else None,
    )


def load_notes(name: str, metadata: Mapping[str, Any], rows: int) -> list[str]:
    """What a loaded recording's metadata says is missing, as lines a command prints (``name`` is its path,
    ``rows`` the rows it loaded)."""
    notes = []
    if not metadata.get("complete", True):
        why = metadata.get("incomplete", "its recording did not end cleanly")
        notes.append(f"warning: {name} is incomplete ({why}); using the {rows} rows it "
                     "holds in order")
    if not metadata.get("order_checked", True):
        notes.append(f"note: {name} is in format version {metadata.get('format_version')}, whose chunks carry no "
                     "order check; record it again to have one")
    return notes


def load_dataset(path: str | os.PathLike[str] | Iterable[str | os.PathLike[str]]) -> Dataset:
    """Load a ``.cds`` recording, or several concatenated, validating format and version.

    A recording that was not closed cleanly loads up to its last whole chunk, with
    ``metadata["complete"]`` False.
    """
    if isinstance(path, (str, os.PathLike)):
        return _read_one(Path(path))
    parts = [_read_one(Path(p)) for p in path]
    return Dataset.concatenate(parts)
