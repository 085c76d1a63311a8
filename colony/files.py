"""Files written aside and moved into place, so that no reader ever finds half of one.

Two ways, one rename: :func:`atomic_output` for a file written whole in one go (weights,
pictures, results, a task's JSON, evolution's state), removed if writing it fails;
:class:`Staged` for a file that grows over a run (a recording), kept under its partial name
when the run fails so that nothing recorded is lost, and moved over the target when it ends well.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

__all__ = ["atomic_output", "Staged"]


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A fresh temporary name in ``path``'s folder, renamed to ``path`` only if the block succeeds.

    The temporary file (hidden, same suffix, so writers that go by suffix still work) is
    removed when the block raises, Ctrl-C included; an existing ``path`` is replaced only by
    a whole new file, in one rename.
    """
    target = Path(path)
    while True:
        temporary = target.with_name(f".{target.stem}.{secrets.token_hex(4)}.tmp{target.suffix}")
        try:
            os.close(os.open(temporary, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))
            break
        except FileExistsError:
            continue
    try:
        yield temporary
        os.replace(temporary, target)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


@dataclass(frozen=True, slots=True)
class Staged:
    """A file written under ``partial`` while a run lasts and moved over ``path`` when it ends well."""

    path: Path
    partial: Path

    def commit(self, *, missing_ok: bool = True) -> None:
        """Move the partial file over ``path``; if it was never written, nothing happens, or with
        ``missing_ok=False`` FileNotFoundError (the file vanished under a writer that made it)."""
        if missing_ok and not self.partial.exists():
            return
        os.replace(self.partial, self.path)

    def discard(self) -> None:
        """Remove the partial file: the run recorded nothing worth keeping."""
        with contextlib.suppress(FileNotFoundError):
            self.partial.unlink()
