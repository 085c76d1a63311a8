"""A live view of a run: a Foxglove WebSocket server (foxglove-sdk) streaming the channels an MCAP
export holds (:mod:`colony.logs.foxglove_messages` builds both), and the MCAP file alongside if asked.

:class:`LiveView` serves a :class:`~colony.logs.steps.Scene`'s steps; :class:`SimulatorLive` and
:class:`RobotsLive` turn a simulated step or a link's cycle into them. Open ``ws://HOST:PORT`` in
Foxglove (docs/bridge.md). The server listens on localhost unless told otherwise: a live view
shows a run to whoever can reach the port.
"""

from __future__ import annotations

import os
import threading
import time
from typing import Any

import numpy as np

from colony.errors import OutputError
from colony.logs import topics
from colony.logs.foxglove_messages import FoxgloveChannels, import_foxglove
from colony.logs.link_view import HostClock, link_rows, link_statuses
from colony.logs.odometry import DeadReckoning, OdomStart
from colony.logs.steps import Scene, StepRows
from colony.sim.robot import RobotSpec
from colony.sim.world import World

__all__ = ["DEFAULT_HOST", "DEFAULT_PORT", "LiveRecorder", "LiveView", "RobotsLive", "SimulatorLive", "robots_scene",
           "simulator_scene"]

DEFAULT_HOST = "127.0.0.1"
"""Where the live view listens by default: this machine only."""
DEFAULT_PORT = 8765
"""Foxglove's usual WebSocket port; 0 picks a free one (:attr:`LiveView.port` says which)."""


def simulator_scene(world: World, num_robots: int, spec: RobotSpec) -> Scene:
    """A simulated run's scene: robots 0..n-1 on ``world``, true poses, a world unit taken as a metre."""
    return Scene(robot_ids=tuple(range(num_robots)), spec=spec, world=world)


def robots_scene(robot_ids: tuple[int, ...], spec: RobotSpec, cell_mm: float, world: World | None = None,
                 start_poses: np.ndarray | None = None) -> Scene:
    """A link's scene: its robots, poses dead-reckoned from odometry, ``cell_mm`` to a world unit, diagnostics;
    ``start_poses`` (R, 3) where the robots were placed on ``world`` (cells, radians), if known (mock robots)."""
    placed = () if start_poses is None else tuple(
        (float(x), float(y), float(heading)) for x, y, heading in np.asarray(start_poses, dtype=np.float64))
    return Scene(robot_ids=tuple(robot_ids), spec=spec, world=world, metres_per_unit=cell_mm / 1000.0,
                 dead_reckoned=True, link_statuses=link_statuses(), start_poses=placed)


class LiveView:
    """A Foxglove WebSocket server for one run's channels, and optionally an MCAP file of them.

    Use as a context manager, or call :meth:`close` (idempotent). The map is sent with the first
    step and again with the step after each subscription to it, so a client that joins late has it;
    so are the ``/tf_static`` transforms placed so far.

    Raises:
        MissingExtraError: foxglove-sdk is not installed.
        OutputError: the server cannot listen on ``host:port``, or ``mcap`` cannot be written.
    """

    def __init__(self, scene: Scene, *, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                 mcap: str | os.PathLike[str] | None = None, overwrite: bool = False) -> None:
        foxglove = import_foxglove()
        self.scene = scene
        self._context = foxglove.Context()
        self._subscribed = threading.Event()
        self._map_time_ns: int | None = None
        self._map_wanted = threading.Event()
        self._placements_wanted = threading.Event()
        self._writer = None
        self._server = None
        if mcap is not None:
            try:
                self._writer = foxglove.open_mcap(str(mcap), allow_overwrite=overwrite, context=self._context)
            except Exception as err:  # foxglove-sdk raises its own (FoxgloveError) and OSError-like errors
                raise OutputError(f"cannot write the live view's MCAP file {str(mcap)!r}: {err}") from err
        self._channels = FoxgloveChannels(scene, self._context)
        try:
            self._server = foxglove.start_server(name="colony", host=host, port=port, context=self._context,
                                                 server_listener=_listener(self))
        except Exception as err:
            self.close()
            raise OutputError(f"cannot start the live view on {host}:{port}: {err}; choose another port "
                              "(0 picks a free one)") from err
        self.host = host
        self.port: int = int(self._server.port)
        """The port the server listens on (the one chosen for port 0)."""

    @property
    def url(self) -> str:
        """What to open in Foxglove (Open connection, Foxglove WebSocket)."""
        return f"ws://{self.host}:{self.port}"

    def wait_for_client(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for a client to subscribe to a channel; whether one did."""
        return self._subscribed.wait(timeout_s)

    def log(self, rows: StepRows) -> None:
        """Stream one step: the map first with the first step, and again before the step after a
        client subscribed to it (from this thread: the server's own calls its listener)."""
        if self._map_time_ns is None or self._map_wanted.is_set():
            self._map_wanted.clear()
            if self._map_time_ns is None:
                self._map_time_ns = rows.time_ns
            self._channels.log_map(self._map_time_ns)
        if self._placements_wanted.is_set():
            self._placements_wanted.clear()
            if not rows.placed:  # a step that places sends them all anyway
                self._channels.log_placements()
        self._channels.log(rows)

    def _subscribed_to(self, topic: str) -> None:
        if topic == topics.MAP:
            self._map_wanted.set()
        elif topic == topics.TF_STATIC:
            self._placements_wanted.set()
        self._subscribed.set()

    def close(self) -> None:
        """Stop the server and finish the MCAP file."""
        server, self._server = self._server, None
        writer, self._writer = self._writer, None
        if server is not None:
            server.stop()
        if writer is not None:
            writer.close()

    def __enter__(self) -> LiveView:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _listener(view: LiveView) -> Any:
    """foxglove-sdk's ServerListener (its other callbacks do nothing) that tells ``view`` of each subscription."""
    from foxglove.websocket import ServerListener

    class Listener(ServerListener):
        def on_subscribe(self, client: Any, channel: Any) -> None:
            view._subscribed_to(channel.topic)

    return Listener()


class SimulatorLive:
    """A simulated run's steps for a :class:`LiveView`, time ``step * dt``, paced at ``speed`` times real time
    (None: as fast as the simulator goes)."""

    def __init__(self, view: LiveView, *, speed: float | None = 1.0) -> None:
        self.view = view
        self.dt_s = view.scene.spec.dt
        self.speed = speed
        self._start: float | None = None

    def log_step(self, step: int, observations: np.ndarray, actions: np.ndarray, poses: np.ndarray) -> None:
        """(N, S) readings, (N, 2) wheel speeds chosen from them and (N, 3) poses they were sensed at."""
        if self.speed is not None:
            now = time.monotonic()
            if self._start is None:
                self._start = now - step * self.dt_s / self.speed
            ahead = self._start + step * self.dt_s / self.speed - now
            if ahead > 0:
                time.sleep(ahead)
        self.view.log(StepRows(time_ns=int(round(step * self.dt_s * 1e9)), step=step,
                               ranges=np.asarray(observations, dtype=np.float32),
                               speeds=np.asarray(actions, dtype=np.float32), poses=np.asarray(poses, dtype=np.float64)))


class LiveRecorder:
    """A rollout's recorder (:class:`colony.control.rollout.Recorder`) that streams each step to a
    :class:`SimulatorLive` and hands it on to ``writer`` (if any)."""

    def __init__(self, live: SimulatorLive, writer: Any = None) -> None:
        self.live = live
        self.writer = writer
        self.columns: tuple[str, ...] = tuple(writer.columns) if writer is not None else ("pose",)
        if "pose" not in self.columns:
            self.columns = (*self.columns, "pose")

    def append(self, observations: np.ndarray, actions: np.ndarray, robot: np.ndarray, step: int,
               **columns: np.ndarray) -> None:
        if self.writer is not None:
            self.writer.append(observations, actions, robot, step,
                               **{name: columns[name] for name in self.writer.columns})
        self.live.log_step(int(step), observations, actions, columns["pose"])


class RobotsLive:
    """A link's cycles for a :class:`LiveView`: host time (``clock``), readings, the wheel speeds chosen,
    poses dead-reckoned from odometry and the link's view."""

    def __init__(self, view: LiveView, *, cell_mm: float, clock: HostClock | None = None) -> None:
        spec = view.scene.spec
        self.view = view
        self._clock = clock if clock is not None else HostClock()
        """The host clock; the one a recording of the same run uses, so their times agree to the bit."""
        self._reckoning = DeadReckoning(len(view.scene.robot_ids), wheel_base=spec.wheel_base, mm_per_unit=cell_mm,
                                        max_speed_mm_s=spec.max_wheel_speed * cell_mm)
        self._start = OdomStart(np.array([pose is not None for pose in view.scene.start_poses], dtype=bool)
                                if view.scene.placed else np.zeros(len(view.scene.robot_ids), dtype=bool))
        self._step = 0

    def log_cycle(self, result: Any, readings: np.ndarray, speeds: np.ndarray, counters: Any) -> None:
        """A cycle's (a CycleResult) (R, S) readings (world units, NaN where not valid), the (R, 2) speeds
        chosen from them (world units per second) and the link's counters after it."""
        time_s = self._clock(result.started_s)
        travel = np.asarray(result.travel_mm, dtype=np.float64)
        poses = self._reckoning.update(travel, time_s)
        placed = self._start.placed(travel)
        self._start.commanded(speeds)
        self.view.log(StepRows(time_ns=int(round(time_s * 1e9)), step=self._step,
                               ranges=np.asarray(readings, dtype=np.float32), speeds=np.asarray(speeds, dtype=np.float32),
                               poses=poses, link=link_rows(result, counters), placed=placed))
        self._step += 1
