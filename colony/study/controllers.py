"""The controllers a study compares, each registered once: its name, how a replicate builds it, its label and colour.

The study's config checks ``controllers`` against this registry, a replicate builds each
controller through its entry, the figures take their labels and colours from it, and the CLI
lists its names. A controller's compiled twin for population evaluation, if it has one, lives
beside its class (:mod:`colony.control.twin`). Adding a controller to the study is one entry::

    from colony.study.controllers import ControllerEntry, register

    register(ControllerEntry("straight", "straight ahead", "#8172b2", build=lambda data: Learned(Straight())))

and ``controllers = ["rule", "straight"]`` in a study's TOML (``--controllers rule,straight``).
An entry registered at run time is seen by this process only; for a study's worker processes,
put the entry in a module of your own and name it in your package's ``colony.controllers``
entry points (``straight = "mypackage.controllers:STRAIGHT"``), which every process loads.

A saved controller (a file ``PolicyController.save`` or ``MLPController.save`` wrote) runs in a
study without registering anything: its TOML names it in ``[controller_files]`` (``mine =
"mine.npz"``) and lists ``mine`` in ``controllers``; :func:`file_entry` is its entry, and
:func:`entry`, :func:`check` and :func:`learned` take the study's files beside the registry.
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from importlib import metadata

from colony import validate
from colony.control.controllers import RandomController
from colony.control.random_speed import calibrated_random
from colony.control.saved import load_saved
from colony.errors import ConfigError
from colony.study.learners import Learned, LearningInput, evolved_network, gradient_network, paper_network, ppo_policy

__all__ = ["ControllerEntry", "REGISTRY", "register", "entry", "names", "ENTRY_POINTS", "check", "learned", "untrained",
           "file_entry", "FILE_COLOURS", "Files"]

ENTRY_POINTS = "colony.controllers"
"""The entry-point group from which every process loads further registered controllers."""

_NAME = re.compile(r"[a-z][a-z0-9_]*")


@dataclass(frozen=True, slots=True)
class ControllerEntry:
    """One controller a study can compare.

    Attributes:
        name: its name in configs, results and on the command line (lower case, digits, ``_``).
        label: its name in figures.
        colour: its colour in figures (a matplotlib colour).
        build: makes the controller of one replicate from what the replicate recorded.
        learned: trained on the replicate's recording (its training facts go into the results).
    """

    name: str
    label: str
    colour: str
    build: Callable[[LearningInput], Learned]
    learned: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _NAME.fullmatch(self.name):
            raise ConfigError(f"controller name {self.name!r}: use lower-case letters, digits and '_', "
                              "starting with a letter")
        validate.path_component(self.name, "controller name")  # it names files of the results: not 'con' or 'nul'
        if not callable(self.build):
            raise ConfigError(f"controller {self.name!r}: build must be a function of the replicate's LearningInput")


def _rule(data: LearningInput) -> Learned:
    """The paper's two rules, as the replicate recorded them."""
    return Learned(data.rule)


def _random(data: LearningInput) -> Learned:
    """Section IV: wheel speeds N(mean, spread) of the rule controller's in the training world (spread x random_spread)."""
    controller = calibrated_random(data.world, data.rule, data.spec, num_robots=data.config.robots,
                                   steps=data.config.steps[data.world.name], speed_rng=data.rng("speed"),
                                   draw_rng=data.rng("random"))
    if data.config.random_spread != 1.0:
        controller = RandomController(controller.mean, controller.spread * data.config.random_spread, controller.rng)
    return Learned(controller)


REGISTRY: dict[str, ControllerEntry] = {}
"""Registered controllers by name, in the order they were registered."""


def register(new: ControllerEntry) -> ControllerEntry:
    """Add ``new`` to the registry; returns it.

    Raises:
        ConfigError: another controller is registered under its name.
    """
    if not isinstance(new, ControllerEntry):
        raise ConfigError(f"register() takes a ControllerEntry, got {type(new).__name__}")
    if new.name in REGISTRY and REGISTRY[new.name] != new:
        raise ConfigError(f"a controller named {new.name!r} is registered already")
    REGISTRY[new.name] = new
    return new


for _entry in (
    ControllerEntry("rule", "rule-based", "#4c72b0", _rule, learned=False),
    ControllerEntry("random", "random", "#c44e52", _random, learned=False),
    ControllerEntry("neural", "neural network", "#55a868", paper_network),
    ControllerEntry("gradient", "gradient-fitted network", "#dd8452", gradient_network),
    ControllerEntry("evolved", "fitness-evolved network", "#8172b2", evolved_network),
    # Needs the rl extra: without it, building one says how to install it.
    ControllerEntry("ppo", "PPO policy", "#937860", ppo_policy),
):
    register(_entry)

_plugins_loaded = False


def _load_plugins() -> None:
    """Register the entries named in installed packages' ``colony.controllers`` entry points, once."""
    global _plugins_loaded
    if _plugins_loaded:
        return
    for point in metadata.entry_points(group=ENTRY_POINTS):
        try:
            loaded = point.load()
        except Exception as err:  # a broken plug-in is named, with what to do
            raise ConfigError(f"entry point {point.name!r} ({point.value}) of {ENTRY_POINTS!r} failed to load: "
                              f"{err}; mend or uninstall the package that declares it") from err
        register(loaded)
    _plugins_loaded = True


def names() -> tuple[str, ...]:
    """Every registered controller's name."""
    _load_plugins()
    return tuple(REGISTRY)


Files = Mapping[str, str] | Sequence[tuple[str, str]]
"""A study's saved controllers: name -> path (its ``controller_files``, or the ``settings`` that hold them)."""

FILE_COLOURS = ("#da8bc3", "#ccb974", "#64b5cd", "#8c8c8c", "#a6761d", "#1b9e77")
"""The figures' colours of a study's saved controllers, in the order the study names them (then again)."""


def file_entry(name: str, path: str, index: int = 0) -> ControllerEntry:
    """The entry of the saved controller at ``path`` run as ``name`` (the ``index``-th of its study's files).

    Its build reads the file with :func:`colony.control.saved.load_saved` (what ``--controller FILE``
    reads) and refuses a file whose SHA-256 is no longer the one the study's task key holds.

    Raises:
        ConfigError: ``name`` is not a controller name (lower case, digits, ``_``; a file name).
    """
    def build(data: LearningInput) -> Learned:
        controller = load_saved(path)
        expected = data.config.controller_digests.get(name)
        with open(path, "rb") as fh:
            digest = hashlib.file_digest(fh, "sha256").hexdigest()
        if expected is not None and digest != expected:
            raise ConfigError(f"controller_files: {name} = {path!r} changed while the study ran (its SHA-256 is "
                              f"{digest[:16]}..., the study's task key holds {expected[:16]}...); run the study again")
        return Learned(controller)

    try:
        return ControllerEntry(name, name, FILE_COLOURS[index % len(FILE_COLOURS)], build, learned=False)
    except ConfigError as err:
        raise ConfigError(f"controller_files: {err}") from None


def _files(files: Files) -> dict[str, str]:
    return dict(files)


def entry(name: str, files: Files = ()) -> ControllerEntry:
    """The entry of the controller called ``name``: one of the study's saved controllers ``files``, or registered.

    Raises:
        ConfigError: no controller of that name is registered or among ``files``.
    """
    given = _files(files)
    if name in given:
        return file_entry(name, given[name], list(given).index(name))
    _load_plugins()
    if name not in REGISTRY:
        raise ConfigError(f"unknown controller {name!r}; registered are {', '.join(REGISTRY)}"
                          + (f", the study's files {', '.join(given)}" if given else ""))
    return REGISTRY[name]


def check(controllers: Sequence[str], where: str = "controllers", files: Files = ()) -> None:
    """Refuse a controller name that is neither registered (plug-ins included) nor one of the study's saved
    controllers ``files``, and a file named as a registered controller is: a study checks this when it starts.

    Raises:
        ConfigError: naming the unknown or clashing controller, and the registered ones.
    """
    known = names()
    given = _files(files)
    for index, name in enumerate(given):
        file_entry(name, given[name], index)  # its name checked as a registered one's is
        if name in known:
            raise ConfigError(f"controller_files: {name!r} is the name of a registered controller; give the file "
                              f"another name (e.g. {name + '_file'!r}) in [controller_files] and in controllers")
    for name in controllers:
        if name not in known and name not in given:
            raise ConfigError(f"{where}: unknown controller {name!r}; registered are {', '.join(known)} "
                              f"(a plug-in registers more through the {ENTRY_POINTS!r} entry points; a saved "
                              "controller file is named in [controller_files]"
                              + (f", as {', '.join(map(repr, given))} are" if given else "") + ")")


def learned(controllers: Sequence[str], files: Files = ()) -> tuple[str, ...]:
    """Those of ``controllers`` trained on the recorded examples, in their order (never a saved one of ``files``)."""
    given = _files(files)
    return tuple(name for name in controllers if name not in given and entry(name).learned)


def untrained() -> tuple[str, ...]:
    """Registered controllers built without a training set (``rule``, ``random``): what a command may name
    besides a weights file."""
    return tuple(name for name in names() if not entry(name).learned)
