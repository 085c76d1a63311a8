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
==================  ==========  =================  ==========================================
"""

from __future__ import annotations

import os
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from colony.errors import ControllerFileError

__all__ = ["FILE_FORMAT", "FILE_VERSION", "Weights", "read", "write"]

FILE_FORMAT = "colony.mlp"
FILE_VERSION = 1

_FILE_KEYS = frozenset(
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


def write(
    path: str | os.PathLike[str],
    *,
    bias: bool,
    hidden_weights: NDArray[np.float64],
    output_weights: NDArray[np.float64],
    input_scale: NDArray[np.float64],
    output_scale: NDArray[np.float64],
) -> None:
    """Write a weights file exactly at ``path``.

    Raises:
        ControllerFileError: ``path`` cannot be written (missing folder, a directory, no permission).
    """
    layer_sizes = [hidden_weights.shape[0] - int(bias), hidden_weights.shape[1], output_weights.shape[1]]
    try:
        fh = open(path, "wb")
    except OSError as err:
        raise ControllerFileError(f"cannot write controller file {os.fspath(path)}: {err.strerror or err}") from err
    with fh:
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
        )


def read(path: str | os.PathLike[str]) -> Weights:
    """Read a weights file, checking every key, dtype, shape and value.

    Raises:
        ControllerFileError: the file is unreadable, not an ``.npz``, of another format or
            version, has missing or unknown keys, pickled objects, or bad shapes or values.
    """
    arrays = _read_npz(path)

    def fail(problem: str) -> ControllerFileError:
        return ControllerFileError(f"{os.fspath(path)}: {problem}")

    missing = sorted(_FILE_KEYS - arrays.keys())
    if missing:
        raise fail(f"missing key(s) {missing}; not a {FILE_FORMAT} file written by MLPController.save")
    unknown = sorted(arrays.keys() - _FILE_KEYS)
    if unknown:
        raise fail(f"unknown key(s) {unknown}")

    fmt = arrays["format"]
    if fmt.dtype.kind != "U" or fmt.shape != () or str(fmt) != FILE_FORMAT:
        raise fail(f"format must be {FILE_FORMAT!r}, got {fmt!r}")
    version = _scalar(arrays["version"], "i", "version", fail)
    if version != FILE_VERSION:
        raise fail(f"unsupported format version {version}; this colony reads version {FILE_VERSION}")
    bias = bool(_scalar(arrays["bias"], "b", "bias", fail))

    sizes = arrays["layer_sizes"]
    if sizes.dtype.kind not in "iu" or sizes.shape != (3,) or np.any(sizes < 1):
        raise fail(f"layer_sizes must be 3 integers >= 1, got {sizes.dtype} {sizes.tolist()}")
    n_in, n_hid, n_out = (int(s) for s in sizes)
    extra = int(bias)
    expected = {
        "hidden_weights": (n_in + extra, n_hid),
        "output_weights": (n_hid + extra, n_out),
        "input_scale": (n_in,),
        "output_scale": (n_out,),
    }
    for key, shape in expected.items():
        value = arrays[key]
        if value.dtype.kind != "f":
            raise fail(f"{key} must be a float array, got dtype {value.dtype}")
        if value.shape != shape:
            raise fail(f"{key} must have shape {shape} for layer_sizes {[n_in, n_hid, n_out]}, got {value.shape}")
        if not np.all(np.isfinite(value)):
            raise fail(f"{key} contains NaN or infinite values")
    for key in ("input_scale", "output_scale"):
        if np.any(arrays[key] <= 0):
            raise fail(f"{key} must be > 0, got {arrays[key].tolist()}")
    return Weights(
        bias=bias,
        hidden_weights=arrays["hidden_weights"],
        output_weights=arrays["output_weights"],
        input_scale=arrays["input_scale"],
        output_scale=arrays["output_scale"],
    )


def _read_npz(path: str | os.PathLike[str]) -> dict[str, NDArray[Any]]:
    """Every array of an ``.npz`` file, read without pickle; errors become ControllerFileError."""
    name = os.fspath(path)
    try:
        loaded = np.load(name, allow_pickle=False)
        if not isinstance(loaded, np.lib.npyio.NpzFile):
            raise ControllerFileError(f"{name}: not an .npz archive (a single .npy array?)")
        with loaded as npz:
            return {key: npz[key] for key in npz.files}
    except ControllerFileError:
        raise
    except OSError as err:
        raise ControllerFileError(f"{name}: cannot read controller file: {err}") from err
    except (ValueError, zipfile.BadZipFile, EOFError, zlib.error, KeyError, NotImplementedError) as err:
        # numpy raises ValueError for object arrays when pickle is disallowed, and for garbage;
        # zlib.error is a damaged compressed member, NotImplementedError an unsupported compression.
        raise ControllerFileError(f"{name}: not a valid controller .npz file: {err}") from err


def _scalar(value: NDArray[Any], kinds: str, key: str, fail: Callable[[str], ControllerFileError]) -> Any:
    """The Python value of a 0-d array whose dtype kind is in ``kinds``."""
    if value.shape != () or value.dtype.kind not in kinds:
        raise fail(f"{key} must be a scalar of kind {kinds!r}, got dtype {value.dtype} shape {value.shape}")
    return value.item()
