"""A deep policy as a controller: any stack of dense layers and activations, in NumPy, saved without pickle.

:class:`PolicyController` is what the PPO learner (:mod:`colony.rl.ppo`) produces and what any
other trained network can be written as: ``(W, b)`` per layer, an activation after each, the
output clipped to the wheels' limit. :meth:`PolicyController.save` writes it as an ``.npz``
that :meth:`PolicyController.load` reads through :mod:`colony.npz` (every header checked, no pickle).

File format ``colony.policy``, version 1:

================  ======  ============  ===============================================
key               dtype   shape         meaning
================  ======  ============  ===============================================
``format``        str     ()            always ``"colony.policy"``
``version``       int     ()            format version, 1
``architecture``  uint8   (B,)          UTF-8 JSON: ``{"activations": [...], "limit": L}``
``weight_K``      float   (out, in)     layer K's weights, as PyTorch stores them
``bias_K``        float   (out,)        layer K's bias
================  ======  ============  ===============================================

Layers ``K = 0 .. len(activations) - 1``; layer 0 takes the (S,) range readings as they are
(world units), the last gives the (2,) wheel speeds ``left, right`` before clipping to ``L``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from colony import validate
from colony.control.controllers import check_observations
from colony.control.weights_file import MAX_ABS_VALUE
from colony.errors import ConfigError, ControllerFileError, OutputError
from colony.files import atomic_output
from colony.npz import Archive, read_archive

__all__ = ["ACTIVATIONS", "FILE_FORMAT", "FILE_KEYS", "FILE_VERSION", "MAX_LAYERS", "PolicyController"]

FILE_FORMAT = "colony.policy"
FILE_VERSION = 1
MAX_LAYERS = 32
"""Most layers a policy file may hold."""
_MAX_ARCHITECTURE_BYTES = 1 << 16


def _leaky_relu(x: NDArray[np.float32]) -> NDArray[np.float32]:
    return np.where(x > 0, x, np.float32(0.01) * x)


def _elu(x: NDArray[np.float32]) -> NDArray[np.float32]:
    return np.where(x > 0, x, np.expm1(np.minimum(x, 0)))


def _sigmoid(x: NDArray[np.float32]) -> NDArray[np.float32]:
    return np.float32(0.5) * (np.tanh(np.float32(0.5) * x) + np.float32(1))


ACTIVATIONS: dict[str, Callable[[NDArray[np.float32]], NDArray[np.float32]]] = {
    "identity": lambda x: x,
    "tanh": np.tanh,
    "relu": lambda x: np.maximum(x, np.float32(0)),
    "leaky_relu": _leaky_relu,
    "elu": _elu,
    "sigmoid": _sigmoid,
    "silu": lambda x: x * _sigmoid(x),
}
"""What may follow a layer, by name (PyTorch's ``nn.Tanh``, ``nn.ReLU``, ``nn.LeakyReLU()``, ``nn.ELU()``, ...)."""

_KEYS = frozenset({"format", "version", "architecture"})
_LAYER_KEYS = frozenset(f"{kind}_{k}" for k in range(MAX_LAYERS) for kind in ("weight", "bias"))
FILE_KEYS = _KEYS | _LAYER_KEYS
"""Every member a policy file may hold."""


class PolicyController:
    """A stack of dense layers in NumPy: ``x = act_k(x W_k^T + b_k)``, the last output clipped to the limit.

    Args:
        layers: ``[(W, b), ...]``, ``W`` (out, in) as PyTorch stores it, ``b`` (out,); layer 0
            takes the range readings, the last gives two wheel speeds.
        limit: the wheels' speed limit, world units per second (> 0); actions are clipped to it.
        activations: one name of :data:`ACTIVATIONS` per layer; default ``tanh`` after every layer
            but the last, ``identity`` after it (SB3's ``MlpPolicy`` mean).

    Raises:
        ConfigError: no layer, shapes that do not chain or do not end in 2 outputs, values not finite
            or beyond ``MAX_ABS_VALUE``, an unknown activation, or a limit that is not > 0.
    """

    def __init__(self, layers: Sequence[tuple[Any, Any]], limit: float,
                 activations: Sequence[str] | None = None) -> None:
        self.layers = [(np.asarray(w, np.float32), np.asarray(b, np.float32)) for w, b in layers]
        self.limit = validate.real(limit, "PolicyController.limit", above=0)
        if not self.layers or len(self.layers) > MAX_LAYERS:
            raise ConfigError(f"PolicyController needs 1 to {MAX_LAYERS} layers, got {len(self.layers)}")
        if activations is None:
            activations = ["tanh"] * (len(self.layers) - 1) + ["identity"]
        self.activations = [str(a) for a in activations]
        if len(self.activations) != len(self.layers):
            raise ConfigError(f"PolicyController has {len(self.layers)} layers but {len(self.activations)} activations")
        unknown = sorted(set(self.activations) - set(ACTIVATIONS))
        if unknown:
            raise ConfigError(f"unknown activation(s) {unknown}; known are {sorted(ACTIVATIONS)}")
        width = None
        for k, (w, b) in enumerate(self.layers):
            if w.ndim != 2 or b.shape != (w.shape[0],) or (width is not None and w.shape[1] != width):
                raise ConfigError(f"layer {k}: weight {w.shape} and bias {b.shape} must be (out, in) and (out,)"
                                  + (f" with in = {width}, the previous layer's out" if width is not None else ""))
            for name, value in (("weight", w), ("bias", b)):
                if not np.all(np.isfinite(value)) or float(np.max(np.abs(value), initial=0.0)) > MAX_ABS_VALUE:
                    raise ConfigError(f"layer {k}'s {name} holds values that are not finite or beyond "
                                      f"{MAX_ABS_VALUE:g}")
            width = w.shape[0]
        if width != 2:
            raise ConfigError(f"the last layer must give 2 wheel speeds (left, right), it gives {width}")
        self._functions = [ACTIVATIONS[a] for a in self.activations]

    @property
    def num_inputs(self) -> int:
        """S, the range readings the first layer takes."""
        return int(self.layers[0][0].shape[1])

    def act(self, observations: np.ndarray) -> np.ndarray:
        """(N, S) range readings -> (N, 2) float32 wheel speeds ``left, right``, clipped to the limit."""
        x = check_observations(observations, self.num_inputs)
        for (w, b), function in zip(self.layers, self._functions):
            x = function(x @ w.T + b)
        return np.clip(x, -self.limit, self.limit).astype(np.float32, copy=False)

    def params(self) -> dict[str, Any]:
        """The layers as plain lists (JSON), as a recording's metadata keeps a controller's parameters."""
        return {"layers": [[w.tolist(), b.tolist()] for w, b in self.layers], "limit": self.limit,
                "activations": list(self.activations)}

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the policy to ``path`` as a portable ``.npz`` (no pickle), exactly at ``path``, whole or not at all.

        Raises:
            ControllerFileError: ``path`` cannot be written (missing folder, a folder, no permission).
        """
        def fail(problem: str) -> ControllerFileError:
            return ControllerFileError(f"cannot write controller file {os.fspath(path)}: {problem}")

        if os.path.isdir(path):
            raise fail("it is a folder")
        architecture = json.dumps({"activations": self.activations, "limit": self.limit}).encode()
        arrays: dict[str, np.ndarray] = {}
        for k, (w, b) in enumerate(self.layers):
            arrays[f"weight_{k}"], arrays[f"bias_{k}"] = w, b
        try:
            with atomic_output(path) as aside, open(aside, "wb") as fh:
                arrays.update(format=np.array(FILE_FORMAT), version=np.array(FILE_VERSION, dtype=np.int64),
                              architecture=np.frombuffer(architecture, dtype=np.uint8))
                np.savez(fh, **arrays)  # type: ignore[arg-type]  # numpy's stub reads **arrays as allow_pickle
        except OutputError as err:
            cause = err.__cause__ if isinstance(err.__cause__, OSError) else err
            raise fail(str(cause.strerror or cause)) from err

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> PolicyController:
        """Read a policy written by :meth:`save`, checking every key, header, shape and value.

        Raises:
            ControllerFileError: anything wrong with the file (the message names it and the problem).
        """
        name = os.fspath(path)

        def fail(problem: str) -> ControllerFileError:
            return ControllerFileError(f"{name}: {problem}")

        def members(archive: Archive) -> PolicyController:
            fmt = archive.array("format", "U", ())
            if str(fmt) != FILE_FORMAT:
                raise fail(f"format must be {FILE_FORMAT!r}, got {str(fmt)!r}")
            version = archive.array("version", "iu", ())
            if int(version) != FILE_VERSION:
                raise fail(f"unsupported format version {int(version)}; this colony reads version {FILE_VERSION}")
            text = archive.array("architecture", "u", None, most=_MAX_ARCHITECTURE_BYTES).tobytes()
            try:
                architecture = json.loads(text.decode())
                activations = [str(a) for a in architecture["activations"]]
                limit = float(architecture["limit"])
            except (ValueError, KeyError, TypeError) as err:
                raise fail(f"architecture is not the JSON {{'activations': [...], 'limit': L}}: {err}") from None
            if not 1 <= len(activations) <= MAX_LAYERS:
                raise fail(f"architecture names {len(activations)} layers; a policy has 1 to {MAX_LAYERS}")
            expected = {f"{kind}_{k}" for k in range(len(activations)) for kind in ("weight", "bias")}
            present = {key for key in _LAYER_KEYS if archive.has(key)}
            if present != expected:
                raise fail(f"layer members {sorted(present)} do not match the {len(activations)} layers "
                           f"of its architecture")
            layers = []
            for k in range(len(activations)):
                w = archive.array(f"weight_{k}", "f", archive.shape(f"weight_{k}"))
                b = archive.array(f"bias_{k}", "f", archive.shape(f"bias_{k}"))
                layers.append((w, b))
            try:
                return cls(layers, limit, activations)
            except ConfigError as err:
                raise fail(str(err)) from None

        return read_archive(name, fail, members, keys=_KEYS, optional=_LAYER_KEYS,
                            kind=f"{FILE_FORMAT} (PolicyController.save)")
