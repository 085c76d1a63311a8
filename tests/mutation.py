"""Seeded mutation fuzzing for the loaders' tests: valid files damaged in many small ways, each reproducible.

A loader under test may refuse a mutated input only with the package's own errors; any other
exception is an escape. :func:`fuzz` returns how many inputs were tried and every escape, with
the index that regenerates its input (``Mutator(seed).mutate(original, index)``).

The suite tries a few thousand inputs per loader, a few seconds each; ``COLONY_FUZZ_SCALE=10``
in the environment tries ten times as many (the first inputs are the same ones).
"""

from __future__ import annotations

import os
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

SCALE = int(os.environ.get("COLONY_FUZZ_SCALE", "1"))
"""How many times the suite's count of inputs a fuzz run tries."""

INTERESTING = (b"\x00", b"\xff", b"\xc3", b"\x80", b"\n", b"\r", b'"', b"'", b"[", b"]", b"{", b"}", b"=", b",",
               b"-", b".", b"0", b"9", b"#", b"\\", b" ")
"""Bytes worth putting anywhere: separators, quotes, brackets, digits, a stray UTF-8 lead and continuation byte."""


@dataclass(frozen=True)
class Mutator:
    """Damages bytes by 1-4 random edits: bit flips, replaced, inserted, deleted, repeated or cut bytes, tokens."""

    seed: int
    tokens: Sequence[bytes] = ()
    """Loader-specific pieces (``b"1e999"``, ``b"Infinity"``, ``b"[["``) spliced in at random places."""

    def mutate(self, data: bytes, index: int) -> bytes:
        """Mutant number ``index`` of ``data``: the same for the same (seed, index), whatever came before."""
        rng = np.random.default_rng([self.seed, index])
        out = bytearray(data)
        for _ in range(int(rng.integers(1, 5))):
            out = self._edit(out, rng)
        return bytes(out)

    def _edit(self, out: bytearray, rng: np.random.Generator) -> bytearray:
        at = int(rng.integers(0, len(out) + 1))
        kind = int(rng.integers(0, 8 if self.tokens else 7))
        if kind == 0 and out:
            out[min(at, len(out) - 1)] ^= 1 << int(rng.integers(8))
        elif kind == 1 and out:
            out[min(at, len(out) - 1)] = INTERESTING[int(rng.integers(len(INTERESTING)))][0]
        elif kind == 2:
            out[at:at] = bytes(rng.integers(0, 256, int(rng.integers(1, 9)), dtype=np.uint8))
        elif kind == 3:
            out[at : at + int(rng.integers(1, 17))] = b""
        elif kind == 4:
            piece = out[at : at + int(rng.integers(1, 65))]
            out[at:at] = piece * int(rng.integers(1, 4))
        elif kind == 5:
            del out[int(rng.integers(0, len(out) + 1)) :]
        elif kind == 6 and out:
            out[min(at, len(out) - 1)] = int(rng.integers(0, 256))
        elif kind == 7:
            out[at:at] = self.tokens[int(rng.integers(len(self.tokens)))]
        return out


@dataclass
class Outcome:
    """What a fuzz run found: inputs tried, accepted and refused, and the escapes (index, exception)."""

    tried: int = 0
    accepted: int = 0
    refused: int = 0
    escapes: list[tuple[int, str]] = field(default_factory=list)

    def __str__(self) -> str:
        return f"{self.tried} inputs: {self.accepted} accepted, {self.refused} refused, {len(self.escapes)} escapes"


def fuzz(load: Callable[[bytes, int], object], original: bytes, *, count: int, mutator: Mutator,
         allowed: type[BaseException] | tuple[type[BaseException], ...],
         check: Callable[[object, bytes], None] | None = None) -> Outcome:
    """Feed ``count`` (times :data:`SCALE`) mutants of ``original`` to ``load(data, index)``.

    A mutant may be refused with ``allowed`` only; one accepted is passed, with its bytes, to
    ``check``, which raises AssertionError if what was loaded is wrong (a silent change).
    """
    outcome = Outcome()
    for index in range(count * SCALE):
        data = mutator.mutate(original, index)
        outcome.tried += 1
        try:
            loaded = load(data, index)
        except allowed:
            outcome.refused += 1
            continue
        except Exception as err:  # noqa: BLE001 - an escape is what this looks for
            frame = traceback.extract_tb(err.__traceback__)[-1]
            outcome.escapes.append((index, f"{type(err).__name__}: {err} ({frame.filename}:{frame.lineno})"[:300]))
            continue
        outcome.accepted += 1
        if check is not None:
            check(loaded, data)
    return outcome


def fuzz_files(load: Callable[[Path], object], original: bytes, folder: Path, suffix: str, *,
               write: Callable[[Path, bytes], object] | None = None, **options) -> Outcome:
    """:func:`fuzz` for a loader of files: each mutant is written to a file of its own in ``folder``, then removed.

    A new name each time: rewriting one file waits for the disk on every input. ``write(path,
    data)`` writes a mutant (default: its bytes as they are).
    """
    def load_mutant(data: bytes, index: int) -> object:
        path = folder / f"mutant_{index}{suffix}"
        (write or Path.write_bytes)(path, data)
        try:
            return load(path)
        finally:
            path.unlink()

    return fuzz(load_mutant, original, **options)
