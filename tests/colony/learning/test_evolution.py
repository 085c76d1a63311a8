"""Fitness evolution: reproducible, resumable to the bit, the paper's mutation rule, and the CLI's files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from colony import cli
from colony.commands.evolve import output_paths
from colony.control.mlp import MLPController
from colony.errors import ConfigError
from colony.learning import evolution, evolution_state, optimizers
from colony.learning.evolution import EvolutionConfig, Fitness, Optimizer, evolve
from colony.learning.population import evaluate_networks
from colony.learning.training import TrainingConfig

SMALL = dict(world_size=12, worlds=2, robots=2, steps=60, generations=4, population=4)


def _config(**changes) -> EvolutionConfig:
    return EvolutionConfig(**{**SMALL, **changes})


@pytest.mark.parametrize("optimizer", ["cmaes", "mutation"])
def test_same_seed_same_run_and_another_seed_another(optimizer):
    a = evolve(_config(optimizer=optimizer))
    b = evolve(_config(optimizer=optimizer))
    c = evolve(_config(optimizer=optimizer, seed=1))
    np.testing.assert_array_equal(a.controller.to_chromosome(), b.controller.to_chromosome())
    np.testing.assert_array_equal(a.curve[:, 2:], b.curve[:, 2:])
    assert not np.array_equal(a.controller.to_chromosome(), c.controller.to_chromosome())
    assert a.curve.shape == (4, len(evolution.CURVE_COLUMNS))


@pytest.mark.parametrize("optimizer", ["cmaes", "mutation"])
def test_resumed_run_equals_an_uninterrupted_one(tmp_path, optimizer):
    whole = evolve(_config(optimizer=optimizer))
    state = tmp_path / "run.state.npz"
    first = evolve(_config(optimizer=optimizer, generations=2), state_path=state)
    assert first.generations == 2
    rest = evolve(_config(optimizer=optimizer), state_path=state, resume=True)
    assert rest.resumed_from == 2 and rest.generations == 4
    np.testing.assert_array_equal(rest.controller.to_chromosome(), whole.controller.to_chromosome())
    np.testing.assert_array_equal(rest.curve[:, 2:], whole.curve[:, 2:])
    with pytest.raises(ConfigError, match="other settings .*stuck_penalty"):
        evolve(_config(optimizer=optimizer, stuck_penalty=1.0), state_path=state, resume=True)


def test_a_standing_network_scores_minus_the_stuck_penalty():
    config = _config(fitness="distance", stuck_penalty=7.5)
    standing = np.zeros((1, MLPController.chromosome_length(7, 10, 2)))
    fitness, distance = evolution._evaluate(config, standing, evolution.scenarios(config, 0))
    assert distance[0] == 0.0
    assert fitness[0] == -7.5


def _forward(config):
    """A network that drives both wheels at 1 cell/s whatever it senses (its output biases), into walls."""
    chromosome = np.zeros((1, MLPController.chromosome_length(7, config.hidden, 2, config.bias)))
    chromosome[0, -2:] = 0.5
    return chromosome


def test_distance_fitness_subtracts_refused_moves_and_stuck_robots():
    config = _config(fitness="distance", refused_penalty=0.5, stuck_penalty=3.0, steps=150)
    forward = _forward(config)
    cases = evolution.scenarios(config, 0)
    fitness, distance = evolution._evaluate(config, forward, cases)
    runs = [evaluate_networks(w, forward, p, config.steps, n_hidden=config.hidden, bias=config.bias) for w, p in cases]
    assert sum(r.refused.sum() for r in runs) > 0 and sum(r.stuck.sum() for r in runs) > 0  # both penalties bite
    expected = np.mean([(r.distance - 0.5 * r.refused - 3.0 * r.stuck).mean() for r in runs])
    assert fitness[0] == pytest.approx(expected, rel=1e-12)
    assert distance[0] == pytest.approx(np.mean([r.distance.mean() for r in runs]), rel=1e-12)


@pytest.mark.parametrize(("fitness", "measure"), [("coverage", "cells"), ("floreano", "floreano")])
def test_coverage_and_floreano_fitness_are_the_runs_measures(fitness, measure):
    config = _config(fitness=fitness, steps=150)
    forward = _forward(config)
    cases = evolution.scenarios(config, 0)
    got, _ = evolution._evaluate(config, forward, cases)
    runs = [evaluate_networks(w, forward, p, config.steps, n_hidden=config.hidden, bias=config.bias) for w, p in cases]
    assert got[0] == pytest.approx(np.mean([getattr(r, measure).mean() for r in runs]), rel=1e-12)
    assert got[0] != evolution._evaluate(_config(fitness="distance", steps=150), forward, cases)[0][0]


def test_the_best_possible_fitness_bounds_each_fitness():
    assert _config(fitness="distance").best_fitness == pytest.approx(2.0 * 0.1 * 60)
    assert _config(fitness="floreano").best_fitness == 1.0
    assert _config(fitness="coverage").best_fitness == 13.0  # the cells along a 12-cell path, the start included
    assert EvolutionConfig().fitness is Fitness(EvolutionConfig().to_dict()["fitness"])
    with pytest.raises(ConfigError, match="fitness = 'speed': allowed is one of 'distance', 'floreano', 'coverage'"):
        EvolutionConfig(fitness="speed")


def test_mutation_follows_eq6_and_keeps_only_a_better_child():
    config = _config(optimizer="mutation", fitness="distance", population=6)
    x0 = np.linspace(-0.1, 0.1, MLPController.chromosome_length(7, 10, 2))
    strategy = optimizers.OnePlusLambda(config, x0)
    first = strategy.ask(0)
    np.testing.assert_array_equal(first[0], x0)  # the parent is evaluated again beside its children
    # E_current = E_base: probability min(1, 1/n + HB) = 1, every weight mutates.
    assert (first[1:] != x0).all()
    fitness = np.array([10.0, 3.0, 9.0, 11.0, 2.0, 1.0, 0.0])
    strategy.tell(first, fitness)
    np.testing.assert_array_equal(strategy.centre, first[3])
    # Near the longest path the shortfall is small, and mostly a single weight mutates.
    strategy.tell(first, np.array([config.longest_path - 0.01, 0, 0, 0, 0, 0, 0.0]))
    np.testing.assert_array_equal(strategy.centre, first[0])
    changed = (strategy.ask(1)[1:] != first[0]).sum(axis=1)
    assert changed.min() >= 1 and np.median(changed) <= 2


@pytest.mark.parametrize("optimizer", ["cmaes", "mutation"])
def test_evolution_raises_the_distance_of_the_kept_network(optimizer):
    # Empty world, distance alone: the fitness rewards driving fast, at most 20 world units here.
    config = _config(optimizer=optimizer, fitness="distance", world="empty", world_size=16, worlds=1, robots=3,
                     steps=100, generations=10, population=8, stuck_penalty=0.0, refused_penalty=0.0)
    curve = evolve(config).curve
    assert curve[-1, 5] > 3 * curve[0, 5]
    np.testing.assert_array_equal(curve[:, 4], curve[:, 5])  # no penalties: fitness is distance


def test_config_file_and_flags(tmp_path):
    path = tmp_path / "evolve.toml"
    path.write_text('optimizer = "mutation"\nsteps = 50\nstuck_penalty = 3.0\n')
    config = EvolutionConfig.load(path, seed=9)
    assert (config.optimizer, config.steps, config.stuck_penalty, config.seed) == (Optimizer.MUTATION, 50, 3.0, 9)
    path.write_text('steps = 50\nspeed = 2\n')
    with pytest.raises(ConfigError, match=r"unknown setting\(s\) \['speed'\]"):
        EvolutionConfig.load(path)
    with pytest.raises(ConfigError, match="population = 1: allowed is an integer >= 2"):
        EvolutionConfig(population=1)


def test_cli_writes_weights_curve_plot_state_and_resumes(tmp_path, capsys):
    config = tmp_path / "small.json"
    config.write_text(json.dumps({**SMALL, "generations": 2}))
    out = tmp_path / "net.npz"
    argv = ["evolve", "--out", str(out), "--config", str(config), "--quiet"]
    assert cli.main(argv) == 0
    paths = output_paths(str(out))
    net = MLPController.load(paths["weights"])
    assert (net.n_inputs, net.n_hidden, net.n_outputs) == (7, 10, 2)
    rows = paths["curve"].read_text().splitlines()
    assert rows[0].split(",") == list(evolution.CURVE_COLUMNS) and len(rows) == 3
    assert paths["plot"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = json.loads(paths["summary"].read_text())
    assert summary["generations"] == 2 and summary["held_out"]["robots"] == 10
    assert "unseen maze layouts" in capsys.readouterr().out
    assert cli.main(argv) == 2  # an existing run is neither overwritten nor continued by default
    assert "--resume" in capsys.readouterr().err
    assert cli.main(argv + ["--resume", "--generations", "3"]) == 0
    summary = json.loads(paths["summary"].read_text())
    assert (summary["resumed_from"], summary["generations"]) == (2, 3)
    assert cli.main(argv + ["--force", "--seed", "4"]) == 0
    assert json.loads(paths["summary"].read_text())["config"]["seed"] == 4
    assert cli.main(argv + ["--force", "--fitness", "floreano"]) == 0
    summary = json.loads(paths["summary"].read_text())
    assert summary["config"]["fitness"] == "floreano"
    assert summary["held_out"]["network_cells"] >= 1 and summary["held_out"]["rule_cells"] >= 1
    assert "floreano fitness" in capsys.readouterr().out


def test_the_cli_names_the_default_fitness(capsys):
    with pytest.raises(SystemExit):
        cli.main(["evolve", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert f"(default: {EvolutionConfig().fitness.value})" in text and "--fitness {coverage,distance,explore,floreano}" in text


def test_the_study_runs_the_gradient_and_evolved_networks_beside_the_paper_network(monkeypatch):
    from colony.study import learners
    from colony.study.config import StudyConfig
    from colony.study.replicate import run_task

    monkeypatch.setattr(learners, "HELD_OUT_STEPS", 30)
    config = StudyConfig(seeds=(0,), robots=3, repetitions=2, world_size=16, train_steps=20, steps_maze=60,
                         steps_aggregate=60, steps_empty=20, training=TrainingConfig.paper(trials=3000), resamples=199,
                         controllers=("rule", "random", "neural", "gradient", "evolved"),
                         evolution=EvolutionConfig(bias=False, generations=2))
    result = run_task(config, 0)
    for world in ("maze", "aggregate", "empty"):
        cells = result["worlds"][world]["controllers"]
        assert set(cells) == {"rule", "random", "neural", "gradient", "evolved"}
    training = result["training"]
    assert training["evolved"]["generations"] == 2
    # L-BFGS fits the recorded examples more closely than the GA's short budget.
    assert training["gradient"]["final_error"] < training["neural"]["final_error"]
    for name in ("neural", "gradient", "evolved"):
        assert training[name]["held_out_action_error"] > 0.0
    # The copies of the rule controller copy it more closely than the network that never saw it.
    assert training["gradient"]["held_out_action_error"] < training["evolved"]["held_out_action_error"]


def test_a_state_file_not_named_npz_is_written_and_resumed_in_place(tmp_path):
    state = tmp_path / "run.state"
    config = _config(generations=2)
    first = evolve(config, state_path=state)
    assert state.is_file() and not (tmp_path / "run.state.npz").exists()
    again = evolve(_config(generations=3), state_path=state, resume=True)
    assert again.resumed_from == first.generations and again.generations == 3


def test_a_run_does_not_depend_on_the_blas_thread_count():
    # A study's task runs in the calling process (BLAS on every core) or in a worker (one thread):
    # CMA-ES's eigendecompositions sum in another order on more threads unless held to one.
    from threadpoolctl import threadpool_info, threadpool_limits

    if max((lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"), default=1) < 2:
        pytest.skip("BLAS runs on one thread here")
    config = _config(generations=12, steps=60)
    weights = []
    for count in (1, 2):
        with threadpool_limits(limits=count, user_api="blas"):
            weights.append(evolve(config).controller.to_chromosome())
    np.testing.assert_array_equal(weights[0], weights[1])


@pytest.fixture(scope="module")
def two_generations(tmp_path_factory):
    """The state file of a two-generation run, and its config."""
    state = tmp_path_factory.mktemp("state") / "run.state.npz"
    config = _config(generations=2)
    evolve(config, state_path=state)
    return state, config


def edited_state(source, target, *, stamp=False, **arrays):
    """``source``'s members with ``arrays`` replaced, dropped (None) or added, saved as numpy saves them;
    with ``stamp``, the digest recomputed to match (as an editor who knows the format would)."""
    from colony.learning.evolution_state import _state_digest

    with np.load(source) as data:
        members = {key: data[key] for key in data.files}
    members.update(arrays)
    if stamp:
        members["digest"] = np.array(_state_digest({k: members[k] for k in ("config", "curve", "candidates", "fitness")}))
    np.savez(target, **{key: value for key, value in members.items() if value is not None})
    return target


@pytest.mark.parametrize(("change", "message"), [
    ({"config": np.array(json.dumps([1, 2]))}, "its config is a list, not a table of settings"),
    ({"config": np.array("{\"optimizer\": ")}, "its config is not JSON"),
    ({"curve": np.zeros(7)}, r"curve must have shape \(2, 7\), got \(7,\)"),
    ({"curve": np.zeros((4, 7))}, r"curve must have shape \(2, 7\), got \(4, 7\)"),
    ({"fitness": np.full((2, 4), np.nan)}, "fitness holds NaN or infinite values"),
    ({"candidates": np.zeros((2, 4, 5))}, r"candidates must have shape \(2, 4, 102\)"),
])
def test_a_state_file_that_does_not_hold_together_is_refused(tmp_path, two_generations, change, message):
    state, config = two_generations
    bad = edited_state(state, tmp_path / "bad.state.npz", stamp=True, **change)
    with pytest.raises(ConfigError, match=rf"cannot resume from '.*bad.state.npz': {message}"):
        evolve(_config(generations=3), state_path=bad, resume=True)


def test_a_state_with_two_generations_of_history_and_four_of_curve_does_not_resume_from_four(tmp_path, two_generations):
    state, _ = two_generations
    with np.load(state) as data:
        curve = data["curve"]
    bad = edited_state(state, tmp_path / "bad.state.npz", stamp=True, curve=np.vstack([curve, curve]))
    with pytest.raises(ConfigError, match="curve must have shape"):
        evolve(_config(generations=6), state_path=bad, resume=True)


def test_a_state_without_a_digest_is_refused_with_the_reason(tmp_path, two_generations):
    state, config = two_generations
    with np.load(state) as data:
        fitness = data["fitness"] * 2  # an edit whose author removed the digest rather than recompute it
    bad = edited_state(state, tmp_path / "bad.state.npz", digest=None, fitness=fitness)
    with pytest.raises(ConfigError, match=r"cannot resume from '.*bad.state.npz': it has no digest \(written by a "
                                          r"colony older than the digest, or the digest was removed\)"):
        evolve(_config(generations=3), state_path=bad, resume=True)


def test_an_edited_value_breaks_the_digest(tmp_path, two_generations):
    state, _ = two_generations
    with np.load(state) as data:
        fitness = data["fitness"].copy()
        assert str(data["digest"]).startswith("sha256:")
    fitness[1, 2] += 1.0
    bad = edited_state(state, tmp_path / "bad.state.npz", fitness=fitness)
    with pytest.raises(ConfigError, match="do not match its digest"):
        evolve(_config(generations=3), state_path=bad, resume=True)


def test_a_declared_billion_generations_is_refused_before_allocation(tmp_path, two_generations):
    import tracemalloc
    import zipfile

    state, _ = two_generations
    bad = tmp_path / "bomb.state.npz"
    with zipfile.ZipFile(state) as old, zipfile.ZipFile(bad, "w", zipfile.ZIP_DEFLATED) as new:
        for name in old.namelist():
            if name != "candidates.npy":
                new.writestr(name, old.read(name))
        with new.open("candidates.npy", "w", force_zip64=True) as member:
            np.lib.format.write_array_header_1_0(member, {"descr": "<f8", "fortran_order": False,
                                                          "shape": (10**9, 6, 102)})
            member.write(bytes(2**20))
    tracemalloc.start()
    try:
        with pytest.raises(ConfigError, match=r"bomb.state.npz.*declare 4.5 TiB"):
            evolve(_config(generations=3), state_path=bad, resume=True)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 20 * 2**20


def test_a_config_file_that_is_not_utf8_names_the_byte(tmp_path):
    path = tmp_path / "evolve.toml"
    path.write_bytes(b'steps = 50\noptimizer = "mutati\xe9n"\n')
    with pytest.raises(ConfigError, match=r"evolve.toml' is not UTF-8 text: byte 0xe9 at offset 30 \(line 2, column 20\)"):
        EvolutionConfig.load(path)
    path.write_bytes(b"[" * 100_000)
    with pytest.raises(ConfigError, match="evolve.toml"):
        EvolutionConfig.load(path)


def test_mutated_state_files_are_refused_or_resume_exactly(tmp_path, two_generations):
    """Seeded mutations of a real state file: ConfigError, or exactly the generations that were saved."""
    import zipfile

    from mutation import Mutator, fuzz_files

    state, config = two_generations
    expected = evolution_state.load_state(state, config)
    deflated = tmp_path / "deflated.state.npz"
    with zipfile.ZipFile(state) as old, zipfile.ZipFile(deflated, "w", zipfile.ZIP_DEFLATED) as new:
        for name in old.namelist():
            new.writestr(name, old.read(name))
    tokens = (b"\x93NUMPY\x01\x00", b"'shape': (1000000000, 6, 102), ", b"|O", b"<U99999", b"PK\x01\x02", b"\xff" * 8,
              b"[1, 2]", b"NaN", b"\x00" * 16)

    def check(loaded, data):
        for got, want in zip(loaded, expected):
            np.testing.assert_array_equal(np.array(got), np.array(want))

    for original in (state, deflated):
        outcome = fuzz_files(lambda path: evolution_state.load_state(path, config), original.read_bytes(), tmp_path,
                             ".state.npz", count=2000, mutator=Mutator(6, tokens), allowed=ConfigError, check=check)
        print(f"evolve state ({original.name}): {outcome}")
        assert outcome.escapes == [], outcome.escapes[:5]
        assert outcome.refused > 1800


def test_a_setting_is_read_by_its_one_name():
    with pytest.raises(ConfigError, match=r"unknown setting\(s\) \['n_hidden'\]"):
        EvolutionConfig.from_mapping({"n_hidden": 5})


def test_a_resumed_curve_counts_seconds_on_from_the_earlier_sessions(tmp_path, two_generations):
    """The state says its two generations took 1000 s; the resumed generation's seconds count on from there."""
    state, _ = two_generations
    with np.load(state) as data:
        curve = data["curve"].copy()
    curve[:, 1] = [500.0, 1000.0]
    resumed = edited_state(state, tmp_path / "long.state.npz", stamp=True, curve=curve)
    result = evolve(_config(generations=3), state_path=resumed, resume=True)
    assert result.curve[:2, 1].tolist() == [500.0, 1000.0]
    assert 1000.0 < result.curve[2, 1] < 1000.0 + 600


def test_seeded_edits_of_a_states_fitness_are_refused_with_the_digest_kept_or_removed(tmp_path, two_generations):
    """The attack on the optional digest: edited fitness in a state whose digest was removed (or left stale)."""
    from mutation import SCALE

    state, _ = two_generations
    with np.load(state) as data:
        fitness = data["fitness"]
    rng = np.random.default_rng(25)
    for trial in range(20 * SCALE):
        edited = fitness.copy()
        edited.flat[rng.integers(edited.size)] += rng.choice([1e-9, 0.5, 100.0])
        removed = trial % 2 == 0
        bad = edited_state(state, tmp_path / f"bad{trial}.state.npz", fitness=edited,
                           **({"digest": None} if removed else {}))
        with pytest.raises(ConfigError, match="it has no digest" if removed else "do not match its digest"):
            evolve(_config(generations=3), state_path=bad, resume=True)
