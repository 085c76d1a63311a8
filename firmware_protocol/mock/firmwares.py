"""The firmwares a mock robot can run, by name: one table from name to factory.

Every factory takes the same arguments and returns a
:class:`~firmware_protocol.mock.robot_firmware.RobotFirmware`; the mock colony knows nothing
else of them. ``prepare`` runs when a colony is made (the C firmware is built then, so a missing
compiler is told at once, not when serving).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from firmware_protocol.errors import SettingError
from firmware_protocol.mock.firmware import MockRobotFirmware
from firmware_protocol.mock.robot_firmware import RobotFirmware
from firmware_protocol.mock.settings import FirmwareSettings

__all__ = ["FIRMWARES", "FirmwareKind", "firmware_kind"]


@dataclass(frozen=True, slots=True)
class FirmwareKind:
    """A firmware a mock robot runs.

    ``make(robot_id, settings, seed=, unique_id=, wire=)`` returns one robot's firmware; wire
    is "can", "can_fd" or "serial".
    """

    name: str
    make: Callable[..., RobotFirmware]
    prepare: Callable[[], object]
    description: str


def _make_c(robot_id: int, settings: FirmwareSettings, *, seed: np.random.SeedSequence, unique_id: int, wire: str):
    from firmware_protocol.mock.c_firmware import CRobotFirmware

    return CRobotFirmware(robot_id, settings, seed=seed, unique_id=unique_id, wire=wire)


def _prepare_c() -> object:
    from firmware_protocol.mock.c_library import load_library

    return load_library()


_KINDS = {
    kind.name: kind
    for kind in (
        FirmwareKind("python", MockRobotFirmware, lambda: None, "the mock's Python state machine"),
        FirmwareKind("c", _make_c, _prepare_c, "the robots' C firmware, built with the system C compiler"),
    )
}
FIRMWARE_KINDS = MappingProxyType(_KINDS)
FIRMWARES = tuple(_KINDS)
"""The firmwares a mock robot can run: "python", "c"."""


def firmware_kind(name: object) -> FirmwareKind:
    """Return the firmware called ``name``, or raise naming the choices."""
    try:
        return _KINDS[name]  # type: ignore[index]
    except (KeyError, TypeError):
        raise SettingError(f"firmware must be one of {FIRMWARES}, got {name!r}") from None
