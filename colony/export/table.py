"""A recording as a tidy table: one row per robot per step, one named column per value.

Columns, in order: ``robot``, ``step``, ``valid``, ``obs_0`` ... ``obs_6`` (range readings,
world units; NaN where not valid), ``left``, ``right`` (wheel speeds, world units per second),
then those the recording holds of ``reward`` (world units), ``x``, ``y``, ``heading`` (pose
the readings were sensed at; world units, radians) and ``odometry_left_mm``,
``odometry_right_mm`` (wheel travel since the robot's boot), ``time`` (host clock, s since the Unix
epoch) and ``link_status`` ... (the link's view: :data:`~colony.logs.link_view.LINK_FIELDS`). Parquet keeps the recording's
metadata as JSON under the schema key ``colony``; CSV gets it beside it in ``OUT.json``. Parquet needs
pyarrow (the ``export`` extra); CSV is written with the standard library.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np

from colony.errors import MissingExtraError, install_hint
from colony.learning.dataset import Dataset
from colony.logs.link_view import LINK_FIELDS

__all__ = ["metadata_text", "require_pyarrow", "tidy_columns", "write_csv", "write_parquet"]

_SPLIT = {"pose": ("x", "y", "heading"), "odometry": ("odometry_left_mm", "odometry_right_mm"),
          "link": tuple(f"link_{name}" for name in LINK_FIELDS)}


def tidy_columns(dataset: Dataset) -> dict[str, np.ndarray]:
    """Every column of the tidy table by name, each (R,) in the recording's row order."""
    columns: dict[str, np.ndarray] = {
        "robot": dataset.robot, "step": dataset.step, "valid": dataset.valid,
    }
    for k in range(dataset.observations.shape[1]):
        columns[f"obs_{k}"] = dataset.observations[:, k]
    columns["left"], columns["right"] = dataset.actions[:, 0], dataset.actions[:, 1]
    for name in dataset.columns:
        values = dataset.column(name)
        if values is None:  # dataset.columns lists only the columns it holds
            continue
        if name in _SPLIT:
            for k, label in enumerate(_SPLIT[name]):
                columns[label] = values[:, k]
        else:
            columns[name] = values
    return columns


def require_pyarrow() -> None:
    """Refuse a table export unless pyarrow imports."""
    try:
        import pyarrow  # noqa: F401
    except ImportError as err:
        raise MissingExtraError(f"exporting a recording needs pyarrow: {install_hint('export')} ({err})") from err


def write_parquet(dataset: Dataset, path: str | os.PathLike[str]) -> Path:
    """Write the tidy table as Parquet (``pandas.read_parquet`` reads it); metadata under the key ``colony``."""
    require_pyarrow()
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.table(tidy_columns(dataset))
    pq.write_table(table.replace_schema_metadata({"colony": json.dumps(dict(dataset.metadata), sort_keys=True)}), path)
    return Path(path)


def write_csv(dataset: Dataset, path: str | os.PathLike[str]) -> Path:
    """Write the tidy table as CSV with a header line (``pandas.read_csv`` reads it); see :func:`metadata_text`.

    Needs nothing beyond numpy: each value is written as numpy prints it, the shortest text that reads
    back as the same value of its dtype (float32 columns as float32), ``nan`` where missing.
    """
    columns = tidy_columns(dataset)
    rows = len(dataset)
    with open(path, "w", newline="") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(columns)
        for start in range(0, rows, _CSV_CHUNK_ROWS):
            text = [values[start:start + _CSV_CHUNK_ROWS].astype(str) for values in columns.values()]
            writer.writerows(zip(*text))
    return Path(path)


_CSV_CHUNK_ROWS = 1 << 16
"""Rows turned into text at a time: the text of a chunk, not of the whole recording, is held."""


def metadata_text(dataset: Dataset) -> str:
    """The recording's metadata as JSON text: what a CSV export writes beside the table (``OUT.json``)."""
    return json.dumps(dict(dataset.metadata), indent=1, sort_keys=True) + "\n"
