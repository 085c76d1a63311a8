"""Frames of a batch: vector_env(render_mode="rgb_array").render(env_index=...), SB3's get_images and video."""

import numpy as np
import pytest

import colony
from colony.controllers import RuleController
from colony.errors import ConfigError
from colony.sim import render

_TRAIL = (235, 150, 150)
_LABEL = (20, 20, 20)


def _run(env, steps):
    observations, _ = env.reset(seed=0, options={"poses": [[2.5, 5.5, 0.0]] * env.num_envs})
    for _ in range(steps):
        observations, *_ = env.step(np.full((env.num_envs, 2), 2.0, np.float32))


def test_a_frame_shows_the_trail_behind_each_robot_its_id_and_the_step():
    env = colony.vector_env("empty", 1, world_size=12, max_cycles=100, render_mode="rgb_array")
    _run(env, 10)  # 2 cells east, from x = 2.5 to 4.5
    frame = env.render(env_index=0)
    ppc = render.PIXELS_PER_CELL
    row = frame[int((12 - 5.5) * ppc)]
    assert tuple(row[int(3.0 * ppc)]) == _TRAIL  # behind the robot, on its path
    assert tuple(row[int(1.5 * ppc)]) != _TRAIL  # not before it started
    plain = render.draw_frame(env.worlds[0], env.poses, None, env.robot)
    beside = (slice(int((12 - 5.5 - 1.5) * ppc), int((12 - 5.5) * ppc)), slice(int(4.5 * ppc), int(6 * ppc)))
    assert (frame[beside] == _LABEL).all(axis=-1).any()  # the robot's id, up and right of it
    assert not (plain[beside] == _LABEL).all(axis=-1).any()
    assert (frame[:ppc] == _LABEL).all(axis=-1).any()  # the caption, top left
    assert not (plain[:ppc] == _LABEL).all(axis=-1).any()
    later = colony.vector_env("empty", 1, world_size=12, max_cycles=100, render_mode="rgb_array")
    _run(later, 11)
    assert not np.array_equal(later.render()[:ppc], frame[:ppc])  # "world 0 step 11", not "... step 10"


def test_render_chooses_worlds_and_each_is_its_own():
    env = colony.vector_env("maze", 3, num_worlds=3, world_size=14, render_mode="rgb_array")
    observations, _ = env.reset(seed=4)
    rule = RuleController()
    for _ in range(5):
        observations, *_ = env.step(rule.act(observations))
    frames = env.render(env_index=[2, 0])
    assert isinstance(frames, tuple) and len(frames) == 2
    assert np.array_equal(frames[1], env.render(env_index=0)) and not np.array_equal(frames[0], frames[1])
    for bad in (3, -1, True):
        with pytest.raises(ConfigError, match="env_index must be a world index from 0 to 2"):
            env.render(env_index=bad)


def test_one_world_renders_as_parallel_env_but_for_the_caption():
    vector = colony.vector_env("maze", 4, world_size=14, render_mode="rgb_array")
    parallel = colony.parallel_env("maze", 4, world_size=14, render_mode="rgb_array")
    observations, _ = vector.reset(seed=2)
    by_agent, _ = parallel.reset(seed=2)
    rule = RuleController()
    for _ in range(8):
        observations, *_ = vector.step(rule.act(observations))
        by_agent, *_ = parallel.step(dict(zip(parallel.agents, rule.act(np.stack(list(by_agent.values()))))))
    a, b = vector.render(), parallel.render()
    ppc = render.PIXELS_PER_CELL
    np.testing.assert_array_equal(a[2 * ppc:], b[2 * ppc:])


def test_render_without_a_render_mode_or_a_reset():
    assert colony.vector_env("maze", 2, world_size=14).render() is None
    with pytest.raises(ConfigError, match="reset"):
        colony.vector_env("maze", 2, world_size=14, render_mode="rgb_array").render()
    with pytest.raises(ConfigError, match="render_mode"):
        colony.vector_env("maze", 2, render_mode="human")


def test_sb3_get_images_and_render_give_every_worlds_frame():
    pytest.importorskip("stable_baselines3")
    envs = colony.sb3_vec_env("maze", 3, num_worlds=2, world_size=14, render_mode="rgb_array")
    envs.reset()
    images = envs.get_images()
    assert len(images) == 6 and images[0] is images[2] and images[3] is not images[0]
    assert images[0].shape == (14 * render.PIXELS_PER_CELL, 14 * render.PIXELS_PER_CELL, 3)
    np.testing.assert_array_equal(images[3], envs.env.render(env_index=1))
    # What VecVideoRecorder asks for: rgb_array mode, and render() giving one array (two worlds, tiled as SB3 tiles).
    assert envs.render_mode == "rgb_array" and envs.get_attr("render_mode") == ["rgb_array"] * 6
    assert envs.render().shape == (2 * images[0].shape[0], images[0].shape[1], 3)
    assert colony.sb3_vec_env("maze", 2, world_size=14).get_images() == [None, None]


def test_sb3s_video_recorder_records_the_worlds(tmp_path):
    pytest.importorskip("moviepy")  # VecVideoRecorder refuses to start without it
    from stable_baselines3.common.vec_env import VecVideoRecorder

    envs = colony.sb3_vec_env("maze", 3, num_worlds=2, world_size=14, render_mode="rgb_array")
    recorder = VecVideoRecorder(envs, str(tmp_path), record_video_trigger=lambda step: step == 0, video_length=3)
    recorder.reset()
    for _ in range(5):
        recorder.step(np.zeros((6, 2), np.float32))
    recorder.close()
    assert list(tmp_path.glob("*.mp4"))


def test_trails_keep_the_last_steps_oldest_first():
    trails = render.Trails(2, steps=4)
    trails.clear(np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))
    assert trails.paths().shape == (2, 1, 2)
    for x in range(1, 7):
        trails.add(np.array([[x, 0.0, 0.0], [x, 1.0, 0.0]]))
    np.testing.assert_array_equal(trails.paths()[0], [[3, 0], [4, 0], [5, 0], [6, 0]])
    np.testing.assert_array_equal(trails.paths()[1, :, 1], [1, 1, 1, 1])
