"""Gradient baseline: the MLP's analytic gradient is right, and L-BFGS fits examples better than the GA."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import approx_fprime, check_grad

import colony
from colony.control.controllers import RuleController
from colony.control.mlp import MLPController
from colony.errors import ConfigError, DatasetError
from colony.learning.gradient import GradientConfig, fit_gradient
from colony.learning.training import TrainingConfig, train


def _rule_examples(steps: int = 30, robots: int = 8, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Readings and the rule controller's wheel speeds, recorded in a small maze."""
    world = colony.make_world("maze", 24, seed=seed)
    swarm = colony.Swarm(world, colony.random_poses(world, robots, np.random.default_rng(seed)))
    rule = RuleController()
    observations, actions = [], []
    for _ in range(steps):
        readings = swarm.sense()
        wheels = rule.act(readings)
        observations.append(readings)
        actions.append(wheels)
        swarm.step(wheels)
    return np.concatenate(observations), np.concatenate(actions)


@pytest.mark.parametrize("bias", [True, False])
def test_gradient_matches_finite_differences(bias):
    rng = np.random.default_rng(1)
    net = MLPController.from_chromosome(
        np.zeros(MLPController.chromosome_length(7, 5, 2, bias)), n_hidden=5, bias=bias
    )
    inputs = rng.uniform(0.0, 1.0, (40, 7))
    targets = rng.normal(0.0, 0.5, (40, 2))
    c = rng.normal(0.0, 1.0, net.n_weights)
    error, gradient = net.loss_and_gradient(c, inputs, targets)
    assert check_grad(lambda w: net.loss_and_gradient(w, inputs, targets)[0],
                      lambda w: net.loss_and_gradient(w, inputs, targets)[1], c) < 1e-6 * np.linalg.norm(gradient)
    numeric = approx_fprime(c, lambda w: net.loss_and_gradient(w, inputs, targets)[0], 1e-7)
    np.testing.assert_allclose(gradient, numeric, rtol=1e-4, atol=1e-7)
    # The error is eq. 5 as the network computes it: the mean squared error in scaled units.
    candidate = MLPController.from_chromosome(c, n_hidden=5, bias=bias)
    assert error == pytest.approx(np.mean((candidate.scaled_outputs(inputs) - targets) ** 2), rel=1e-12)


def test_lbfgs_reaches_a_lower_error_than_the_ga_on_a_small_set():
    x, y = _rule_examples()
    ga = train(x, y, TrainingConfig(trials=60_000, seed=3), input_scale=0.2, output_scale=2.0)
    fitted = fit_gradient(x, y, GradientConfig(seed=3, max_iterations=500))
    error = fitted.loss_and_gradient(fitted.to_chromosome(), x * 0.2, y / 2.0)[0]
    assert error < ga.train_error
    # Same shape and scaling as the GA's network, so everything that loads one runs the other.
    assert (fitted.n_inputs, fitted.n_hidden, fitted.n_outputs, fitted.bias) == (7, 10, 2, True)
    np.testing.assert_array_equal(fitted.output_scale, ga.controller.output_scale)
    again = fit_gradient(x, y, GradientConfig(seed=3, max_iterations=500))
    np.testing.assert_array_equal(again.to_chromosome(), fitted.to_chromosome())


def test_bad_input_is_refused():
    net = MLPController.from_chromosome(np.zeros(102))
    with pytest.raises(ConfigError, match=r"shape \(102,\)"):
        net.loss_and_gradient(np.zeros(5), np.zeros((3, 7)), np.zeros((3, 2)))
    with pytest.raises(ConfigError, match=r"\(N, 7\) and \(N, 2\)"):
        net.loss_and_gradient(np.zeros(102), np.zeros((3, 6)), np.zeros((3, 2)))
    with pytest.raises(DatasetError, match="empty"):
        fit_gradient(np.zeros((0, 7)), np.zeros((0, 2)))
    with pytest.raises(ConfigError, match="max_iterations"):
        GradientConfig(max_iterations=0)
