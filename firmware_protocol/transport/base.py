"""What every transport offers the link: messages in and out, counters, one error type.

A transport only moves frames: it encodes messages, writes them, reads and decodes frames, and
translates the driver's exceptions into :class:`~firmware_protocol.errors.TransportError` once,
``from`` the driver's error. Policy (sequence numbers, deadlines, the sensor assembler) is the
link's. ``recv`` returns messages as decoded: on classic CAN the two sensor halves arrive as
:class:`SensorLow` and :class:`SensorHigh`, never assembled here.
"""

from __future__ import annotations

import abc
import threading
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

from firmware_protocol.errors import SettingError, TransportError
from firmware_protocol.wire.messages import Message
from firmware_protocol.wire.vocabulary import DropReason, drop_counts

__all__ = ["Transport", "TransportCounters", "merged_drops"]


@dataclass(frozen=True, slots=True)
class TransportCounters:
    """Snapshot of a transport's traffic.

    Attributes:
        frames_sent: frames written (a serial emergency stop on N ports counts N).
        frames_received: frames read, decoded or not (serial: delimited frames).
        decoded: frames delivered as messages.
        dropped: frames the decoders discarded, by reason; every :class:`DropReason` is a key.
        bus_errors: CAN error frames received (serial: always 0).
        frame_gaps: frames missing from the robots' serial ``frame_seq`` sequences, as far as
            seen (CAN: always 0).
    """

    frames_sent: int = 0
    frames_received: int = 0
    decoded: int = 0
    dropped: Mapping[DropReason, int] = field(default_factory=lambda: drop_counts({}))
    bus_errors: int = 0
    frame_gaps: int = 0

    def __post_init__(self) -> None:
        for name in ("frames_sent", "frames_received", "decoded", "bus_errors", "frame_gaps"):
            value = getattr(self, name)
            if type(value) is not int or value < 0:
                raise SettingError(f"TransportCounters.{name} must be an int >= 0, got {value!r}")
        object.__setattr__(self, "dropped", drop_counts(self.dropped))

    @property
    def dropped_total(self) -> int:
        """All frames the decoders discarded."""
        return sum(self.dropped.values())


class Transport(abc.ABC):
    """Moves protocol messages over one bus or set of ports; a context manager that closes itself.

    Subclasses implement :meth:`_send_all`, :meth:`_recv`, :meth:`_close` and :attr:`counters`;
    the public methods add the closed-state check and make :meth:`close` idempotent. ``send`` may
    be called from any thread (also a signal handler's); ``recv`` from one thread at a time.
    """

    def __init__(self) -> None:
        self._closed = False
        self._close_lock = threading.Lock()

    def __enter__(self) -> Transport:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    @property
    def long_frames(self) -> bool:
        """True when the medium carries the 16-byte kinds (SecureCommand, SecureRelease): serial and CAN FD."""
        return True

    @property
    def closed(self) -> bool:
        """True once :meth:`close` was called."""
        return self._closed

    def send(self, message: Message) -> None:
        """Send one message.

        Raises:
            TransportError: the driver failed or the transport is closed.
            EncodeError: the message cannot be put on the wire.
        """
        self.send_all((message,))

    def send_all(self, messages: Iterable[Message]) -> None:
        """Send messages in order, as few writes as the medium allows; raises like :meth:`send`."""
        self._check_open()
        self._send_all(tuple(messages))

    def recv(self, timeout_s: float | None = None) -> Message | None:
        """Return the next decoded message, or None if none came within ``timeout_s`` (None: wait).

        Frames that do not decode are counted in :attr:`counters` and skipped.

        Raises:
            TransportError: the driver failed, the bus went bus-off, or the transport is closed.
        """
        if timeout_s is not None and not timeout_s >= 0:
            raise SettingError(f"timeout_s must be >= 0 or None, got {timeout_s!r}")
        self._check_open()
        return self._recv(timeout_s)

    def close(self) -> None:
        """Release the bus or ports; safe to call twice and from any thread."""
        with self._close_lock:
            if self._closed:
                return
            self._closed = True
        self._close()

    @property
    @abc.abstractmethod
    def counters(self) -> TransportCounters:
        """Return a snapshot of the traffic counters."""

    @abc.abstractmethod
    def _send_all(self, messages: tuple[Message, ...]) -> None: ...

    @abc.abstractmethod
    def _recv(self, timeout_s: float | None) -> Message | None: ...

    @abc.abstractmethod
    def _close(self) -> None: ...

    def _check_open(self) -> None:
        if self._closed:
            raise TransportError(f"{type(self).__name__} is closed")


def merged_drops(counters: Iterable[Counter[DropReason]]) -> Counter[DropReason]:
    """Return the sum of several decoders' drop counters."""
    total: Counter[DropReason] = Counter()
    for counter in counters:
        total.update(dict(counter))
    return total
