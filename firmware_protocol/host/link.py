"""The link: drives a colony over a transport on a fixed schedule and owns the session's policy.

One receive thread reads the transport and feeds a :class:`~firmware_protocol.host.session.LinkSession`;
the caller's thread runs :meth:`Link.cycle`. A cycle waits for its slot on the absolute schedule
``t0 + k * period_s``, sends one command per robot carrying the cycle's seq, waits until every
report of that seq is in or the deadline passes, and returns a
:class:`~firmware_protocol.host.session.CycleResult`. If the receive thread dies or the transport
fails, the next ``cycle()`` raises; nothing waits longer than its deadline::

    with Link(CanTransport(interface="socketcan", channel="can0")) as link:
        link.start()
        while running:
            result = link.cycle(controller.act(observations))
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from collections.abc import Iterable, Iterator
from typing import cast

import numpy as np

from firmware_protocol.errors import BusLogError, LinkError, LinkTimeoutError, SettingError, TransportError
from firmware_protocol.host.counters import LinkCounters
from firmware_protocol.host.cycle_result import StopResult
from firmware_protocol.host.link_config import LinkConfig
from firmware_protocol.host.robot_state import RobotStatus
from firmware_protocol.host.session import CycleResult, LinkSession
from firmware_protocol.transport.base import Transport
from firmware_protocol.wire.messages import Command, Heartbeat, Identity, Message, SecureCommand, Status
from firmware_protocol.wire.vocabulary import StopReason

__all__ = ["Link", "LinkConfig", "CycleResult", "RobotStatus", "LinkCounters", "StopResult"]

_RECV_POLL_S = 0.02
_STOP_REPEAT_S = 0.02
"""An emergency stop is sent again this often until every robot confirmed it, s."""
_COMMANDS = (Command, SecureCommand)
_WAKING = (Heartbeat, Status, Identity)
_JOIN_TIMEOUT_S = 2.0
_HELD_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """On the main thread, hold SIGINT and SIGTERM until the block ends, then deliver the first."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = {}
    for number in _HELD_SIGNALS:
        handler = signal.getsignal(number)
        if handler is not None and handler is not signal.SIG_IGN:  # None: not set from Python
            previous[number] = signal.signal(number, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
        if caught:
            signal.raise_signal(caught[0])


def waited_enough(now_s: float, deadline_s: float, limit_s: float, owed: bool, drained_s: float, heard_s: float) -> bool:
    """Whether a cycle whose reports are not all in stops waiting at ``now_s``: at its limit, or past its
    deadline when no report is owed and the receive thread found nothing waiting (at ``drained_s``)
    since the last frame it took (at ``heard_s``); times in s of one clock."""
    return now_s >= limit_s or (now_s >= deadline_s and not owed and drained_s >= max(deadline_s, heard_s))


class Link:
    """A session with a colony over one transport; a context manager whose exit calls :meth:`stop`.

    Args:
        transport: the bus or ports; owned by the link and closed by :meth:`stop`.
        config: robots, period, deadlines; the default drives robots 1..8 at 50 Hz.

    Raises:
        SettingError: ``config.auth_key`` is set but the transport carries only classic CAN frames.
    """

    def __init__(self, transport: Transport, config: LinkConfig | None = None):
        self.transport = transport
        self.config = config if config is not None else LinkConfig()
        if self.config.auth_key is not None and not transport.long_frames:
            raise SettingError(
                f"LinkConfig.auth_key is set, but {type(transport).__name__} carries only classic CAN frames (8 bytes): "
                "authenticated commands need CAN FD (CanTransport(fd=True)) or a serial link (SerialTransport)"
            )
        self.stop_result: StopResult | None = None
        """What the emergency stop of :meth:`stop` brought back (None before it ran)."""
        self._session = LinkSession(self.config)
        self._lock = threading.RLock()
        self._wake = threading.Condition(self._lock)
        self._stopping = threading.Event()
        self._stopped = False
        self._stop_lock = threading.RLock()  # re-entrant: a signal handler may stop() inside stop()
        self._rx_thread: threading.Thread | None = None
        self._rx_error: BaseException | None = None
        self._t0: float | None = None
        self._slot = 0
        self._deadline_s: float | None = None  # the open cycle's, while cycle() waits for its reports
        self._drained_s = -float("inf")  # the receive thread found nothing waiting at this time, s
        self._heard_s = -float("inf")  # the receive thread last took a frame at this time, s

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.stop()

    # --- life cycle -----------------------------------------------------------------------

    def start(self) -> None:
        """Wait for every robot's heartbeat and Identity, check them, then enable all robots.

        Once every robot was heard, start() listens one ``heartbeat_s`` longer, so that a second
        robot answering on an id (another unique id) is heard too. On failure the link is
        stopped (robots commanded to stop, transport closed) first.

        Raises:
            LinkTimeoutError: some robots sent no heartbeat or Identity within ``hello_timeout_s``; names them.
            VersionMismatchError: a robot speaks another protocol version or schema hash.
            DuplicateRobotError: two robots (different unique ids) answer on one robot id; names both.
            LinkError: the link was stopped, or its receive thread died.
        """
        self._check_running()
        if self._rx_thread is not None:
            raise LinkError("Link.start() was already called")
        self._rx_thread = threading.Thread(target=self._receive_loop, name="firmware_protocol-link-rx", daemon=True)
        self._rx_thread.start()
        try:
            with self._wake:
                session = self._session
                self._wake.wait_for(
                    lambda: self._rx_error is not None or not (session.missing_hello() or session.missing_identity()),
                    timeout=self.config.hello_timeout_s,
                )
                self._raise_receive_error()
                missing = session.missing_hello()
                if missing:
                    raise LinkTimeoutError(
                        f"no heartbeat from robots {missing} within {self.config.hello_timeout_s} s "
                        f"(heard {sorted(set(self.config.robot_ids) - set(missing))}); check power, wiring, "
                        "bit rate and robot ids"
                    )
                session.check_hello()
                unnamed = session.missing_identity()
                if unnamed:
                    raise LinkTimeoutError(
                        f"robots {unnamed} sent heartbeats but no Identity within {self.config.hello_timeout_s} s; "
                        "they run firmware older than protocol 3: flash firmware built from this firmware_protocol"
                    )
                listen_until = time.monotonic() + self.config.heartbeat_s
                while self._rx_error is None and (remaining := listen_until - time.monotonic()) > 0:
                    self._wake.wait(remaining)  # a second robot on an id answers within a heartbeat
                    session.check_hello()
                self._raise_receive_error()
                session.check_hello()
                self._session.enable(now_s=time.monotonic())  # heard during start(): online from now
        except BaseException:
            self.stop()
            raise

    def enable(self, robot_ids: Iterable[int] | None = None) -> None:
        """Drive robots again (all when None) from the next cycle, also after a watchdog trip, reboot or rejoin.

        Each cycle sends each of them a Release (boot id and session of its newest Status) before
        its ENABLE command, until a report confirms the motors are enabled.

        Raises:
            ValueError: a robot id is not in the colony.
            VersionMismatchError: a robot's current boot speaks another protocol or schema.
            DuplicateRobotError: two unique ids answered on a robot's id.
        """
        self._check_running()
        with self._lock:
            self._session.enable(robot_ids, time.monotonic())

    def emergency_stop(self, reason: StopReason | int = StopReason.OPERATOR, timeout_s: float = 0.5) -> StopResult:
        """Broadcast an emergency stop and repeat it every 20 ms until every robot confirmed it latched.

        A robot confirms with a Status (of its trusted boot) received since the stop began, showing
        it latched with a session not older than the one known before (newer, if it was
        released). Every round also sends each robot a stop command. From here no robot is
        driven until :meth:`enable`. Send failures are counted (``transport_errors``), not raised.

        Args:
            reason: the stop's reason code (any byte; robots stop on every code).
            timeout_s: how long to repeat, s.

        Returns:
            which robots confirmed and which did not within ``timeout_s``.

        Raises:
            LinkError: the link is stopped.
        """
        self._check_running()
        return self._emergency_stop(reason, timeout_s)

    def _emergency_stop(self, reason: StopReason | int, timeout_s: float) -> StopResult:
        deadline = time.monotonic() + timeout_s
        listening = self._rx_thread is not None
        while True:
            with self._lock:
                messages = self._session.stop_messages(reason)
            self._send_each(messages)
            next_round = time.monotonic() + _STOP_REPEAT_S
            with self._wake:
                while True:
                    result = self._session.stop_result()
                    now = time.monotonic()
                    alive = listening and self._rx_error is None and self._rx_thread is not None and self._rx_thread.is_alive()
                    if result.all_confirmed or not alive or now >= deadline:
                        return result
                    if now >= next_round:
                        break
                    self._wake.wait(min(next_round, deadline) - now)

    def _send_each(self, messages: list[Message]) -> None:
        """Send each message on its own: a failing one (counted) does not keep the others back."""
        for message in messages:
            try:
                self.transport.send(message)
            except BusLogError:
                self._session.note("transport_errors")  # the frame went out; its log entry did not
            except (TransportError, OSError):
                self._session.note("transport_errors")
                continue
            if type(message) in _COMMANDS:
                self._session.note("commands_sent")

    def stop(self) -> None:
        """Emergency-stop every robot (repeated until each confirms, up to ``stop_timeout_s``), end the receive thread, close.

        The stop's outcome is kept in :attr:`stop_result`. Idempotent; safe in ``finally`` and
        from a signal handler. Each frame is sent on its own, so a failing one (counted in
        ``transport_errors``, not raised) does not keep the others back. On the main thread SIGINT
        and SIGTERM wait until the link is stopped; a stop cut short anyway (an exception raised
        into it) is done again by the next call. A concurrent call waits for the first and returns.
        """
        with self._stop_lock:
            if self._stopped:
                return
            with _signals_held():
                self._shut_down()

    def _shut_down(self) -> None:
        """Emergency-stop the robots; end and join the receive thread; close the transport."""
        self.stop_result = self._emergency_stop(StopReason.HOST_SHUTDOWN, self.config.stop_timeout_s)
        self._stopping.set()
        self._stopped = True
        thread = self._rx_thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(_JOIN_TIMEOUT_S)
        try:
            self.transport.close()
        except (TransportError, OSError):
            self._session.note("transport_errors")
        with self._wake:
            self._wake.notify_all()

    @contextlib.contextmanager
    def stop_on_signals(self, signals: Iterable[int] = (signal.SIGTERM,)) -> Iterator[Link]:
        """Within the block, these signals stop the link and raise ``SystemExit(128 + signal)``.

        Ctrl-C (SIGINT) already raises KeyboardInterrupt, which the context manager handles.
        Call from the main thread; the previous handlers are restored on exit.
        """
        def handler(signum: int, frame: object) -> None:
            self.stop()
            raise SystemExit(128 + signum)

        previous = {number: signal.signal(number, handler) for number in signals}
        try:
            yield self
        finally:
            for number, old in previous.items():
                signal.signal(number, old)

    # --- the control cycle ----------------------------------------------------------------

    def cycle(self, speeds_mm_s: np.ndarray) -> CycleResult:
        """Run one control cycle with (R, 2) wheel speeds in mm/s (left, right), rows as ``robot_ids``.

        Robots not driven (every status but ENABLED and STALE) are sent stop instead.

        Raises:
            EncodeError: bad speeds (shape, NaN, beyond +-32767 mm/s); a ValueError too. Speeds
                within that are cut to ``max_speed_mm_s`` and the ramp (counted ``speed_limited``).
            TransportError: the transport failed (now or in the receive thread: bus-off, port gone).
            LinkError: the receive thread died, or the link is not started or already stopped.
        """
        self._check_running()
        if self._rx_thread is None:
            raise LinkError("call Link.start() before Link.cycle()")
        late_s = self._wait_for_slot()
        with self._lock:
            self._raise_receive_error()
            started_s = time.monotonic()
            _, commands = self._session.open_cycle(speeds_mm_s, started_s)
            sent = sum(type(message) in _COMMANDS for message in commands)
        try:
            self.transport.send_all(commands)
        except BaseException as err:
            with self._lock:
                self._session.close_cycle(time.monotonic(), started_s=started_s, late_s=late_s)
                if isinstance(err, (TransportError, OSError)):
                    self._session.note("transport_errors")
                if isinstance(err, BusLogError):
                    self._session.note("commands_sent", sent)  # on the bus; only the log failed
            raise
        deadline = started_s + cast(float, self.config.deadline_s)  # LinkConfig fills in the defaults
        limit = started_s + cast(float, self.config.wait_limit_s)
        # Past the deadline, wait (up to the limit) for the reports robots still owe, which a
        # loaded machine delivers late, and until the receive thread has found nothing more
        # waiting since it last took a frame.
        with self._wake:
            self._session.note("commands_sent", sent)
            self._deadline_s = deadline
            while not self._session.complete and self._rx_error is None and not self._stopping.is_set():
                now = time.monotonic()
                if waited_enough(now, deadline, limit, self._session.owed, self._drained_s, self._heard_s):
                    break
                self._wake.wait((deadline if now < deadline else limit) - now)
            self._deadline_s = None
            result = self._session.close_cycle(time.monotonic(), started_s=started_s, late_s=late_s)
            self._raise_receive_error()
        return result

    def _wait_for_slot(self) -> float:
        period = self.config.period_s
        now = time.monotonic()
        if period is None:
            return 0.0
        if self._t0 is None:
            self._t0, self._slot = now, 0
            return 0.0
        self._slot += 1
        target = self._t0 + self._slot * period
        if now < target:
            time.sleep(target - now)
            return max(0.0, time.monotonic() - target)
        late = now - target
        if late > period:
            # Over a period behind: skip the missed slots instead of bursting to catch up.
            self._slot = int((now - self._t0) // period)
            with self._lock:
                self._session.note("schedule_overruns")
        return late

    # --- inspection -----------------------------------------------------------------------

    @property
    def counters(self) -> LinkCounters:
        """A frozen snapshot of every counter, the transport's decoder drops, bus errors and frame gaps included."""
        transport = self.transport.counters
        with self._lock:
            return self._session.counters(dict(transport.dropped), transport.bus_errors, transport.frame_gaps)

    @property
    def status(self) -> dict[int, RobotStatus]:
        """The link's verdict on each robot, by robot id."""
        with self._lock:
            return {robot_id: record.status for robot_id, record in self._session.records.items()}

    @property
    def running(self) -> bool:
        """True between a successful :meth:`start` and :meth:`stop`, with the receive thread alive."""
        thread = self._rx_thread
        return not self._stopped and thread is not None and thread.is_alive() and self._rx_error is None

    # --- receive thread -------------------------------------------------------------------

    def _receive_loop(self) -> None:
        try:
            while not self._stopping.is_set():
                deadline = self._deadline_s
                # While a cycle waits, wake at its deadline, and past it once after the frames taken,
                # to tell it that nothing more came: then it ends unless a report is still owed.
                timeout = _RECV_POLL_S
                if deadline is not None and self._drained_s < max(deadline, self._heard_s):
                    timeout = min(_RECV_POLL_S, max(0.0, deadline - time.monotonic()))
                message = self.transport.recv(timeout)
                if message is None:
                    empty_s = time.monotonic()  # when nothing was waiting, not when the lock came (a frame may be in by then)
                    with self._wake:
                        self._drained_s = empty_s
                        if self._deadline_s is not None:
                            self._wake.notify_all()
                    continue
                with self._lock:
                    now = time.monotonic()
                    self._heard_s = now
                    if self._session.receive(message, now) or type(message) in _WAKING:
                        self._wake.notify_all()
        except BaseException as err:  # noqa: BLE001 - reported to the caller by the next cycle()
            if self._stopping.is_set():
                return
            with self._wake:
                self._rx_error = err
                if isinstance(err, (TransportError, OSError)):
                    self._session.note("transport_errors")
                self._wake.notify_all()

    def _raise_receive_error(self) -> None:
        err = self._rx_error
        if err is None:
            thread = self._rx_thread
            if thread is not None and not thread.is_alive() and not self._stopping.is_set():
                raise LinkError("the link's receive thread ended without an error")
            return
        if isinstance(err, TransportError):
            raise TransportError(f"the link's transport failed: {err}") from err
        raise LinkError(f"the link's receive thread died: {type(err).__name__}: {err}") from err

    def _check_running(self) -> None:
        if self._stopped:
            raise LinkError("the link is stopped; create a new Link with a new transport")
