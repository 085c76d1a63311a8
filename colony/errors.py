"""The exceptions colony raises.

Every class also inherits the builtin it refines, so callers may catch either::

    ColonyError
     +-- ConfigError(ValueError)          a parameter or configuration is invalid
     |    +-- ActionError(ValueError)     an action given to an env is malformed
     +-- WorldError(ValueError)           a world cannot be built or used
     |    +-- MapFormatError(ValueError)  a text map is malformed (names line and column)
     +-- DatasetError(ValueError)         a recorded dataset is missing, corrupt or of another version
     +-- ControllerFileError(ValueError)  a saved controller file is malformed
     +-- HardwareError(OSError)           the robots or their link cannot be used
     +-- MissingExtraError(ImportError)   an optional dependency (an extra such as colony-robots[rl]) is not installed
     +-- OutputError(OSError)             an output cannot be written (disk full, permissions)
          +-- OutputBusyError(OSError)    another run is writing the same output (names its process)
"""

from __future__ import annotations

__all__ = [
    "ColonyError",
    "ConfigError",
    "ActionError",
    "WorldError",
    "MapFormatError",
    "DatasetError",
    "ControllerFileError",
    "HardwareError",
    "MissingExtraError",
    "OutputError",
    "OutputBusyError",
    "DISTRIBUTION",
    "install_hint",
]


class ColonyError(Exception):
    """Base class of every error colony raises on purpose."""


class ConfigError(ColonyError, ValueError):
    """A parameter or configuration is invalid; the message names it and its value."""


class ActionError(ConfigError):
    """An action passed to an environment is malformed (shape, NaN, unknown agent)."""


class WorldError(ColonyError, ValueError):
    """A world cannot be built, generated or used."""


class MapFormatError(WorldError):
    """A text map is malformed; the message names the line and column (1-based)."""

    def __init__(self, message: str, *, line: int | None = None, column: int | None = None):
        where = ""
        if line is not None:
            where = f"line {line}" + (f", column {column}" if column is not None else "") + ": "
        super().__init__(where + message)
        self.line = line
        self.column = column


class DatasetError(ColonyError, ValueError):
    """A recorded dataset is missing, corrupt, or of an unsupported format version."""


class ControllerFileError(ColonyError, ValueError):
    """A saved controller (weights) file is malformed or does not match its declared shape."""


class HardwareError(ColonyError, OSError):
    """The robots or the link to them cannot be used (port, interface, schema mismatch)."""


class MissingExtraError(ColonyError, ImportError):
    """A feature needs an optional dependency that is not installed; the message names the pip command."""


DISTRIBUTION = "colony-robots"
"""colony's distribution name (``pip install colony-robots``); the import package is ``colony``. The name
``colony`` on the package index is another project."""


def install_hint(extra: str) -> str:
    """The command that installs colony's ``extra``: ``pip install -e '.[rl]'`` run in a colony checkout."""
    return f"pip install -e '.[{extra}]' in a colony checkout (or pip install '{DISTRIBUTION}[{extra}]')"


class OutputError(ColonyError, OSError):
    """An output cannot be written: the message names the file and the reason (``errno`` is kept)."""


class OutputBusyError(OutputError):
    """Another run is writing the same output; ``pid`` is that run's process id."""

    def __init__(self, message: str, *, pid: int | None = None):
        super().__init__(message)
        self.pid = pid
