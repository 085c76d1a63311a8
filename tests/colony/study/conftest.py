"""Tiny study settings shared by the study tests: small worlds, few robots, short runs."""

import pytest

from colony.study.config import StudyConfig

TINY = dict(robots=3, repetitions=2, world_size=16, train_steps=20, steps_maze=60, steps_aggregate=60,
            steps_empty=20, trials=3000, resamples=199)


@pytest.fixture
def tiny():
    """A StudyConfig that runs a task in well under a second."""
    return StudyConfig(seeds=(0, 1), **TINY)


def tiny_toml(**extra) -> str:
    """The tiny settings as TOML lines."""
    values = {**TINY, **extra}
    return "\n".join(f"{k} = {v!r}".replace("'", '"').replace("True", "true").replace("False", "false")
                     for k, v in values.items()) + "\n"
