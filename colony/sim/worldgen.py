"""Seeded generators of the paper's three worlds (Figure 2): Maze, Aggregate and Empty."""

from __future__ import annotations

import enum
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from colony import validate
from colony.errors import ConfigError, WorldError
from colony.memory import check_memory
from colony.sim.world import World

__all__ = [
    "DEFAULT_WORLD_SIZE",
    "MIN_WORLD_SIZE",
    "WORLD_NAMES",
    "WorldName",
    "maze_world",
    "aggregate_world",
    "empty_world",
    "make_world",
    "resolve_world",
    "reachable",
]

DEFAULT_WORLD_SIZE = 40
"""Default side m of the m-by-m worlds, in cells; close to the look of the paper's Figure 2."""

MIN_WORLD_SIZE = 3
"""Smallest side of a generated world, cells: a solid outer ring around at least one free cell. The one
floor every setting of a world's size (env, vector env, evolution, study) is checked against."""


GENERATOR_BYTES_PER_CELL = 48
"""Memory a generator uses per cell, bytes: a dozen boolean grids of the flood fill and door
search, and (iy, ix) int64 indices of the free cells, in the generator and in the World."""


def _check_size(size: int) -> int:
    size = validate.integer(size, "world_size", low=MIN_WORLD_SIZE)
    check_memory(size**2 * GENERATOR_BYTES_PER_CELL, f"a {size}x{size}-cell world")
    return size


def _bordered(size: int) -> np.ndarray:
    grid = np.zeros((size, size), dtype=np.bool_)
    grid[0, :] = grid[-1, :] = grid[:, 0] = grid[:, -1] = True
    return grid


def reachable(solid: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    """(rows, cols) bool mask of free cells 4-connected to ``start`` (iy, ix)."""
    seen = np.zeros_like(solid, dtype=np.bool_)
    if solid[start]:
        return seen
    seen[start] = True
    frontier = np.zeros_like(seen)
    frontier[start] = True
    free = ~solid
    # Vectorised flood fill: grow the frontier one cell in each direction per pass.
    while frontier.any():
        grown = np.zeros_like(frontier)
        grown[1:, :] |= frontier[:-1, :]
        grown[:-1, :] |= frontier[1:, :]
        grown[:, 1:] |= frontier[:, :-1]
        grown[:, :-1] |= frontier[:, 1:]
        frontier = grown & free & ~seen
        seen |= frontier
    return seen


def _connect(solid: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Open single wall cells until every free cell is reachable from every other."""
    solid = solid.copy()
    while True:
        free = np.argwhere(~solid)
        region = reachable(solid, tuple(free[0]))
        if region.sum() == len(free):
            return solid
        # A wall cell with the reachable region on one side and an unreachable free
        # cell on the opposite side is a one-cell door between them.
        lost = ~solid & ~region
        doors = np.zeros_like(solid)
        doors[1:-1, :] |= (region[:-2, :] & lost[2:, :]) | (lost[:-2, :] & region[2:, :])
        doors[:, 1:-1] |= (region[:, :-2] & lost[:, 2:]) | (lost[:, :-2] & region[:, 2:])
        doors &= solid
        doors[0, :] = doors[-1, :] = doors[:, 0] = doors[:, -1] = False
        candidates = np.argwhere(doors)
        if len(candidates) == 0:
            # Pockets behind walls thicker than one cell: fill them instead.
            solid |= lost
            return solid
        iy, ix = candidates[rng.integers(len(candidates))]
        solid[iy, ix] = False


def maze_world(
    size: int = DEFAULT_WORLD_SIZE,
    *,
    seed: int | np.random.Generator | None = 0,
    min_room: int = 5,
    gap: int = 3,
    cell_size: float = 1.0,
) -> World:
    """Maze World: straight one-cell walls dividing the space, with openings (recursive division).

    Args:
        size: side m of the world in cells, border included.
        seed: seed or generator for the layout.
        min_room: smallest width of a room or corridor, in cells.
        gap: width of the opening left in each wall, in cells.
        cell_size: side of a cell in world units.
    """
    size = _check_size(size)
    if min_room < 1 or gap < 1:
        raise ConfigError(f"min_room and gap must be at least 1 cell, got {min_room} and {gap}")
    rng = np.random.default_rng(seed)
    solid = _bordered(size)
    # Regions are half-open boxes of free cells (y0, y1, x0, x1) inside the border.
    stack = [(1, size - 1, 1, size - 1)]
    while stack:
        y0, y1, x0, x1 = stack.pop()
        h, w = y1 - y0, x1 - x0
        can_split_x = w >= 2 * min_room + 1
        can_split_y = h >= 2 * min_room + 1
        if not (can_split_x or can_split_y):
            continue
        vertical = can_split_x and (not can_split_y or w > h or (w == h and rng.random() < 0.5))
        if vertical:
            wx = int(rng.integers(x0 + min_room, x1 - min_room))
            solid[y0:y1, wx] = True
            g = int(rng.integers(y0, max(y0 + 1, y1 - gap + 1)))
            solid[g : g + gap, wx] = False
            stack += [(y0, y1, x0, wx), (y0, y1, wx + 1, x1)]
        else:
            wy = int(rng.integers(y0 + min_room, y1 - min_room))
            solid[wy, x0:x1] = True
            g = int(rng.integers(x0, max(x0 + 1, x1 - gap + 1)))
            solid[wy, g : g + gap] = False
            stack += [(y0, wy, x0, x1), (wy + 1, y1, x0, x1)]
    return World(_connect(solid, rng), cell_size=cell_size, name="maze")


def aggregate_world(
    size: int = DEFAULT_WORLD_SIZE,
    *,
    seed: int | np.random.Generator | None = 0,
    density: float = 0.2,
    cluster_cells: int = 12,
    cell_size: float = 1.0,
) -> World:
    """Aggregate World: clusters of matter grown from random seeds until ``density`` is reached.

    Args:
        size: side m of the world in cells, border included.
        seed: seed or generator for the layout.
        density: target fraction of the interior cells that are solid, in [0, 0.6].
        cluster_cells: mean number of cells in one cluster.
        cell_size: side of a cell in world units.
    """
    size = _check_size(size)
    if not 0.0 <= density <= 0.6:
        raise ConfigError(f"density must lie in [0, 0.6], got {density!r}")
    if cluster_cells < 1:
        raise ConfigError(f"cluster_cells must be at least 1, got {cluster_cells!r}")
    rng = np.random.default_rng(seed)
    solid = _bordered(size)
    interior = (size - 2) ** 2
    target = int(round(density * interior))
    steps = np.array([(0, 1), (0, -1), (1, 0), (-1, 0)])
    placed = 0
    while placed < target:
        iy, ix = rng.integers(1, size - 1, size=2)
        length = max(1, int(rng.poisson(cluster_cells)))
        # A cluster is a short random walk; its cells stick together into an aggregate.
        for _ in range(length):
            if placed >= target:
                break
            if not solid[iy, ix]:
                solid[iy, ix] = True
                placed += 1
            dy, dx = steps[rng.integers(4)]
            iy = int(np.clip(iy + dy, 1, size - 2))
            ix = int(np.clip(ix + dx, 1, size - 2))
    free = np.argwhere(~solid)
    if len(free) == 0:
        raise WorldError(f"density {density} left no free cell; lower it")
    # Fill enclosed pockets: matter surrounding a hole is part of the aggregate.
    sizes = []
    remaining = ~solid
    while remaining.any():
        start = tuple(np.argwhere(remaining)[0])
        region = reachable(solid, start)
        sizes.append((int(region.sum()), region))
        remaining &= ~region
    largest = max(sizes, key=lambda item: item[0])[1]
    solid |= ~largest
    return World(solid, cell_size=cell_size, name="aggregate")


def empty_world(
    size: int = DEFAULT_WORLD_SIZE,
    *,
    seed: int | np.random.Generator | None = 0,
    cell_size: float = 1.0,
) -> World:
    """Empty World: only the solid border. ``seed`` is accepted for a uniform signature."""
    del seed
    return World(_bordered(_check_size(size)), cell_size=cell_size, name="empty")


class WorldName(enum.StrEnum):
    """The generated worlds (the paper's three, Figure 2), in Figure 4's order."""

    MAZE = "maze"
    AGGREGATE = "aggregate"
    EMPTY = "empty"


_GENERATORS: dict[str, Callable[..., World]] = {
    WorldName.MAZE: maze_world,
    WorldName.AGGREGATE: aggregate_world,
    WorldName.EMPTY: empty_world,
}

WORLD_NAMES: tuple[WorldName, ...] = tuple(WorldName)
"""Names accepted by :func:`make_world`."""


def make_world(
    name: str,
    size: int = DEFAULT_WORLD_SIZE,
    *,
    seed: int | np.random.Generator | None = 0,
    cell_size: float = 1.0,
    **params: object,
) -> World:
    """Generate the world called ``name`` ("maze", "aggregate" or "empty")."""
    try:
        generator = _GENERATORS[name]
    except (KeyError, TypeError):
        raise ConfigError(
            f"unknown world {name!r}; choose one of {', '.join(WORLD_NAMES)}, "
            "or pass a World or the path of a text map"
        ) from None
    try:
        return generator(size, seed=seed, cell_size=cell_size, **params)
    except TypeError as err:
        raise ConfigError(f"bad parameter for the {name} world: {err}") from None


def resolve_world(
    world: str | os.PathLike[str] | World,
    *,
    size: int = DEFAULT_WORLD_SIZE,
    seed: int | np.random.Generator | None = None,
    cell_size: float = 1.0,
    params: Mapping[str, Any] | None = None,
) -> World:
    """Turn a world name, map path or World into a World (named worlds generated from ``seed``)."""
    if isinstance(world, World):
        return world
    if not isinstance(world, (str, os.PathLike)):
        raise ConfigError(f"world = {world!r}: allowed is one of {', '.join(repr(w.value) for w in WORLD_NAMES)}, "
                          "a text map's path or a colony.sim.world.World")
    if isinstance(world, str) and world in WORLD_NAMES:
        return make_world(world, size, seed=seed, cell_size=cell_size, **dict(params or {}))
    if isinstance(world, (str, os.PathLike)):
        path = Path(world)
        if path.suffix or path.exists() or os.sep in str(world):
            return World.load(path, cell_size=cell_size)
    return make_world(os.fspath(world), size, seed=seed, cell_size=cell_size)  # raises, naming the valid worlds
