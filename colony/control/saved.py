"""A saved controller by its file: the paper's network (``colony.mlp``) or a deep policy (``colony.policy``).

:func:`load_saved` reads the file's ``format`` member (through :mod:`colony.npz`'s checks) and
hands the file to the class that wrote it; every command that takes ``--controller FILE`` calls it.
"""

from __future__ import annotations

import os
import zipfile

from colony.control import policy, weights_file
from colony.control.mlp import MLPController
from colony.control.policy import PolicyController
from colony.errors import ControllerFileError
from colony.npz import Archive, read_archive

__all__ = ["FORMATS", "load_saved", "saved_format"]

FORMATS: dict[str, type[MLPController] | type[PolicyController]] = {
    weights_file.FILE_FORMAT: MLPController, policy.FILE_FORMAT: PolicyController,
}
"""Each saved controller format by name, and the class whose ``load`` reads it."""


def saved_format(path: str | os.PathLike[str]) -> str | None:
    """The ``format`` member of a controller file; None for a file that is no zip archive at all.

    Raises:
        ControllerFileError: an archive whose members fail :mod:`colony.npz`'s checks, or without ``format``.
    """
    name = os.fspath(path)

    def fail(problem: str) -> ControllerFileError:
        return ControllerFileError(f"{name}: {problem}")

    if not os.path.isfile(name):
        return None
    try:
        with zipfile.ZipFile(name) as archive:  # the central directory only: the names the archive declares
            keys = {n[: -len(".npy")] for n in archive.namelist() if n.endswith(".npy")}
    except (OSError, zipfile.BadZipFile, ValueError):
        return None
    if "format" not in keys:
        raise fail(f"no 'format' member; not a controller file ({', '.join(FORMATS)})")

    def read(archive: Archive) -> str:
        return str(archive.array("format", "U", ()))

    # Which members belong is the format's reader's to check; here only that each is a plain array.
    return read_archive(name, fail, read, keys=("format",), optional=keys, kind="controller")


def load_saved(path: str | os.PathLike[str]) -> MLPController | PolicyController:
    """The controller saved at ``path``, read by the class of its format (:data:`FORMATS`).

    A file that is no archive goes to the network's reader, whose message names what it is
    (a recording, a single ``.npy`` array, a missing file).

    Raises:
        ControllerFileError: the file is damaged, not a controller file, or of an unknown format.
    """
    fmt = saved_format(path)
    if fmt is None:
        return MLPController.load(path)
    if fmt not in FORMATS:
        raise ControllerFileError(f"{os.fspath(path)}: unknown controller format {fmt!r}; known are {', '.join(FORMATS)}")
    return FORMATS[fmt].load(path)
