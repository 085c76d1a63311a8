"""The evolved neural controller: a fully connected one-hidden-layer perceptron (paper Fig. 3).

Shapes and units (the package glossary):

* observations: ``(N, n_inputs)`` float32 range readings, cells, in ``[0, max_range]``;
* actions: ``(N, n_outputs)`` float32 wheel speeds, cells/s, ``(left, right)``.

The network, with ``I`` inputs, ``H`` hidden units and ``M`` outputs::

    x = observations * input_scale          (N, I)   scaled inputs, in [0, 1] by default
    u = [x, 1] @ hidden_weights              (N, H)   eq. (3); the column of ones only if bias
    y = [sigmoid(u), 1] @ output_weights     (N, M)   linear outputs, scaled units
    actions = y * output_scale               (N, M)   cells/s

A bias is a weight from a constant input of 1, so with ``bias=True`` (the default)
``hidden_weights`` is ``(I + 1, H)`` and ``output_weights`` is ``(H + 1, M)``, the last row
of each holding the biases. ``bias=False`` gives exactly the paper's equation (3):
``(I, H)`` and ``(H, M)``, no biases.

The chromosome (eq. 4) is ``hidden_weights.ravel()`` followed by ``output_weights.ravel()``
(row-major): ``wh_11 .. wh_1H, .., wh_I1 .. wh_IH, [hidden biases], wo_11 .. wo_1M, ..,
wo_H1 .. wo_HM, [output biases]``.

Saved as a ``.npz`` weights file, read without pickle: see :mod:`colony.control.weights_file`.
"""

from __future__ import annotations

import hashlib
import os
from typing import Any

import math

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from colony import threads
from colony.control import twin, weights_file
from colony.control.weights_file import FILE_FORMAT, FILE_VERSION
from colony import validate
from colony.errors import ConfigError
from colony.sim.robot import RobotSpec

__all__ = [
    "pack_twin",
    "DEFAULT_MAX_RANGE",
    "DEFAULT_MAX_WHEEL_SPEED",
    "FILE_FORMAT",
    "FILE_VERSION",
    "MLPController",
]

DEFAULT_MAX_RANGE = RobotSpec().max_range
"""Sensor range, cells, behind the default ``input_scale`` (the robot's default ``max_range``)."""

DEFAULT_MAX_WHEEL_SPEED = RobotSpec().max_wheel_speed
"""Wheel speed, cells/s, behind the default ``output_scale`` (the robot's default limit)."""


def _scale_vector(value: ArrayLike, size: int, name: str) -> NDArray[np.float64]:
    """Broadcast a scalar or ``(size,)`` scale to a read-only ``(size,)`` float64 vector > 0."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{name} must be a number or an array of {size} numbers, got {value!r}") from err
    if array.ndim == 0:
        array = np.full(size, float(array))
    if array.shape != (size,):
        raise ConfigError(f"{name} must be a scalar or have shape ({size},), got shape {array.shape}")
    if not np.all(np.isfinite(array)) or np.any(array <= 0):
        raise ConfigError(f"{name} must be finite and > 0, got {array.tolist()}")
    array = array.copy()
    array.setflags(write=False)
    return array


def _weight_matrix(value: ArrayLike, name: str) -> NDArray[np.float64]:
    """A read-only finite 2-D float64 copy of a weight matrix."""
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{name} must be a 2-D array of numbers, got {value!r}") from err
    if array.ndim != 2 or 0 in array.shape:
        raise ConfigError(f"{name} must be a non-empty 2-D array, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ConfigError(f"{name} must be finite, got {np.count_nonzero(~np.isfinite(array))} NaN/inf values")
    array.setflags(write=False)
    return array


def _sigmoid(u: NDArray[np.float64]) -> NDArray[np.float64]:
    """Logistic function, computed without overflow warnings for large ``|u|``."""
    return 0.5 * (1.0 + np.tanh(0.5 * u))


class MLPController:
    """A batched one-hidden-layer perceptron mapping range readings to wheel speeds.

    Args:
        hidden_weights: ``(I + bias, H)`` input-to-hidden weights; with ``bias`` the last row
            holds the hidden biases.
        output_weights: ``(H + bias, M)`` hidden-to-output weights; with ``bias`` the last row
            holds the output biases.
        bias: whether both matrices carry a bias row (a weight from a constant input of 1).
        input_scale: scalar or ``(I,)`` factor on raw observations, 1/cells; default
            ``1 / DEFAULT_MAX_RANGE`` so inputs lie in ``[0, 1]``.
        output_scale: scalar or ``(M,)`` factor on network outputs, cells/s; default
            ``DEFAULT_MAX_WHEEL_SPEED``.
        period_s: the control period the network was trained at, s (default the simulator's step,
            0.1 s); saved in its weights file, so the robots run it at that period or say how to resample.

    Raises:
        ConfigError: shapes disagree, or a value is not finite, or a scale is not > 0.
    """

    __slots__ = ("_hidden_weights", "_output_weights", "_bias", "_input_scale", "_output_scale", "period_s")

    def __init__(
        self,
        hidden_weights: ArrayLike,
        output_weights: ArrayLike,
        *,
        bias: bool = True,
        input_scale: ArrayLike | None = None,
        output_scale: ArrayLike | None = None,
        period_s: float = weights_file.DEFAULT_PERIOD_S,
    ) -> None:
        self.period_s = validate.real(period_s, "period_s", above=0, high=3600)
        if not isinstance(bias, (bool, np.bool_)):
            raise ConfigError(f"bias must be True or False, got {bias!r}")
        wh = _weight_matrix(hidden_weights, "hidden_weights")
        wo = _weight_matrix(output_weights, "output_weights")
        extra = int(bool(bias))
        n_inputs, n_hidden = wh.shape[0] - extra, wh.shape[1]
        if n_inputs < 1:
            raise ConfigError(f"hidden_weights with bias={bool(bias)} needs at least {1 + extra} rows, got {wh.shape}")
        if wo.shape[0] != n_hidden + extra:
            raise ConfigError(
                f"output_weights must have {n_hidden + extra} rows ({n_hidden} hidden units"
                f"{' + bias' if extra else ''}), got shape {wo.shape}"
            )
        self._hidden_weights = wh
        self._output_weights = wo
        self._bias = bool(bias)
        self._input_scale = _scale_vector(
            1.0 / DEFAULT_MAX_RANGE if input_scale is None else input_scale, n_inputs, "input_scale"
        )
        self._output_scale = _scale_vector(
            DEFAULT_MAX_WHEEL_SPEED if output_scale is None else output_scale, wo.shape[1], "output_scale"
        )

    # ----------------------------------------------------------------- shape
    @property
    def n_inputs(self) -> int:
        """Number of inputs ``I`` (sensors)."""
        return self._input_scale.shape[0]

    @property
    def n_hidden(self) -> int:
        """Number of hidden units ``H``."""
        return self._hidden_weights.shape[1]

    @property
    def n_outputs(self) -> int:
        """Number of outputs ``M`` (actuators)."""
        return self._output_scale.shape[0]

    @property
    def bias(self) -> bool:
        """Whether the weight matrices carry a bias row."""
        return self._bias

    @property
    def n_weights(self) -> int:
        """Length of the chromosome: ``(I + bias) * H + (H + bias) * M``."""
        return self._hidden_weights.size + self._output_weights.size

    @property
    def hidden_weights(self) -> NDArray[np.float64]:
        """Read-only ``(I + bias, H)`` float64 input-to-hidden weights."""
        return self._hidden_weights

    @property
    def output_weights(self) -> NDArray[np.float64]:
        """Read-only ``(H + bias, M)`` float64 hidden-to-output weights."""
        return self._output_weights

    @property
    def input_scale(self) -> NDArray[np.float64]:
        """Read-only ``(I,)`` float64 factor on raw observations, 1/cells."""
        return self._input_scale

    @property
    def output_scale(self) -> NDArray[np.float64]:
        """Read-only ``(M,)`` float64 factor on network outputs, cells/s."""
        return self._output_scale

    @staticmethod
    def chromosome_length(n_inputs: int, n_hidden: int, n_outputs: int, bias: bool = True) -> int:
        """Number of weights of a network of this shape: ``(I + bias) * H + (H + bias) * M``."""
        extra = int(bool(bias))
        return (n_inputs + extra) * n_hidden + (n_hidden + extra) * n_outputs

    # --------------------------------------------------------------- control
    def act(self, observations: ArrayLike) -> NDArray[np.float32]:
        """Wheel speeds for a batch of sensor readings.

        Args:
            observations: ``(N, I)`` range readings, cells; any N, including 0.

        Returns:
            ``(N, M)`` float32 wheel speeds, cells/s.

        Raises:
            ConfigError: ``observations`` is not ``(N, I)``.
        """
        obs = np.asarray(observations, dtype=np.float64)
        if obs.ndim != 2 or obs.shape[1] != self.n_inputs:
            raise ConfigError(
                f"observations must have shape (N, {self.n_inputs}), got {obs.shape}"
                + ("; pass one robot as obs.reshape(1, -1)" if obs.ndim == 1 else "")
            )
        return (self.scaled_outputs(obs * self._input_scale) * self._output_scale).astype(np.float32)

    def scaled_outputs(self, inputs: NDArray[np.float64]) -> NDArray[np.float64]:
        """Network outputs in scaled units for already scaled inputs.

        Args:
            inputs: ``(N, I)`` float64 scaled inputs (``observations * input_scale``).

        Returns:
            ``(N, M)`` float64 outputs before ``output_scale``; the units training's error uses.
        """
        wh, wo = self._hidden_weights, self._output_weights
        with threads.one_blas_thread(len(inputs) * self.n_weights):
            if self._bias:
                hidden = _sigmoid(inputs @ wh[:-1] + wh[-1])
                return hidden @ wo[:-1] + wo[-1]
            return _sigmoid(inputs @ wh) @ wo

    def twin(self) -> twin.Twin:
        """The network compiled, for population loops (:mod:`colony.control.twin`)."""
        return twin.Twin(twin.compiled(_mlp_twin), pack_twin(self.to_chromosome(), self.n_hidden, self.bias, self.input_scale,
                                              self.output_scale), max(self.n_hidden, 1))

    # ------------------------------------------------------------ chromosome
    def to_chromosome(self) -> NDArray[np.float64]:
        """The weights as the paper's chromosome (eq. 4): a new ``(n_weights,)`` float64 vector."""
        return np.concatenate([self._hidden_weights.ravel(), self._output_weights.ravel()])

    @classmethod
    def from_chromosome(
        cls,
        chromosome: ArrayLike,
        *,
        n_inputs: int = 7,
        n_hidden: int = 10,
        n_outputs: int = 2,
        bias: bool = True,
        input_scale: ArrayLike | None = None,
        output_scale: ArrayLike | None = None,
    ) -> MLPController:
        """Build a controller from a chromosome laid out as :meth:`to_chromosome` makes it.

        Raises:
            ConfigError: the chromosome's length does not match the shape, or a size is < 1.
        """
        for name, value in (("n_inputs", n_inputs), ("n_hidden", n_hidden), ("n_outputs", n_outputs)):
            validate.integer(value, name, low=1)
        c = np.asarray(chromosome, dtype=np.float64)
        expected = cls.chromosome_length(n_inputs, n_hidden, n_outputs, bias)
        if c.shape != (expected,):
            raise ConfigError(
                f"chromosome for {n_inputs}-{n_hidden}-{n_outputs} (bias={bool(bias)}) needs shape "
                f"({expected},), got {c.shape}"
            )
        extra = int(bool(bias))
        split = (n_inputs + extra) * n_hidden
        return cls(
            c[:split].reshape(n_inputs + extra, n_hidden),
            c[split:].reshape(n_hidden + extra, n_outputs),
            bias=bias,
            input_scale=input_scale,
            output_scale=output_scale,
        )

    # ------------------------------------------------------------------ file
    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the controller to ``path`` as a portable ``.npz`` (no pickle), exactly at ``path``.

        Raises:
            ControllerFileError: ``path`` cannot be written (missing folder, a directory, no permission).
        """
        weights_file.write(
            path,
            bias=self._bias,
            hidden_weights=self._hidden_weights,
            output_weights=self._output_weights,
            input_scale=self._input_scale,
            output_scale=self._output_scale,
            period_s=self.period_s,
        )

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> MLPController:
        """Read a controller written by :meth:`save`, checking every key, dtype, shape and value.

        Raises:
            ControllerFileError: anything wrong with the file, down to a flipped bit or a
                hostile header (see :func:`colony.control.weights_file.read`); nothing else.
        """
        weights = weights_file.read(path)
        return cls(
            weights.hidden_weights,
            weights.output_weights,
            bias=weights.bias,
            input_scale=weights.input_scale,
            output_scale=weights.output_scale,
            period_s=weights.period_s,
        )

    def loss_and_gradient(
        self, chromosome: ArrayLike, inputs: ArrayLike, targets: ArrayLike
    ) -> tuple[float, NDArray[np.float64]]:
        """Training error (eq. 5) of ``chromosome`` in this network's shape, and its gradient.

        For gradient training (:mod:`colony.learning.gradient`): the error is the genetic
        training's, the mean over examples and outputs of the squared error in scaled units.

        Args:
            chromosome: ``(n_weights,)`` weights laid out as :meth:`to_chromosome`.
            inputs: ``(N, I)`` scaled inputs (``observations * input_scale``).
            targets: ``(N, M)`` scaled targets (``actions / output_scale``).

        Returns:
            ``(E, dE/dc)``: the error and its ``(n_weights,)`` float64 gradient, by backpropagation.

        Raises:
            ConfigError: a shape does not match this network.
        """
        c = np.asarray(chromosome, dtype=np.float64)
        if c.shape != (self.n_weights,):
            raise ConfigError(f"chromosome must have shape ({self.n_weights},) for {self!r}, got {c.shape}")
        x = np.asarray(inputs, dtype=np.float64)
        t = np.asarray(targets, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.n_inputs or t.shape != (len(x), self.n_outputs) or len(x) == 0:
            raise ConfigError(
                f"inputs and targets must have shapes (N, {self.n_inputs}) and (N, {self.n_outputs}) with "
                f"N >= 1, got {x.shape} and {t.shape}"
            )
        extra = int(self._bias)
        split = self._hidden_weights.size
        wh = c[:split].reshape(self._hidden_weights.shape)
        wo = c[split:].reshape(self._output_weights.shape)
        n_in, n_hid = self.n_inputs, self.n_hidden
        grad_wh = np.empty_like(wh)
        grad_wo = np.empty_like(wo)
        with threads.one_blas_thread(3 * len(x) * self.n_weights):
            hidden = _sigmoid(x @ wh[:n_in] + (wh[n_in] if extra else 0.0))
            residual = hidden @ wo[:n_hid] + (wo[n_hid] if extra else 0.0) - t
            d_out = (2.0 / residual.size) * residual  # dE/dy
            d_pre = (d_out @ wo[:n_hid].T) * hidden * (1.0 - hidden)  # dE/du, through the sigmoid
            grad_wh[:n_in] = x.T @ d_pre
            grad_wo[:n_hid] = hidden.T @ d_out
        if extra:
            grad_wh[n_in] = d_pre.sum(axis=0)
            grad_wo[n_hid] = d_out.sum(axis=0)
        error = float(np.mean(residual * residual))
        return error, np.concatenate([grad_wh.ravel(), grad_wo.ravel()])

    def params(self) -> dict[str, Any]:
        """Layer sizes, scaling and a digest of the weights, for recordings and reports."""
        digest = hashlib.sha256(self.to_chromosome().tobytes()).hexdigest()[:16]
        return {
            "n_inputs": self.n_inputs,
            "n_hidden": self.n_hidden,
            "n_outputs": self.n_outputs,
            "bias": self.bias,
            "input_scale": self.input_scale.tolist(),
            "output_scale": self.output_scale.tolist(),
            "weights_sha256": digest,
        }

    def __repr__(self) -> str:
        return (
            f"MLPController({self.n_inputs}-{self.n_hidden}-{self.n_outputs}, bias={self._bias}, "
            f"n_weights={self.n_weights})"
        )


def pack_twin(chromosome: ArrayLike, n_hidden: int, bias: bool, input_scale: ArrayLike,
              output_scale: ArrayLike) -> NDArray[np.float64]:
    """The twin's parameters: ``[n_hidden, bias, input_scale (I), output_scale (2), chromosome]``."""
    return np.concatenate([[float(n_hidden), float(bool(bias))], np.asarray(input_scale, dtype=np.float64),
                           np.asarray(output_scale, dtype=np.float64), np.asarray(chromosome, dtype=np.float64)])


@numba.njit(cache=True)
def _mlp_twin(params, obs, i, hidden):
    """:meth:`MLPController.act` for robot i, float64 inside and float32 out.

    The float64 sums may differ from numpy's BLAS and vector functions in the last bit, which
    the float32 rounding of the action absorbs (see :mod:`colony.learning.population`).
    """
    n_in = obs.shape[1]
    n_hidden = int(params[0])
    bias = params[1] != 0.0
    w = params[4 + n_in:]
    n_wh = (n_in + bias) * n_hidden
    for h in range(n_hidden):
        hidden[h] = w[n_in * n_hidden + h] if bias else 0.0
    for k in range(n_in):
        x = np.float64(obs[i, k]) * params[2 + k]
        row = k * n_hidden
        for h in range(n_hidden):
            hidden[h] += x * w[row + h]
    for h in range(n_hidden):
        # The logistic function as 1 / (1 + exp(-u)), three times cheaper than by tanh.
        hidden[h] = 1.0 / (1.0 + math.exp(-hidden[h]))
    left = 0.0
    right = 0.0
    for h in range(n_hidden):
        left += hidden[h] * w[n_wh + 2 * h]
        right += hidden[h] * w[n_wh + 2 * h + 1]
    if bias:
        left += w[n_wh + 2 * n_hidden]
        right += w[n_wh + 2 * n_hidden + 1]
    return np.float64(np.float32(left * params[2 + n_in])), np.float64(np.float32(right * params[3 + n_in]))
