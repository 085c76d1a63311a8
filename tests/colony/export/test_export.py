"""colony export: a recording as a Minari dataset Minari loads, and as tidy Parquet and CSV tables."""

import json
import sys

import minari
import numpy as np
import pyarrow.csv as pcsv
import pyarrow.parquet as pq
import pytest

from colony import cli, load_dataset
from colony.errors import MissingExtraError
from colony.export.minari_dataset import robot_episodes, write_minari
from colony.learning.dataset import Dataset

ROBOTS, STEPS = 3, 6


@pytest.fixture
def recording(tmp_path):
    path = tmp_path / "run.cds"
    assert cli.main(["record", "--out", str(path), "--steps", str(STEPS), "--robots", str(ROBOTS), "--size", "14"]) == 0
    return path


def test_minari_loads_one_episode_per_robot_with_rewards_and_poses(recording, tmp_path, monkeypatch, capsys):
    root = tmp_path / "datasets"
    assert cli.main(["export", str(recording), "--to", "minari", "--out", str(root)]) == 0
    assert "colony/maze/run-v0" in capsys.readouterr().out
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    loaded = minari.load_dataset("colony/maze/run-v0")
    data = load_dataset(recording)
    assert loaded.total_episodes == ROBOTS and loaded.total_steps == ROBOTS * (STEPS - 1)
    assert json.loads(loaded.storage.metadata["description"])["seed"] == 0
    for robot, episode in enumerate(loaded.iterate_episodes()):
        rows = np.flatnonzero(data.robot == robot)  # steps 0..5 of this robot, in order
        np.testing.assert_array_equal(episode.observations, data.observations[rows])
        np.testing.assert_array_equal(episode.actions, data.actions[rows[:-1]])
        np.testing.assert_array_equal(episode.rewards, data.rewards[rows[:-1]])
        np.testing.assert_array_equal(episode.infos["pose"], data.poses[rows])
        np.testing.assert_array_equal(episode.infos["robot"].ravel(), np.full(STEPS, robot))
        assert episode.truncations.tolist() == [False] * (STEPS - 2) + [True] and not episode.terminations.any()
        assert episode.rewards.any()
    # An existing dataset is kept unless --force.
    assert cli.main(["export", str(recording), "--to", "minari", "--out", str(root)]) == 2
    assert "exists" in capsys.readouterr().err
    assert cli.main(["export", str(recording), "--to", "minari", "--out", str(root), "--force",
                     "--dataset-id", "colony/maze/again-v0"]) == 0


def test_a_simulated_recording_recovers_its_env_in_the_recorded_world(recording, tmp_path, monkeypatch, capsys):
    assert cli.main(["export", str(recording), "--to", "minari"]) == 0  # no --out: beside the recording
    root = recording.parent / "minari_datasets"
    assert f"MINARI_DATASETS_PATH={root}" in capsys.readouterr().out
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    loaded = minari.load_dataset("colony/maze/run-v0")
    assert loaded.spec.env_spec.id == "colony/Maze-v0"
    env = loaded.recover_environment()
    data = load_dataset(recording)
    assert env.spec.kwargs["max_cycles"] == STEPS
    first = next(loaded.iterate_episodes())
    # The recovered env is the recording's world: from robot 0's recorded pose it senses what the recording holds.
    observation, _ = env.reset(seed=0, options={"poses": data.poses[data.robot == 0][:1]})
    np.testing.assert_array_equal(observation, first.observations[0])
    assert env.unwrapped.unwrapped_parallel.world.to_text() == data.metadata["world_map"]
    observation, reward, _, _, _ = env.step(first.actions[0])
    np.testing.assert_array_equal(observation, first.observations[1])
    assert reward == first.rewards[0]


def test_the_export_help_says_where_minari_datasets_go(capsys):
    with pytest.raises(SystemExit):
        cli.main(["export", "--help"])
    assert "minari_datasets beside RECORDING" in " ".join(capsys.readouterr().out.split())


def test_a_robot_recording_exports_with_nan_rewards_and_its_odometry(tmp_path, monkeypatch):
    data = Dataset(np.arange(28, dtype=np.float32).reshape(4, 7), np.ones((4, 2), np.float32), np.array([7, 9, 7, 9]),
                   np.array([0, 0, 1, 1]), np.array([True, False, True, True]), {"source": "hardware", "world": "physical"},
                   odometry=np.array([[0.0, 0.0], [np.nan, np.nan], [3.0, 4.0], [5.0, 6.0]]))
    data.observations[1] = np.nan
    episodes = robot_episodes(data)
    assert [e["infos"]["robot"][0, 0] for e in episodes] == [7, 9]
    assert np.isnan(episodes[0]["rewards"]).all()
    np.testing.assert_array_equal(episodes[1]["infos"]["odometry"], [[np.nan, np.nan], [5.0, 6.0]])
    write_minari(data, "colony/physical/robots-v0", tmp_path)
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    loaded = minari.load_dataset("colony/physical/robots-v0")
    second = list(loaded.iterate_episodes())[1]
    assert np.isnan(second.observations[0]).all() and second.infos["valid"].ravel().tolist() == [False, True]


@pytest.mark.parametrize("fmt", ["parquet", "csv"])
def test_the_tidy_table_has_every_row_and_value(recording, fmt, capsys):
    assert cli.main(["export", str(recording), "--to", fmt]) == 0
    out = recording.with_suffix("." + fmt)
    table = pq.read_table(out) if fmt == "parquet" else pcsv.read_csv(out)
    data = load_dataset(recording)
    assert table.num_rows == len(data) == ROBOTS * STEPS
    assert table.column_names == ["robot", "step", "valid", *[f"obs_{k}" for k in range(7)], "left", "right",
                                  "reward", "x", "y", "heading"]
    columns = table.to_pydict()
    np.testing.assert_array_equal(columns["robot"], data.robot)
    # float32 values survive the text exactly (read back as float32; reward and pose are float64).
    np.testing.assert_array_equal(np.float32(columns["obs_3"]), data.observations[:, 3])
    np.testing.assert_array_equal(np.float32(columns["right"]), data.actions[:, 1])
    np.testing.assert_array_equal(columns["reward"], data.rewards)
    np.testing.assert_array_equal(columns["heading"], data.poses[:, 2])
    metadata = (json.loads(table.schema.metadata[b"colony"]) if fmt == "parquet"
                else json.loads(out.with_name(out.name + ".json").read_text()))
    assert metadata["world_map"] == data.metadata["world_map"]
    assert cli.main(["export", str(recording), "--to", fmt]) == 2  # an existing output is refused
    assert "--force" in capsys.readouterr().err


def test_csv_is_written_without_pyarrow(recording, monkeypatch):
    with monkeypatch.context() as patched:
        patched.setitem(sys.modules, "pyarrow", None)
        assert cli.main(["export", str(recording), "--to", "csv"]) == 0
        assert cli.main(["export", str(recording), "--to", "parquet"]) == 2  # parquet still needs it
    table = pcsv.read_csv(recording.with_suffix(".csv")).to_pydict()
    data = load_dataset(recording)
    assert table["valid"] == data.valid.tolist()
    np.testing.assert_array_equal(np.float32(table["obs_0"]), data.observations[:, 0])
    np.testing.assert_array_equal(table["x"], data.poses[:, 0])


def test_bad_requests_are_refused_by_name(recording, tmp_path, capsys, monkeypatch):
    assert cli.main(["export", str(tmp_path / "none.cds"), "--to", "csv"]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert cli.main(["export", str(recording), "--to", "csv", "--out", str(recording)]) == 2
    assert cli.main(["export", str(recording), "--to", "parquet", "--dataset-id", "x"]) == 2
    assert "--to minari" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["export", str(recording), "--to", "hdf5"])
    monkeypatch.setitem(sys.modules, "minari", None)
    assert cli.main(["export", str(recording), "--to", "minari", "--out", str(tmp_path)]) == 2
    assert "pip install -e '.[export]' in a colony checkout" in capsys.readouterr().err
    with pytest.raises(MissingExtraError):
        write_minari(load_dataset(recording), "colony/x/y-v0", tmp_path)


def test_a_robot_recordings_host_time_and_link_view_are_columns_of_the_table(tmp_path):
    from colony.learning.dataset import write_dataset
    from colony.logs.link_view import LINK_FIELDS

    link = np.arange(2 * len(LINK_FIELDS), dtype=np.float64).reshape(2, len(LINK_FIELDS))
    data = Dataset(np.zeros((2, 7), np.float32), np.zeros((2, 2), np.float32), np.array([4, 5]), np.array([0, 0]),
                   np.ones(2, bool), {"source": "hardware", "num_sensors": 7, "num_actions": 2},
                   odometry=np.ones((2, 2)), times=np.array([1.8e9, 1.8e9 + 0.5]), link=link)
    path = write_dataset(tmp_path / "robots.cds", data)
    assert cli.main(["export", str(path), "--to", "parquet"]) == 0
    table = pq.read_table(path.with_suffix(".parquet"))
    assert table.column_names[-1 - len(LINK_FIELDS):] == ["time", *(f"link_{name}" for name in LINK_FIELDS)]
    np.testing.assert_array_equal(table["time"].to_numpy(), data.times)
    for k, name in enumerate(LINK_FIELDS):
        np.testing.assert_array_equal(table[f"link_{name}"].to_numpy(), link[:, k])
