"""Recorded sensor/actuator data: one crash-safe file format for simulation and hardware.

A recording holds one row per robot per step: the sensor vector the controller saw, the
wheel speeds it chose, the robot id, the step index and a validity flag. Rows marked
invalid (a reading that was missing or stale on hardware) keep NaN observations; they are
never zero-filled, and :meth:`Dataset.training_arrays` leaves them out.

File layout (``.cds``, little-endian), written incrementally so that nothing flushed is lost:

=========  ==============================================================================
header     ``b"COLONYDS"``, u16 format version, u32 metadata length, metadata (UTF-8
           JSON), u32 CRC-32 of everything before it
chunk      ``b"CHNK"``, u32 row count, u32 payload length, payload (packed rows), u32
           CRC-32 of the chunk's count, length and payload; repeated
footer     ``b"DONE"``, u64 total rows, u32 CRC-32; written by a clean close
=========  ==============================================================================

A row packs ``robot`` (u32), ``step`` (u32), ``valid`` (u8), ``observations`` (S x f32)
and ``actions`` (A x f32); S and A are in the metadata (``num_sensors``, ``num_actions``).
Format version 2 adds, after them, the optional columns the metadata's ``columns`` list names,
in :data:`COLUMNS` order: ``reward`` (f64), ``pose`` (3 x f64) and ``odometry`` (2 x f64); a
recording without them is written as version 1, and both versions load.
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
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from colony import validate
from colony.errors import ConfigError, DatasetError, OutputError
from colony.files import Staged
from colony.memory import check_memory, format_bytes
from colony.learning.dataset_rows import COLUMNS, Dataset, columns_of, row_dtype

__all__ = ["COLUMNS", "FORMAT_VERSION", "Dataset", "DatasetWriter", "load_dataset", "row_dtype", "write_dataset"]

FORMAT_VERSION = 2
"""The newest format version written (for recordings with optional columns; without them, 1)."""
_READABLE = (1, 2)
_MAGIC = b"COLONYDS"
_CHUNK = b"CHNK"
_DONE = b"DONE"
_REQUIRED_METADATA = ("source", "num_sensors", "num_actions")


def _crc(*parts: bytes) -> int:
    value = 0
    for part in parts:
        value = zlib.crc32(part, value)
    return value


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
        meta["format_version"] = version = FORMAT_VERSION if self.columns else 1
        self.path = Path(path)
        self.partial_path = self.path.with_name(self.path.name + ".part") if staged else self.path
        """Where the rows are written until a clean close (``path`` itself unless staged)."""
        self._dtype = row_dtype(int(meta["num_sensors"]), int(meta["num_actions"]), self.columns)
        self._fsync = fsync
        self.rows = 0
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
        self._write(head + struct.pack("<I", _crc(head)))

    def _write(self, data: bytes, rows: int = 0) -> None:
        file = self._file
        if file is None:
            raise DatasetError(f"dataset {str(self.path)!r} is closed")
        try:
            file.write(data)
            self.rows += rows  # counted as soon as the chunk is in the file, before a slow fsync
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
        declared optional column by name (``reward=`` (R,), ``pose=`` (R, 3), ``odometry=`` (R, 2))."""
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
        counts = struct.pack("<II", rows, len(payload))
        self._write(_CHUNK + counts + payload + struct.pack("<I", _crc(counts, payload)), rows)

    def close(self) -> None:
        """Write the footer and close the file (idempotent)."""
        if self._file is None:
            return
        total = struct.pack("<Q", self.rows)
        self._write(_DONE + total + struct.pack("<I", _crc(total)))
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


def _chunk_at(data: bytes, offset: int, dtype: np.dtype) -> np.ndarray | None:
    """The rows of the chunk starting at ``offset``, or None unless it is whole and its checksum holds."""
    if data[offset : offset + 4] != _CHUNK or len(data) < offset + 16:
        return None
    rows, size = struct.unpack_from("<II", data, offset + 4)
    stop = offset + 12 + size + 4
    if size != rows * dtype.itemsize or len(data) < stop:
        return None
    payload = data[offset + 12 : stop - 4]
    if struct.unpack_from("<I", data, stop - 4)[0] != _crc(data[offset + 4 : offset + 12], payload):
        return None
    return np.frombuffer(payload, dtype=dtype)


def _footer_total(data: bytes) -> int | None:
    """The row count of a whole, checksummed footer closing ``data``, or None."""
    if len(data) < 16 or data[-16:-12] != _DONE:
        return None
    total = data[-12:-4]
    return struct.unpack("<Q", total)[0] if struct.unpack_from("<I", data, len(data) - 4)[0] == _crc(total) else None


def _check_torn_tail(path: Path, data: bytes, offset: int, number: int, before: int, dtype: np.dtype) -> None:
    """Refuse a bad chunk at ``offset`` unless it is a torn tail, the only damage a crash leaves.

    Any field of a chunk may be the damaged one (a length that claims more bytes than the file
    holds looks like a torn tail), so the rest of the file is searched for whole chunks and a
    footer by their magic and checksums: if one is found, rows were written after the damage.
    """
    following = chunks_after = 0
    at = data.find(_CHUNK, offset + 1)
    while at != -1:
        chunk = _chunk_at(data, at, dtype)
        if chunk is None:
            at = data.find(_CHUNK, at + 1)
            continue
        following += len(chunk)
        chunks_after += 1
        at = data.find(_CHUNK, at + 12 + len(chunk) * dtype.itemsize + 4)
    total = _footer_total(data[offset + 1 :])
    declared = len(data) >= offset + 12 and data[offset : offset + 4] == _CHUNK
    stop = offset + 12 + struct.unpack_from("<I", data, offset + 8)[0] + 4 if declared else offset + 12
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
    offset = end + 4
    chunks: list[np.ndarray] = []
    complete = False
    while offset < len(data):
        tag = data[offset : offset + 4]
        if tag == _DONE and len(data) == offset + 16:
            total = data[offset + 4 : offset + 12]
            rows_read = sum(len(c) for c in chunks)
            if struct.unpack_from("<I", data, offset + 12)[0] != _crc(total) or struct.unpack("<Q", total)[0] != rows_read:
                raise DatasetError(
                    f"{path}: the footer does not match the {rows_read} rows read; the file was altered"
                )
            complete = True
            break
        if tag == _DONE and len(data) < offset + 16:
            break  # a footer torn by a crash: every chunk before it is whole
        chunk = _chunk_at(data, offset, dtype)
        if chunk is not None:
            chunks.append(chunk)
            offset += 12 + len(chunk) * dtype.itemsize + 4
            continue
        _check_torn_tail(path, data, offset, len(chunks) + 1, sum(len(c) for c in chunks), dtype)
        break
    record = np.concatenate(chunks) if chunks else np.zeros(0, dtype=dtype)
    metadata["complete"] = complete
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
    )


def load_dataset(path: str | os.PathLike[str] | Iterable[str | os.PathLike[str]]) -> Dataset:
    """Load a ``.cds`` recording, or several concatenated, validating format and version.

    A recording that was not closed cleanly loads up to its last whole chunk, with
    ``metadata["complete"]`` False.
    """
    if isinstance(path, (str, os.PathLike)):
        return _read_one(Path(path))
    parts = [_read_one(Path(p)) for p in path]
    return Dataset.concatenate(parts)
