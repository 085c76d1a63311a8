"""The paper's genetic training algorithm for :class:`~colony.control.mlp.MLPController` (Section III).

A population of one: the chromosome is the network's weight vector (eq. 4), initialised with
small uniform random numbers. Each *trial* mutates the current chromosome into a candidate,
evaluates it, and keeps it only if its error is strictly lower. One trial follows the
presentation of each training example, cycling through the set; a pass over the set is an
*epoch*, and the training curve holds the training error after each epoch.

Mutation (eq. 6): every weight mutates with probability
``min(1, BaseMutateProb + HB * E_current / E_base)``, ``BaseMutateProb = 1 / n_weights`` and
``E_base`` the error of the initial chromosome. Drawing a Bernoulli per weight is replaced by
drawing how many weights mutate from ``Binomial(n_weights, p)`` and then which ones uniformly
without replacement (a partial Fisher-Yates shuffle); that gives exactly the same distribution
over mutated sets at a cost proportional to the number mutated. Since the paper mutates "one or
more" weights per iteration, a draw of zero is redrawn (a zero-truncated binomial), so no trial
evaluates an unchanged candidate. Mutation sizes are normal with mean 0 and a mean *magnitude*
``E|delta| = mutation_fraction * mean(|initial weights|)``, i.e.
``sigma = mutation_fraction * mean|c0| * sqrt(pi / 2)``, fixed for the whole run.

Error (eq. 5): the mean over outputs of the squared error, in scaled output units
(``actions * output_scale**-1``), averaged over examples for the set's error.

What a candidate is compared on is :class:`Acceptance` (the paper's reading is ``"example"``:
Section III mutates after each example, to keep a mutation "that reduces error for another
training example"; :meth:`TrainingConfig.paper` and ``colony train`` use it with eq. 3's
network without bias terms, while the library's defaults keep the project's faster-converging
choice):

* ``"dataset"`` (default): the candidate's error over the whole training set must be lower.
  The example presented only paces the trials. Evaluation is incremental: the hidden
  pre-activations, activations and outputs of every example are cached, and a trial
  recomputes only the hidden units and outputs its mutations touch (all of them once more
  than half the hidden units change); the cache is recomputed from scratch each epoch.
  The training curve never increases.
* ``"example"``: the candidate's error on the presented example alone must be lower. Cheap
  per trial, but a mutation that helps one example usually hurts the others, so the set's
  error stalls: on the benchmark's synthetic set (``benchmarks/bench_training.py``, 10 hidden
  units, 3 seeds) it ends 4.2 times worse than ``"dataset"`` after 500,000 trials and 8.1
  times worse after 2,000,000, hence not the default. ``E_current`` for eq. 6 is then the
  set's error at the end of the last epoch.

All random draws come from one :class:`numpy.random.Generator` seeded through
:class:`numpy.random.SeedSequence`, so a seed fixes the result bit for bit on one machine.
"""

from __future__ import annotations

import enum
import math
import time
import warnings
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray
from tqdm import tqdm

from colony.errors import ConfigError, DatasetError
from colony import validate
from colony.control.mlp import MLPController
from colony.memory import check_memory
from colony.learning.training_kernels import Evaluation, dataset_trials, example_trials

__all__ = [
    "PAPER_MUTATION_RANGE",
    "Acceptance",
    "StopReason",
    "TrainingConfig",
    "TrainingResult",
    "PAPER_TRAINING",
    "mutation_probability",
    "train",
]

_Number = TypeVar("_Number", np.float64, np.int64)


class Acceptance(enum.StrEnum):
    """What a mutated candidate's error is measured on before it may replace the current one."""

    DATASET = "dataset"
    """Error over the whole training set (default)."""
    EXAMPLE = "example"
    """Error on the currently presented example alone."""


class StopReason(enum.StrEnum):
    """Why training stopped."""

    TRIALS = "trials"
    """The trial budget ``trials`` was used up."""
    TARGET = "target"
    """The training error reached ``target_error``."""
    TIME = "time"
    """The wall-time budget ``max_seconds`` ran out."""


PAPER_MUTATION_RANGE = (0.01, 0.05)
"""Section III: mutation magnitudes were on average 1% to 5% of the initial weight magnitudes."""

MAX_HIDDEN = 1_000
"""Most hidden units a network may have."""
MAX_TRIALS = 1_000_000_000
"""Largest trial budget (at about a million trials a minute, most of a day)."""

PAPER_TRAINING = {"bias": False, "acceptance": Acceptance.EXAMPLE}
"""The settings Section III states that the defaults of :class:`TrainingConfig` do not follow:
eq. 3's network has no bias term, and a mutation made after an example is kept if it lowers that
example's error."""


@dataclass(frozen=True, slots=True)
class TrainingConfig:
    """Hyperparameters of the genetic training; the defaults follow the paper where it gives values.

    Attributes:
        hidden: hidden units of the network.
        bias: give hidden and output units a bias (a weight from a constant input of 1);
            ``False`` is the paper's eq. (3) exactly.
        trials: trial budget (one trial = one mutation and the evaluation deciding on it);
            ``None`` for no trial budget.
        target_error: stop once the training error (eq. 5, scaled units) is at or below this;
            0 never stops early.
        max_seconds: wall-time budget, seconds; ``None`` for none. Checked between batches of
            trials sized to take about 50 ms each.
        hb: HB of eq. 6, how strongly the current error raises the mutation probability.
        base_mutate_prob: BaseMutateProb of eq. 6; ``None`` means ``1 / n_weights``.
        mutation_fraction: mean mutation magnitude as a fraction of the mean initial weight
            magnitude; the paper used 1% to 5% (a value outside that range warns).
        init_scale: initial weights are uniform in ``[-init_scale, init_scale]``. Together with
            ``mutation_fraction`` it sets the fixed mutation size; 0.1 ended lowest on the
            benchmark's set at 2M trials (0.5 ended about 1.5x higher).
        acceptance: what candidates are compared on; see :class:`Acceptance`.
        seed: seed of the run's :class:`numpy.random.SeedSequence`.
    """

    hidden: int = 10
    bias: bool = True
    trials: int | None = 2_000_000
    target_error: float = 0.0
    max_seconds: float | None = None
    hb: float = 1.0
    base_mutate_prob: float | None = None
    mutation_fraction: float = 0.03
    init_scale: float = 0.1
    acceptance: Acceptance = Acceptance.DATASET
    seed: int = 0

    def __post_init__(self) -> None:
        def name(field: str) -> str:
            return f"TrainingConfig.{field}"

        set_ = object.__setattr__
        set_(self, "hidden", validate.integer(self.hidden, name("hidden"), low=1, high=MAX_HIDDEN))
        set_(self, "bias", validate.flag(self.bias, name("bias")))
        if self.trials is not None:
            set_(self, "trials", validate.integer(self.trials, name("trials"), low=1, high=MAX_TRIALS))
        set_(self, "target_error", validate.real(self.target_error, name("target_error"), low=0))
        if self.max_seconds is not None:
            set_(self, "max_seconds", validate.real(self.max_seconds, name("max_seconds"), above=0))
        if self.trials is None and self.max_seconds is None:
            raise ConfigError("TrainingConfig.trials and max_seconds cannot both be None (training would never stop)")
        set_(self, "hb", validate.real(self.hb, name("hb"), low=0, high=100))
        if self.base_mutate_prob is not None:
            # How near 0 it may be depends on the network's size: train() refuses one that expects too few mutations.
            set_(self, "base_mutate_prob", validate.real(self.base_mutate_prob, name("base_mutate_prob"), above=0,
                                                        high=1))
        set_(self, "mutation_fraction", validate.real(self.mutation_fraction, name("mutation_fraction"), above=0,
                                                     high=1))
        if not PAPER_MUTATION_RANGE[0] <= self.mutation_fraction <= PAPER_MUTATION_RANGE[1]:
            warnings.warn(
                f"TrainingConfig.mutation_fraction = {self.mutation_fraction!r} lies outside the paper's "
                "1% to 5% of the initial weight magnitude", stacklevel=3,
            )
        set_(self, "init_scale", validate.real(self.init_scale, name("init_scale"), above=0, high=100))
        set_(self, "acceptance", validate.choice(self.acceptance, name("acceptance"), Acceptance))
        set_(self, "seed", validate.integer(self.seed, name("seed"), low=0))

    @classmethod
    def paper(cls, **changes: object) -> TrainingConfig:
        """The paper's settings (:data:`PAPER_TRAINING` over the defaults), then ``changes``."""
        return cls(**{**PAPER_TRAINING, **changes})  # type: ignore[arg-type]


@dataclass(frozen=True, slots=True)
class TrainingResult:
    """The outcome of :func:`train`.

    Attributes:
        controller: the trained network, with the scaling it was trained with.
        curve: ``(E + 1,)`` float64 training error (eq. 5, scaled units): before the first trial,
            then after each epoch, and after the last partial epoch if the run stopped mid-epoch.
        curve_trials: ``(E + 1,)`` int64 number of trials done at each entry of ``curve``.
        validation_curve: like ``curve`` for the held-out set, or ``None`` without one.
        trials: trials done.
        accepted: trials whose candidate was kept.
        elapsed: wall time of the run, seconds (including any compilation).
        stop_reason: why it stopped.
        mutation_sigma: standard deviation of every mutation, weight units (fixed for the run).
        base_mutate_prob: BaseMutateProb of eq. 6 that the run used.
    """

    controller: MLPController
    curve: NDArray[np.float64]
    curve_trials: NDArray[np.int64]
    validation_curve: NDArray[np.float64] | None
    trials: int
    accepted: int
    elapsed: float
    stop_reason: StopReason
    mutation_sigma: float = math.nan
    base_mutate_prob: float = math.nan

    @property
    def base_error(self) -> float:
        """E_base: the training error of the initial chromosome."""
        return float(self.curve[0])

    @property
    def train_error(self) -> float:
        """The final training error (eq. 5, scaled units)."""
        return float(self.curve[-1])

    @property
    def validation_error(self) -> float | None:
        """The final held-out error, or ``None`` without a validation set."""
        return None if self.validation_curve is None else float(self.validation_curve[-1])


def mutation_probability(
    current_error: float, base_error: float, n_weights: int, *, hb: float = 1.0, base_mutate_prob: float | None = None
) -> float:
    """Per-weight mutation probability of eq. 6: ``min(1, BaseMutateProb + HB * E_current / E_base)``.

    ``BaseMutateProb`` defaults to ``1 / n_weights``; the compiled trials use the same formula.
    """
    base = 1.0 / n_weights if base_mutate_prob is None else base_mutate_prob
    return min(1.0, base + hb * current_error / base_error)


# --------------------------------------------------------------------------------------------
# Driver.
# --------------------------------------------------------------------------------------------

_MIN_EXPECTED_MUTATIONS = 1e-3
"""Smallest n_weights * BaseMutateProb accepted: below it the zero-truncated draw of how many
weights mutate would be redrawn over a thousand times per trial on average."""
_CHUNK_TRIALS = 32_768
_BATCH_SECONDS = 0.05
"""Target wall time of one compiled batch of trials. The time budget is checked between
batches, and a trial's cost varies a hundredfold (early trials mutate most weights, late ones
one or two; large sets cost more per trial), so the batch size adapts to the measured rate."""


def _check_set(observations: ArrayLike, actions: ArrayLike, what: str) -> tuple[NDArray, NDArray]:
    """(N, I) and (N, M) finite float64 copies of a training or validation set."""
    try:
        x = np.array(observations, dtype=np.float64)
        y = np.array(actions, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise DatasetError(f"{what}: observations and actions must be numeric arrays ({err})") from err
    if x.ndim != 2 or x.shape[1] < 1:
        raise DatasetError(f"{what}: observations must have shape (N, n_inputs), got {x.shape}")
    if y.ndim != 2 or y.shape[1] < 1:
        raise DatasetError(f"{what}: actions must have shape (N, n_outputs), got {y.shape}")
    if x.shape[0] != y.shape[0]:
        raise DatasetError(f"{what}: {x.shape[0]} observations but {y.shape[0]} actions; rows must pair up")
    if x.shape[0] == 0:
        raise DatasetError(f"{what} is empty; record at least one step")
    for name, array in (("observations", x), ("actions", y)):
        bad = ~np.isfinite(array)
        if bad.any():
            row = int(np.argwhere(bad)[0, 0])
            raise DatasetError(f"{what}: {name} has {int(bad.sum())} NaN/infinite values (first in row {row})")
    return x, y


def train(
    observations: ArrayLike,
    actions: ArrayLike,
    config: TrainingConfig | None = None,
    *,
    input_scale: ArrayLike,
    output_scale: ArrayLike,
    progress: bool = False,
    validation: tuple[ArrayLike, ArrayLike] | None = None,
) -> TrainingResult:
    """Train an :class:`MLPController` on recorded behaviour with the paper's genetic algorithm.

    Args:
        observations: ``(N, I)`` range readings, cells.
        actions: ``(N, M)`` wheel speeds, cells/s, the behaviour to reproduce.
        config: hyperparameters; ``TrainingConfig()`` if ``None``.
        input_scale: scalar or ``(I,)`` factor on observations, 1/cells (e.g. ``1 / max_range``).
        output_scale: scalar or ``(M,)`` factor on outputs, cells/s (e.g. ``max_wheel_speed``);
            errors are measured on ``actions / output_scale``.
        progress: show a tqdm progress bar on stderr.
        validation: optional held-out ``(observations, actions)``, evaluated after each epoch.

    Returns:
        The trained controller, its training curve and run statistics.

    Raises:
        DatasetError: a set is empty, misshapen, or not finite.
        ConfigError: the config or a scale is invalid.
    """
    start = time.perf_counter()
    config = TrainingConfig() if config is None else config
    if not isinstance(config, TrainingConfig):
        raise ConfigError(f"config must be a TrainingConfig, got {type(config).__name__}")
    x, y = _check_set(observations, actions, "training set")
    n, n_in = x.shape
    n_out = y.shape[1]
    hid, bias = config.hidden, config.bias
    n_w = MLPController.chromosome_length(n_in, hid, n_out, bias)
    # The (H, N) activation caches of the training and validation sets (four more in dataset
    # acceptance) and a handful of chromosome-sized vectors, float64.
    val_shape = np.shape(validation[0]) if isinstance(validation, tuple) and len(validation) == 2 else ()
    n_val = int(val_shape[0]) if val_shape else 0
    caches = (2 + 2 * (config.acceptance is Acceptance.DATASET)) * (n + n_val)
    check_memory(8 * ((hid + 1) * caches + 8 * n_w), f"a network of {hid} hidden units on {n} rows")

    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(config.seed)))
    c = rng.uniform(-config.init_scale, config.init_scale, n_w)
    shape = dict(n_inputs=n_in, n_hidden=hid, n_outputs=n_out, bias=bias)
    initial = MLPController.from_chromosome(c, **shape, input_scale=input_scale, output_scale=output_scale)
    in_scale, out_scale = initial.input_scale, initial.output_scale
    sigma = config.mutation_fraction * float(np.mean(np.abs(c))) * math.sqrt(math.pi / 2)
    base_p = 1.0 / n_w if config.base_mutate_prob is None else float(config.base_mutate_prob)
    if n_w * base_p < _MIN_EXPECTED_MUTATIONS:
        # Each trial mutates one or more weights: the count is redrawn while it is 0, about
        # 1 / (n_weights * p) times, which never ends as p approaches 0.
        raise ConfigError(
            f"TrainingConfig.base_mutate_prob = {base_p!r} with {n_w} weights expects "
            f"{n_w * base_p:.2g} mutations per trial; use at least {_MIN_EXPECTED_MUTATIONS / n_w:.3g} "
            "(or None for 1 / n_weights)"
        )

    train_set = Evaluation(x * in_scale, y / out_scale, hid, bias)
    if validation is None:
        val_set = Evaluation(np.zeros((0, n_in)), np.zeros((0, n_out)), hid, bias)
    else:
        if not isinstance(validation, tuple) or len(validation) != 2:
            raise DatasetError("validation must be a tuple (observations, actions)")
        vx, vy = _check_set(*validation, "validation set")
        if vx.shape[1] != n_in or vy.shape[1] != n_out:
            raise DatasetError(
                f"validation set has {vx.shape[1]} inputs and {vy.shape[1]} outputs; "
                f"the training set has {n_in} and {n_out}"
            )
        val_set = Evaluation(vx * in_scale, vy / out_scale, hid, bias)

    norm = n * n_out
    vnorm = max(val_set.n, 1) * n_out
    sse = train_set.sse(c, hid)
    sse_base = sse
    target_sse = config.target_error * norm
    curve = [sse / norm]
    vcurve = [val_set.sse(c, hid) / vnorm]
    curve_trials = [0]

    perm = np.arange(n_w, dtype=np.int64)
    old = np.empty(n_w)
    dataset_mode = config.acceptance is Acceptance.DATASET
    if dataset_mode:
        scratch = (
            np.empty((hid, n)), np.empty((hid, n)), np.empty((n_out, n)), np.empty(n_out),
            np.full(hid, -1, dtype=np.int64), np.empty(hid, dtype=np.int64), np.zeros(n_out, dtype=np.bool_),
        )
    else:
        hidden = np.empty(hid + int(bias))
    max_chunk = 8 * _CHUNK_TRIALS
    chunk = max(1, min(_CHUNK_TRIALS, (1 << 20) // n))
    epochs_out = np.zeros(max_chunk // n + 2)
    vepochs_out = np.zeros(max_chunk // n + 2)
    vs = val_set

    trials = accepted = pos = 0
    reason = StopReason.TARGET if sse <= target_sse else None
    bar = tqdm(total=config.trials, disable=not progress, unit="trial", unit_scale=True, desc="training")
    try:
        while reason is None:
            todo = chunk if config.trials is None else min(chunk, config.trials - trials)
            batch_start = time.perf_counter()
            common = (rng, sigma, base_p, config.hb, sse_base, target_sse, todo, pos, sse,
                      vs.XT, vs.TT, vs.UT, vs.AT, vs.YT, vs.sse_m, epochs_out, vepochs_out)
            if dataset_mode:
                t = train_set
                done, acc, pos, n_curve, sse, hit = dataset_trials(
                    c, perm, old, hid, t.XT, t.TT, t.UT, t.AT, t.YT, t.sse_m, *scratch, *common)
            else:
                t = train_set
                done, acc, pos, n_curve, sse, hit = example_trials(
                    c, perm, old, hid, t.X, t.T, hidden, t.XT, t.TT, t.UT, t.AT, t.YT, t.sse_m, *common)
            for e in range(n_curve):
                curve_trials.append(trials + (e + 1) * n - (trials % n))
            batch_seconds = time.perf_counter() - batch_start
            if batch_seconds > 0:
                chunk = int(min(max_chunk, max(1, done * _BATCH_SECONDS / batch_seconds)))
            trials += done
            accepted += acc
            curve.extend((epochs_out[:n_curve] / norm).tolist())
            vcurve.extend((vepochs_out[:n_curve] / vnorm).tolist())
            bar.update(done)
            bar.set_postfix(error=f"{sse / norm:.3g}", refresh=False)
            if hit:
                reason = StopReason.TARGET
            elif config.trials is not None and trials >= config.trials:
                reason = StopReason.TRIALS
            elif config.max_seconds is not None and time.perf_counter() - start >= config.max_seconds:
                reason = StopReason.TIME
    finally:
        bar.close()
    if curve_trials[-1] != trials:
        curve.append(train_set.sse(c, hid) / norm)
        vcurve.append(val_set.sse(c, hid) / vnorm)
        curve_trials.append(trials)

    def frozen(array: NDArray[_Number]) -> NDArray[_Number]:
        array.setflags(write=False)
        return array

    return TrainingResult(
        controller=MLPController.from_chromosome(c, **shape, input_scale=in_scale, output_scale=out_scale),
        curve=frozen(np.array(curve, dtype=np.float64)),
        curve_trials=frozen(np.array(curve_trials, dtype=np.int64)),
        validation_curve=None if validation is None else frozen(np.array(vcurve, dtype=np.float64)),
        trials=trials,
        accepted=accepted,
        elapsed=time.perf_counter() - start,
        stop_reason=reason,
        mutation_sigma=sigma,
        base_mutate_prob=base_p,
    )
