"""The physical colony as a PettingZoo parallel environment (``colony_hardware_v0``).

Same agents, spaces and step contract as :mod:`colony.sim.env`, backed by a
:class:`firmware_protocol.host.link.Link`: ``step`` sends one command per robot and returns the
sensor vectors of that control cycle, in world units.

========================  ===========================================================
Agents                    ``robot_0`` ... ``robot_{R-1}`` for the link's robot ids in order
Observation / action      as in the simulator: ``Box(0, max_range, (7,))`` and
                          ``Box(-max_wheel_speed, max_wheel_speed, (2,))``, world units
Reward                    path length from the robot's odometry since the last step
Period                    one step is one link cycle (``robot.dt``, default the link's
                          ``period_s``); a robot whose ``dt`` is a whole number of link
                          periods needs ``resample="hold"``: each step's speeds are
                          held over that many cycles; any other mismatch is refused
Termination               never; truncation after ``max_cycles`` steps
Infos                     ``"fresh"``: the reading is from this cycle; ``"status"``: link
                          state (enabled, stale, offline, rejoined, rebooted, watchdog,
                          stopped, fault, incompatible, unknown); ``"health"``: the flags of
                          the robot's latest heartbeat by name (``("LOW_BATTERY",)``; a
                          robot in ``"fault"`` is never driven until re-enabled);
                          ``"robot_id"``; ``"age"``: cycles since the last fresh reading;
                          ``"distance"``: cumulative odometry path; ``"odometry_mm"``:
                          (2,) wheel travel since the robot's boot (NaN before the
                          first); ``"no_echo"`` and
                          ``"blocked"``: (7,) bool sensor flags; ``"sensor_stale"``: the
                          robot says a range did not refresh; ``"bumper"``: pressed;
                          ``"diagnostics"``: what the robot says of itself
                          (:class:`~firmware_protocol.RobotDiagnostics` as a dict: unique
                          id, build id, protocol version, latch reason, its counters)
========================  ===========================================================

``live=True`` streams every cycle to Foxglove (a WebSocket server on ``ws://127.0.0.1:8765``;
pass a :class:`colony.logs.live.LiveView` for another address, a free port or an MCAP file
alongside): the channels of ``colony export --to mcap``, poses dead-reckoned from odometry.

A robot whose reading is missing or stale keeps its last fresh reading, flagged with
``fresh=False``; it is never zero-filled, and it is told to stand still until it reports
again (no robot is driven blind). ``reset`` waits a few cycles for every robot's first
reading of the new episode; one that has not reported by then shows NaN (outside the
observation space, on purpose: there is no reading to give). When the episode is truncated
the robots are told to stand still, as simulated robots stop with their episode, and the last
step's reward and observation include the cycle they drove on until the stop reached them
(the step waits, a few cycles at most, for every robot to answer the stop).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from colony.sim.agents import action_array, robot_spaces
from colony import validate
from colony.errors import ConfigError
from colony.hardware.calibration import Calibration
from colony.hardware.drive import Drive
from colony.logs.live import LiveView, RobotsLive, robots_scene
from colony.sim.robot import RobotSpec
from firmware_protocol.host.link import Link, RobotStatus
from firmware_protocol import HealthFlags, SensorStatus

__all__ = ["HardwareEnv", "hardware_env"]

_RESET_CYCLES = 10
"""Standing-still cycles ``reset`` waits at most for every robot's first reading."""
_RESET_SLACK_S = 0.1
"""Slack added to the time between cycles when telling an odometry reset from motion, s."""


class HardwareEnv(ParallelEnv):
    """PettingZoo parallel env over a link to real (or mock) robots; see the module docstring."""

    metadata = {"name": "colony_hardware_v0", "render_modes": [], "is_parallelizable": False}

    def __init__(
        self,
        link: Link,
        *,
        max_cycles: int = 1000,
        robot: RobotSpec | None = None,
        calibration: Calibration | None = None,
        live: bool | LiveView = False,
        resample: str | None = None,
    ) -> None:
        max_cycles = validate.integer(max_cycles, "max_cycles", low=1)
        self.link = link
        period_s = getattr(link.config, "period_s", None)
        self.robot = robot if robot is not None else RobotSpec(dt=period_s if period_s else RobotSpec().dt)
        self.cycles_per_step = _cycles_per_step(self.robot.dt, period_s, resample)
        self.calibration = calibration if calibration is not None else Calibration()
        self.calibration.check_top_speed(self.robot)
        self.robot_ids = tuple(link.config.robot_ids)
        self.max_cycles = max_cycles
        self.render_mode = None
        self.possible_agents = [f"robot_{i}" for i in range(len(self.robot_ids))]
        self._observation_spaces, self._action_spaces = robot_spaces(self.robot, self.possible_agents)
        self.agents: list[str] = []
        self._live: frozenset[str] = frozenset()
        self._started = False
        self._closed = False
        n = len(self.robot_ids)
        self._last = np.full((n, self.robot.num_sensors), np.nan, dtype=np.float32)
        self._age = np.zeros(n, dtype=np.int64)
        self._travel = np.full((n, 2), np.nan)
        self._distance = np.zeros(n)
        self._cycle = 0
        self._last_start: float | None = None
        self._drive: Drive | None = None  # the last cycle's policy: who the next command drives
        self._stream = self._live_view(live)
        self.live_view: LiveView | None = self._stream.view if self._stream is not None else None
        """The live view (``live=``), or None: its ``url`` is what to open in Foxglove."""

    def _live_view(self, live: bool | LiveView) -> RobotsLive | None:
        """``live=True``: a Foxglove WebSocket server on localhost's default port; a LiveView: that one."""
        if live is False:
            return None
        if live is True:
            live = LiveView(robots_scene(self.robot_ids, self.robot, self.calibration.cell_mm))
        elif not isinstance(live, LiveView):
            raise ConfigError(f"live must be True, False or a colony.logs.live.LiveView; got {live!r}")
        return RobotsLive(live, cell_mm=self.calibration.cell_mm)

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        """Range readings of one robot, world units; the same object every call."""
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        """Wheel speeds of one robot (left, right), world units per second; the same object every call."""
        return self._action_spaces[agent]

    def reset(self, seed: int | None = None, options: Mapping[str, Any] | None = None):
        """Start (first time) or re-enable the robots, stand still for one cycle and read them."""
        del seed, options  # the real world cannot be reseeded
        self._check_open()
        if not self._started:
            self.link.start()
            self._started = True
        else:
            self.link.enable()
        self.agents = self.possible_agents[:]
        self._live = frozenset(self.agents)
        self._cycle = 0
        self._distance = np.zeros(len(self.robot_ids))
        self._travel = np.full((len(self.robot_ids), 2), np.nan)
        self._last_start = None
        self._last.fill(np.nan)  # nothing from the last episode stands in for this one's readings
        self._age.fill(0)
        # Stand still until every robot has reported once (or give up after a few cycles, and
        # let infos say which have not: their observations are NaN until they do).
        for _ in range(_RESET_CYCLES):
            result = self.link.cycle(np.zeros((len(self.robot_ids), 2)))
            self._absorb(result, np.zeros((len(self.robot_ids), 2)))
            if np.isfinite(self._last).all():
                break
        return dict(zip(self.agents, self._last.copy())), self._infos(result)

    def _absorb(self, result: Any, speeds: np.ndarray) -> np.ndarray:
        """Take in a cycle's readings and odometry (and show them live, with the ``speeds`` sent in it,
        world units per second); returns (R,) odometry path since last cycle."""
        self._drive = Drive.of(result, self.calibration, self.robot)
        fresh = self._drive.fresh
        ranges = self.calibration.ranges_from_mm(result.ranges_mm, self.robot)
        if self._stream is not None:
            self._stream.log_cycle(result, np.where(fresh[:, None], ranges, np.nan), speeds, self.link.counters)
        self._last[fresh] = ranges[fresh]
        self._age = np.where(fresh, 0, self._age + 1)
        travel = np.asarray(result.travel_mm, dtype=np.float64)
        # Odometry counts from each robot's boot: after a reboot it starts again from zero,
        # so a rebooted robot's baseline is dropped rather than read as a huge step.
        rebooted = np.array([status is RobotStatus.REBOOTED for status in result.status])
        self._travel[rebooted] = np.nan
        known = np.isfinite(travel).all(axis=1) & np.isfinite(self._travel).all(axis=1)
        delta = np.where(known[:, None], travel - np.nan_to_num(self._travel), 0.0)
        # Path length of an arc from wheel travel: |left + right| / 2, in world units.
        step = np.abs(delta.sum(axis=1)) / 2.0 / self.calibration.cell_mm
        if self._last_start is not None:
            # A reset the link has not reported yet shows as a jump no robot could drive: twice
            # top speed over the time since the last cycle plus a heartbeat period of slack.
            elapsed_s = result.started_s - self._last_start + _RESET_SLACK_S
            step = np.where(step > 2.0 * self.robot.max_wheel_speed * elapsed_s, 0.0, step)
        self._last_start = result.started_s
        have = np.isfinite(travel).all(axis=1)
        self._travel[have] = travel[have]
        self._distance += step
        return step

    def _infos(self, result: Any) -> dict[str, dict[str, Any]]:
        fresh = np.asarray(result.fresh, dtype=bool)
        robots = self.link.counters.robots
        return {
            agent: {
                "fresh": bool(fresh[i]),
                "status": result.status[i].value,
                "robot_id": self.robot_ids[i],
                "age": int(self._age[i]),
                "distance": float(self._distance[i]),
                "odometry_mm": self._travel[i].copy(),
                "no_echo": np.asarray(result.no_echo[i], dtype=bool),
                "blocked": np.asarray(result.blocked[i], dtype=bool),
                "sensor_stale": bool(result.sensor_status[i] & SensorStatus.STALE),
                "bumper": bool(result.sensor_status[i] & SensorStatus.BUMPER),
                "health": tuple(str(flag.name) for flag in HealthFlags if result.health[i] & flag),
                "diagnostics": robots[self.robot_ids[i]].as_dict() if self.robot_ids[i] in robots else {},
            }
            for i, agent in enumerate(self.agents)
        }

    def step(self, actions: Mapping[str, Any]):
        """Send one command per robot, wait for the cycle's readings, and report them."""
        self._check_open()
        if not self.agents:
            raise ConfigError("the episode is over (all agents truncated); call reset()")
        array = action_array(actions, self.agents, self._live)
        reward = np.zeros(len(self.robot_ids))
        for _ in range(self.cycles_per_step):  # resample="hold": the step's speeds held over its link cycles
            # docs/bridge.md: a robot without a fresh reading it was driven on is told to stand still.
            speeds = self._drive.speeds(array, self.robot) if self._drive is not None else np.zeros_like(array)
            result = self.link.cycle(self.calibration.speeds_to_mm_s(speeds))
            reward = reward + self._absorb(result, speeds)
        self._cycle += 1
        agents = self.agents
        observations = dict(zip(agents, self._last.copy()))
        rewards = dict(zip(agents, reward.tolist()))
        infos = self._infos(result)
        done = self._cycle >= self.max_cycles
        terminations = dict.fromkeys(agents, False)
        truncations = dict.fromkeys(agents, done)
        if done:
            # Stand still once the episode is over. The robots drove on with this step's speeds
            # until the stop reached them: the stop's answer says how far and where they are now,
            # so the last step's reward and observation are of the world at rest.
            for _ in range(_RESET_CYCLES):
                result = self.link.cycle(np.zeros((len(self.robot_ids), 2)))
                reward = reward + self._absorb(result, np.zeros((len(self.robot_ids), 2)))
                if np.asarray(result.fresh, dtype=bool).all():
                    break
            observations = dict(zip(agents, self._last.copy()))
            rewards = dict(zip(agents, reward.tolist()))
            infos = self._infos(result)
            self.agents = []
            self._live = frozenset()
        return observations, rewards, terminations, truncations, infos

    def render(self) -> None:
        """The physical colony has no rendering; look at the robots."""
        return None

    def _check_open(self) -> None:
        if self._closed:
            raise ConfigError("the environment is closed (its robots stopped); make a new one with "
                              "colony.hardware_env(link) to drive them again")

    def close(self) -> None:
        """Stop every robot and close the link, then the live view (safe to call twice); ``reset`` and ``step``
        then refuse."""
        self._closed = True
        try:
            self.link.stop()
        finally:
            if self._stream is not None:
                self._stream.view.close()


def _cycles_per_step(step_s: float, period_s: float | None, resample: str | None) -> int:
    """Link cycles per env step: 1 when the robot's step is the link's period, the whole ratio with
    ``resample="hold"``; any other mismatch is refused (one control period, docs/bridge.md)."""
    if resample not in (None, "hold"):
        raise ConfigError(f"resample must be None or 'hold', got {resample!r}")
    if period_s is None or abs(step_s - period_s) <= 1e-9 * period_s:
        return 1
    ratio = step_s / period_s
    whole = round(ratio)
    if resample is None or whole < 1 or abs(ratio - whole) > 1e-6:
        fix = (f"resample='hold' to hold each step's speeds over {whole} link cycles" if whole >= 1
               and abs(ratio - whole) <= 1e-6 else "a step that is a whole number of link periods")
        raise ConfigError(f"robot.dt = {step_s:g} s but the link cycles every {period_s:g} s; give a RobotSpec with "
                          f"dt = {period_s:g}, or {fix}")
    return whole


def hardware_env(link: Link, **kwargs: Any) -> HardwareEnv:
    """The robots behind ``link`` as a PettingZoo ``ParallelEnv``; keyword arguments as :class:`HardwareEnv`."""
    return HardwareEnv(link, **kwargs)
