"""Known arenas for calibrating robots: a map and the pose each robot starts the routine from.

An arena file is TOML (cells are the map's, 1 world unit each; headings in degrees,
counter-clockwise from +x)::

    name = "bench"
    start = [5.5, 4.5, 0.0]     # x, y in cells, heading in degrees
    map = '''
    ##########
    #........#
    ...
    ##########
    '''

Robots do not see each other in calibration, so on the bench every robot runs the routine from
the same start (one at a time, or each in its own copy of the arena); the mock puts them all
there at once. :data:`ARENAS` names the built-in arenas ``--map`` also takes.
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from colony import validate
from colony.errors import ConfigError, WorldError
from colony.sim import kernels
from colony.sim.world import World

__all__ = ["ARENAS", "Arena", "load_arena"]

_MAX_FILE_BYTES = 1 << 20


@dataclass(frozen=True, slots=True)
class Arena:
    """A walled map and the start pose of the calibration routine.

    Attributes:
        name: what reports and recordings call it.
        world: the map, one world unit per cell.
        start: (x, y, heading) of the start pose: cells and radians.
    """

    name: str
    world: World
    start: tuple[float, float, float]

    def __post_init__(self) -> None:
        if len(self.start) != 3 or not all(math.isfinite(float(v)) for v in self.start):
            raise ConfigError(f"arena {self.name!r}: start must be x, y, heading (3 finite numbers), got {self.start}")
        if not bool(self.world.is_free(np.array([self.start[0]]), np.array([self.start[1]]))[0]):
            raise ConfigError(f"arena {self.name!r}: the start ({self.start[0]:g}, {self.start[1]:g}) is in a solid cell "
                              "or outside the map; put it in a free cell")

    @property
    def wall_ahead(self) -> float:
        """Distance from the start pose straight ahead to the first wall, cells."""
        x, y, heading = self.start
        solid = np.ascontiguousarray(self.world.solid)
        return float(kernels.cast_ray(solid, x, y, math.cos(heading), math.sin(heading), 1e6))

    def poses(self, n: int) -> np.ndarray:
        """(n, 3) float64: every robot at the start pose."""
        return np.tile(np.array(self.start, dtype=np.float64), (n, 1))

    def to_json(self) -> dict[str, Any]:
        """What a recording's metadata keeps of the arena, enough to rebuild it (:meth:`from_json`)."""
        x, y, heading = self.start
        return {"name": self.name, "map": self.world.to_text(), "start": [x, y, math.degrees(heading)]}

    @classmethod
    def from_json(cls, data: Any, where: str = "arena") -> Arena:
        """The arena a recording's metadata (or an arena file) describes: ``name``, ``map`` text, ``start``."""
        if not isinstance(data, dict):
            raise ConfigError(f"{where} must be a table with name, map and start, got {type(data).__name__}")
        missing = [key for key in ("map", "start") if key not in data]
        if missing:
            raise ConfigError(f"{where} lacks {', '.join(missing)}: give the map as text and start = [x, y, heading_deg]")
        name = str(data.get("name", "custom"))
        text = data["map"]
        if not isinstance(text, str):
            raise ConfigError(f"{where}: map must be text rows of '#' and '.', got {type(text).__name__}")
        start = data["start"]
        if not isinstance(start, list) or len(start) != 3 or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in start
        ):
            raise ConfigError(f"{where}: start must be [x, y, heading_deg], three numbers; got {start!r}")
        try:
            world = World.from_text(text.strip("\n") + "\n", name=name)
        except WorldError as err:
            raise ConfigError(f"{where}: map: {err}") from None
        return cls(name, world, (float(start[0]), float(start[1]), math.radians(float(start[2]))))


def _builtin(name: str, rows: list[str], start: tuple[float, float, float]) -> Arena:
    return Arena(name, World.from_text("\n".join(rows) + "\n", name=name), (start[0], start[1], math.radians(start[2])))


ARENAS = MappingProxyType({
    arena.name: arena
    for arena in (
        # A 8 x 7-cell room (0.8 x 0.7 m at 100 mm cells); the start faces the east wall 3.5 cells away.
        _builtin("bench", ["##########", *["#........#"] * 7, "##########"], (5.5, 4.5, 0.0)),
    )
})
"""The built-in arenas by name."""


def load_arena(name_or_path: str | os.PathLike[str]) -> Arena:
    """A built-in arena by name (:data:`ARENAS`) or an arena file (TOML, see the module docstring)."""
    text_name = os.fspath(name_or_path)
    if text_name in ARENAS:
        return ARENAS[text_name]
    path = Path(text_name)
    if not path.exists():
        raise ConfigError(f"--map {text_name!r} is neither a built-in arena ({', '.join(ARENAS)}) nor an arena file")
    text = validate.file_text(path, f"arena file {text_name!r}", limit=_MAX_FILE_BYTES)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"arena file {text_name!r} is not valid TOML: {err}") from None
    data.setdefault("name", path.stem)
    return Arena.from_json(data, f"arena file {text_name!r}")
