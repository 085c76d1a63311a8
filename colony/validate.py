"""The checks of what users pass in: one for each kind of value, shared by every constructor and command.

Each returns the value in its plain Python type or raises :class:`~colony.errors.ConfigError`
with a message naming the setting, the value and what is allowed (``robots = 0: allowed is an
integer >= 1``). Integers may be numpy integers; a bool is never taken for a number.
:func:`command_line` turns a check into an argparse type.
"""

from __future__ import annotations

import argparse
import enum
import math
import operator
import os
import re
import stat
from collections.abc import Callable, Iterable, Mapping
from typing import Any, BinaryIO, TypeVar

from colony.errors import ColonyError, ConfigError

__all__ = ["integer", "seed", "reset_options", "real", "choice", "flag", "id_list", "path_component", "text", "regular_file", "read_file", "file_text", "command_line"]

T = TypeVar("T")


def _bounds(low: float | None, high: float | None, *, above: float | None = None, below: float | None = None) -> str:
    def shown(bound: float) -> str:  # integers exactly: 2**32 - 1 is 4294967295, not 4.29497e+09
        return str(bound) if isinstance(bound, int) else f"{bound:g}"

    parts = []
    if low is not None and high is not None:
        return f"from {shown(low)} to {shown(high)}"
    if low is not None:
        parts.append(f">= {shown(low)}")
    if above is not None:
        parts.append(f"> {shown(above)}")
    if high is not None:
        parts.append(f"<= {shown(high)}")
    if below is not None:
        parts.append(f"< {shown(below)}")
    return " and ".join(parts)


def _refuse(name: str, value: Any, allowed: str) -> ConfigError:
    error = ConfigError(f"{name} = {value!r}: allowed is {allowed}")
    error.allowed = allowed  # type: ignore[attr-defined]  # what command_line() says instead
    return error


def integer(value: Any, name: str, *, low: int | None = None, high: int | None = None) -> int:
    """``value`` as an int within ``[low, high]`` (either bound may be left open)."""
    allowed = f"an integer {_bounds(low, high)}".rstrip()
    if isinstance(value, bool):
        raise _refuse(name, value, allowed)
    try:
        number = operator.index(value)
    except TypeError:
        raise _refuse(name, value, allowed) from None
    if (low is not None and number < low) or (high is not None and number > high):
        raise _refuse(name, value, allowed)
    return number


def seed(value: Any, name: str = "seed") -> int | None:
    """``value`` if it can seed a random generator: None (fresh entropy) or an integer >= 0."""
    if value is None:
        return None
    try:
        return integer(value, name, low=0)
    except ConfigError:
        raise _refuse(name, value, "None or an integer >= 0") from None


def reset_options(options: Any, known: Iterable[str] = ("poses",)) -> dict[str, Any]:
    """The options of an env's ``reset``: None or a dict; keys other than ``known`` are ignored, as
    Gymnasium's and PettingZoo's checkers expect (they pass ``{"options": 1}``)."""
    if options is None:
        return {}
    names = sorted(known)
    allowed = "None or a dict of the keys " + ", ".join(repr(k) for k in names) + " (such as {'poses': array (n, 3)})"
    if not isinstance(options, Mapping):
        raise _refuse("options", options, allowed)
    return dict(options)


def real(value: Any, name: str, *, low: float | None = None, high: float | None = None, above: float | None = None,
         below: float | None = None) -> float:
    """``value`` as a finite float within the bounds: ``low``/``high`` inclusive, ``above``/``below`` exclusive."""
    allowed = f"a finite number {_bounds(low, high, above=above, below=below)}".rstrip()
    if isinstance(value, bool) or isinstance(value, str):
        raise _refuse(name, value, allowed)
    try:
        number = float(value)
    except (TypeError, ValueError, OverflowError):
        raise _refuse(name, value, allowed) from None
    if not math.isfinite(number) or (low is not None and number < low) or (high is not None and number > high) \
            or (above is not None and number <= above) or (below is not None and number >= below):
        raise _refuse(name, value, allowed)
    return number


def choice(value: Any, name: str, allowed: Iterable[T]) -> T:
    """``value`` if it is one of ``allowed`` (an enum's member by its value too: ``"maze"`` for ``WorldName.MAZE``)."""
    options = list(allowed)
    for option in options:
        if value == option or (isinstance(option, enum.Enum) and value == option.value):
            return option
    listed = ", ".join(repr(o.value if isinstance(o, enum.Enum) else o) for o in options)
    raise _refuse(name, value, f"one of {listed}")


def flag(value: Any, name: str) -> bool:
    """``value`` if it is ``True`` or ``False`` (numpy's bools too)."""
    if isinstance(value, bool) or type(value).__name__ == "bool_":
        return bool(value)
    raise _refuse(name, value, "true or false")


_ID_PART = re.compile(r"(\d{1,20})(?:-(\d{1,20}))?", re.ASCII)
"""One part of an id list: ``7`` or ``3-9``, ASCII digits only (int() would take ``1_000`` and other scripts' digits)."""


def _distinct(parts: list[tuple[int, int]]) -> int:
    """How many distinct ids the inclusive ranges ``parts`` cover, counted without listing them."""
    count, reach = 0, None
    for first, last in sorted(parts):
        if reach is not None and first <= reach:
            first = reach + 1
        if first <= last:
            count += last - first + 1
        reach = last if reach is None else max(reach, last)
    return count


def id_list(text: Any, name: str, *, low: int, high: int | None = None, merge: bool = False,
            example: str = "1-8 or 1,2,5", most: int | None = None) -> tuple[int, ...]:
    """``"1-3,5"`` (or an int, or a list of ints) as ids in ``[low, high]``, at most ``most`` of them.

    Each part is checked, and the ids are counted, before a range is expanded, so a range of a
    billion ids costs no more than its text. With ``merge``, ids are returned sorted and once
    each; without, in the order given and a repeated id is refused.
    """
    allowed = f"ids like {example}, each an integer {_bounds(low, high)}"
    if isinstance(text, bool):
        raise _refuse(name, text, allowed)
    parts: list[tuple[int, int]] = []
    if isinstance(text, (list, tuple)) or not isinstance(text, str):
        items = list(text) if isinstance(text, (list, tuple)) else [text]
        for item in items:
            one = integer(item, name, low=low, high=high)
            parts.append((one, one))
    else:
        for part in text.replace(" ", "").split(","):
            match = _ID_PART.fullmatch(part)
            if match is None:
                raise _refuse(name, text, allowed)
            first, last = match.groups()
            pair = (int(first), int(last if last is not None else first))
            if not low <= pair[0] <= pair[1] or (high is not None and pair[1] > high):
                raise _refuse(name, text, allowed + ", each range low to high")
            parts.append(pair)
    if most is not None and (_distinct(parts) if merge else sum(b - a + 1 for a, b in parts)) > most:
        raise _refuse(name, text, f"at most {most} ids in all")
    ids = [i for first, last in parts for i in range(first, last + 1)]
    if not ids:
        raise _refuse(name, text, allowed)
    if merge:
        return tuple(sorted(set(ids)))
    if len(set(ids)) != len(ids):
        raise _refuse(name, text, allowed + ", each once")
    return tuple(ids)


_RESERVED_NAMES = frozenset({"con", "prn", "aux", "nul", *(f"{port}{n}" for port in ("com", "lpt") for n in range(10))})
"""Names Windows keeps for devices, with or without an extension (``nul.json`` is the device too)."""
_NAME_CHARACTERS = re.compile(r"[^\x00-\x1f\x7f/\\<>:\"|?*]+")
_MAX_NAME = 100


def path_component(value: Any, name: str) -> str:
    """``value`` if it can name one file or folder inside an output folder, and nothing outside it.

    Refused: anything but a string, an empty name, ``.`` and ``..``, a separator (``/``, ``\\``)
    and so any absolute path, control characters and the characters Windows forbids
    (``<>:"|?*``), a leading ``.`` (hidden, and the lock files' names), a trailing ``.`` or
    space (Windows drops them), reserved device names (``con``, ``nul``, ``com1``, ...), and
    names longer than 100 characters.
    """
    allowed = (f"a single file name of 1 to {_MAX_NAME} characters: no '/', '\\', '..', control characters or "
               "any of <>:\"|?*, not starting with '.', not ending with '.' or a space, not a device name (con, nul, ...)")
    if not isinstance(value, str) or not 1 <= len(value) <= _MAX_NAME or not _NAME_CHARACTERS.fullmatch(value):
        raise _refuse(name, value, allowed)
    if value.startswith(".") or value.endswith((".", " ")) or value.split(".")[0].strip().lower() in _RESERVED_NAMES:
        raise _refuse(name, value, allowed)
    return value


def text(data: bytes, name: str, *, error: type[ColonyError] = ConfigError) -> str:
    """``data`` decoded as UTF-8, or ``error`` naming ``name`` and the first bad byte: offset, line and column."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        line = data.count(b"\n", 0, err.start) + 1
        column = len(data[data.rfind(b"\n", 0, err.start) + 1 : err.start].decode("utf-8")) + 1  # in characters
        raise error(f"{name} is not UTF-8 text: byte 0x{data[err.start]:02x} at offset {err.start} "
                    f"(line {line}, column {column}) cannot be decoded ({err.reason})") from None


def regular_file(path: str | os.PathLike[str], name: str, *, error: type[ColonyError] = ConfigError) -> BinaryIO:
    """``path`` open for reading if it is a regular file; a device, FIFO, socket or folder is refused unread.

    Opened without blocking (a FIFO with no writer would otherwise hang the open), then checked
    with ``fstat`` on the open file, so the check and the read are of the same file.

    Raises:
        error: naming ``name``: missing, unreadable, or not a regular file.
    """
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    except FileNotFoundError:
        raise error(f"{name} does not exist") from None
    except OSError as err:
        raise error(f"cannot read {name}: {err.strerror or err}") from err
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            kind = ("a folder" if stat.S_ISDIR(mode) else "a FIFO (named pipe)" if stat.S_ISFIFO(mode)
                    else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else "a socket" if stat.S_ISSOCK(mode)
                    else "not a regular file")
            raise error(f"{name} is {kind}, not a regular file; give the path of a file")
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_file(path: str | os.PathLike[str], name: str, *, limit: int | None = None,
              error: type[ColonyError] = ConfigError, kind: str = "a file of its kind") -> bytes:
    """The bytes of the regular file ``path`` (see :func:`regular_file`): at most what ``fstat`` says it
    holds, and refused with ``error`` if that is more than ``limit`` bytes (read no further: ``kind`` holds less)."""
    with regular_file(path, name, error=error) as handle:
        try:
            size = os.fstat(handle.fileno()).st_size
            if limit is not None and size > limit:
                raise error(f"{name} is larger than {limit:,} bytes, more than {kind} holds")
            data = handle.read(size if limit is None else limit + 1)
        except OSError as err:
            raise error(f"cannot read {name}: {err.strerror or err}") from err
    if limit is not None and len(data) > limit:  # it grew while we read
        raise error(f"{name} is larger than {limit:,} bytes, more than {kind} holds")
    return data


def file_text(path: str | os.PathLike[str], name: str, *, limit: int, error: type[ColonyError] = ConfigError,
              kind: str = "a file of its kind") -> str:
    """The UTF-8 text of the regular file ``path``, refused with ``error`` naming ``name`` if it is missing,
    unreadable, not a regular file, larger than ``limit`` bytes or not UTF-8 (see :func:`read_file`, :func:`text`)."""
    return text(read_file(path, name, limit=limit, error=error, kind=kind), name, error=error)


def command_line(check: Callable[..., T], parse: Callable[[str], Any] = str, **bounds: Any) -> Callable[[str], T]:
    """An argparse type: ``check(parse(text), name, **bounds)``, its ConfigError told as argparse tells errors.

    For example ``type=command_line(integer, int, low=1)`` for a count.
    """
    def convert(text: str) -> T:
        try:
            value = parse(text)
        except (TypeError, ValueError):
            value = text
        try:
            return check(value, "value", **bounds)
        except ConfigError as err:
            raise argparse.ArgumentTypeError(f"must be {getattr(err, 'allowed', err)}, got {text!r}") from None
    convert.__name__ = check.__name__  # argparse names the type in its message: "invalid integer value"
    return convert
