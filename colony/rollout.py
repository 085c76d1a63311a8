"""``colony.rollout``, the documented import path of the rollout helpers (code in :mod:`colony.control.rollout`)."""

from colony.control.random_speed import rule_speed_stats
from colony.control.rollout import STUCK_WINDOW, Trajectory, run, run_env
from colony.learning.recording import recording_metadata

__all__ = ["STUCK_WINDOW", "Trajectory", "recording_metadata", "rule_speed_stats", "run", "run_env"]
