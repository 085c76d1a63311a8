"""A gradient baseline for the paper's training: the same network fitted to the same examples by L-BFGS.

The paper trains its network with a mutation-only genetic algorithm (Section III,
:mod:`colony.learning.training`). To say what that buys, this fits the same
:class:`~colony.control.mlp.MLPController` (same shape, scaling, initial weights and error,
eq. 5 in scaled units) by quasi-Newton descent: ``scipy.optimize.minimize`` with
``method="L-BFGS-B"`` and the analytic gradient of
:meth:`MLPController.loss_and_gradient`. Nothing is random but the initial weights, drawn as
the genetic training draws them from the config's seed, so a seed fixes the result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import minimize

from colony.control.mlp import MLPController
from colony import threads, validate
from colony.errors import ConfigError
from colony.learning.training import _check_set

__all__ = ["GradientConfig", "fit_gradient"]


@dataclass(frozen=True, slots=True)
class GradientConfig:
    """Settings of the gradient fit.

    Attributes:
        hidden: hidden units of the network.
        bias: hidden and output units carry a bias, as :class:`~colony.learning.training.TrainingConfig`.
        max_iterations: L-BFGS iterations at most.
        tolerance: stop when the error (eq. 5, scaled units) falls by less than this fraction
            in an iteration (scipy's ``ftol``).
        init_scale: initial weights are uniform in ``[-init_scale, init_scale]``, as the GA's.
        seed: seed of the initial weights' :class:`numpy.random.SeedSequence`.
    """

    hidden: int = 10
    bias: bool = True
    max_iterations: int = 2000
    tolerance: float = 1e-12
    init_scale: float = 0.1
    seed: int = 0

    def __post_init__(self) -> None:
        for name, low in (("hidden", 1), ("max_iterations", 1), ("seed", 0)):
            object.__setattr__(self, name, validate.integer(getattr(self, name), f"GradientConfig.{name}", low=low))
        object.__setattr__(self, "bias", validate.flag(self.bias, "GradientConfig.bias"))
        for name in ("tolerance", "init_scale"):
            object.__setattr__(self, name, validate.real(getattr(self, name), f"GradientConfig.{name}", above=0))


def fit_gradient(
    observations: ArrayLike,
    actions: ArrayLike,
    config: GradientConfig | None = None,
    *,
    input_scale: ArrayLike = 0.2,
    output_scale: ArrayLike = 2.0,
) -> MLPController:
    """Fit an :class:`MLPController` to recorded behaviour by L-BFGS on the eq. 5 error.

    Args:
        observations: ``(N, I)`` range readings, cells.
        actions: ``(N, M)`` wheel speeds, cells/s, the behaviour to reproduce.
        config: settings; ``GradientConfig()`` if ``None``.
        input_scale: scalar or ``(I,)`` factor on observations, 1/cells (default ``1 / 5``,
            the default robot's range), as :func:`colony.learning.training.train`.
        output_scale: scalar or ``(M,)`` factor on outputs, cells/s (default 2, its top speed).

    Raises:
        DatasetError: a set is empty, misshapen, or not finite.
        ConfigError: the config or a scale is invalid.
    """
    config = GradientConfig() if config is None else config
    if not isinstance(config, GradientConfig):
        raise ConfigError(f"config must be a GradientConfig, got {type(config).__name__}")
    x, y = _check_set(observations, actions, "training set")
    shape = dict(n_inputs=x.shape[1], n_hidden=config.hidden, n_outputs=y.shape[1], bias=config.bias)
    n_w = MLPController.chromosome_length(**shape)
    # The initial weights are drawn exactly as the genetic training draws them from its seed.
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(config.seed)))
    c0 = rng.uniform(-config.init_scale, config.init_scale, n_w)
    net = MLPController.from_chromosome(c0, **shape, input_scale=input_scale, output_scale=output_scale)
    inputs = x * net.input_scale
    targets = y / net.output_scale
    # One BLAS thread: the products are small, where threads only wait on each other (ten
    # times slower on a busy 2-core machine), and the sums then never depend on the thread count.
    with threads.one_blas_thread(3 * len(inputs) * n_w):  # as loss_and_gradient counts: one limit for the fit
        found = minimize(
            net.loss_and_gradient,
            c0,
            args=(inputs, targets),
            jac=True,
            method="L-BFGS-B",
            options={"maxiter": config.max_iterations, "ftol": config.tolerance, "gtol": 1e-10},
        )
    return MLPController.from_chromosome(
        found.x, **shape, input_scale=net.input_scale, output_scale=net.output_scale
    )
