"""Numba's disk cache for colony's compiled kernels, stamped with every kernel module's source.

numba keys a cached function by its own file's modification time and size, but a compiled
function also holds what it calls from other modules: after an edit to ``colony/sim/kernels.py``
alone, ``colony/learning/population_loops.py`` would load machine code built from the old
physics. Here every colony kernel's cache entry is stamped with a digest of all the modules in
:data:`KERNEL_MODULES`, so an edit to any one of them recompiles them all, and a stale entry is
never run. :func:`install` must run before those modules are imported (``colony/__init__`` does).
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Sequence
from pathlib import Path

from numba.core import caching

__all__ = ["KERNEL_MODULES", "install", "sources_digest"]

KERNEL_MODULES = (
    "colony.control.controllers",
    "colony.control.mlp",
    "colony.learning.population_loops",
    "colony.learning.training_kernels",
    "colony.sim.kernels",
    "colony.sim.model_kernels",
    "colony.sim.rewards",
)
"""Every colony module that defines a function compiled with ``cache=True``."""


def sources_digest(paths: Sequence[Path]) -> str:
    """SHA-256 over the paths' contents, in order; a missing file (an install without sources) counts as empty."""
    digest = hashlib.sha256()
    for path in paths:
        digest.update(path.read_bytes() if path.is_file() else b"")
        digest.update(b"\0")
    return digest.hexdigest()


def _stamped(base: type, root: str, stamp: str) -> type:
    """A subclass of numba's locator ``base`` for files under ``root``, whose source stamp adds ``stamp``."""

    def get_source_stamp(self):
        return (base.get_source_stamp(self), stamp)

    def from_function(cls, py_func, py_file):
        if not os.path.realpath(py_file).startswith(root):
            return None
        return super(locator, cls).from_function(py_func, py_file)

    locator = type(f"Stamped{base.__name__}", (base,), {
        "get_source_stamp": get_source_stamp,
        "from_function": classmethod(from_function),
    })
    return locator


def install(root: Path, modules: Sequence[str], package: str) -> None:
    """Stamp the cache of every compiled function under ``root`` (the directory of ``package``) with
    the digest of ``modules``' sources (dotted names inside ``package``). Installing again for the same
    root replaces the earlier stamp."""
    root = Path(root).resolve()
    paths = [root.joinpath(*name.split(".")[1:]).with_suffix(".py") for name in modules if name.startswith(package)]
    stamp = sources_digest(paths)
    prefix = str(root) + os.sep
    classes: list[type] = [c for c in caching.CacheImpl._locator_classes if getattr(c, "_colony_root", None) != prefix]
    stamped: list[type] = []
    for base in (caching.UserProvidedCacheLocator, caching.InTreeCacheLocator, caching.UserWideCacheLocator):
        locator = _stamped(base, prefix, stamp)
        setattr(locator, "_colony_root", prefix)
        stamped.append(locator)
    caching.CacheImpl._locator_classes = stamped + classes  # type: ignore[assignment]  # numba types it loosely


install(Path(__file__).parent, KERNEL_MODULES, "colony")
