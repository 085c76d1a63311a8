"""Refusing array sizes the machine cannot hold, before numpy tries to allocate them.

A size that does not fit (``--robots 1000000000``, ``world_size=100000``, ``--hidden
1000000000``) would otherwise run for a while and then die by ``MemoryError`` or the
kernel's OOM killer. Each place that sizes arrays from a user's number estimates the bytes it
will allocate and calls :func:`check_memory` first.
"""

from __future__ import annotations

import importlib
import os

from colony.errors import ConfigError

__all__ = ["check_memory", "format_bytes", "machine_memory"]


def machine_memory() -> int | None:
    """Physical memory of this machine, bytes (psutil if installed, else sysconf); None if unknown."""
    try:
        psutil = importlib.import_module("psutil")  # optional: also knows Windows and macOS
    except ImportError:
        psutil = None
    if psutil is not None:
        return int(psutil.virtual_memory().total)
    try:
        return int(os.sysconf("SC_PHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):  # a platform without these names
        return None


def format_bytes(count: float) -> str:
    """A byte count for people: ``'1.5 GiB'``."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(count) < 1024 or unit == "PiB":
            return f"{count:.0f} {unit}" if unit == "B" else f"{count:.1f} {unit}"
        count /= 1024
    raise AssertionError("unreachable")  # pragma: no cover


def check_memory(nbytes: float, what: str) -> None:
    """Refuse ``what`` when its estimated ``nbytes`` exceed the machine's physical memory.

    Raises:
        ConfigError: saying how much ``what`` would need and how much the machine has.
    """
    total = machine_memory()
    if total is not None and nbytes > total:
        raise ConfigError(
            f"{what} would need about {format_bytes(nbytes)} of memory; this machine has "
            f"{format_bytes(total)}; use a smaller size"
        )
