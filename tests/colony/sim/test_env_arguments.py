"""Every bad argument of the envs' constructors and ``reset`` is colony's ConfigError (a ValueError too),
naming the value and what is allowed; good ones keep working."""

from __future__ import annotations

import numpy as np
import pytest

import colony
from colony.errors import ConfigError


@pytest.mark.parametrize("seed", [-1, 1.5, "x", float("nan"), [1], True])
@pytest.mark.parametrize("make", [lambda: colony.parallel_env(num_robots=2, world_size=16),
                                  lambda: colony.vector_env(num_robots=2, world_size=16)], ids=["parallel", "vector"])
def test_a_bad_seed_is_a_config_error_naming_the_allowed_seeds(make, seed):
    env = make()
    with pytest.raises(ConfigError) as caught:
        env.reset(seed=seed)
    assert str(caught.value) == f"seed = {seed!r}: allowed is None or an integer >= 0"
    assert isinstance(caught.value, ValueError)


@pytest.mark.parametrize("world", [None, 3, 1.5, ["maze"]])
def test_a_world_of_the_wrong_kind_is_a_config_error_listing_the_worlds(world):
    with pytest.raises(ConfigError, match=r"world = .*allowed is one of 'maze', 'aggregate', 'empty'"):
        colony.parallel_env(world=world)


@pytest.mark.parametrize("options", [[1, 2], "poses", 3])
def test_reset_options_other_than_a_dict_are_refused(options):
    with pytest.raises(ConfigError) as caught:
        colony.parallel_env(num_robots=2, world_size=16).reset(seed=0, options=options)
    assert str(caught.value) == (f"options = {options!r}: allowed is None or a dict of the keys 'poses' "
                                 "(such as {'poses': array (n, 3)})")


@pytest.mark.parametrize("poses, message", [
    (np.full((2, 3), np.nan), r"options\['poses'\]\[0\] .* is not finite"),
    (np.zeros((3, 3)), r"options\['poses'\] must have shape \(2, 3\)"),
    (np.zeros((2, 3)), r"options\['poses'\]\[0\] = \(0, 0\) lies in a solid cell"),
])
def test_reset_parses_poses_as_the_swarm_does(poses, message):
    with pytest.raises(ConfigError, match=message):
        colony.parallel_env(world="empty", num_robots=2, world_size=16).reset(seed=0, options={"poses": poses})


@pytest.mark.parametrize("argument", [{"interact": "yes"}, {"cell_size": 0}, {"cell_size": float("nan")},
                                      {"robot": "e-puck"}, {"world_params": [0.2]}])
def test_constructor_options_are_checked(argument):
    with pytest.raises(ConfigError, match=f"{next(iter(argument))} = "):
        colony.parallel_env(num_robots=2, world_size=16, **argument)


def test_good_seeds_and_poses_still_work():
    env = colony.parallel_env(world="empty", num_robots=2, world_size=16)
    first, _ = env.reset(seed=np.int64(3))
    again, infos = env.reset(seed=3, options={"poses": [[5.5, 5.5, 0.0], [8.5, 8.5, 4.0]]})
    assert infos["robot_1"]["pose"][2] == pytest.approx(4.0 - 2 * np.pi)
    assert set(first) == set(again) == {"robot_0", "robot_1"}
