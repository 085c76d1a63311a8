"""Recordings keep rewards and poses (simulation) and odometry (robots); version 1 files still load."""

from pathlib import Path

import numpy as np
import pytest

import colony
from colony import DatasetError
from colony.control.controllers import RuleController
from colony.control.rollout import run, run_env
from colony.learning.recording import recording_metadata
from colony.learning.dataset import FORMAT_VERSION, Dataset, DatasetWriter, load_dataset, write_dataset

GOLDEN = Path(__file__).parent / "golden" / "v1.cds"
META = {"source": "sim", "num_sensors": 7, "num_actions": 2}


def test_a_version_1_recording_written_before_the_columns_loads_unchanged():
    # golden/v1.cds was written by the format-1 writer from these draws (see its metadata note).
    rng = np.random.default_rng(0)
    observations, actions, valid = [], [], []
    for t in range(3):
        obs = rng.uniform(0, 5, (4, 7)).astype(np.float32)
        if t == 1:
            obs[1] = np.nan
        observations.append(obs)
        actions.append(rng.uniform(-2, 2, (4, 2)).astype(np.float32))
        valid.append(np.arange(4) != 1 if t == 1 else np.ones(4, bool))
    data = load_dataset(GOLDEN)
    assert data.metadata["format_version"] == 1 and data.metadata["complete"] is True
    assert data.metadata["order_checked"] is False and "incomplete" not in data.metadata
    np.testing.assert_array_equal(data.observations, np.concatenate(observations))
    np.testing.assert_array_equal(data.actions, np.concatenate(actions))
    np.testing.assert_array_equal(data.valid, np.concatenate(valid))
    np.testing.assert_array_equal(data.step, np.repeat(np.arange(3), 4))
    assert data.columns == () and data.rewards is None and data.poses is None and data.odometry is None


def test_every_recording_is_written_in_the_current_version_whose_order_is_checked(tmp_path):
    with DatasetWriter(tmp_path / "plain.cds", META) as writer:
        writer.append(np.zeros((2, 7)), np.zeros((2, 2)), [0, 1], 0)
    meta = load_dataset(tmp_path / "plain.cds").metadata
    assert meta["format_version"] == FORMAT_VERSION == 4 and meta["order_checked"] is True and meta["complete"] is True


def test_a_version_2_recording_still_loads_and_says_it_has_no_order_check():
    data = load_dataset(GOLDEN.with_name("v2.cds"))  # written by colony 76fe32b's writer: see its note
    rng = np.random.default_rng(0)
    draws = [(rng.uniform(0, 5, (3, 7)), rng.uniform(-2, 2, (3, 2))) for _ in range(2)]
    assert data.metadata["format_version"] == 2 and data.metadata["complete"] is True
    assert data.metadata["order_checked"] is False
    np.testing.assert_array_equal(data.observations, np.concatenate([o for o, _ in draws]).astype(np.float32))
    np.testing.assert_array_equal(data.rewards, [0, 0, 0, 1, 1, 1])


def test_a_simulated_run_records_each_steps_reward_and_pose(tmp_path):
    world = colony.make_world("maze", 20, seed=0)
    poses = colony.random_poses(world, 5, np.random.default_rng(0))
    spec = colony.RobotSpec()
    path = tmp_path / "run.cds"
    with DatasetWriter(path, recording_metadata(world, RuleController(), spec, seed=0)) as writer:
        trajectory = run(world, RuleController(), poses, 30, spec, writer=writer)
    data = load_dataset(path)
    assert data.metadata["format_version"] == FORMAT_VERSION and data.columns == ("reward", "pose")
    # Row (t, i) holds the pose robot i sensed at and the path its step travelled, to the bit.
    np.testing.assert_array_equal(data.poses.reshape(30, 5, 3), trajectory.poses[:-1])
    np.testing.assert_array_equal(data.rewards.reshape(30, 5), trajectory.travelled)
    assert data.rewards.dtype == np.float64 and (data.rewards > 0).any()


def test_the_dict_api_records_rewards_and_poses_from_the_env(tmp_path):
    env = colony.parallel_env(world="maze", num_robots=3, world_size=16, max_cycles=12)
    env.reset(seed=2)
    path = tmp_path / "env.cds"
    with DatasetWriter(path, recording_metadata(env.world, RuleController(), env.robot, seed=2)) as writer:
        totals = run_env(env, RuleController(), seed=2, writer=writer)
    data = load_dataset(path)
    per_robot = [data.rewards[data.robot == i].sum() for i in range(3)]
    np.testing.assert_allclose(per_robot, [totals[f"robot_{i}"] for i in range(3)], rtol=0, atol=1e-12)
    # The first rows' poses are where reset(seed=2) put the robots.
    _, infos = env.reset(seed=2)
    np.testing.assert_array_equal(data.poses[:3], np.stack([infos[a]["pose"] for a in env.agents]))


def test_the_writer_insists_on_the_columns_it_declared(tmp_path):
    with DatasetWriter(tmp_path / "a.cds", {**META, "columns": ["reward"]}) as writer:
        with pytest.raises(DatasetError, match=r"lacks \['reward'\]"):
            writer.append(np.zeros((2, 7)), np.zeros((2, 2)), [0, 1], 0)
        with pytest.raises(DatasetError, match=r"undeclared \['pose'\]"):
            writer.append(np.zeros((2, 7)), np.zeros((2, 2)), [0, 1], 0, reward=[1, 2], pose=np.zeros((2, 3)))
        writer.append(np.zeros((2, 7)), np.zeros((2, 2)), [0, 1], 0, reward=[0.5, 0.25])
    assert load_dataset(tmp_path / "a.cds").rewards.tolist() == [0.5, 0.25]
    with pytest.raises(DatasetError, match="columns must be a list of names"):
        DatasetWriter(tmp_path / "b.cds", {**META, "columns": ["speed"]})


def test_concatenation_keeps_a_column_some_parts_lack_as_nan(tmp_path):
    with_odometry = Dataset(np.zeros((2, 7), np.float32), np.zeros((2, 2), np.float32), np.array([3, 4]),
                            np.zeros(2, np.int64), np.ones(2, bool), {"source": "hardware"},
                            odometry=np.array([[1.0, 2.0], [3.0, 4.0]]))
    plain = Dataset(np.ones((1, 7), np.float32), np.ones((1, 2), np.float32), np.array([0]), np.array([0]),
                    np.ones(1, bool), {"source": "sim"})
    joined = Dataset.concatenate([with_odometry, plain])
    assert joined.columns == ("odometry",) and joined.rewards is None
    np.testing.assert_array_equal(joined.odometry[:2], with_odometry.odometry)
    assert np.isnan(joined.odometry[2]).all()
    again = load_dataset(write_dataset(tmp_path / "joined.cds", joined))
    np.testing.assert_array_equal(again.odometry, joined.odometry)


def test_a_mock_robot_recording_keeps_odometry_host_time_and_the_links_view(tmp_path):
    import time

    from colony.learning.dataset_rows import LINK_FIELDS
    from tools.collect_from_robots import main

    out = tmp_path / "mock.cds"
    before = time.time()
    assert main(["--mock", "can", "--steps", "40", "--out", str(out), "--quiet", "--robots", "1,2"]) == 0
    after = time.time()
    data = load_dataset(out)
    assert data.columns == ("odometry", "time", "link") and data.odometry.shape == (len(data), 2)
    # Host time: one per cycle, both robots' rows alike, 50 Hz apart on the schedule, within the run.
    times = data.times.reshape(40, 2)
    assert (times[:, 0] == times[:, 1]).all() and before < times[0, 0] and times[-1, 0] < after
    np.testing.assert_allclose(np.diff(times[:, 0]).mean(), 1 / 50, rtol=0.2)
    assert data.link.shape == (len(data), len(LINK_FIELDS))
    status = data.link[:, LINK_FIELDS.index("status")].astype(int)
    assert {data.metadata["link_statuses"][code] for code in status} == {"enabled"}
    np.testing.assert_array_equal(data.link[::2, LINK_FIELDS.index("cycles")], np.arange(1, 41))
    travel = data.odometry[data.robot == 1]
    known = np.isfinite(travel).all(axis=1)
    assert known[-10:].all() and np.abs(np.diff(travel[known], axis=0)).sum() > 0  # the wheels turned
