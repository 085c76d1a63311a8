"""The packages' public surface stays typed: mypy is clean and the entry points name their types."""

import inspect
import subprocess
import sys
import typing
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_mypy_reports_no_error_in_either_package():
    run = subprocess.run(
        [sys.executable, "-m", "mypy", "--config-file", str(ROOT / "pyproject.toml")],
        cwd=ROOT, capture_output=True, text=True, check=False,
    )
    assert run.returncode == 0, run.stdout + run.stderr


def _entry_points():
    import colony
    from colony.learning.dataset import Dataset
    from colony.sim.env import ColonyEnv
    from firmware_protocol import Link

    assert colony.parallel_env is ColonyEnv  # a class: what it returns is itself
    assert colony.vector_env is colony.rl.ColonyVectorEnv  # likewise
    yield colony.env
    yield colony.load_dataset
    yield colony.make_world
    yield colony.random_poses
    for cls in (colony.Swarm, ColonyEnv, Dataset, Link, colony.rl.ColonyVectorEnv):
        for name, member in inspect.getmembers(cls, inspect.isfunction):
            if not name.startswith("_"):
                yield member


@pytest.mark.parametrize("function", list(_entry_points()), ids=lambda f: f.__qualname__)
def test_public_entry_points_return_a_named_type(function):
    hints = typing.get_type_hints(function)
    assert "return" in hints, f"{function.__qualname__} has no return annotation"
    assert hints["return"] is not typing.Any, f"{function.__qualname__} returns Any"
