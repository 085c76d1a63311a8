"""Recorded rows in memory: :class:`Dataset`, and the packed layout of one row (:func:`row_dtype`).

The file format that stores them, chunked and checksummed, is :mod:`colony.learning.dataset`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from colony.errors import DatasetError
from colony.logs.link_view import LINK_FIELDS

__all__ = ["COLUMNS", "LINK_FIELDS", "Dataset", "row_dtype", "columns_of"]


COLUMNS: dict[str, tuple[int, ...]] = {
    "reward": (), "pose": (3,), "odometry": (2,), "time": (), "link": (len(LINK_FIELDS),),
}
"""Optional float64 columns by name and per-row shape, in file order:
``reward`` the step's reward (the simulator's: path length travelled, world units);
``pose`` (3,) ``x, y, heading`` when the observation was sensed (world units, radians; simulation);
``odometry`` (2,) ``left, right`` wheel travel since the robot's boot, mm (robots);
``time`` the host's clock when the cycle's commands went out, s since the Unix epoch (robots; format 4);
``link`` (:data:`LINK_FIELDS`,) the link's view of the robot after the cycle (robots; format 4)."""

def row_dtype(num_sensors: int, num_actions: int, columns: Sequence[str] = ()) -> np.dtype:
    """The packed structured dtype of one recorded row, with the optional ``columns`` (names in :data:`COLUMNS`)."""
    return np.dtype(
        [
            ("robot", "<u4"),
            ("step", "<u4"),
            ("valid", "u1"),
            ("observations", "<f4", (num_sensors,)),
            ("actions", "<f4", (num_actions,)),
        ]
        + [(name, "<f8", COLUMNS[name]) for name in COLUMNS if name in columns]
    )


def columns_of(metadata: Mapping[str, Any]) -> tuple[str, ...]:
    """The optional columns ``metadata`` declares, in file order; refuses an unknown one."""
    names = metadata.get("columns", [])
    if isinstance(names, str) or not isinstance(names, Sequence) or any(n not in COLUMNS for n in names):
        raise DatasetError(f"dataset columns must be a list of names among {list(COLUMNS)}; got {names!r}")
    return tuple(name for name in COLUMNS if name in names)


@dataclass(frozen=True, slots=True, eq=False)
class Dataset:
    """Recorded rows with their metadata.

    Attributes:
        observations: (R, S) float32 sensor vectors, world units; NaN where not valid.
        actions: (R, 2) float32 wheel speeds (left, right), world units per second.
        robot: (R,) int64 robot id, as written (u32 in the file): the simulator numbers its
            robots 0..n-1, a hardware recording stores each robot's bus id.
        step: (R,) int64 step index.
        valid: (R,) bool, False where the reading was missing or stale.
        metadata: world, seed, controller and parameters, source ("sim"/"hardware"), ...
        rewards: (R,) float64 reward of the step, or None where not recorded (see :data:`COLUMNS`).
        poses: (R, 3) float64 pose the observation was sensed at (simulation), or None.
        odometry: (R, 2) float64 wheel travel since boot, mm (robots), or None.
        times: (R,) float64 host time of the row's cycle, s since the Unix epoch (robots), or None.
        link: (R, len(LINK_FIELDS)) float64 link status, health and counters (robots), or None.
    """

    observations: np.ndarray
    actions: np.ndarray
    robot: np.ndarray
    step: np.ndarray
    valid: np.ndarray
    metadata: Mapping[str, Any] = field(default_factory=dict)
    rewards: np.ndarray | None = None
    poses: np.ndarray | None = None
    odometry: np.ndarray | None = None
    times: np.ndarray | None = None
    link: np.ndarray | None = None

    def __post_init__(self) -> None:
        rows = len(self.observations)
        for name in ("actions", "robot", "step", "valid", "rewards", "poses", "odometry", "times", "link"):
            if getattr(self, name) is not None and len(getattr(self, name)) != rows:
                raise DatasetError(
                    f"dataset column {name!r} has {len(getattr(self, name))} rows, observations has {rows}"
                )

    def __len__(self) -> int:
        return len(self.observations)

    def column(self, name: str) -> np.ndarray | None:
        """The optional column ``name`` of :data:`COLUMNS` (``reward`` is :attr:`rewards`), or None."""
        return {"reward": self.rewards, "pose": self.poses, "odometry": self.odometry, "time": self.times,
                "link": self.link}[name]

    @property
    def columns(self) -> tuple[str, ...]:
        """The optional columns this dataset holds, in file order."""
        return tuple(name for name in COLUMNS if self.column(name) is not None)

    @property
    def X(self) -> np.ndarray:  # noqa: N802 - the paper's name for the inputs
        """The paper's X: the observations."""
        return self.observations

    @property
    def Y(self) -> np.ndarray:  # noqa: N802 - the paper's name for the outputs
        """The paper's Y: the actions."""
        return self.actions

    def training_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(observations, actions) of the valid rows only, ready for training."""
        keep = self.valid & np.isfinite(self.observations).all(axis=1) & np.isfinite(self.actions).all(axis=1)
        return self.observations[keep], self.actions[keep]

    @staticmethod
    def concatenate(datasets: Sequence[Dataset]) -> Dataset:
        """Join recordings with the same sensor and actuator counts; metadata lists the parts.

        An optional column that some parts hold is kept, NaN in the rows of the parts without it.
        """
        if not datasets:
            raise DatasetError("no datasets to concatenate")
        widths = {(d.observations.shape[1], d.actions.shape[1]) for d in datasets}
        if len(widths) > 1:
            raise DatasetError(f"cannot concatenate recordings of different widths (sensors, actions): {sorted(widths)}")
        sources = {d.metadata.get("source") for d in datasets}
        (num_sensors, num_actions), = widths
        kept = {name for d in datasets for name in d.columns}

        def joined(name: str) -> np.ndarray | None:
            if name not in kept:
                return None
            return np.concatenate([
                d.column(name) if d.column(name) is not None else np.full((len(d), *COLUMNS[name]), np.nan)
                for d in datasets
            ])

        return Dataset(
            observations=np.concatenate([d.observations for d in datasets]),
            actions=np.concatenate([d.actions for d in datasets]),
            robot=np.concatenate([d.robot for d in datasets]),
            step=np.concatenate([d.step for d in datasets]),
            valid=np.concatenate([d.valid for d in datasets]),
            metadata={
                "source": sources.pop() if len(sources) == 1 else "mixed",
                "num_sensors": num_sensors,
                "num_actions": num_actions,
                "parts": [dict(d.metadata) for d in datasets],
                "part_rows": [len(d) for d in datasets],
                **({"columns": [name for name in COLUMNS if name in kept]} if kept else {}),
            },
            rewards=joined("reward"),
            poses=joined("pose"),
            odometry=joined("odometry"),
            times=joined("time"),
            link=joined("link"),
        )
