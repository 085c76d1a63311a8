"""What the link knows about each robot: its status and the facts behind it.

Status transitions (the link applies them; see ``docs/bridge.md``)::

    UNKNOWN  --enable()-------------------------------> ENABLED
    ENABLED  --stale_after cycles without a report----> STALE --fresh report--> ENABLED
    ENABLED/STALE --heartbeat with WATCHDOG_TRIPPED---> WATCHDOG   (also from STOPPED)
    ENABLED/STALE --report without MOTORS_ENABLED-----> STOPPED    (once the robot confirmed enable())
    ENABLED/STALE --EmergencyStop seen on the bus-----> STOPPED    (another host's or an operator's)
    any      --heartbeat of a new boot, with evidence--> REBOOTED  (UNKNOWN stays UNKNOWN; see robot_trust)
    ENABLED/STALE --no frame for offline_after_s------> OFFLINE
    OFFLINE  --heartbeat again (rejoin)---------------> REBOOTED (new boot), WATCHDOG (tripped),
                                                        STOPPED (latched), REJOINED (neither),
                                                        INCOMPATIBLE (another protocol or schema)
    any known --heartbeat in state FAULT, or a report---> FAULT     (a hardware fault: MOTOR_FAULT)
               with SensorStatus.FAULT
    ENABLED/STALE --Identity with a second unique id--> INCOMPATIBLE (two robots answer on one id)
    REBOOTED/WATCHDOG/STOPPED/OFFLINE/REJOINED/FAULT --enable()--> ENABLED
                                                        (FAULT again if the robot's answer to
                                                        the Release still says FAULT)

Robots in any status but ENABLED and STALE are sent stop commands, never driven; ``enable()``
refuses an INCOMPATIBLE robot as ``start()`` refuses it.
"""

from __future__ import annotations

import enum

from firmware_protocol.host.robot_diagnostics import DiagnosticsTracker
from firmware_protocol.wire.messages import Heartbeat, Status
from firmware_protocol.wire.sequence import SequenceTracker
from firmware_protocol.wire.vocabulary import HealthFlags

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
    """Heard again after OFFLINE speaking another protocol version or schema, or a second robot
    (another unique id) answers on its id; never driven."""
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
        hello: the first heartbeat of the robot's current (trusted) boot, or None before one came.
        boot_id: the trusted boot id (see :mod:`~firmware_protocol.host.robot_trust`).
        newest_heartbeat_seq: the newest ``last_command_seq`` a believed heartbeat of this boot
            carried that this host sent (None: none yet).
        suspected_boot: a new boot id heard without evidence yet, or None.
        robot_status: the newest believed Status of the trusted boot (what a Release carries).
        held_status: the newest Status of another boot id (adopted if that boot is trusted later).
        newest_report_seq: the newest seq this host sent that a sensor report of the robot answered.
        last_heard_s: monotonic time of the last believed frame from the robot, s (None: never).
        missed: consecutive closed cycles without a fresh report.
        releasing: after ``enable()``, until a report of ``release_seq`` or later says the motors
            are enabled: each cycle sends a Release before the command, and heartbeats still
            showing the old watchdog trip or fault are ignored.
        release_seq: seq of the first cycle that sent a Release, or None before one went out.
        reports: sequence tracker of the robot's sensor reports; reset by :meth:`enable` and on reboot.
        first_report_seq: seq of the first report since ``reports`` was last reset (None before one).
        health: error flags of the robot's latest believed heartbeat.
        odometry_seq: seq of the newest odometry taken (None before one, and after a reset of ``reports``).
        diagnostics: what the robot said of itself (identity, counters).
        identified: an Identity came from the robot.
        stop_baseline: during an emergency stop, (session, latched) of the robot's believed
            Status when the stop began (None: none known); ``stop_confirmed`` once a believed
            Status since shows it latched with a session not older (newer, if it was released).
    """

    __slots__ = ("robot_id", "status", "hello", "boot_id", "newest_heartbeat_seq", "suspected_boot", "robot_status",
                 "held_status", "newest_report_seq", "last_heard_s", "missed", "releasing", "release_seq", "reports", "first_report_seq",
                 "health", "odometry_seq", "diagnostics", "identified", "stop_baseline", "stop_confirmed")

    def __init__(self, robot_id: int):
        self.robot_id = robot_id
        self.status = RobotStatus.UNKNOWN
        self.hello: Heartbeat | None = None
        self.boot_id: int | None = None
        self.newest_heartbeat_seq: int | None = None
        self.suspected_boot: int | None = None
        self.robot_status: Status | None = None
        self.held_status: Status | None = None
        self.newest_report_seq: int | None = None
        self.last_heard_s: float | None = None
        self.missed = 0
        self.releasing = False
        self.release_seq: int | None = None
        self.reports = SequenceTracker()
        self.first_report_seq: int | None = None
        self.health = HealthFlags(0)
        self.odometry_seq: int | None = None
        self.diagnostics = DiagnosticsTracker(robot_id)
        self.identified = False
        self.stop_baseline: tuple[int, bool] | None = None
        self.stop_confirmed = False

    @property
    def driven(self) -> bool:
        """True when the robot gets the controller's speeds."""
        return self.status in DRIVEN_STATUSES

    def enable(self) -> None:
        """Mark the robot driven again; each cycle sends it a Release until it confirms.

        The report sequence tracker starts afresh: a robot re-enabled after a long silence must
        not have its new reports judged against numbers from before it.
        """
        self.status = RobotStatus.ENABLED
        self.missed = 0
        self.releasing = True
        self.release_seq = None
        self.reports.reset()
        self.odometry_seq = None
