"""Tiny study settings shared by the study tests: small worlds, few robots, short runs.

A module of its own (not conftest) so test files import it by a name no other folder's conftest shares.
"""

from colony.learning.training import TrainingConfig
from colony.study.config import TRAINING_KEYS, StudyConfig

TINY = dict(robots=3, repetitions=2, world_size=16, train_steps=20, steps_maze=60, steps_aggregate=60,
            steps_empty=20, training=TrainingConfig.paper(trials=3000), resamples=199)


def tiny_toml(**extra) -> str:
    """The tiny settings as TOML lines: the study's keys, then the [training] table (before any [variants])."""
    values = {**TINY, **extra}
    given, default = values.pop("training", StudyConfig().training), StudyConfig().training
    training = {k: getattr(given, k) for k in TRAINING_KEYS if getattr(given, k) != getattr(default, k)}

    def lines(table):
        return "\n".join(f"{k} = {v!r}".replace("'", '"').replace("True", "true").replace("False", "false")
                         for k, v in table.items()) + "\n"

    return lines(values) + "[training]\n" + lines(training)
