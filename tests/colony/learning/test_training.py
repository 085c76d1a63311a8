"""The genetic training: it learns, is deterministic, follows eq. 6, and its kernels are exact."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from colony.learning import training as tr
from colony.learning import training_kernels as tk
from colony.errors import ConfigError, DatasetError
from colony.control.mlp import MLPController
from colony.learning.training import Acceptance, StopReason, TrainingConfig, mutation_probability, train

MAX_RANGE = 5.0
MAX_SPEED = 2.0


def rule_data(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(n, 7) float32 ranges in [0, 5] and (n, 2) wheel speeds from the paper's two rules."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(0, MAX_RANGE, (n, 7)).astype(np.float32)
    gain = MAX_SPEED / (3 * MAX_RANGE)
    left = gain * x[:, 0:3].sum(1)
    right = gain * x[:, 4:7].sum(1)
    right = np.where(x.sum(1) < 0.45 * 7 * MAX_RANGE, -right, right)
    return x, np.stack([left, right], 1).astype(np.float32)


def run(x, y, **overrides) -> tr.TrainingResult:
    config = TrainingConfig(**{"trials": 20_000, "hidden": 5, **overrides})
    return train(x, y, config, input_scale=1 / MAX_RANGE, output_scale=MAX_SPEED)


def reference_mse(controller: MLPController, x, y) -> float:
    """Eq. 5 averaged over examples, in scaled output units, computed with plain numpy."""
    outputs = controller.scaled_outputs(np.asarray(x, dtype=np.float64) * controller.input_scale)
    return float(np.mean((outputs - np.asarray(y, dtype=np.float64) / controller.output_scale) ** 2))


@pytest.fixture(scope="module")
def data():
    return rule_data(120, seed=0)


# ------------------------------------------------------------------------------ learning


def test_training_reduces_error_on_a_synthetic_mapping(data):
    x, y = data
    xv, yv = rule_data(120, seed=1)
    config = TrainingConfig(hidden=5, trials=60_000)
    result = train(x, y, config, input_scale=0.2, output_scale=2.0, validation=(xv, yv))
    assert result.stop_reason is StopReason.TRIALS
    assert result.trials == 60_000
    assert result.train_error < 0.1 * result.base_error
    assert result.validation_error < 0.2 * result.validation_curve[0]
    assert 0 < result.accepted < result.trials
    assert result.train_error == pytest.approx(reference_mse(result.controller, x, y), rel=1e-9)
    assert result.controller.act(x).shape == (120, 2)


def test_dataset_acceptance_never_increases_the_training_error(data):
    result = run(*data, trials=30_000, acceptance="dataset")
    assert np.all(np.diff(result.curve) <= 0)
    assert result.curve[-1] < result.curve[0]


def test_example_acceptance_trains_too(data):
    result = run(*data, trials=30_000, acceptance=Acceptance.EXAMPLE)
    assert result.train_error < 0.5 * result.base_error
    assert result.train_error == pytest.approx(reference_mse(result.controller, *data), rel=1e-9)


def test_curve_records_each_epoch_and_the_final_partial_one(data):
    x, y = data
    result = run(x, y, trials=1_000)  # 8 whole epochs of 120, then 40 trials
    np.testing.assert_array_equal(result.curve_trials, [0, 120, 240, 360, 480, 600, 720, 840, 960, 1000])
    assert result.curve.shape == result.curve_trials.shape
    assert result.validation_curve is None and result.validation_error is None
    assert not result.curve.flags.writeable


def test_no_bias_network_trains(data):
    result = run(*data, bias=False, trials=10_000)
    assert not result.controller.bias
    assert result.controller.n_weights == 7 * 5 + 5 * 2
    assert result.train_error < result.base_error


# ------------------------------------------------------------------------- determinism


def test_same_seed_same_weights_bit_for_bit(data):
    # Over 40,000 trials, so the run spans more than one compiled batch.
    a = run(*data, trials=40_000, seed=7)
    b = run(*data, trials=40_000, seed=7)
    np.testing.assert_array_equal(a.controller.to_chromosome(), b.controller.to_chromosome())
    np.testing.assert_array_equal(a.curve, b.curve)
    assert a.accepted == b.accepted


def test_different_seed_different_weights(data):
    a = run(*data, trials=5_000, seed=1)
    b = run(*data, trials=5_000, seed=2)
    assert not np.array_equal(a.controller.to_chromosome(), b.controller.to_chromosome())


@pytest.mark.parametrize("acceptance", list(Acceptance))
def test_example_mode_is_deterministic(data, acceptance):
    a = run(*data, trials=3_000, seed=3, acceptance=acceptance)
    b = run(*data, trials=3_000, seed=3, acceptance=acceptance)
    np.testing.assert_array_equal(a.controller.to_chromosome(), b.controller.to_chromosome())


# ------------------------------------------------------------------------------ eq. 6


def test_mutation_probability_follows_equation_6():
    n_w = 102
    assert mutation_probability(1.0, 1.0, n_w) == 1.0  # at the start: capped at 1, all weights mutate
    assert mutation_probability(0.5, 1.0, n_w) == pytest.approx(1 / n_w + 0.5)
    assert mutation_probability(1e-9, 1.0, n_w) == pytest.approx(1 / n_w)  # late: BaseMutateProb
    assert mutation_probability(0.1, 1.0, n_w, hb=0.5, base_mutate_prob=0.2) == pytest.approx(0.25)
    errors = np.geomspace(1.0, 1e-6, 20)
    probs = [mutation_probability(e, 1.0, n_w) for e in errors]
    assert np.all(np.diff(probs) <= 0)


@pytest.mark.parametrize("p", [1.0, 0.3, 1 / 102])
def test_mutation_draws_match_independent_bernoullis(p):
    """Binomial count then a uniform subset: one or more weights, each equally likely."""
    n_w, draws = 102, 20_000
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(0)))
    c = np.zeros(n_w)
    perm = np.arange(n_w)
    old = np.empty(n_w)
    counts = np.empty(draws)
    hits = np.zeros(n_w)
    for i in range(draws):
        k = tk.mutate(c, perm, old, p, 1.0, rng)
        counts[i] = k
        hits[perm[:k]] += 1
        assert len(set(perm[:k].tolist())) == k
        c[perm[:k]] = old[:k]
    assert counts.min() >= 1
    # Zero-truncated binomial mean.
    expected = n_w * p / (1 - (1 - p) ** n_w)
    assert counts.mean() == pytest.approx(expected, rel=0.03)
    per_weight = hits / draws
    assert per_weight.std() < 0.1 * per_weight.mean() + 0.01
    np.testing.assert_array_equal(c, 0.0)


def test_mutation_magnitude_is_the_configured_fraction():
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(1)))
    c = np.zeros(50)
    perm = np.arange(50)
    old = np.empty(50)
    deltas = []
    for _ in range(2_000):
        k = tk.mutate(c, perm, old, 1.0, 0.25, rng)
        deltas.append(c[perm[:k]].copy())
        c[:] = 0.0
    deltas = np.concatenate(deltas)
    assert np.mean(np.abs(deltas)) == pytest.approx(0.25 * np.sqrt(2 / np.pi), rel=0.02)


def _clone(rng: np.random.Generator) -> np.random.Generator:
    twin = np.random.Generator(np.random.PCG64())
    twin.bit_generator.state = rng.bit_generator.state
    return twin


@pytest.mark.parametrize("ratio", [0.25, 0.04])
@pytest.mark.parametrize("acceptance", list(Acceptance))
def test_compiled_trials_mutate_with_the_probability_of_equation_6(data, ratio, acceptance):
    """The compiled trainers draw each trial's mutation with p = BaseMutateProb + HB * E_current / E_base.

    Replaying the generator through ``mutate`` with eq. 6's p for each trial's current error
    must leave it in the state the compiled trials leave it in (a trial draws nothing else).
    """
    x, y = data
    n, hid = 120, 5
    xs, ys = np.asarray(x, np.float64) * 0.2, np.asarray(y, np.float64) / 2.0
    n_w = MLPController.chromosome_length(7, hid, 2)
    c = np.random.default_rng(2).uniform(-0.1, 0.1, n_w)
    ev = tk.Evaluation(xs, ys, hid, True)
    empty = tk.Evaluation(np.zeros((0, 7)), np.zeros((0, 2)), hid, True)
    hb, base_p, sigma = 0.7, 1.0 / n_w, 0.01
    current = ev.sse(c, hid)
    sse_base = current / ratio
    scratch = (np.empty((hid, n)), np.empty((hid, n)), np.empty((2, n)), np.empty(2),
               np.full(hid, -1, dtype=np.int64), np.empty(hid, dtype=np.int64), np.zeros(2, dtype=np.bool_))
    perm, old = np.arange(n_w, dtype=np.int64), np.empty(n_w)
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(11)))
    twin = _clone(rng)
    replay_c, replay_perm = c.copy(), np.arange(n_w, dtype=np.int64)
    for trial in range(6):
        tail = (rng, sigma, base_p, hb, sse_base, 0.0, 1, trial, current, empty.XT, empty.TT, empty.UT,
                empty.AT, empty.YT, empty.sse_m, np.empty(2), np.empty(2))
        if acceptance is Acceptance.DATASET:
            done, *_, after, _ = tk.dataset_trials(c, perm, old, hid, ev.XT, ev.TT, ev.UT, ev.AT, ev.YT, ev.sse_m,
                                                   *scratch, *tail)
        else:
            done, *_, after, _ = tk.example_trials(c, perm, old, hid, ev.X, ev.T, np.empty(hid + 1), ev.XT, ev.TT,
                                                   ev.UT, ev.AT, ev.YT, ev.sse_m, *tail)
        assert done == 1
        p = mutation_probability(current, sse_base, n_w, hb=hb)
        if trial == 0:
            assert p == pytest.approx(base_p + hb * ratio)
        tk.mutate(replay_c, replay_perm, np.empty(n_w), p, sigma, twin)
        assert rng.bit_generator.state == twin.bit_generator.state, f"trial {trial}"
        replay_c[:] = c
        replay_perm[:] = perm
        current = after


def test_train_mutates_by_the_configured_fraction_of_the_initial_weights():
    """E|delta| = mutation_fraction * mean|c0| (Section III): seen in the weights a trial changed."""
    x, y = rule_data(60, seed=4)
    fraction, hid = 0.04, 60
    n_w = MLPController.chromosome_length(7, hid, 2)
    deltas, sizes = [], []
    for seed in range(40):
        config = TrainingConfig(hidden=hid, trials=1, seed=seed, mutation_fraction=fraction, hb=0.0,
                                base_mutate_prob=1.0)
        result = train(x, y, config, input_scale=1 / MAX_RANGE, output_scale=MAX_SPEED)
        c0 = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed))).uniform(-0.1, 0.1, n_w)
        assert result.mutation_sigma == pytest.approx(fraction * np.mean(np.abs(c0)) * np.sqrt(np.pi / 2), rel=1e-12)
        if result.accepted:
            deltas.append(np.abs(result.controller.to_chromosome() - c0))
            sizes.append(np.mean(np.abs(c0)))
    assert len(deltas) >= 5
    measured = np.mean(np.concatenate(deltas)) / np.mean(sizes)
    assert measured == pytest.approx(fraction, rel=0.1)


def test_a_mutation_probability_that_could_be_zero_is_refused(data):
    with pytest.raises(ConfigError, match="base_mutate_prob .* mutations per trial"):
        run(*data, base_mutate_prob=1e-300, trials=10)


def test_mutation_size_outside_the_papers_range_warns(data):
    with pytest.warns(UserWarning, match="outside the paper's 1% to 5%"):
        config = TrainingConfig(mutation_fraction=0.2, trials=10)
    assert train(*data, config, input_scale=0.2, output_scale=2.0).trials == 10


def test_mutation_probability_is_high_early_and_low_late_in_a_run(data):
    """Early trials mutate most weights (many accepted big moves); late ones only a few."""
    x, y = data
    n_w = MLPController.chromosome_length(7, 5, 2)
    result = run(x, y, trials=30_000)
    # Eq. 6 itself: BaseMutateProb + HB * E_current / E_base, capped at 1.
    assert mutation_probability(0.5, 2.0, 50, hb=0.8) == pytest.approx(1 / 50 + 0.8 * 0.25)
    assert mutation_probability(3.0, 2.0, 50) == 1.0
    early = mutation_probability(result.curve[1], result.base_error, n_w)
    late = mutation_probability(result.curve[-1], result.base_error, n_w)
    assert early > 3 * late
    assert late < 0.2 and late >= 1 / n_w


# ---------------------------------------------------------------- kernels vs numpy


def test_sigmoid_kernel_matches_numpy():
    u = np.concatenate([np.linspace(-60, 60, 10_001), np.random.default_rng(0).normal(0, 5, 999)])
    out = np.empty_like(u)
    tk._sigmoid_into(u, out)
    np.testing.assert_allclose(out, 1 / (1 + np.exp(-u)), rtol=1e-14, atol=1e-300)
    extreme = np.array([-1e4, -800.0, 800.0, 1e4])
    tk._sigmoid_into(extreme, out[:4])
    np.testing.assert_allclose(out[:4], [0.0, 0.0, 1.0, 1.0], atol=1e-300)


@pytest.mark.parametrize("bias", [True, False])
def test_full_evaluation_matches_numpy(data, bias):
    x, y = data
    n_w = MLPController.chromosome_length(7, 6, 2, bias)
    c = np.random.default_rng(5).normal(0, 2, n_w)
    net = MLPController.from_chromosome(c, n_hidden=6, bias=bias, input_scale=0.2, output_scale=2.0)
    ev = tk.Evaluation(np.asarray(x, np.float64) * 0.2, np.asarray(y, np.float64) / 2.0, 6, bias)
    assert ev.sse(c, 6) / y.size == pytest.approx(reference_mse(net, x, y), rel=1e-12)


@pytest.mark.parametrize("n_hidden", [1, 4, 12])
def test_incremental_trials_match_full_evaluation(data, n_hidden):
    """After many incremental trials (fewer than an epoch, so no resync), caches equal a fresh evaluation."""
    x, y = data
    n = 119
    xs, ys = np.asarray(x[:n], np.float64) * 0.2, np.asarray(y[:n], np.float64) / 2.0
    n_w = MLPController.chromosome_length(7, n_hidden, 2)
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(9)))
    c = rng.uniform(-0.5, 0.5, n_w)
    ev = tk.Evaluation(xs, ys, n_hidden, True)
    sse0 = ev.sse(c, n_hidden)
    empty = tk.Evaluation(np.zeros((0, 7)), np.zeros((0, 2)), n_hidden, True)
    scratch = (
        np.empty((n_hidden, n)), np.empty((n_hidden, n)), np.empty((2, n)), np.empty(2),
        np.full(n_hidden, -1, dtype=np.int64), np.empty(n_hidden, dtype=np.int64), np.zeros(2, dtype=np.bool_),
    )
    perm, old = np.arange(n_w, dtype=np.int64), np.empty(n_w)
    sse = sse0
    accepted_total = 0
    for p_scale in (1.0, 0.05, 0.0):  # many, then few, then about one mutation per trial
        done, acc, pos, n_curve, sse, hit = tk.dataset_trials(
            c, perm, old, n_hidden, ev.XT, ev.TT, ev.UT, ev.AT, ev.YT, ev.sse_m, *scratch,
            rng, 0.05, 1.0 / n_w, p_scale, sse0, 0.0, 39, 0 if p_scale == 1.0 else pos, sse,
            empty.XT, empty.TT, empty.UT, empty.AT, empty.YT, empty.sse_m, np.empty(2), np.empty(2),
        )
        assert done == 39 and n_curve == 0 and not hit
        accepted_total += acc
        cached = (ev.UT.copy(), ev.AT.copy(), ev.YT.copy())
        fresh_sse = ev.sse(c, n_hidden)
        assert sse == pytest.approx(fresh_sse, rel=1e-12)
        for got, want in zip(cached, (ev.UT, ev.AT, ev.YT)):
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    assert accepted_total > 0
    net = MLPController.from_chromosome(c, n_hidden=n_hidden, input_scale=0.2, output_scale=2.0)
    assert sse / ys.size == pytest.approx(reference_mse(net, x[:n], y[:n]), rel=1e-12)


# ---------------------------------------------------------------------------- stopping


def test_stops_on_target_error(data):
    result = run(*data, trials=1_000_000, target_error=0.01)
    assert result.stop_reason is StopReason.TARGET
    assert result.train_error <= 0.01 * (1 + 1e-9)
    assert result.trials < 1_000_000


def test_stops_on_time_budget(data):
    config = TrainingConfig(hidden=5, trials=None, max_seconds=0.2)
    result = train(*data, config, input_scale=0.2, output_scale=2.0)
    assert result.stop_reason is StopReason.TIME
    assert 0.2 <= result.elapsed < 5.0
    assert result.trials > 0


def test_progress_bar(data, capsys):
    config = TrainingConfig(hidden=3, trials=2_000)
    train(*data, config, input_scale=0.2, output_scale=2.0, progress=False)
    assert "training" not in capsys.readouterr().err
    train(*data, config, input_scale=0.2, output_scale=2.0, progress=True)
    assert "training" in capsys.readouterr().err


# -------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("hidden", 0),
        ("hidden", 2.5),
        ("hidden", True),
        ("bias", 1),
        ("trials", 0),
        ("target_error", -1.0),
        ("target_error", float("nan")),
        ("max_seconds", 0.0),
        ("hb", -0.1),
        ("base_mutate_prob", 0.0),
        ("base_mutate_prob", 1.5),
        ("mutation_fraction", 0.0),
        ("mutation_fraction", 1.5),
        ("init_scale", 0.0),
        ("acceptance", "population"),
        ("seed", -1),
    ],
)
def test_config_refuses_bad_values(field, value):
    with pytest.raises(ConfigError, match=rf"TrainingConfig\.{field} .*{value!r}"):
        TrainingConfig(**{field: value})


def test_config_needs_a_stopping_budget():
    with pytest.raises(ConfigError, match="never stop"):
        TrainingConfig(trials=None, max_seconds=None)


def test_config_is_frozen_and_takes_acceptance_strings():
    config = TrainingConfig(acceptance="example")
    assert config.acceptance is Acceptance.EXAMPLE
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.hb = 2.0  # type: ignore[misc]
    assert TrainingConfig().acceptance is Acceptance.DATASET


def test_train_refuses_bad_data(data):
    x, y = data
    kw = dict(input_scale=0.2, output_scale=2.0)
    with pytest.raises(DatasetError, match="empty"):
        train(np.zeros((0, 7)), np.zeros((0, 2)), **kw)
    with pytest.raises(DatasetError, match="120 observations but 119 actions"):
        train(x, y[:-1], **kw)
    with pytest.raises(DatasetError, match=r"observations must have shape \(N, n_inputs\)"):
        train(x[:, 0], y, **kw)
    bad = x.copy()
    bad[17, 3] = np.nan
    with pytest.raises(DatasetError, match="row 17"):
        train(bad, y, **kw)
    with pytest.raises(DatasetError, match="validation set has 6 inputs"):
        train(x, y, **kw, validation=(x[:, :6], y))
    with pytest.raises(ConfigError, match="input_scale"):
        train(x, y, input_scale=[0.2, 0.2], output_scale=2.0)
    with pytest.raises(ConfigError, match="config must be a TrainingConfig"):
        train(x, y, {"trials": 5}, **kw)  # type: ignore[arg-type]
