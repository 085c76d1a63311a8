"""A few-line robot of protocol 3 for pure LinkSession tests: latch, session, Release, freshness.

Not the mock's firmware (that is :mod:`firmware_protocol.mock`): just enough of the design's robot
rules for the host's policy to be tested without threads, a bus or a clock.
"""

from __future__ import annotations

import numpy as np

from firmware_protocol import (
    Command, EmergencyStop, Heartbeat, Identity, LatchReason, Release, RobotState, SecureCommand, SecureRelease,
    SensorReport, SensorStatus, Status,
)
from firmware_protocol.wire.auth import verify

RANGES = np.arange(7, dtype=np.float32) * 10 + 100


class RobotDouble:
    """One robot: latched at boot; released only by a Release with its boot id and session."""

    def __init__(self, robot_id, boot_id=7, session=100, unique_id=None, key=None):
        self.robot_id = robot_id
        self.boot_id = boot_id
        self.session = session
        self.latch = LatchReason.BOOT
        self.newest_seq = None
        self.speed = np.zeros(2)
        self.unique_id = 0x1000 + robot_id if unique_id is None else unique_id
        self.key = key
        self.freshness = 0
        self.releases_taken = 0
        self.stop_input = False

    @property
    def latched(self):
        return self.latch is not LatchReason.NONE

    def hello(self):
        return [self.heartbeat(RobotState.BOOT), self.status(), self.identity()]

    def heartbeat(self, state=None):
        if state is None:
            state = RobotState.STOPPED if self.latched else RobotState.RUNNING
        seq = 0 if self.newest_seq is None else self.newest_seq
        return Heartbeat(self.robot_id, state, last_command_seq=seq, boot_id=self.boot_id)

    def status(self):
        return Status(self.robot_id, self.boot_id, self.session, self.latch)

    def identity(self):
        return Identity(self.robot_id, self.unique_id, 5, 3)

    def _latch(self, reason):
        if not self.latched:
            self.session = (self.session + 1) & 0xFFFF
        self.latch = reason
        self.speed[:] = 0

    def take(self, message):
        """Take one host message; return what the robot answers."""
        kind = type(message)
        if kind is EmergencyStop:
            self._latch(LatchReason.EMERGENCY_STOP)
            return [self.heartbeat(), self.status()]
        if getattr(message, "robot_id", None) != self.robot_id:
            return []
        if self.key is not None:
            if kind not in (SecureCommand, SecureRelease) or not verify(message, self.key, self.boot_id):
                return []
            if message.freshness <= self.freshness:
                return []
            self.freshness = message.freshness
            message = message.command if kind is SecureCommand else message.release
            kind = type(message)
        elif kind not in (Command, Release):
            return []
        if kind is Release:
            if self.stop_input:
                self._latch(LatchReason.STOP_INPUT)
            elif self.latched and (message.boot_id, message.session) == (self.boot_id, self.session):
                self.latch = LatchReason.NONE
                self.newest_seq = (message.first_seq - 1) & 0xFFFF
                self.releases_taken += 1
            return [self.status()]
        if self.newest_seq is not None and not 0 < (message.seq - self.newest_seq) % 65536 < 32768:
            return []  # stale
        self.newest_seq = message.seq
        answers = []
        if not self.latched:
            if message.flags & message.flags.STOP:
                self._latch(LatchReason.HOST_STOP)
                answers += [self.heartbeat(), self.status()]
            elif message.flags & message.flags.ENABLE:
                self.speed = np.asarray(message.speed_mm_s, float)
        status = SensorStatus.MOTORS_ENABLED if not self.latched else SensorStatus(0)
        return [*answers, SensorReport(self.robot_id, message.seq, RANGES, status)]


def cycle(session, robots, now, speeds=None, between=()):
    """Run one cycle of ``session`` against ``robots`` (a dict id -> RobotDouble); ``between`` frames go in first.

    Returns (messages sent, CycleResult).
    """
    for message in between:
        session.receive(message, now)
    if speeds is None:
        speeds = np.full((len(session.robot_ids), 2), 50.0)
    _, messages = session.open_cycle(speeds, now)
    for message in messages:
        for robot in robots.values():
            for answer in robot.take(message):
                session.receive(answer, now)
    return messages, session.close_cycle(now + 0.001, started_s=now, late_s=0.0)


def started_colony(session, robots, now=0.99):
    """Greet every robot (hello, Status, Identity), check, enable."""
    for robot in robots.values():
        for message in robot.hello():
            session.receive(message, now)
    session.check_hello()
    session.enable(now_s=now)
