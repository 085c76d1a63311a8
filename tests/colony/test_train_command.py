"""``colony train`` trains on the paper's settings unless told otherwise: no bias terms, per-example acceptance."""

import pytest

from colony import cli
from colony.control.mlp import MLPController
from colony.learning.training import Acceptance, TrainingConfig


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    data = tmp_path_factory.mktemp("train") / "run.cds"
    assert cli.main(["record", "--out", str(data), "--steps", "20", "--robots", "4", "--size", "20"]) == 0
    return data


def test_the_paper_settings_by_default(recording, tmp_path, capsys):
    weights = tmp_path / "paper.npz"
    assert cli.main(["train", str(recording), "--out", str(weights), "--trials", "2000", "--quiet"]) == 0
    assert not MLPController.load(weights).bias
    assert "(no bias, example acceptance: the paper's settings)" in capsys.readouterr().out


def test_the_projects_alternatives_on_request(recording, tmp_path, capsys):
    weights = tmp_path / "project.npz"
    assert cli.main(["train", str(recording), "--out", str(weights), "--trials", "2000", "--quiet", "--bias",
                     "--acceptance", "dataset"]) == 0
    assert MLPController.load(weights).bias
    assert "(with bias, dataset acceptance: not the paper's settings)" in capsys.readouterr().out


def test_training_config_paper():
    config = TrainingConfig.paper(hidden=4)
    assert (config.bias, config.acceptance, config.hidden) == (False, Acceptance.EXAMPLE, 4)
    assert TrainingConfig.paper(bias=True).bias
