import pytest

from colony import ConfigError, WORLD_NAMES, make_world
from colony.sim.worldgen import reachable


@pytest.mark.parametrize("name", WORLD_NAMES)
def test_generated_worlds_are_seeded(name):
    a = make_world(name, 30, seed=3)
    b = make_world(name, 30, seed=3)
    assert a == b
    assert a.solid.shape == (30, 30)
    assert a.name == name


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("name", WORLD_NAMES)
def test_every_free_cell_is_reachable(name, seed):
    world = make_world(name, 33, seed=seed)
    free = world.free_cells
    region = reachable(world.solid, tuple(free[0]))
    assert region.sum() == len(free)


def test_maze_has_long_straight_walls():
    world = make_world("maze", 40, seed=0)
    inner = world.solid[1:-1, 1:-1]
    # A maze of dividing walls: some interior row or column is solid over many cells in a row.
    def longest_run(line):
        best = run = 0
        for v in line:
            run = run + 1 if v else 0
            best = max(best, run)
        return best
    runs = [longest_run(r) for r in inner] + [longest_run(c) for c in inner.T]
    assert max(runs) >= 10
    assert 0.05 < inner.mean() < 0.35
    assert make_world("maze", 40, seed=1) != world


def test_aggregate_density_parameter():
    sparse = make_world("aggregate", 40, seed=0, density=0.05).solid[1:-1, 1:-1].mean()
    dense = make_world("aggregate", 40, seed=0, density=0.25).solid[1:-1, 1:-1].mean()
    assert 0.03 < sparse < 0.1
    assert 0.2 < dense < 0.4


def test_empty_world_is_border_only():
    world = make_world("empty", 12)
    assert not world.solid[1:-1, 1:-1].any()


def test_unknown_world_lists_the_valid_ones():
    with pytest.raises(ConfigError, match="maze, aggregate, empty"):
        make_world("forest")


@pytest.mark.parametrize("size", [2, 0, 3.5, "40"])
def test_bad_size_refused(size):
    with pytest.raises(ConfigError, match="world_size"):
        make_world("maze", size)
