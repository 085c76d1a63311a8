"""What the subcommands share: argparse types, output checks and how a controller is named."""

from __future__ import annotations

import argparse
import contextlib
import os
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from colony import validate
from colony.errors import ConfigError
from colony.files import OutputLock, atomic_output

if TYPE_CHECKING:
    from colony.control.controllers import Controller
    from colony.sim.robot import RobotSpec
    from colony.sim.world import World

__all__ = [
    "add_episode_flags",
    "add_rerun_flags",
    "check_rerun",
    "add_threads_flag",
    "atomic_output",
    "check_new_output",
    "count",
    "integer_at_least",
    "load_controller",
    "MAX_INTEGER",
    "natural",
    "new_output",
    "output_dir",
    "check_output_file",
    "positive_number",
    "recorded_robot",
]


MAX_INTEGER = 2**63 - 1
"""Largest integer a flag takes (what numpy's int64 holds) unless it says less."""


def integer_at_least(minimum: int, most: int = MAX_INTEGER):
    """An argparse type: an integer from ``minimum`` to ``most``, refused with a message that says so.

    Below ``minimum`` (or not a number) the message names the lower bound alone, above ``most`` both.
    """
    at_least = validate.command_line(validate.integer, int, low=minimum)
    within = validate.command_line(validate.integer, int, low=minimum, high=most)

    def convert(text: str) -> int:
        at_least(text)
        return within(text)

    convert.__name__ = within.__name__  # argparse names the type in its message: "invalid integer value"
    return convert


def positive_number(text: str) -> float:
    """An argparse type: a finite number > 0."""
    return validate.command_line(validate.real, float, above=0)(text)


count = integer_at_least(1)
natural = integer_at_least(0)


def add_episode_flags(parser: argparse.ArgumentParser) -> None:
    """``--world --robots --size --controller --seed``: the simulated run of ``record`` and ``render``."""
    parser.add_argument("--world", default="maze", help="maze, aggregate, empty or a text map file (default: maze)")
    parser.add_argument("--robots", type=count, default=10, help="number of robots (default: 10)")
    parser.add_argument("--size", type=count, default=40, help="world side, in cells (default: 40)")
    parser.add_argument("--controller", default="rule", help="rule, random or a controller file .npz: a network (MLPController.save) or a "
                             "deep policy (PolicyController.save) (default: rule)")
    parser.add_argument("--seed", type=natural, default=0,
                        help="seed of the world, poses and controller (default: 0)")


def add_threads_flag(parser: argparse.ArgumentParser) -> None:
    """``--threads N``: the thread budget of colony's kernels (:mod:`colony.threads`), applied by the CLI."""
    parser.add_argument(
        "--threads", type=count, default=None,
        help="threads colony's compiled kernels use, in all (default: all cores, or COLONY_THREADS); "
             "with --jobs J each worker gets THREADS // J, at least 1",
    )


def add_rerun_flags(parser: argparse.ArgumentParser, *, resume: str, force: str) -> None:
    """``--resume``, ``--force`` and ``--quiet``; ``resume`` and ``force`` say what they keep and replace.

    The two are exclusive (:func:`check_rerun`); without either, a command refuses an earlier run's output.
    """
    parser.add_argument("--resume", action="store_true", help=f"{resume} (default: off)")
    parser.add_argument("--force", action="store_true", help=f"{force} (default: off)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar (default: shown)")


def check_rerun(args: argparse.Namespace, kept: str) -> None:
    """Refuse ``--resume`` with ``--force``: one keeps an earlier run's ``kept``, the other replaces it."""
    if args.resume and args.force:
        raise ConfigError(f"--resume keeps what an earlier run left ({kept}) and --force replaces it; give one of them")


def load_controller(
    name: str, *, world: World | None = None, spec: RobotSpec | None = None, rng: np.random.Generator | None = None
) -> Controller:
    """``rule``, ``random`` (mean/spread measured from the rule controller in ``world``) or a controller file.

    A file is what ``MLPController.save`` (the paper's network) or ``PolicyController.save`` (a deep
    policy, such as the PPO learner's) wrote; :func:`colony.control.saved.load_saved` tells them apart.
    """
    from colony.control.controllers import RuleController
    from colony.control.random_speed import calibrated_random
    from colony.control.saved import load_saved

    if name == "rule":
        return RuleController()
    if name == "random":
        if world is None or rng is None:
            raise ConfigError("the random controller needs a world to measure the rule controller's speed in")
        return calibrated_random(world, RuleController(), spec, speed_rng=rng, draw_rng=rng)
    path = Path(name)
    if not path.exists():
        from colony.study.controllers import untrained

        raise ConfigError(f"controller {name!r} is neither one of {', '.join(map(repr, untrained()))} "
                          "nor an existing controller file (.npz: MLPController.save or PolicyController.save)")
    return load_saved(path)


def output_dir(path: str) -> Path:
    """Create the output folder ``path`` (and its parents), or say why it cannot be one."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {path!r} is a file; give a folder for the outputs")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"cannot use {path!r} as the output folder: {err.strerror or err}") from err
    return out


def check_output_file(path: str, flag: str = "--out") -> None:
    """Refuse an output file that cannot be written, before any work goes into it."""
    target = Path(path)
    if target.is_dir():
        raise ConfigError(f"{flag} {path!r} is a folder; give a file name")
    if not target.parent.is_dir():
        raise ConfigError(f"{flag} {path!r}: the folder {str(target.parent)!r} does not exist")
    if not os.access(target.parent, os.W_OK) or (target.exists() and not os.access(target, os.W_OK)):
        raise ConfigError(f"{flag} {path!r} is not writable")


def check_new_output(
    path: str | os.PathLike[str],
    *,
    force: bool,
    inputs: Iterable[str | os.PathLike[str]] = (),
    flag: str = "--out",
) -> Path:
    """Refuse an output file before any work goes into it, and return it as a Path.

    Refused: a folder, a missing or read-only folder, an existing file unless ``force``, and,
    even with ``force``, any of ``inputs`` (the same file under another name included).

    Raises:
        ConfigError: naming the output, why, and what to do.
    """
    name = os.fspath(path)
    check_output_file(name, flag)
    target = Path(name)
    for source in inputs:
        with contextlib.suppress(OSError):  # an input that is not a file cannot be overwritten
            if target.exists() and os.path.samefile(source, target):
                raise ConfigError(f"{flag} {name!r} is also an input ({os.fspath(source)!r}); give another file name")
    if target.exists() and not force:
        raise ConfigError(f"{flag} {name!r} exists; give --force to replace it, or another file name")
    return target


@contextlib.contextmanager
def new_output(
    path: str | os.PathLike[str],
    *,
    force: bool,
    inputs: Iterable[str | os.PathLike[str]] = (),
    flag: str = "--out",
) -> Iterator[Path]:
    """:func:`check_new_output`, the output this run's alone while the block runs.

    Raises:
        OutputBusyError: another run is writing it (:class:`~colony.files.OutputLock`: the message
            names that run's process).
        ConfigError: as :func:`check_new_output`.
    """
    check_output_file(os.fspath(path), flag)  # its folder exists and is writable: the lock file goes there
    with OutputLock.file(path, flag):
        yield check_new_output(path, force=force, inputs=inputs, flag=flag)


def recorded_robot(metadata: Mapping[str, Any]) -> RobotSpec:
    """The robot a recording was made with (its scales set the network's), default if unrecorded."""
    from colony.sim.robot import RobotSpec

    parts = metadata.get("parts", [metadata])
    specs = {tuple(sorted(p["robot"].items())) for p in parts if isinstance(p.get("robot"), dict)}
    if len(specs) > 1:
        raise ConfigError("the recordings were made with different robots (sensor range or speed); train on one kind")
    if not specs:
        return RobotSpec()
    try:
        return RobotSpec(**dict(specs.pop()))
    except TypeError as err:
        raise ConfigError(f"the recording's robot parameters are not understood: {err}") from err
