"""What the link knows about each robot: its status and the facts behind it.

Status transitions (the link applies them; see ``docs/bridge.md``)::

    UNKNOWN  --enable()-------------------------------> ENABLED
    ENABLED  --stale_after cycles without a report----> STALE --fresh report--> ENABLED
    ENABLED/STALE --heartbeat with WATCHDOG_TRIPPED---> WATCHDOG   (also from STOPPED)
    ENABLED/STALE --report without MOTORS_ENABLED-----> STOPPED    (once the robot confirmed enable())
    ENABLED/STALE --EmergencyStop seen on the bus-----> STOPPED    (another host's or an operator's)
    any      --heartbeat with a new boot_id or BOOT---> REBOOTED  (UNKNOWN stays UNKNOWN)
    ENABLED/STALE --no frame for offline_after_s------> OFFLINE
    OFFLINE  --heartbeat again (rejoin)---------------> REBOOTED (new boot), WATCHDOG (tripped),
                                                        STOPPED (latched), REJOINED (neither),
                                                        INCOMPATIBLE (another protocol or schema)
    any known --heartbeat in state FAULT, or a report---> FAULT     (a hardware fault: MOTOR_FAULT)
               with SensorStatus.FAULT
    REBOOTED/WATCHDOG/STOPPED/OFFLINE/REJOINED/FAULT --enable()--> ENABLED
                                                        (FAULT again if the robot's answer to
                                                        CLEAR_FAULTS still says FAULT)

Robots in any status but ENABLED and STALE are sent stop commands, never driven; ``enable()``
refuses an INCOMPATIBLE robot as ``start()`` refuses it.
"""

from __future__ import annotations

import enum

from firmware_protocol.wire.messages import Heartbeat
from firmware_protocol.wire.sequence import SequenceTracker
from firmware_protocol.wire.vocabulary import HealthFlags, RobotState

__all__ = ["RobotStatus", "RobotRecord", "DRIVEN_STATUSES"]


class RobotStatus(enum.Enum):
    """The link's verdict on one robot."""

    UNKNOWN = "unknown"
    """Not enabled yet (before ``start()``)."""
    ENABLED = "enabled"
    """Driven, reporting."""
    STALE = "stale"
    """Driven, but its last ``stale_after`` or more reports did not arrive in time."""
    OFFLINE = "offline"
    """Silent for ``offline_after_s``; sent stop until re-enabled."""
    REBOOTED = "rebooted"
    """Reset since it was enabled (new boot_id); sent stop until re-enabled."""
    WATCHDOG = "watchdog"
    """Its command watchdog tripped; sent stop until re-enabled."""
    STOPPED = "stopped"
    """Its motors are off though it was driven (an emergency stop from anywhere, a latch the
    host did not cause); sent stop until re-enabled."""
    REJOINED = "rejoined"
    """Heard again after OFFLINE, its heartbeat compatible and showing no latch; sent stop until re-enabled."""
    INCOMPATIBLE = "incompatible"
    """Heard again after OFFLINE speaking another protocol version or schema; never driven."""
    FAULT = "fault"
    """The robot reports a hardware fault (its state FAULT; its health flags say which); never driven
    until ``enable()`` and a report showing the robot left FAULT."""


DRIVEN_STATUSES = frozenset({RobotStatus.ENABLED, RobotStatus.STALE})
"""Statuses whose robots get the controller's speeds; all others get stop commands."""


class RobotRecord:
    """Mutable bookkeeping of one robot, owned by the link session.

    Attributes:
        robot_id: the robot.
        status: the link's current verdict.
        hello: the first heartbeat of the robot's current boot, or None before one came.
        boot_id: boot id of that heartbeat.
        last_heard_s: monotonic time of the last frame from the robot, s (None: never).
        missed: consecutive closed cycles without a fresh report.
        clearing: after ``enable()``, until a report of ``clear_seq`` or later says the motors
            are enabled: commands carry CLEAR_FAULTS and heartbeats still showing the old
            watchdog trip are ignored.
        clear_seq: seq of the first command that carried CLEAR_FAULTS, or None before it went out.
        reports: sequence tracker of the robot's sensor reports; reset by :meth:`enable` and on reboot.
        first_report_seq: seq of the first report since ``reports`` was last reset (None before one).
        health: error flags of the robot's latest heartbeat.
        odometry_seq: seq of the newest odometry taken (None before one, and after a reset of ``reports``).
    """

    __slots__ = ("robot_id", "status", "hello", "boot_id", "last_state", "last_heard_s", "missed", "clearing", "clear_seq",
                 "reports", "first_report_seq", "health", "odometry_seq")

    def __init__(self, robot_id: int):
        self.robot_id = robot_id
        self.status = RobotStatus.UNKNOWN
        self.hello: Heartbeat | None = None
        self.boot_id: int | None = None
        self.last_state: RobotState | None = None
        self.last_heard_s: float | None = None
        self.missed = 0
        self.clearing = False
        self.clear_seq: int | None = None
        self.reports = SequenceTracker()
        self.first_report_seq: int | None = None
        self.health = HealthFlags(0)
        self.odometry_seq: int | None = None

    @property
    def driven(self) -> bool:
        """True when the robot gets the controller's speeds."""
        return self.status in DRIVEN_STATUSES

    def enable(self) -> None:
        """Mark the robot driven again; its commands carry CLEAR_FAULTS until it confirms.

        The report sequence tracker starts afresh: a robot re-enabled after a long silence must
        not have its new reports judged against numbers from before it.
        """
        self.status = RobotStatus.ENABLED
        self.missed = 0
        self.clearing = True
        self.clear_seq = None
        self.reports.reset()
        self.odometry_seq = None
