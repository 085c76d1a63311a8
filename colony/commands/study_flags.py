"""The study's settings as command-line flags, and the options shared by ``colony reproduce`` and ``colony study``.

Every key of :class:`~colony.study.config.StudyConfig` is a flag (``train_steps`` ->
``--train-steps``), and so is every key of its ``[training]`` table (``--hidden``); a flag given
on the command line overrides the same key of ``--config``. The ``[evolution]`` and ``[families]``
tables are set in the config file only.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import shutil
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from colony.commands.arguments import (add_rerun_flags, add_threads_flag, check_new_output, check_rerun,
                                      integer_at_least, output_dir)
from colony.errors import ConfigError
from colony.files import OutputLock
from colony.study.config import (TRAINING_KEYS, StudyConfig, config_from_mapping, layered, load_toml,
                                 parse_seeds)

if TYPE_CHECKING:
    from colony.study.runner import RunSummary

__all__ = ["add_setting_flags", "add_run_flags", "settings_from_flags", "config_from_args", "study_output",
           "print_tasks"]

_HELP = {
    "seeds": "replicates, e.g. 0-9 or 3,5,20-29 (default: 0-9)",
    "robots": "robots per simulation (paper: 10)",
    "repetitions": "simulations per world and controller (paper: 3)",
    "world_size": "side of each world, cells (default: 40)",
    "train_world": "world the training set is recorded in (paper: maze)",
    "train_steps": "steps recorded for the training set (paper: 50)",
    "min_corner_escapes": "record on until this many Rule-2 examples (default: 0, the paper's fixed steps)",
    "max_record_steps": "cap of the recording under --min-corner-escapes, steps (default: 1000)",
    "test_layouts": "test in the training layout ('training', the paper) or in 'unseen' layouts",
    "steps_maze": "test steps in Maze World (paper: 1000)",
    "steps_aggregate": "test steps in Aggregate World (paper: 1000)",
    "steps_empty": "test steps in Empty World (paper: 100)",
    "sensor_noise": "Gaussian noise on each range reading, standard deviation in cells (default: 0)",
    "actuator_noise": "Gaussian noise on each wheel speed, standard deviation in cells/s (default: 0)",
    "interact": "robots block and sense each other (paper: no)",
    "controllers": "comma-separated controllers compared, among those registered: {registered}, and the saved "
                   "controllers the config file names in [controller_files] (default: rule,random,neural)",
    "rule_threshold": "Rule 2 fires below this summed reading, cells (default: 10)",
    "hidden": "hidden units (default: 10)",
    "bias": "bias terms in the network (paper, eq. 3: none)",
    "acceptance": "keep a mutation if it lowers the presented 'example''s error (paper) or the whole 'dataset''s",
    "trials": "training budget per network, trials (default: %(default)s)",
    "mutation_fraction": "mean mutation size / mean initial weight size (paper: 0.01-0.05; outside warns)",
    "hb": "HB of eq. 6 (paper: close to 1)",
    "base_mutate_prob": "BaseMutateProb of eq. 6 (default: 1 / n_weights, the paper's)",
    "init_scale": "initial weights uniform in [-s, s] (default: 0.1)",
    "random_spread": "random controller's speed spread, times the rule controller's (default: 1)",
    "margin": "'as well as' means within 1 - margin and 1 / (1 - margin) of B: equivalence (default: 0.25)",
    "alpha": "significance level; intervals at 1 - alpha (default: 0.05)",
    "resamples": "random sign patterns per test beyond 16 seeds (default: 9999)",
    "adjust": "Holm-adjust each family of claims' p-values (default: on; --no-adjust: raw p)",
    "curve_points": "learning curves: checkpoints of each learner's training measured in held-out layouts "
                    "(default: 0, none)",
    "power": "estimate every claim's power and the seeds it needs for 80%% (default: only claims not significant)",
    "margin_basis": "'fixed' (--margin) or 'half_rule_advantage' (half the rule's advantage over random, same seeds)",
    "power_difference": "the stated difference whose power is estimated: ratio 1 +- this, or a difference (default: 0.1)",
    "stuck_window": "a robot is stuck after this many steps without leaving a cell (default: 100)",
    "robot_model": "the robots recorded and tested on: a preset (ideal, worn, ir-sensors) or a robot model TOML file "
                   "(default: ideal)",
    "randomise_robot_model": "the evolved network and PPO train under domain randomisation over the robot model's "
                             "standard errors (default: off)",
}


def _type(name: str, default: Any):
    if name == "seeds":
        def seeds(text: str) -> tuple[int, ...]:
            try:
                return parse_seeds(text)
            except ValueError as err:
                raise argparse.ArgumentTypeError(str(err)) from None

        return seeds
    if name == "controllers":
        return lambda text: tuple(part.strip() for part in text.split(",") if part.strip())
    if isinstance(default, bool):
        return None
    if isinstance(default, int):
        return integer_at_least(0)
    if isinstance(default, float) or default is None:
        return float
    return str


def _settings() -> Iterator[tuple[str, Any]]:
    """(key, default) of every setting that is a flag: the study's own keys, then its training config's."""
    for f in dataclasses.fields(StudyConfig):
        if f.name.startswith("_") or f.name in ("evolution", "families", "ppo", "pairs",
                                                "controller_files"):  # tables and lists: the config file only
            continue
        default = f.default if f.default_factory is dataclasses.MISSING else f.default_factory()
        if f.name == "training":
            for name in TRAINING_KEYS:
                yield name, getattr(default, name)
        else:
            yield f.name, default


def add_setting_flags(parser: argparse.ArgumentParser) -> None:
    """One flag per setting; unset flags stay ``None`` so the config file or the default applies."""
    group = parser.add_argument_group("settings (each also a key of --config; --hidden ... --init-scale of its "
                                      "[training] table)")
    for name, default in _settings():
        f = argparse.Namespace(name=name)
        flag = "--" + f.name.replace("_", "-")
        text = _HELP[f.name].replace("%(default)s", str(default))
        if f.name == "controllers":
            from colony.study.controllers import names

            text = text.format(registered=", ".join(names()))
        if isinstance(default, bool):
            group.add_argument(flag, dest=f.name, action=argparse.BooleanOptionalAction, default=None, help=text)
        else:
            group.add_argument(flag, dest=f.name, type=_type(f.name, default), default=None, help=text)


DEFAULT_VERIFY = 3
"""Reused tasks ``--verify`` recomputes when it is given no number: a few tasks' time buys a check of the set."""


def add_run_flags(parser: argparse.ArgumentParser) -> None:
    """--jobs, --threads, --ray, --ray-address, --resume, --force, --quiet."""
    parser.add_argument("--jobs", type=integer_at_least(1), default=None,
                        help="local worker processes (default: all cores)")
    add_threads_flag(parser)
    parser.add_argument("--ray", action="store_true", help="run the tasks on Ray (pip install -e '.[cluster]' in a checkout)")
    parser.add_argument("--ray-address", default=None,
                        help="address of a running Ray cluster (default with --ray: a local Ray instance)")
    add_rerun_flags(parser, resume="keep the tasks already finished in --out instead of recomputing them",
                    force="replace the results of an earlier run in --out (default: refuse them)")
    parser.add_argument("--verify", type=integer_at_least(0), nargs="?", const=DEFAULT_VERIFY, default=0, metavar="K",
                        help=f"with --resume, recompute K reused tasks drawn at random (default K: {DEFAULT_VERIFY}) and "
                             "refuse the reused set if any differs from its file: a task file's digest finds "
                             "damage, not a deliberate edit (default: none)")
    parser.add_argument("--verify-all", action="store_true",
                        help="with --resume, recompute every reused task and rewrite any that differs (default: off)")


@contextlib.contextmanager
def study_output(path: str, marker: str, args: argparse.Namespace) -> Iterator[Path]:
    """The --out folder, this run's alone while the block runs (:class:`~colony.files.OutputLock`).

    Refused: a folder another run is writing (naming its process), and, unless --force or
    --resume, one that holds an earlier run's ``marker`` or task files. With --force the
    earlier tasks are removed.
    """
    check_rerun(args, "tasks")
    if (args.verify or args.verify_all) and not args.resume:
        raise ConfigError("--verify and --verify-all check the tasks --resume reuses; give --resume too")
    out = output_dir(path)
    with OutputLock.folder(out):
        check_new_output(out / marker, force=args.force or args.resume)
        tasks = out / "tasks"
        if not (args.force or args.resume) and tasks.is_dir() and any(tasks.glob("*/seed_*.json")):
            raise ConfigError(f"--out {path!r} holds finished tasks of an earlier run; give --resume to keep them "
                              "or --force to start afresh")
        if args.force and tasks.is_dir():
            shutil.rmtree(tasks)
        yield out


def print_tasks(summary: RunSummary, out: Path, command: str, *, shown: int = 5) -> None:
    """The tasks line of the summary, and on stderr each task file --resume found but could not reuse, and why."""
    checked = ""
    if summary.verified:
        same = len(summary.verified) - len(summary.differed)
        checked = f" ({len(summary.verified)} of them recomputed to verify: {same} identical"
        checked += f", {len(summary.differed)} differed and were rewritten)" if summary.differed else ")"
    print(f"Tasks: {summary.computed} computed, {summary.reused} reused from {out / 'tasks'}{checked}")
    for path in summary.differed:
        print(f"colony {command}: rewrote {path}: recomputing it gave other results than the file held",
              file=sys.stderr)
    refused = list(summary.recomputed.items())
    for path, why in refused[:shown]:
        print(f"colony {command}: recomputed {path}: the file {why}", file=sys.stderr)
    if len(refused) > shown:
        print(f"colony {command}: recomputed {len(refused) - shown} more task files that could not be reused",
              file=sys.stderr)


def settings_from_flags(args: argparse.Namespace) -> dict[str, Any]:
    """The settings given as flags (those left unset are absent), the training ones in a ``training`` table."""
    out: dict[str, Any] = {}
    for name, _ in _settings():
        value = getattr(args, name, None)
        if value is not None:
            if name in TRAINING_KEYS:
                out.setdefault("training", {})[name] = value
            else:
                out[name] = value
    return out


def config_from_args(args: argparse.Namespace, *, allow_variants: bool = False) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    """(base settings, variants) from ``--config`` (if any) with the flags laid over the base."""
    base: dict[str, Any] = {}
    variants: dict[str, dict[str, Any]] = {}
    path = getattr(args, "config", None)
    if path:
        base, variants = load_toml(path)
        if variants and not allow_variants:
            raise ConfigError(f"config {path!r} has [variants.*]; run it with `colony study {path}`")
    base = layered(base, settings_from_flags(args))
    where = str(path or "flags")
    from colony.study import controllers

    # A bad base, or a controller not registered, is refused before any work.
    config = config_from_mapping(base, where=where)
    controllers.check(config.controllers, f"{where}: controllers", config.controller_files)
    return base, variants
