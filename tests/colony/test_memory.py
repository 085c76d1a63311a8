"""Sizes the machine cannot hold are refused up front, saying how much they would need."""

import numpy as np
import pytest

import colony
from colony import ConfigError, memory
from colony import cli

GIB = 2**30


@pytest.fixture
def eight_gib(monkeypatch):
    """A machine with 8 GiB, whatever this one has."""
    monkeypatch.setattr(memory, "machine_memory", lambda: 8 * GIB)


def test_the_machine_memory_is_known():
    assert memory.machine_memory() > 2**27  # more than 128 MiB on any machine that runs the tests


def test_a_size_beyond_the_machine_says_what_it_would_need(eight_gib):
    memory.check_memory(7 * GIB, "a small thing")
    with pytest.raises(ConfigError, match=r"a big thing would need about 9.0 GiB of memory; this machine has 8.0 GiB"):
        memory.check_memory(9 * GIB, "a big thing")


def test_a_huge_world_is_refused_before_it_is_allocated(eight_gib):
    with pytest.raises(ConfigError, match=r"a 100000x100000-cell world would need about 447.0 GiB"):
        colony.parallel_env(world_size=100_000)
    with pytest.raises(ConfigError, match="world would need"):
        colony.make_world("maze", 100_000)


def test_huge_swarms_are_refused_before_they_are_allocated(eight_gib):
    world = colony.make_world("empty", 10)
    with pytest.raises(ConfigError, match=r"1000000000 robots would need about .* GiB"):
        colony.random_poses(world, 10**9, np.random.default_rng(0))
    with pytest.raises(ConfigError, match=r"100000000 agents would need"):
        colony.parallel_env(world="empty", num_robots=10**8)


def test_commands_refuse_sizes_beyond_the_machine(eight_gib, tmp_path, capsys, monkeypatch):
    data = tmp_path / "run.cds"
    assert cli.main(["record", "--out", str(data), "--robots", "1000000000", "--size", "12"]) == 2
    assert "1000000000 robots would need about" in capsys.readouterr().err and not data.exists()
    assert cli.main(["record", "--out", str(data), "--steps", "3", "--robots", "2", "--size", "12"]) == 0
    weights = tmp_path / "net.npz"
    assert cli.main(["train", str(data), "--out", str(weights), "--hidden", "1000000000", "--quiet"]) == 2
    assert "hidden = 1000000000: allowed is an integer from 1 to 1000" in capsys.readouterr().err  # its bound
    monkeypatch.setattr(memory, "machine_memory", lambda: 64 * 1024)  # a network within the bound, too big here
    assert cli.main(["train", str(data), "--out", str(weights), "--hidden", "1000", "--quiet"]) == 2
    assert "network of 1000 hidden units on 6 rows would need about" in capsys.readouterr().err
    assert not weights.exists()
