"""A trajectory's behaviour measures on paths drawn by hand: coverage, displacement, turning, when and how long stuck."""

import numpy as np
import pytest

from colony.control.rollout import Trajectory


def _trajectory(xy, heading=None):
    """A Trajectory of one or more robots from (T+1, N, 2) positions (headings 0 unless given)."""
    xy = np.asarray(xy, np.float64)
    if xy.ndim == 2:
        xy = xy[:, None, :]
    h = np.zeros(xy.shape[:2]) if heading is None else np.asarray(heading, np.float64).reshape(xy.shape[:2])
    poses = np.concatenate([xy, h[..., None]], axis=2)
    travelled = np.hypot(*np.diff(xy, axis=0).transpose(2, 0, 1))
    return Trajectory(poses, travelled, np.zeros((len(xy) - 1, xy.shape[1], 2), np.float32))


def test_cells_visited_counts_distinct_cells_not_steps():
    # Out along a row of 4 cells and back: 8 moves, 4 cells.
    x = [0.5, 1.5, 2.5, 3.5, 3.6, 2.5, 1.5, 0.5, 0.6]
    t = _trajectory(np.c_[x, np.full(9, 0.5)])
    assert t.cells_visited().tolist() == [4]
    assert t.cells_visited(cell_size=2.0).tolist() == [2]
    # Circling inside one cell covers one cell however far it drives.
    angle = np.linspace(0, 20 * np.pi, 400)
    circle = _trajectory(np.c_[5.5 + 0.3 * np.cos(angle), 5.5 + 0.3 * np.sin(angle)])
    assert circle.cells_visited().tolist() == [1] and circle.distance[0] > 18
    # Two robots at once, the second on a column (cells (0,0), (0,1), (0,2)).
    both = _trajectory(np.stack([np.c_[x, np.full(9, 0.5)], np.c_[np.full(9, 0.5), np.linspace(0.5, 2.5, 9)]], 1))
    assert both.cells_visited().tolist() == [4, 3]


def test_displacement_is_start_to_end():
    t = _trajectory([[1.0, 1.0], [4.0, 1.0], [4.0, 5.0]])
    assert t.displacement.tolist() == pytest.approx([5.0]) and t.distance.tolist() == pytest.approx([7.0])


def test_turning_wraps_round_pi():
    heading = [3.1, -3.1, -3.0, -3.0]  # across +-pi: turns of 0.083, 0.1, 0
    t = _trajectory(np.zeros((4, 2)) + 2.0, heading)
    assert t.turning.tolist() == pytest.approx([(2 * np.pi - 6.2 + 0.1) / 3])


def test_a_robot_is_stuck_from_the_step_its_window_is_confined():
    # Drives 10 cells in 50 steps (0.2 a step), then stays at x = 11 for 150 steps.
    moving = np.c_[np.linspace(1.0, 11.0, 51), np.full(51, 1.0)]
    xy = np.r_[moving, np.c_[np.full(150, 11.0), np.full(150, 1.0)]]
    t = _trajectory(xy)
    stuck = t.stuck_steps(window=100)
    assert stuck.shape == (201, 1)
    # Stuck at step s once poses s-100 .. s lie within a cell of pose s (x = 11): poses from 46 on
    # (x = 10.2) do, pose 45 (x = 10.0) does not, so from step 146 on.
    first = int(t.first_stuck(window=100)[0])
    assert first == 146 and stuck[first:, 0].all() and not stuck[:first, 0].any()
    assert t.stuck_fraction(window=100)[0] == pytest.approx((201 - first) / 200)
    assert t.stuck(window=100)[0]
    # The default window is the study's 100 steps.
    assert t.first_stuck().tolist() == [146] and t.stuck_fraction()[0] == pytest.approx((201 - 146) / 200)
    # A robot that keeps moving is never stuck; a run shorter than the window has no stuck step.
    assert t.first_stuck(window=100).tolist() == [first]
    assert _trajectory(moving).first_stuck(window=20).tolist() == [-1]
    assert _trajectory(np.full((30, 2), 2.0)).stuck_steps(window=100).sum() == 0
    assert _trajectory(np.full((30, 2), 2.0)).first_stuck(window=10).tolist() == [10]
