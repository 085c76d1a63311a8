"""The link's configuration: robots, control period, deadlines, liveness limits and the bus budget.

On CAN (the default) the bus budget assumes worst-case classic CAN frames of
:data:`WORST_CASE_FRAME_BITS` bits (an 8-byte data frame with 11-bit identifier, maximal bit
stuffing and interframe space). Per control cycle a colony of R robots puts R commands, 2R
sensor halves and R odometry frames on the bus, and every robot adds one heartbeat per
``heartbeat_s``.

With ``serial_baudrate`` set the budget is that of a serial line instead, at
:data:`SERIAL_BITS_PER_BYTE` bits per byte (8N1), with the largest legal frame of each kind
(COBS overhead and delimiter included). The line is full duplex, so each direction is checked
against ``max_bus_load`` on its own: host to robots carries R commands per cycle; robots to host
R sensor reports (whole, one frame each) and R odometry frames per cycle, plus R heartbeats per
``heartbeat_s``. That is for R robots on ONE shared port; with ``serial_per_robot`` (one port
per robot) the budget is per port, and each port carries one robot's traffic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import cast

from firmware_protocol.errors import SettingError
from firmware_protocol.wire.auth import KEY_BYTES
from firmware_protocol.wire.schema import COLONY_ROBOT_IDS, MAX_ROBOT_ID, is_robot_id
from firmware_protocol.wire.serial_frame import frame_wire_length
from firmware_protocol.wire.vocabulary import MessageKind

__all__ = [
    "LinkConfig", "positive_number", "WORST_CASE_FRAME_BITS", "SERIAL_BITS_PER_BYTE", "UNTHROTTLED_DEADLINE_S",
    "DEADLINE_FRACTION", "WIRE_MAX_SPEED_MM_S",
]

WORST_CASE_FRAME_BITS = 135
SERIAL_BITS_PER_BYTE = 10
"""Bits a byte takes on a serial line: start bit, 8 data bits, stop bit."""
WIRE_MAX_SPEED_MM_S = 32767.0
"""Largest wheel speed magnitude a command carries, mm/s."""
UNTHROTTLED_DEADLINE_S = 0.005
DEADLINE_FRACTION = 0.8
"""Default deadline as a fraction of the period: reports must be in before 80% of it has passed."""
_FRAMES_PER_ROBOT_AND_CYCLE = 4  # command, sensor low, sensor high, odometry
_SERIAL_TO_ROBOTS = (MessageKind.COMMAND,)
_SERIAL_TO_HOST = (MessageKind.SENSOR_REPORT, MessageKind.ODOMETRY)


@dataclass(frozen=True, slots=True)
class _Traffic:
    """The worst-case traffic of one medium (CAN bus) or one direction of a serial line."""

    name: str
    cycle_bits: int
    """Bits of one control cycle's frames."""
    heartbeat_bits_per_s: float
    """Bit rate of the robots' heartbeats, bit/s."""


def positive_number(owner: str, name: str, value: object) -> float:
    """Return ``value`` as a float if it is a finite int or float > 0 (a bool is not).

    The settings of the link and of the mock robots (periods, timeouts, fractions) share this check.

    Raises:
        ValueError: naming ``owner.name`` and the value.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise SettingError(f"{owner}.{name} must be a finite number > 0, got {value!r}")
    return float(value)


@dataclass(frozen=True, slots=True)
class LinkConfig:
    """How the link drives the colony.

    Attributes:
        robot_ids: the robots, in the order of the rows of every (R, ...) array.
        period_s: control period, s (default 50 Hz); None runs cycles back to back.
        deadline_s: how long a cycle waits for every robot's report after sending its commands,
            s; default 0.8 * period_s, or 5 ms unthrottled.
        stale_after: consecutive cycles without a fresh report after which a robot is STALE.
        offline_after_s: silence (no frame at all) after which a robot is OFFLINE, s.
        hello_timeout_s: how long ``start()`` waits for every robot's heartbeat, s.
        bitrate: CAN bit rate, bit/s (for the bus budget).
        max_bus_load: largest fraction of the bit rate the control loop may use (on serial: of
            each direction's).
        heartbeat_s: the robots' heartbeat period, s (for the bus budget).
        first_seq: sequence number of the first cycle (0..65535).
        serial_baudrate: None for a CAN budget at ``bitrate``; else the baud rate of the serial
            line(s), and the budget is a line's (``bitrate`` is then unused).
        serial_per_robot: with ``serial_baudrate``, each robot has a port of its own, which
            carries only its traffic; False: all robots share one port.
        max_speed_mm_s: largest wheel speed magnitude the host ever sends, mm/s (the firmware's
            default limit; a larger one is allowed, the robot then cuts too).
        ramp_mm_s_per_ms: largest change of a wheel's commanded speed per ms between two cycles,
            mm/s per ms (per period_s, or per measured time between cycles when unthrottled).
        stop_timeout_s: how long :meth:`Link.stop` repeats its emergency stop for every robot
            to confirm it latched, s.
        auth_key: None, or the robots' 16-byte key: the host then sends only SecureCommand and
            SecureRelease (CAN FD or serial; a classic-CAN transport is refused).
        wait_limit_s: the longest a cycle waits after sending its commands, s; default 2 *
            deadline_s, at most stale_after * period_s (no robot is commanded while a cycle
            waits). Past the deadline it waits only for the reports robots still owe
            (:attr:`LinkSession.owed <firmware_protocol.host.session.LinkSession.owed>`: an
            ENABLED robot's, whose odometry of the cycle has not come either) and for the receive
            thread to take what came: a robot answering late (a loaded host) is read, a report
            lost on the way is not waited for. A wait past the next slot makes the schedule skip
            it (``schedule_overruns``).
    """

    robot_ids: tuple[int, ...] = tuple(COLONY_ROBOT_IDS)
    period_s: float | None = 0.02
    deadline_s: float | None = None
    stale_after: int = 3
    offline_after_s: float = 0.5
    hello_timeout_s: float = 2.0
    bitrate: int = 1_000_000
    max_bus_load: float = 0.5
    heartbeat_s: float = 0.1
    first_seq: int = 0
    serial_baudrate: int | None = None
    serial_per_robot: bool = False
    max_speed_mm_s: float = 300.0
    ramp_mm_s_per_ms: float = 20.0
    stop_timeout_s: float = 0.5
    auth_key: bytes | None = None
    wait_limit_s: float | None = None

    def __post_init__(self) -> None:
        ids = tuple(self.robot_ids)
        bad = [i for i in ids if not is_robot_id(i)]
        if not ids or bad or len(set(ids)) != len(ids):
            raise SettingError(
                f"LinkConfig.robot_ids must be distinct ints in 1..{MAX_ROBOT_ID}, at least one; got {self.robot_ids!r}"
            )
        object.__setattr__(self, "robot_ids", ids)
        if self.period_s is not None:
            positive_number("LinkConfig", "period_s", self.period_s)
        if self.deadline_s is None:
            default = UNTHROTTLED_DEADLINE_S if self.period_s is None else DEADLINE_FRACTION * self.period_s
            object.__setattr__(self, "deadline_s", default)
        positive_number("LinkConfig", "deadline_s", self.deadline_s)
        if self.period_s is not None and cast(float, self.deadline_s) > self.period_s:  # set just above
            raise SettingError(
                f"LinkConfig.deadline_s = {self.deadline_s} s is longer than period_s = {self.period_s} s; "
                "reports must be in before the next cycle starts"
            )
        if self.wait_limit_s is None:
            object.__setattr__(self, "wait_limit_s", 2 * cast(float, self.deadline_s))
        positive_number("LinkConfig", "wait_limit_s", self.wait_limit_s)
        if cast(float, self.wait_limit_s) < cast(float, self.deadline_s):
            raise SettingError(
                f"LinkConfig.wait_limit_s = {self.wait_limit_s} s is shorter than deadline_s = {self.deadline_s} s; "
                "a cycle waits at least until its deadline"
            )
        if type(self.stale_after) is not int or self.stale_after < 1:
            raise SettingError(f"LinkConfig.stale_after must be an int >= 1 (cycles), got {self.stale_after!r}")
        # While a cycle waits no robot is commanded or marked stale: no wait outlasts the time that makes one stale.
        if self.period_s is not None and cast(float, self.wait_limit_s) > self.stale_after * self.period_s + 1e-12:
            raise SettingError(
                f"LinkConfig.wait_limit_s = {self.wait_limit_s} s is longer than stale_after x period_s = "
                f"{self.stale_after * self.period_s:.4g} s: while a cycle waits no robot gets a command, so their "
                "watchdogs would trip; give at most that"
            )
        for name in ("offline_after_s", "hello_timeout_s", "heartbeat_s"):
            positive_number("LinkConfig", name, getattr(self, name))
        if type(self.bitrate) is not int or self.bitrate <= 0:
            raise SettingError(f"LinkConfig.bitrate must be an int > 0 (bit/s), got {self.bitrate!r}")
        positive_number("LinkConfig", "max_bus_load", self.max_bus_load)
        if self.max_bus_load > 1:
            raise SettingError(f"LinkConfig.max_bus_load must be at most 1, got {self.max_bus_load!r}")
        if type(self.first_seq) is not int or not 0 <= self.first_seq <= 0xFFFF:
            raise SettingError(f"LinkConfig.first_seq must be an int in 0..65535, got {self.first_seq!r}")
        baud = self.serial_baudrate
        if baud is not None and (type(baud) is not int or baud <= 0):
            raise SettingError(f"LinkConfig.serial_baudrate must be None or an int > 0 (baud), got {baud!r}")
        if type(self.serial_per_robot) is not bool:
            raise SettingError(f"LinkConfig.serial_per_robot must be True or False, got {self.serial_per_robot!r}")
        self._check_safety()
        if self.period_s is not None and self.bus_load > self.max_bus_load:
            self._refuse_period()

    def _check_safety(self) -> None:
        positive_number("LinkConfig", "max_speed_mm_s", self.max_speed_mm_s)
        if self.max_speed_mm_s > WIRE_MAX_SPEED_MM_S:
            raise SettingError(
                f"LinkConfig.max_speed_mm_s must be at most {WIRE_MAX_SPEED_MM_S} (what a command carries), "
                f"got {self.max_speed_mm_s!r}"
            )
        positive_number("LinkConfig", "ramp_mm_s_per_ms", self.ramp_mm_s_per_ms)
        positive_number("LinkConfig", "stop_timeout_s", self.stop_timeout_s)
        key = self.auth_key
        if key is not None and (not isinstance(key, (bytes, bytearray)) or len(key) != KEY_BYTES):
            shown = f"{len(key)} bytes" if isinstance(key, (bytes, bytearray)) else type(key).__name__
            raise SettingError(
                f"LinkConfig.auth_key must be None or {KEY_BYTES} bytes (the key the robots were built with), got {shown}"
            )
        if key is not None:
            object.__setattr__(self, "auth_key", bytes(key))

    def __repr__(self) -> str:
        fields_ = ", ".join(
            f"{name}={'<key>' if name == 'auth_key' and value is not None else repr(value)}"
            for name, value in ((item, getattr(self, item)) for item in self.__dataclass_fields__)
        )
        return f"LinkConfig({fields_})"

    def _refuse_period(self) -> None:
        period = cast(float, self.period_s)  # called only when period_s is set
        traffic = max(self._traffic(), key=lambda item: self._load(item, period))
        load = self._load(traffic, period)
        lowest = (
            f"{self.min_period_s * 1e3:.3g} ms ({1 / self.min_period_s:.4g} Hz)" if math.isfinite(self.min_period_s)
            else "none: the heartbeats alone exceed it (fewer robots, a longer heartbeat_s or a faster line)"
        )
        rate = f"{period * 1e3:.3g} ms ({1 / period:.4g} Hz) for {self.num_robots} robots"
        if self.serial_baudrate is None:
            raise SettingError(
                f"a period of {rate} loads the bus to {load:.0%} of {self.bitrate} bit/s "
                f"({traffic.cycle_bits} bits per cycle of {WORST_CASE_FRAME_BITS}-bit frames plus heartbeats), "
                f"over max_bus_load = {self.max_bus_load:.0%}; the lowest allowed period is {lowest}"
            )
        heartbeats = " plus heartbeats" if traffic.heartbeat_bits_per_s else ""
        port = "each robot's own serial port (one robot's traffic)" if self.serial_per_robot else "one serial port"
        raise SettingError(
            f"a period of {rate} on {port} loads its {traffic.name} direction to {load:.0%} of "
            f"{self.serial_baudrate} baud ({traffic.cycle_bits // SERIAL_BITS_PER_BYTE} bytes per cycle at "
            f"{SERIAL_BITS_PER_BYTE} bits a byte{heartbeats}), over max_bus_load = {self.max_bus_load:.0%}; "
            f"the lowest allowed period is {lowest}"
        )

    @property
    def num_robots(self) -> int:
        """Number of robots R."""
        return len(self.robot_ids)

    @property
    def line_rate(self) -> int:
        """Bits per second of the medium the budget is for: ``serial_baudrate``, else ``bitrate``."""
        return self.bitrate if self.serial_baudrate is None else self.serial_baudrate

    @property
    def cycle_bits(self) -> int:
        """Worst-case bits one control cycle puts on the bus, heartbeats excluded.

        On serial: on the direction that limits the period most (robots to host).
        """
        return self._limiting().cycle_bits

    @property
    def heartbeat_bits_per_s(self) -> float:
        """Worst-case bit rate of the robots' heartbeats, bit/s (on serial: robots to host)."""
        return self._limiting().heartbeat_bits_per_s

    @property
    def bus_load(self) -> float:
        """Worst-case fraction of the line rate the loop uses at ``period_s`` (0 when unthrottled).

        On serial: of the busier direction.
        """
        if self.period_s is None:
            return 0.0
        return max(self._load(traffic, self.period_s) for traffic in self._traffic())

    @property
    def min_period_s(self) -> float:
        """The shortest period that keeps the bus load (each direction's) within ``max_bus_load``, s."""
        return max(self._min_period(traffic) for traffic in self._traffic())

    def _traffic(self) -> tuple[_Traffic, ...]:
        robots = self.num_robots
        if self.serial_baudrate is None:
            return (
                _Traffic(
                    "bus", _FRAMES_PER_ROBOT_AND_CYCLE * robots * WORST_CASE_FRAME_BITS,
                    robots * WORST_CASE_FRAME_BITS / self.heartbeat_s,
                ),
            )

        per_port = 1 if self.serial_per_robot else robots

        def bits(kinds: tuple[MessageKind, ...]) -> int:
            return per_port * SERIAL_BITS_PER_BYTE * sum(frame_wire_length(kind) for kind in kinds)

        heartbeats = bits((MessageKind.HEARTBEAT,)) / self.heartbeat_s
        to_robots = (MessageKind.SECURE_COMMAND,) if self.auth_key is not None else _SERIAL_TO_ROBOTS
        return _Traffic("host-to-robots", bits(to_robots), 0.0), _Traffic(
            "robots-to-host", bits(_SERIAL_TO_HOST), heartbeats,
        )

    def _limiting(self) -> _Traffic:
        return max(self._traffic(), key=self._min_period)

    def _load(self, traffic: _Traffic, period_s: float) -> float:
        return (traffic.cycle_bits / period_s + traffic.heartbeat_bits_per_s) / self.line_rate

    def _min_period(self, traffic: _Traffic) -> float:
        budget = self.max_bus_load * self.line_rate - traffic.heartbeat_bits_per_s
        return math.inf if budget <= 0 else traffic.cycle_bits / budget
