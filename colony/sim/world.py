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
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from colony import validate
from colony.errors import ConfigError, MapFormatError, WorldError
from colony.files import write_text
from colony.memory import check_memory

__all__ = ["Cell", "World", "MIN_MAP_SIZE", "MAX_MAP_SIZE"]

MIN_MAP_SIZE = 3
"""Smallest number of rows and of columns a map may have (a border around one cell)."""
MAX_MAP_SIZE = 4096
"""Largest number of rows and of columns a text map may have: a 4096 x 4096 world holds 300 MB."""
_MAX_MAP_BYTES = (MAX_MAP_SIZE + 2) * (MAX_MAP_SIZE + 1) + 64
_HEADER = re.compile(r"map rows=(\d{1,12}) cols=(\d{1,12})", re.ASCII)


_BYTES_PER_CELL = 18
"""Memory a World holds per cell, bytes: its boolean grid and the (iy, ix) int64 free-cell indices."""


class Cell(enum.Enum):
    """What a grid cell holds, with its character in a text map."""

    FREE = "."
    SOLID = "#"


_NOT_A_CELL = re.compile("[^" + re.escape("".join(c.value for c in Cell)) + "]")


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
        """Parse a text map (first line = top row), optionally after a header ``map rows=R cols=C``.

        A map with the header (what :meth:`save` writes) must hold exactly that many rows and
        columns, so a file cut short, even at a line's end, is refused instead of read as a
        smaller map. Declared or not, a map may have at most :data:`MAX_MAP_SIZE` rows and columns.

        A leading byte-order mark (U+FEFF) is skipped and lines may end in ``\r\n``; a tab, a
        lone ``\r`` or any other character in a row is refused, naming its line and column.
        Blank lines at the end (spaces and tabs only) are ignored.

        Raises:
            MapFormatError: the map is empty, not rectangular, smaller than 3x3 or larger than
                allowed, of another size than its header declares, uses a character other than
                ``#`` and ``.``, or has no free cell; the message names the line and column.
        """
        # One rule (the README's "Worlds"): what editors add unseen is taken, a leading byte-order mark
        # and "\r\n" line ends; anything that changes the drawing is refused where it is: a tab (of no
        # fixed width), a lone "\r", any character but '#' and '.'. Rows end at "\n" (or "\r\n") only:
        # str.splitlines would also break rows at form feeds, \x1c-\x1e, \x85 and U+2028, hiding them.
        text = text.removeprefix(BOM)
        lines = [line.removesuffix("\r") for line in text.split("\n")]
        while lines and not lines[-1].strip(" \t"):
            lines.pop()
        declared, first = None, 1
        if lines and lines[0].startswith("map"):
            declared, lines, first = _header(lines[0]), lines[1:], 2
        if not lines:
            raise MapFormatError("the map is empty; draw rows of '#' (solid) and '.' (free)")
        width = declared[1] if declared else len(lines[0])
        if width > MAX_MAP_SIZE or len(lines) > MAX_MAP_SIZE:
            raise MapFormatError(f"the map is {len(lines)}x{width} cells; at most {MAX_MAP_SIZE} rows and columns "
                                 "are allowed", line=first, column=1)
        for number, line in enumerate(lines, start=first):
            found = _NOT_A_CELL.search(line)
            if found is not None:
                raise MapFormatError(
                    f"unexpected character {found.group()!r}; use '#' for solid and '.' for free cells",
                    line=number,
                    column=found.start() + 1,
                )
            if len(line) != width:
                against = f"the header declares {width}" if declared else f"the first row has {width}"
                raise MapFormatError(
                    f"row has {len(line)} cells but {against}; maps must be rectangular",
                    line=number,
                    column=min(len(line), width) + 1,
                )
        if declared and len(lines) != declared[0]:
            raise MapFormatError(
                f"the header declares {declared[0]} rows but the map holds {len(lines)}"
                + (" (the file was cut short?)" if len(lines) < declared[0] else ""),
                line=first + len(lines),
                column=1,
            )
        if len(lines) < MIN_MAP_SIZE or width < MIN_MAP_SIZE:
            raise MapFormatError(
                f"the map is {len(lines)}x{width} cells; it must be at least {MIN_MAP_SIZE}x{MIN_MAP_SIZE}",
                line=min(len(lines), MIN_MAP_SIZE) + first - 1,
                column=1,
            )
        cells = np.frombuffer("".join(lines).encode("ascii"), dtype=np.uint8).reshape(len(lines), width)
        grid = cells == ord(Cell.SOLID.value)
        if grid[1:-1, 1:-1].all():
            raise MapFormatError(
                "the map has no free cell inside its border (the outer ring is always solid)",
                line=first,
                column=1,
            )
        return cls(grid[::-1].copy(), cell_size=cell_size, name=name)

    @classmethod
    def load(cls, path: str | os.PathLike[str], *, cell_size: float = 1.0) -> World:
        """Read a text map file; errors name the file, line and column."""
        path = Path(path)
        text = validate.file_text(path, f"map file {str(path)!r}", limit=_MAX_MAP_BYTES, error=WorldError,
                                  kind=f"a map of {MAX_MAP_SIZE} x {MAX_MAP_SIZE} cells")
        try:
            return cls.from_text(text, cell_size=cell_size, name=path.stem)
        except MapFormatError as err:
            located = MapFormatError(f"{path}: {err}")
            located.line, located.column = err.line, err.column
            raise located from None

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the map as a text file that :meth:`load` reads back to an equal world.

        The file starts with the header ``map rows=R cols=C``, so that one cut short is refused.
        """
        write_text(path, f"map rows={self.rows} cols={self.cols}\n" + self.to_text())


BOM = "\ufeff"
"""The byte-order mark some editors (Windows Notepad) put at the start of a UTF-8 file; a map may start with it."""


def _header(line: str) -> tuple[int, int]:
    """(rows, cols) of a header line ``map rows=R cols=C``, each from 3 to MAX_MAP_SIZE."""
    match = _HEADER.fullmatch(line.strip(" \t"))
    if match is None:
        raise MapFormatError("a first line starting with 'map' must read 'map rows=R cols=C', the map's size",
                             line=1, column=1)
    rows, cols = int(match.group(1)), int(match.group(2))
    if not (MIN_MAP_SIZE <= rows <= MAX_MAP_SIZE and MIN_MAP_SIZE <= cols <= MAX_MAP_SIZE):
        raise MapFormatError(f"the header declares {rows}x{cols} cells; allowed are {MIN_MAP_SIZE} to "
                             f"{MAX_MAP_SIZE} rows and columns", line=1, column=1)
    return rows, cols
