"""The paper's experiment end to end, at its full (small) size, with its findings checked."""

import json

import numpy as np
import pytest

from colony import cli
from colony.learning.dataset import load_dataset
from colony.learning.experiment import CONTROLLERS, WORLDS, check_findings
from colony.control.mlp import MLPController


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    assert cli.main(["reproduce", "--out", str(out), "--quiet"]) == 0
    return out, json.loads((out / "results.json").read_text())


def test_results_have_the_documented_shape(results):
    out, summary = results
    distance = summary["distance"]
    assert list(distance) == list(WORLDS)
    for world in WORLDS:
        assert list(distance[world]) == list(CONTROLLERS)
        for cell in distance[world].values():
            assert set(cell) == {"mean", "std", "steps", "stuck"}
            assert cell["mean"] >= 0 and cell["std"] >= 0 and 0 <= cell["stuck"] <= 30
    assert distance["empty"]["rule"]["steps"] == 100
    assert distance["maze"]["rule"]["steps"] == distance["aggregate"]["rule"]["steps"] == 1000
    csv_rows = (out / "results.csv").read_text().strip().splitlines()
    assert len(csv_rows) == 1 + len(WORLDS) * len(CONTROLLERS)
    for name in ("figure4_distance.png", "figure2_worlds.png", "figure1_robot.png", "training_curve.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_papers_findings_are_reproduced(results):
    _, summary = results
    d = {w: {c: v["mean"] for c, v in row.items()} for w, row in summary["distance"].items()}
    # Maze: rule and neural both travel far more than random; neural comes close to rule.
    assert d["maze"]["rule"] > 2 * d["maze"]["random"]
    assert d["maze"]["neural"] > 2 * d["maze"]["random"]
    assert d["maze"]["neural"] >= 0.75 * d["maze"]["rule"]
    # Aggregate: rule > neural > random.
    assert d["aggregate"]["rule"] > d["aggregate"]["neural"] > d["aggregate"]["random"]
    # Empty: all three move, and the rule controller is faster there than in the maze.
    assert min(d["empty"].values()) > 0
    assert d["empty"]["rule"] / 100 > d["maze"]["rule"] / 1000
    # Neural robots do not get stuck in Maze World; random ones do.
    assert summary["distance"]["maze"]["neural"]["stuck"] <= 2
    assert summary["distance"]["maze"]["random"]["stuck"] > 5
    assert summary["findings_not_met"] == [] == check_findings(summary["distance"])


def test_outputs_are_loadable(results):
    out, summary = results
    data = load_dataset(out / "dataset.cds")
    assert len(data) == 500 and data.metadata["world"] == "maze"
    net = MLPController.load(out / "neural_controller.npz")
    assert net.n_inputs == 7 and net.n_outputs == 2
    assert summary["training"]["final_error"] < 0.01 * summary["training"]["base_error"]
    # The recorded set holds corner escapes (Rule 2), which the network needs to learn.
    x = data.observations
    assert summary["training"]["rule2_examples"] == int((x.sum(axis=1) < 10.0).sum()) > 0


def test_same_seed_same_study(results, tmp_path):
    _, summary = results
    assert cli.main(["reproduce", "--out", str(tmp_path), "--quiet"]) == 0
    again = json.loads((tmp_path / "results.json").read_text())
    assert again["distance"] == summary["distance"]
    assert cli.main(["reproduce", "--out", str(tmp_path / "other"), "--quiet", "--seed", "4"]) == 0
    other = json.loads((tmp_path / "other" / "results.json").read_text())
    assert other["distance"] != summary["distance"]
