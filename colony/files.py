"""Outputs that no reader finds half written, that one run at a time writes, and that a later run can check.

- :func:`atomic_output` (and :func:`write_text` for a text): a file written whole in one go
  (weights, pictures, results, a task's JSON, evolution's state) goes under a temporary name
  beside the target, is flushed to disk and renamed over it; if writing fails the temporary is
  removed and the previous file, if any, is kept.
- :class:`Staged`: a file that grows over a run (a recording), kept under its partial name when
  the run fails so that nothing recorded is lost, and moved over the target when it ends well.
- :class:`OutputLock`: a run's exclusive claim on an output file or folder; a second run aimed
  at it is refused with an error naming the first one's process.
- :func:`json_digest`: the digest stored in the JSON files a later run reads back (task
  results, ``results.json``), so that a damaged file is recognised: a torn write, a flipped
  bit, an edit that left the digest as it was. The digest has no key, so it cannot recognise
  a deliberate edit whose author recomputed it; the proof against that is recomputation
  (``colony study --resume --verify K``, ``--verify-all``: runs are deterministic).

A write that fails raises :class:`~colony.errors.OutputError` naming the file and the reason.
"""

from __future__ import annotations

import contextlib
import datetime
import hashlib
import json
import os
import secrets
import socket
import sys
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from colony.errors import ColonyError, OutputBusyError, OutputError

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: see OutputLock
    fcntl = None  # type: ignore[assignment]

__all__ = ["atomic_output", "write_text", "Staged", "OutputLock", "json_digest"]


def _cannot_write(path: Path, err: OSError) -> OutputError:
    error = OutputError(f"cannot write {str(path)!r}: {err.strerror or err}")
    error.errno = err.errno
    return error


def _fresh_name(target: Path) -> Path:
    """An empty file of a new hidden name beside ``target``, with its suffix (writers go by suffix)."""
    while True:
        temporary = target.with_name(f".{target.stem}.{secrets.token_hex(4)}.tmp{target.suffix}")
        try:
            os.close(os.open(temporary, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))
            return temporary
        except FileExistsError:
            continue
        except OSError as err:
            raise _cannot_write(target, err) from err


def _sync(path: Path) -> None:
    """Flush ``path`` (a file or a folder) to disk, so that a rename never outlives the data it names."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A fresh temporary name in ``path``'s folder, renamed to ``path`` only if the block succeeds.

    The temporary file (hidden, same suffix) is removed when the block raises, Ctrl-C
    included; an existing ``path`` is replaced only by a whole new file, in one rename.

    Raises:
        OutputError: the file cannot be written (a full disk, no permission): names ``path``.
    """
    target = Path(path)
    temporary = _fresh_name(target)
    try:
        yield temporary
        _sync(temporary)
        os.replace(temporary, target)
    except BaseException as err:
        with contextlib.suppress(OSError):
            temporary.unlink(missing_ok=True)
        if isinstance(err, OSError) and not isinstance(err, ColonyError):
            raise _cannot_write(target, err) from err
        raise
    with contextlib.suppress(OSError):  # some file systems cannot sync a folder
        _sync(target.parent)


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` through :func:`atomic_output`; returns ``path``."""
    with atomic_output(path) as aside:
        aside.write_text(text, encoding="utf-8")
    return Path(path)


def json_digest(value: Mapping[str, Any]) -> str:
    """SHA-256 of ``value``'s JSON (keys sorted), its own ``"digest"`` key left out: it finds damage, not edits
    (anyone can recompute it; see the module's docstring).

    The same after a round trip through :func:`json.dumps` and :func:`json.loads`: floats are
    written by their shortest exact repr.
    """
    content = {key: item for key, item in value.items() if key != "digest"}
    text = json.dumps(content, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


class OutputLock:
    """One run's exclusive claim on an output, from :meth:`acquire` to :meth:`release` (or as a ``with`` block).

    The claim is a lock file, ``NAME.lock`` beside an output file (:meth:`file`) or
    ``.colony.lock`` inside an output folder (:meth:`folder`), holding the holder's pid, host,
    command line and start time, and locked with ``flock`` while the run lasts. The kernel
    drops a flock when its process ends, however it ends, so a lock file nobody holds is stale
    (left by a killed run): it is taken over, and :attr:`took_over` names the process that left it.
    Released, the lock file is removed.
    """

    def __init__(self, target: str | os.PathLike[str], lock_path: str | os.PathLike[str], flag: str = "--out") -> None:
        self.target = Path(target)
        self.lock_path = Path(lock_path)
        self.flag = flag
        self.took_over: int | None = None
        """The pid named in a stale lock file this claim replaced, if any."""
        self._fd: int | None = None

    @classmethod
    def file(cls, path: str | os.PathLike[str], flag: str = "--out") -> OutputLock:
        """The claim on an output file: ``NAME.lock`` beside it."""
        target = Path(path)
        return cls(target, target.with_name(target.name + ".lock"), flag)

    @classmethod
    def folder(cls, path: str | os.PathLike[str], flag: str = "--out") -> OutputLock:
        """The claim on an output folder: ``.colony.lock`` inside it (nothing is written outside it)."""
        return cls(path, Path(path) / ".colony.lock", flag)

    @property
    def held(self) -> bool:
        """Whether this object holds the claim now."""
        return self._fd is not None

    def acquire(self) -> OutputLock:
        """Claim the output for this run.

        Raises:
            OutputBusyError: another run holds it; the message names its process and command.
            OutputError: the lock file cannot be made or locked there.
        """
        if self._fd is not None:
            return self
        while True:
            try:
                fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as err:
                raise _cannot_write(self.lock_path, err) from err
            try:
                self._lock(fd)
            except BaseException:
                os.close(fd)
                raise
            try:  # its holder may have released (removed) it between our open and our lock
                current = os.stat(self.lock_path)
            except FileNotFoundError:
                current = None
            if current is not None and os.path.samestat(os.fstat(fd), current):
                break
            os.close(fd)
        left = _holder(fd).get("pid")
        self.took_over = left if isinstance(left, int) and left != os.getpid() else None
        command = " ".join([os.path.basename(sys.argv[0]), *sys.argv[1:]]) if sys.argv else ""
        holder = {"pid": os.getpid(), "host": socket.gethostname(), "command": command[:300],
                  "since": datetime.datetime.now().astimezone().isoformat(timespec="seconds")}
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(holder) + "\n").encode("utf-8"), 0)
        self._fd = fd
        return self

    def _lock(self, fd: int) -> None:
        if fcntl is None:  # pragma: no cover - no flock: an existing lock file is never taken as stale
            if _holder(fd):
                raise self._busy(_holder(fd), hint=f"delete {str(self.lock_path)!r} if that run is over")
            return
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise self._busy(_live_holder(fd)) from None
        except OSError as err:
            raise OutputError(f"cannot lock {str(self.lock_path)!r} to claim {self.flag} {str(self.target)!r}: "
                              f"{err.strerror or err}") from err

    def _busy(self, holder: Mapping[str, Any], hint: str = "") -> OutputBusyError:
        pid = holder.get("pid")
        who = f"process {pid}" if isinstance(pid, int) else "a process that has not yet signed its lock file"
        if holder.get("host") and holder.get("host") != socket.gethostname():
            who += f" on {holder['host']}"
        if holder.get("command"):
            who += f" ({holder['command']})"
        if holder.get("since"):
            who += f", since {holder['since']}"
        return OutputBusyError(
            f"{self.flag} {str(self.target)!r} is being written by another run: {who}; wait for it to end or "
            f"give another {self.flag}{'; ' + hint if hint else ''}",
            pid=pid if isinstance(pid, int) else None,
        )

    def release(self) -> None:
        """End the claim and remove the lock file (nothing happens if it is not held)."""
        fd, self._fd = self._fd, None
        if fd is None:
            return
        with contextlib.suppress(OSError):  # removed while still locked, so no other run holds this one
            self.lock_path.unlink()
        os.close(fd)

    def __enter__(self) -> OutputLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


_SIGNING_S = 0.5
"""How long a run refused by a held lock waits for its holder to sign it, s (a holder signs right after locking)."""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # another user's process: alive
        return True
    return True


def _live_holder(fd: int) -> dict[str, Any]:
    """What the lock file says of the run that holds it now.

    A run that takes over a stale lock signs it just after locking; until then the file still
    names the run that left it, which has ended. So a named process of this host that is not
    alive is read again, for a moment, and never told as the holder.
    """
    deadline = time.monotonic() + _SIGNING_S
    while True:
        holder = _holder(fd)
        pid = holder.get("pid")
        here = holder.get("host") in (None, socket.gethostname())
        if not isinstance(pid, int) or not here or _alive(pid):
            return holder
        if time.monotonic() > deadline:
            return {}  # "a process that has not yet signed its lock file"
        time.sleep(0.005)


def _holder(fd: int) -> dict[str, Any]:
    """What a lock file says of its holder (empty if it says nothing readable)."""
    try:
        holder = json.loads(os.pread(fd, 4096, 0).decode("utf-8"))
    except (OSError, ValueError, RecursionError):
        return {}
    return holder if isinstance(holder, dict) else {}


@dataclass(frozen=True, slots=True)
class Staged:
    """A file written under ``partial`` while a run lasts and moved over ``path`` when it ends well.

    :meth:`claim` makes ``path`` this run's (an :class:`OutputLock`) until :meth:`commit`,
    :meth:`discard` or :meth:`release`.
    """

    path: Path
    partial: Path
    _lock: OutputLock | None = field(default=None, init=False, repr=False, compare=False)

    def claim(self, flag: str = "--out") -> None:
        """Claim ``path`` for this run; raises :class:`~colony.errors.OutputBusyError` if another run has it."""
        lock = self._lock or OutputLock.file(self.path, flag)
        object.__setattr__(self, "_lock", lock)
        lock.acquire()

    def commit(self, *, missing_ok: bool = True) -> None:
        """Move the partial file over ``path``, then release ``path``; if it was never written, nothing
        is moved, or with ``missing_ok=False`` FileNotFoundError (the file vanished under a writer that made it)."""
        try:
            if missing_ok and not self.partial.exists():
                return
            os.replace(self.partial, self.path)
        except FileNotFoundError:
            raise
        except OSError as err:
            raise _cannot_write(self.path, err) from err
        finally:
            self.release()

    def discard(self) -> None:
        """Remove the partial file (the run recorded nothing worth keeping) and release ``path``."""
        with contextlib.suppress(FileNotFoundError):
            self.partial.unlink()
        self.release()

    def release(self) -> None:
        """End this run's claim on ``path``, if it made one."""
        if self._lock is not None:
            self._lock.release()
