"""Reading ``.npz`` archives that may be damaged or hostile, without pickle and without inflating anything unbounded.

:func:`read_archive` opens an archive and hands an :class:`Archive` to the caller's reader.
Before any array is read it checks the member names (each ``KEY.npy``, once, the keys
expected), the zip flags (not encrypted; stored or deflated) and every member's ``.npy``
header, parsed by a strict grammar of what numpy writes (a plain dtype, a shape) instead of
being evaluated. The bytes the members declare must fit the machine's memory and at most
``inflation`` times the file's own size: a deflated array of zeros is a thousand times its
file, while what colony writes is stored, so such a bomb is refused unread.
:meth:`Archive.array` then checks a member's dtype kind and shape and reads it to its end, so
that zipfile checks its CRC.

Every problem is raised as the caller's error (``fail(message)``), naming the file; nothing
else escapes.
"""

from __future__ import annotations

import lzma
import math
import os
import re
import zipfile
import zlib
from collections.abc import Callable, Collection
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from colony import validate
from colony.errors import ColonyError, ConfigError
from colony.memory import check_memory, format_bytes

__all__ = ["Archive", "read_archive", "INFLATION"]

T = TypeVar("T")


class _Refused(ColonyError):
    """What :func:`colony.validate.regular_file` found, told again as the caller's error."""
Fail = Callable[[str], ColonyError]

INFLATION = 64.0
"""Default bound on the data an archive declares, as a multiple of the file's size (plus 1 MiB)."""
_SLACK = 1 << 20
_MAX_HEADER = 1024
"""Longest ``.npy`` header read: numpy's own for a plain array is under 128 bytes."""
_HEADER = re.compile(
    r"\{\s*'descr':\s*'([<>|=][biufcUS]\d{1,5})',\s*'fortran_order':\s*(True|False),\s*"
    r"'shape':\s*\(((?:\s*\d{1,19}\s*,)*\s*(?:\d{1,19})?\s*)\),?\s*\}[ \x00]*\n?",
)
"""What numpy writes for a plain array: ``{'descr': '<f8', 'fortran_order': False, 'shape': (7, 10), }``."""


@dataclass(frozen=True, slots=True)
class _Member:
    info: zipfile.ZipInfo
    shape: tuple[int, ...]
    fortran: bool
    dtype: np.dtype
    offset: int
    """Bytes of magic and header before the data."""

    @property
    def nbytes(self) -> int:
        return math.prod(self.shape) * self.dtype.itemsize


class Archive:
    """The members of an open archive, every name, flag and header checked and their sizes bounded."""

    def __init__(self, archive: zipfile.ZipFile, file_size: int, fail: Fail, *, keys: Collection[str],
                 optional: Collection[str] = (), kind: str, inflation: float = INFLATION,
                 itemsize: int = 64) -> None:
        self._archive = archive
        self._fail = fail
        self._itemsize = itemsize
        infos: dict[str, zipfile.ZipInfo] = {}
        for info in archive.infolist():
            if not info.filename.endswith(".npy"):
                raise fail(f"member {info.filename!r} is not an .npy array; not a {kind} file")
            key = info.filename[: -len(".npy")]
            if key in infos:
                raise fail(f"member {info.filename!r} appears twice")
            infos[key] = info
        missing = sorted(set(keys) - infos.keys())
        if missing:
            raise fail(f"missing key(s) {missing}; not a {kind} file")
        unknown = sorted(infos.keys() - set(keys) - set(optional))
        if unknown:
            raise fail(f"unknown key(s) {unknown}")
        for key, info in infos.items():
            if info.flag_bits & 0x1:
                raise fail(f"member {key!r} is marked encrypted; {kind} files are never encrypted (damaged file?)")
            if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
                raise fail(f"member {key!r} uses zip compression method {info.compress_type}; "
                           f"{kind} files are stored or deflated (np.savez, np.savez_compressed)")
        self._members = {key: self._header(key, info, kind) for key, info in infos.items()}
        declared = sum(m.nbytes for m in self._members.values())
        bound = inflation * file_size + _SLACK
        if declared > bound:
            largest = max(self._members, key=lambda k: self._members[k].nbytes)
            m = self._members[largest]
            raise fail(f"its arrays declare {format_bytes(declared)} ({largest} alone {m.dtype} {m.shape}), more than "
                       f"{inflation:g} times the file's {format_bytes(file_size)}: a damaged or hostile file "
                       "(a compression bomb?), refused unread")
        try:
            check_memory(declared, "the arrays it declares")
        except ConfigError as err:
            raise fail(str(err)) from None

    def _header(self, key: str, info: zipfile.ZipInfo, kind: str) -> _Member:
        fail = self._fail
        with self._archive.open(info) as fh:
            magic = fh.read(8)
            if len(magic) < 8 or magic[:6] != b"\x93NUMPY":
                raise fail(f"member {key!r} is not an .npy array: it does not start with numpy's magic")
            version = (magic[6], magic[7])
            if version not in ((1, 0), (2, 0)):
                raise fail(f"{key} is in .npy format version {version}; numpy writes 1.0 or 2.0 for plain arrays")
            width = 2 if version == (1, 0) else 4
            length = int.from_bytes(fh.read(width), "little")
            if length > _MAX_HEADER:
                raise fail(f"member {key!r} has a {length}-byte .npy header; numpy writes fewer than {_MAX_HEADER}")
            raw = fh.read(length)
        match = _HEADER.fullmatch(raw.decode("latin1"))
        if len(raw) != length or match is None:
            if b"'O'" in raw or b"|O" in raw:
                raise fail(f"{key} holds pickled Python objects; {kind} files hold numbers only")
            raise fail(f"member {key!r} is not an .npy array: its header {raw[:80]!r} is not that of a plain array")
        descr, fortran, dims = match.groups()
        try:
            dtype = np.dtype(descr)
        except TypeError:
            raise fail(f"member {key!r} declares dtype {descr!r}, which is not a dtype") from None
        shape = tuple(int(d) for d in dims.replace(" ", "").split(",") if d)
        if dims.strip() and "," not in dims:  # "(7)" is not a tuple: numpy never writes it
            raise fail(f"member {key!r} is not an .npy array: shape ({dims}) is not a tuple")
        if dtype.itemsize > self._itemsize:
            raise fail(f"{key} declares dtype {dtype}, wider than the {self._itemsize} bytes an element may have")
        return _Member(info, shape, fortran == "True", dtype, 8 + width + length)

    def has(self, key: str) -> bool:
        """Whether the archive holds ``key``."""
        return key in self._members

    def shape(self, key: str) -> tuple[int, ...]:
        """The shape member ``key``'s header declares (nothing of its data is read)."""
        return self._members[key].shape

    def array(self, key: str, kinds: str, shape: tuple[int, ...] | None = None, *, most: int = 8) -> NDArray[Any]:
        """The member ``key``, refused unless its header declares a dtype of ``kinds`` and ``shape``.

        ``shape`` None accepts any shape of at most ``most`` elements (the small scalar members).
        """
        fail = self._fail
        member = self._members[key]
        dtype, declared = member.dtype, member.shape
        if dtype.kind not in kinds:
            wanted = "a float array" if kinds == "f" else f"a scalar of kind {kinds!r}"
            raise fail(f"{key} must be {wanted}, got dtype {dtype} shape {declared}")
        size = math.prod(declared)
        if (shape is None and size > most) or (shape is not None and declared != shape):
            wanted = ("a scalar or a short vector" if most <= 8 else f"at most {most} elements") if shape is None \
                else str(shape)
            raise fail(f"{key} must have shape {wanted}, got {declared}")
        with self._archive.open(member.info) as fh:
            fh.read(member.offset)
            data = fh.read(member.nbytes + 1)  # to the member's end, so zipfile checks its CRC
        if len(data) != member.nbytes:
            raise fail(f"{key} holds {len(data)}{'+' if len(data) > member.nbytes else ''} bytes of data; "
                       f"its header declares {member.nbytes}")
        return np.frombuffer(data, dtype=dtype).reshape(declared, order="F" if member.fortran else "C")


def read_archive(path: str | os.PathLike[str], fail: Fail, reader: Callable[[Archive], T], *,
                 keys: Collection[str], optional: Collection[str] = (), kind: str,
                 inflation: float = INFLATION, itemsize: int = 64) -> T:
    """``reader(archive)`` on the checked archive at ``path``; any damage raises ``fail(message)``.

    ``keys`` must all be there and ``optional`` may be; ``itemsize`` is the widest element
    (bytes) a member may declare: 64 takes numbers and short strings.
    """
    name = os.fspath(path)
    try:
        with validate.regular_file(name, f"{kind} file", error=_Refused) as handle:
            size = os.fstat(handle.fileno()).st_size
            with zipfile.ZipFile(handle) as archive:
                return reader(Archive(archive, size, fail, keys=keys, optional=optional, kind=kind,
                                      inflation=inflation, itemsize=itemsize))
    except _Refused as err:
        raise fail(str(err)) from None
    except ColonyError:
        raise
    except OSError as err:
        raise fail(f"cannot read {kind} file: {err.strerror or err}") from err
    except (ValueError, zipfile.BadZipFile, EOFError, zlib.error, KeyError, NotImplementedError,
            RuntimeError, lzma.LZMAError, OverflowError, MemoryError) as err:
        # BadZipFile covers a bad CRC or a damaged directory; RuntimeError is zipfile's answer to
        # an encryption flag, lzma/zlib errors a damaged compressed stream, OverflowError and
        # MemoryError sizes in a damaged directory too large to seek or allocate.
        raise fail(f"not a valid {kind} .npz file: {err}") from err
