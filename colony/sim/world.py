"""Grid worlds: m-by-m (or any rectangular) maps of solid and free cells in continuous space.

Coordinates follow ROS REP 103: x to the right along the columns, y up, origin at the
lower-left corner of the map, lengths in world units (one cell is ``cell_size`` world
units, 1 by default). Cells are half-open boxes ``[ix, ix+1) x [iy, iy+1)`` in cell
coordinates, so a point on a cell boundary belongs to the cell above or to the right.

In memory, ``World.solid[iy, ix]`` is True for a solid cell, with ``iy = 0`` the bottom
row. In a text map the first line is the top row: ``#`` is solid, ``.`` is free.
"""

from __future__ import annotations

import enum
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from colony import validate
from colony.errors import ConfigError, MapFormatError, WorldError
from colony.memory import check_memory

__all__ = ["Cell", "World", "MIN_MAP_SIZE"]

MIN_MAP_SIZE = 3
"""Smallest number of rows and of columns a map may have (a border around one cell)."""


_BYTES_PER_CELL = 18
"""Memory a World holds per cell, bytes: its boolean grid and the (iy, ix) int64 free-cell indices."""


class Cell(enum.Enum):
    """What a grid cell holds, with its character in a text map."""

    FREE = "."
    SOLID = "#"


@dataclass(frozen=True, slots=True, eq=False)
class World:
    """An immutable grid of solid and free cells.

    Attributes:
        solid: (rows, cols) bool, ``solid[iy, ix]``; row 0 is the bottom of the world.
        cell_size: side of one cell in world units.
        name: a label for pictures and recordings ("maze", "aggregate", "empty", a file name).
    """

    solid: np.ndarray
    cell_size: float = 1.0
    name: str = "custom"
    _free_cells: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        grid = np.asarray(self.solid)
        if grid.ndim != 2:
            raise WorldError(f"solid must be a 2-D (rows, cols) array, got shape {grid.shape}")
        rows, cols = grid.shape
        if rows < MIN_MAP_SIZE or cols < MIN_MAP_SIZE:
            raise WorldError(
                f"a world needs at least {MIN_MAP_SIZE}x{MIN_MAP_SIZE} cells, got {rows}x{cols}"
            )
        try:
            validate.real(self.cell_size, "cell_size", above=0)
        except ConfigError as err:
            raise WorldError(str(err)) from None
        check_memory(rows * cols * _BYTES_PER_CELL, f"a {rows}x{cols}-cell world")
        grid = np.array(grid, dtype=np.bool_, copy=True)
        # The border is always solid so no robot can leave the world.
        grid[0, :] = grid[-1, :] = True
        grid[:, 0] = grid[:, -1] = True
        free = np.argwhere(~grid)
        if len(free) == 0:
            raise WorldError("the world has no free cell inside its border; robots cannot be placed")
        grid.flags.writeable = False
        free.flags.writeable = False
        object.__setattr__(self, "solid", grid)
        object.__setattr__(self, "cell_size", float(self.cell_size))
        object.__setattr__(self, "_free_cells", free)

    @property
    def rows(self) -> int:
        """Number of cell rows (along y)."""
        return self.solid.shape[0]

    @property
    def cols(self) -> int:
        """Number of cell columns (along x)."""
        return self.solid.shape[1]

    @property
    def width(self) -> float:
        """Extent along x in world units."""
        return self.cols * self.cell_size

    @property
    def height(self) -> float:
        """Extent along y in world units."""
        return self.rows * self.cell_size

    @property
    def free_cells(self) -> np.ndarray:
        """(K, 2) int64 ``(iy, ix)`` indices of every free cell."""
        return self._free_cells

    def is_free(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Whether each point (world units) lies in a free cell; points outside count as solid."""
        ix = np.floor(np.asarray(x, dtype=np.float64) / self.cell_size).astype(np.int64)
        iy = np.floor(np.asarray(y, dtype=np.float64) / self.cell_size).astype(np.int64)
        inside = (ix >= 0) & (ix < self.cols) & (iy >= 0) & (iy < self.rows)
        out = np.zeros(np.broadcast(ix, iy).shape, dtype=np.bool_)
        out[inside] = ~self.solid[iy[inside], ix[inside]]
        return out

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, World):
            return NotImplemented
        return self.cell_size == other.cell_size and np.array_equal(self.solid, other.solid)

    def __hash__(self) -> int:
        return hash((self.solid.shape, self.solid.tobytes(), self.cell_size))

    # -- text maps -------------------------------------------------------------------------

    def to_text(self) -> str:
        """The map as text: one line per row, top row first, ``#`` solid, ``.`` free."""
        chars = np.where(self.solid[::-1], Cell.SOLID.value, Cell.FREE.value)
        return "\n".join("".join(row) for row in chars) + "\n"

    @classmethod
    def from_text(cls, text: str, *, cell_size: float = 1.0, name: str = "custom") -> World:
        """Parse a text map (first line = top row).

        Raises:
            MapFormatError: the map is empty, not rectangular, smaller than 3x3, uses a
                character other than ``#`` and ``.``, or has no free cell; the message
                names the line and column.
        """
        # Rows end at "\n" (or "\r\n") only: str.splitlines would also break rows at form feeds,
        # \x1c-\x1e, \x85 and U+2028, hiding them, and at a stray "\r", misnumbering the lines.
        lines = [line.removesuffix("\r") for line in text.split("\n")]
        while lines and not lines[-1].strip(" \t"):
            lines.pop()
        if not lines:
            raise MapFormatError("the map is empty; draw rows of '#' (solid) and '.' (free)")
        width = len(lines[0])
        allowed = {c.value for c in Cell}
        for number, line in enumerate(lines, start=1):
            for column, char in enumerate(line, start=1):
                if char not in allowed:
                    raise MapFormatError(
                        f"unexpected character {char!r}; use '#' for solid and '.' for free cells",
                        line=number,
                        column=column,
                    )
            if len(line) != width:
                raise MapFormatError(
                    f"row has {len(line)} cells but the first row has {width}; maps must be rectangular",
                    line=number,
                    column=min(len(line), width) + 1,
                )
        if len(lines) < MIN_MAP_SIZE or width < MIN_MAP_SIZE:
            raise MapFormatError(
                f"the map is {len(lines)}x{width} cells; it must be at least {MIN_MAP_SIZE}x{MIN_MAP_SIZE}",
                line=min(len(lines), MIN_MAP_SIZE),
                column=1,
            )
        grid = np.array([[c == Cell.SOLID.value for c in line] for line in lines], dtype=np.bool_)
        inner = grid[1:-1, 1:-1]
        if inner.all():
            raise MapFormatError(
                "the map has no free cell inside its border (the outer ring is always solid)",
                line=1,
                column=1,
            )
        return cls(grid[::-1].copy(), cell_size=cell_size, name=name)

    @classmethod
    def load(cls, path: str | os.PathLike[str], *, cell_size: float = 1.0) -> World:
        """Read a text map file; errors name the file, line and column."""
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError as err:
            raise WorldError(f"map file {str(path)!r} does not exist") from err
        except (OSError, UnicodeDecodeError) as err:
            raise WorldError(f"cannot read map file {str(path)!r}: {err}") from err
        try:
            return cls.from_text(text, cell_size=cell_size, name=path.stem)
        except MapFormatError as err:
            located = MapFormatError(f"{path}: {err}")
            located.line, located.column = err.line, err.column
            raise located from None

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the map as a text file that :meth:`load` reads back to an equal world."""
        Path(path).write_text(self.to_text(), encoding="utf-8")
