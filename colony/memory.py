"""Refusing array sizes the process cannot hold, before numpy tries to allocate them.

A size that does not fit (``--robots 1000000000``, ``world_size=100000``, ``--hidden
1000000000``) would otherwise run for a while and then die by ``MemoryError`` or the
kernel's OOM killer. Each place that sizes arrays from a user's number estimates the bytes it
will allocate and calls :func:`check_memory` first.

The limit is the smallest of three (:func:`memory_limit`): the machine's physical memory, what
the address-space limit (``RLIMIT_AS``, ``ulimit -v``) leaves beside what the process has
mapped already, and what the cgroup's ``memory.max`` (v1: ``memory.limit_in_bytes``) leaves
beside what the group uses already (a container, a systemd slice, a batch job).
"""

from __future__ import annotations

import importlib
import os
from dataclasses import dataclass
from pathlib import Path

from colony.errors import ConfigError

try:
    import resource
except ImportError:  # pragma: no cover - Windows has no rlimits
    resource = None  # type: ignore[assignment]

__all__ = ["Limit", "check_memory", "format_bytes", "machine_memory", "memory_limit", "out_of_memory"]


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


def _mapped() -> int:
    """Bytes of address space this process has mapped (``/proc/self/statm``; 0 where unknown)."""
    try:
        return int(Path("/proc/self/statm").read_text().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError, AttributeError):
        return 0


def address_space_left() -> int | None:
    """What ``RLIMIT_AS`` (``ulimit -v``) leaves beside the address space already mapped; None if unlimited."""
    if resource is None:  # pragma: no cover
        return None
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft == resource.RLIM_INFINITY or soft < 0:
        return None
    return max(0, soft - _mapped())


CGROUP_ROOT = Path("/sys/fs/cgroup")
"""Where the cgroup file systems are mounted."""


def _number(path: Path) -> int | None:
    try:
        text = path.read_text().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None  # "max" (v2) is no limit


def cgroup_memory_left(root: Path | None = None, membership: str | None = None) -> int | None:
    """What the cgroup's memory limit leaves beside its current use; None if there is no limit.

    cgroup v2 (``memory.max``, ``memory.current``) in this process's group and its parents, else
    v1 (``memory/memory.limit_in_bytes``, ``memory.usage_in_bytes``); a v1 "limit" of 2**60 or
    more is the kernel's way of saying none. ``membership`` is the text of ``/proc/self/cgroup``
    (read if not given).
    """
    root = CGROUP_ROOT if root is None else root
    groups: list[tuple[Path, str, str]] = []
    if membership is None:
        try:
            membership = Path("/proc/self/cgroup").read_text()
        except OSError:
            membership = ""
    lines = membership.splitlines()
    for line in lines:
        _, controllers, path = line.split(":", 2) if line.count(":") >= 2 else ("", "", "")
        relative = path.lstrip("/")
        if controllers == "":
            groups += [(root / relative, "memory.max", "memory.current")]
        elif "memory" in controllers.split(","):
            groups += [(root / "memory" / relative, "memory.limit_in_bytes", "memory.usage_in_bytes")]
    groups += [(root, "memory.max", "memory.current"), (root / "memory", "memory.limit_in_bytes", "memory.usage_in_bytes")]
    left: int | None = None
    for folder, limit_name, usage_name in groups:
        for place in (folder, *folder.parents):
            if root not in (place, *place.parents):
                break
            limit = _number(place / limit_name)
            if limit is None or limit >= 2**60:
                continue
            room = max(0, limit - (_number(place / usage_name) or 0))
            left = room if left is None else min(left, room)
    return left


@dataclass(frozen=True, slots=True)
class Limit:
    """The memory a new allocation may take, ``nbytes``, and what sets it (``"this machine has"``)."""

    nbytes: int
    source: str


def memory_limit() -> Limit | None:
    """The smallest of physical memory, what ``RLIMIT_AS`` leaves and what the cgroup leaves; None if none is known."""
    limits = [Limit(n, source) for n, source in (
        (machine_memory(), "this machine has"),
        (address_space_left(), "the address-space limit (ulimit -v) leaves"),
        (cgroup_memory_left(), "the cgroup's memory limit (memory.max) leaves"),
    ) if n is not None]
    return min(limits, key=lambda limit: limit.nbytes) if limits else None


def format_bytes(count: float) -> str:
    """A byte count for people: ``'1.5 GiB'``."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(count) < 1024 or unit == "PiB":
            return f"{count:.0f} {unit}" if unit == "B" else f"{count:.1f} {unit}"
        count /= 1024
    raise AssertionError("unreachable")  # pragma: no cover


def check_memory(nbytes: float, what: str) -> None:
    """Refuse ``what`` when its estimated ``nbytes`` exceed :func:`memory_limit`.

    Raises:
        ConfigError: saying how much ``what`` would need, how much the limit allows and which limit it is.
    """
    limit = memory_limit()
    if limit is not None and nbytes > limit.nbytes:
        raise ConfigError(
            f"{what} would need about {format_bytes(nbytes)} of memory; {limit.source} "
            f"{format_bytes(limit.nbytes)}; use a smaller size"
        )


def out_of_memory(err: MemoryError) -> ConfigError:
    """The one-line error for a MemoryError an estimate did not foresee."""
    detail = str(err).split("\n")[0][:200]
    return ConfigError(f"out of memory{': ' + detail if detail else ''}; use smaller sizes "
                       "(fewer robots, steps or frames, a smaller world) or raise the memory limit")
