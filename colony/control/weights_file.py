"""The MLP controller's weights file: a portable ``.npz`` written and read without pickle.

Format version 1:

==================  ==========  =================  ==========================================
key                 dtype       shape              meaning
==================  ==========  =================  ==========================================
``format``          str         ()                 always ``"colony.mlp"``
``version``         int         ()                 format version, 1
``layer_sizes``     int         (3,)               ``(I, H, M)``
``bias``            bool        ()                 whether the weight matrices carry a bias row
``hidden_weights``  float       (I + bias, H)      input-to-hidden weights
``output_weights``  float       (H + bias, M)      hidden-to-output weights
``input_scale``     float       (I,)               factor applied to raw observations, > 0
``output_scale``    float       (M,)               factor applied to network outputs, > 0
``period_s``        float       ()                 optional: the control period the network was
                                                   trained at, s (absent: the simulator's 0.1 s)
==================  ==========  =================  ==========================================
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from colony import validate
from colony.errors import ConfigError, ControllerFileError, OutputError
from colony.files import atomic_output
from colony.memory import check_memory
from colony.npz import Archive, read_archive

__all__ = ["DEFAULT_PERIOD_S", "FILE_FORMAT", "FILE_KEYS", "FILE_VERSION", "MAX_ABS_VALUE", "Weights", "read", "write"]

FILE_FORMAT = "colony.mlp"
FILE_VERSION = 1

MAX_ABS_VALUE = 1e6
"""Largest magnitude a weight or scale in a file may have. Trained networks stay within a few
hundred; at 1e6 every hidden unit is saturated for any reading, and values such as 1e300 make
``act()`` overflow to inf, so larger values mean a damaged file, not a network."""

DEFAULT_PERIOD_S = 0.1
"""The period of a file that does not say: the simulator's step (``RobotSpec.dt``), where every network
without one was trained."""

_RECORDING_MAGIC = b"COLONYDS"
"""How a ``.cds`` recording starts (colony.learning.dataset), named in the error for a mix-up."""

FILE_KEYS = frozenset(
    {"format", "version", "layer_sizes", "bias", "hidden_weights", "output_weights", "input_scale", "output_scale"}
)


@dataclass(frozen=True, slots=True)
class Weights:
    """The checked contents of a weights file."""

    bias: bool
    hidden_weights: NDArray[np.float64]
    output_weights: NDArray[np.float64]
    input_scale: NDArray[np.float64]
    output_scale: NDArray[np.float64]
    period_s: float = DEFAULT_PERIOD_S


def write(
    path: str | os.PathLike[str],
    *,
    bias: bool,
    hidden_weights: NDArray[np.float64],
    output_weights: NDArray[np.float64],
    input_scale: NDArray[np.float64],
    output_scale: NDArray[np.float64],
    period_s: float = DEFAULT_PERIOD_S,
) -> None:
    """Write a weights file exactly at ``path`` (no suffix added), whole: written aside and renamed over it.

    Raises:
        ControllerFileError: ``path`` cannot be written (missing folder, a directory, no permission),
            or a value is not finite or beyond ``MAX_ABS_VALUE`` (nothing is written then).
    """
    layer_sizes = [hidden_weights.shape[0] - int(bias), hidden_weights.shape[1], output_weights.shape[1]]

    def fail(problem: str) -> ControllerFileError:
        return ControllerFileError(f"cannot write controller file {os.fspath(path)}: {problem}")

    for key, value in (("hidden_weights", hidden_weights), ("output_weights", output_weights),
                       ("input_scale", input_scale), ("output_scale", output_scale)):
        _check_values(key, np.asarray(value, dtype=np.float64), fail)  # never write what read() refuses
    if not (math.isfinite(period_s) and 0 < period_s <= 3600):
        raise fail(f"period_s must be a control period in s, 0 < period_s <= 3600, got {period_s!r}")
    if os.path.isdir(path):
        raise fail("it is a folder")
    try:
        with atomic_output(path) as aside, open(aside, "wb") as fh:
            np.savez(
                fh,
                format=np.array(FILE_FORMAT),
                version=np.array(FILE_VERSION, dtype=np.int64),
                layer_sizes=np.array(layer_sizes, dtype=np.int64),
                bias=np.array(bias),
                hidden_weights=hidden_weights,
                output_weights=output_weights,
                input_scale=input_scale,
                output_scale=output_scale,
                period_s=np.array(float(period_s)),
            )
    except OutputError as err:
        cause = err.__cause__ if isinstance(err.__cause__, OSError) else err
        raise fail(str(cause.strerror or cause)) from err


def read(path: str | os.PathLike[str]) -> Weights:
    """Read a weights file, checking every member's name, dtype, shape and values.

    Names, zip flags and every member's ``.npy`` header (shape and dtype) are checked before
    any data is read, and the data they declare is bounded by the machine's memory and by
    :data:`colony.npz.INFLATION` times the file's size, so a damaged or hostile file (a
    compression bomb included) costs no more than a small multiple of the file itself.

    Raises:
        ControllerFileError: the file is unreadable, a recording, not an ``.npz``, encrypted or
            compressed other than by deflate, of another format or version, has missing,
            unknown or non-``.npy`` members, pickled objects, bad shapes, declares more data
            than the bound, or has values that are not finite or exceed ``MAX_ABS_VALUE``.
    """
    name = os.fspath(path)

    def fail(problem: str) -> ControllerFileError:
        return ControllerFileError(f"{name}: {problem}")

    try:
        with validate.regular_file(name, "controller file", error=ControllerFileError) as fh:
            head = fh.read(8)
    except ControllerFileError as err:
        raise fail(str(err)) from None
    except OSError as err:
        raise fail(f"cannot read controller file: {err.strerror or err}") from err
    if head == _RECORDING_MAGIC:
        raise ControllerFileError(
            f"{name} is a recording (.cds), not a weights file (.npz); train weights from it with "
            f"`colony train {name} --out net.npz`"
        )
    if head.startswith(np.lib.format.MAGIC_PREFIX):
        raise fail("not an .npz archive (a single .npy array?); save controllers with MLPController.save")
    return read_archive(name, fail, lambda archive: _read_members(archive, fail), keys=FILE_KEYS,
                        optional=("period_s",), kind=f"{FILE_FORMAT} (MLPController.save)")


def _read_members(members: Archive, fail: Callable[[str], ControllerFileError]) -> Weights:
    fmt = members.array("format", "U", ())
    if str(fmt) != FILE_FORMAT:
        raise fail(f"format must be {FILE_FORMAT!r}, got {fmt!r}")
    version = _scalar(members.array("version", "iu", None), "iu", "version", fail)
    if version != FILE_VERSION:
        raise fail(f"unsupported format version {version}; this colony reads version {FILE_VERSION}")
    bias = bool(_scalar(members.array("bias", "b", None), "b", "bias", fail))

    sizes = members.array("layer_sizes", "iu", None)
    if sizes.shape != (3,) or np.any(sizes < 1):
        raise fail(f"layer_sizes must be 3 integers >= 1, got {sizes.dtype} {sizes.tolist()}")
    n_in, n_hid, n_out = (int(s) for s in sizes)
    extra = int(bias)
    expected = {
        "hidden_weights": (n_in + extra, n_hid),
        "output_weights": (n_hid + extra, n_out),
        "input_scale": (n_in,),
        "output_scale": (n_out,),
    }
    try:
        check_memory(8 * sum(math.prod(shape) for shape in expected.values()),
                     f"a {n_in}-{n_hid}-{n_out} network")
    except ConfigError as err:
        raise fail(str(err)) from None
    arrays: dict[str, NDArray[np.float64]] = {}
    for key, shape in expected.items():
        value = members.array(key, "f", shape).astype(np.float64)
        _check_values(key, value, fail)
        arrays[key] = value
    period_s = DEFAULT_PERIOD_S
    if members.has("period_s"):
        period_s = float(_scalar(members.array("period_s", "f", None), "f", "period_s", fail))
        if not (math.isfinite(period_s) and 0 < period_s <= 3600):
            raise fail(f"period_s must be a control period in s, 0 < period_s <= 3600, got {period_s!r}")
    return Weights(bias=bias, period_s=period_s, **arrays)


def _check_values(key: str, value: NDArray[np.float64], fail: Callable[[str], ControllerFileError]) -> None:
    """Refuse NaN, infinite or absurdly large weights and scales that are not > 0."""
    if not np.all(np.isfinite(value)):
        raise fail(f"{key} contains NaN or infinite values")
    largest = float(np.max(np.abs(value), initial=0.0))
    if largest > MAX_ABS_VALUE:
        raise fail(f"{key} holds a value of magnitude {largest:g}, beyond the {MAX_ABS_VALUE:g} a weights "
                   "file may hold; the file is damaged or not a trained network")
    if key.endswith("_scale") and np.any(value <= 0):
        raise fail(f"{key} must be > 0, got {value.tolist()}")


def _scalar(value: NDArray[Any], kinds: str, key: str, fail: Callable[[str], ControllerFileError]) -> Any:
    """The Python value of a 0-d array whose dtype kind is in ``kinds``."""
    if value.shape != () or value.dtype.kind not in kinds:
        raise fail(f"{key} must be a scalar of kind {kinds!r}, got dtype {value.dtype} shape {value.shape}")
    return value.item()
