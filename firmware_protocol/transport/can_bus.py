"""The CAN transport: protocol messages over any python-can bus (socketcan, pcan, slcan, virtual, ...).

Identifiers are always 11-bit (``is_extended_id=False``). A bus given to the constructor is owned
by the transport from then on and shut down by :meth:`CanTransport.close`, as are the listeners.
Error frames are counted; one with the bus-off class bit (SocketCAN's ``CAN_ERR_BUSOFF``) raises
:class:`~firmware_protocol.errors.TransportError`, as does any exception of the driver.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterable, Sequence
from typing import Any

import can

from firmware_protocol.wire.can_codec import CanDecoder, to_can_message
from firmware_protocol.errors import BusLogError, SettingError, TransportError
from firmware_protocol.wire.messages import Message
from firmware_protocol.wire.schema import COLONY_ROBOT_IDS
from firmware_protocol.transport.base import Transport, TransportCounters

__all__ = ["CanTransport", "CAN_ERR_BUSOFF"]

CAN_ERR_BUSOFF = 0x40
"""Error class bit of a bus-off error frame (linux/can/error.h), in ``arbitration_id``."""
_DRIVER_ERRORS = (can.CanError, OSError, ValueError)


class CanTransport(Transport):
    """Moves messages over a python-can bus.

    Args:
        bus: an open bus, owned by the transport from now on; or None to open
            ``can.Bus(interface=..., channel=..., bitrate=..., fd=...)``. No config file is read:
            without a bus, ``interface`` and ``channel`` are required.
        fd: open the bus in CAN FD mode (robots then send whole :class:`SensorReport` frames).
        robot_ids: the colony's robot ids; other robots' frames are dropped as FOREIGN_ROBOT.
        listeners: receive every raw :class:`can.Message` in both directions (for example
            ``can.Logger("run.asc")``); stopped by :meth:`close`.
        send_timeout_s: how long a send may wait for room in the driver's queue.

    Raises:
        TransportError: the bus cannot be opened (unknown interface, missing device, permission).
    """

    def __init__(
        self,
        bus: can.BusABC | None = None,
        *,
        interface: str | None = None,
        channel: str | None = None,
        bitrate: int | None = None,
        fd: bool = False,
        robot_ids: Iterable[int] = COLONY_ROBOT_IDS,
        listeners: Sequence[can.Listener] = (),
        send_timeout_s: float = 0.1,
    ):
        super().__init__()
        if not send_timeout_s > 0:
            raise SettingError(f"send_timeout_s must be > 0, got {send_timeout_s!r}")
        self._decoder = CanDecoder(robot_ids)
        self._listeners = tuple(listeners)
        self._listener_lock = threading.Lock()
        self._send_lock = threading.RLock()
        self._send_timeout_s = send_timeout_s
        self._sent = 0
        self._received = 0
        self._bus_errors = 0
        self.fd = fd
        self._bus = bus if bus is not None else self._open(interface, channel, bitrate, fd)

    @staticmethod
    def _open(interface: str | None, channel: str | None, bitrate: int | None, fd: bool) -> can.BusABC:
        if interface is None or channel is None:
            raise SettingError(
                f"CanTransport needs a bus, or an interface and a channel; got interface={interface!r}, "
                f"channel={channel!r}"
            )
        options: dict[str, Any] = {"interface": interface, "channel": channel}  # can.Bus(**kwargs: Any)
        if bitrate is not None:
            options["bitrate"] = bitrate
        if fd:
            options["fd"] = True
        try:
            return can.Bus(**options)
        except (*_DRIVER_ERRORS, ImportError) as err:
            raise TransportError(
                f"cannot open CAN interface {interface!r} channel {channel!r}: {err}"
            ) from err

    @property
    def long_frames(self) -> bool:
        """True on CAN FD (``fd=True``); classic CAN frames hold 8 bytes, too few for a signed command."""
        return self.fd

    @property
    def bus(self) -> can.BusABC:
        """The python-can bus the frames travel on."""
        return self._bus

    @property
    def counters(self) -> TransportCounters:
        """Snapshot of the traffic counters and the decoder's drops."""
        return TransportCounters(
            frames_sent=self._sent, frames_received=self._received, decoded=self._decoder.decoded,
            dropped=dict(self._decoder.dropped), bus_errors=self._bus_errors,
        )

    def _send_all(self, messages: tuple[Message, ...]) -> None:
        frames = [to_can_message(message) for message in messages]
        log_error: BusLogError | None = None
        with self._send_lock:
            for frame in frames:
                try:
                    self._bus.send(frame, timeout=self._send_timeout_s)
                except _DRIVER_ERRORS as err:
                    raise TransportError(f"CAN send of {frame.arbitration_id:#05x} failed: {err}") from err
                self._sent += 1
                if self._listeners:
                    frame.timestamp = time.time()
                    frame.is_rx = False
                    try:
                        self._notify(frame)
                    except BusLogError as err:  # the log failed, not the bus: send the rest first
                        log_error = log_error or err
        if log_error is not None:
            raise log_error

    def _recv(self, timeout_s: float | None) -> Message | None:
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            remaining = None if deadline is None else max(0.0, deadline - time.monotonic())
            try:
                frame = self._bus.recv(remaining)
            except _DRIVER_ERRORS as err:
                raise TransportError(f"CAN receive failed: {err}") from err
            if frame is None:
                return None
            self._received += 1
            self._notify(frame)
            if frame.is_error_frame:
                self._bus_errors += 1
                if frame.arbitration_id & CAN_ERR_BUSOFF:
                    raise TransportError(f"CAN controller went bus-off (error frame {frame.arbitration_id:#x})")
                continue
            message = self._decoder.decode_message(frame)
            if message is not None:
                return message
            if deadline is not None and time.monotonic() >= deadline:
                return None

    def _notify(self, frame: can.Message) -> None:
        if not self._listeners:
            return
        with self._listener_lock:
            for listener in self._listeners:
                try:
                    listener.on_message_received(frame)
                except Exception as err:
                    raise BusLogError(f"bus log listener {listener!r} failed: {err}") from err

    def _close(self) -> None:
        errors = []
        with self._listener_lock:
            for listener in self._listeners:
                try:
                    listener.stop()
                except Exception as err:  # noqa: BLE001 - every listener gets stopped
                    errors.append(err)
        try:
            self._bus.shutdown()
        except _DRIVER_ERRORS as err:
            errors.append(err)
        if errors:
            raise TransportError(f"closing the CAN transport failed: {errors[0]}") from errors[0]
