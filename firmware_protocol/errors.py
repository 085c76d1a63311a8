"""The exceptions firmware_protocol raises.

Every class also inherits the builtin it refines, so callers may catch either::

    ProtocolError
     +-- SettingError(ValueError)             a setting of the link, a transport or the mock is out of range
     |    +-- SettingTypeError(TypeError)      ... or of the wrong kind
     +-- UsageError(RuntimeError)             an object used out of order (a mock colony started twice)
     +-- EncodeError(ValueError)              a value cannot be put on the wire (NaN, out of range, bad id)
     +-- DecodeError(ValueError)              bytes do not form a valid message (length, reserved bits, COBS)
     |    +-- ChecksumError(ValueError)        a serial frame's CRC-16 or a command's CRC-8 does not match
     |    +-- UnknownMessageError(LookupError) an identifier or kind code names no message of this schema
     |    +-- DecodeTypeError(TypeError)       a decoder was given no bytes-like data, or an id that is no int
     +-- VersionMismatchError(ValueError)     the peer speaks another protocol version or schema hash
 +-- FirmwareBuildError(RuntimeError)     the C firmware could not be built or loaded for the mock
     +-- LinkError(OSError)                   the link to the robots failed (dead receive thread, closed link)
          +-- TransportError(OSError)          a bus or port failed: open, send, receive, bus-off
          |    +-- BusLogError(OSError)         a bus log (python-can listener) failed; the frame itself went through
          +-- LinkTimeoutError(TimeoutError)   robots did not answer in time (no heartbeat at start)
          +-- DuplicateRobotError(ValueError)  two robots (two unique ids) answer on one robot id

Decoders raise nothing outside this tree, whatever they are given. Transports translate
driver exceptions (python-can, pyserial, OS) into :class:`TransportError` once, ``from`` the cause.
"""

from __future__ import annotations

__all__ = [
    "ProtocolError",
    "SettingError",
    "SettingTypeError",
    "UsageError",
    "EncodeError",
    "DecodeError",
    "ChecksumError",
    "UnknownMessageError",
    "DecodeTypeError",
    "VersionMismatchError",
    "FirmwareBuildError",
    "LinkError",
    "TransportError",
    "BusLogError",
    "LinkTimeoutError",
    "DuplicateRobotError",
]


class ProtocolError(Exception):
    """Base class of every error firmware_protocol raises on purpose."""


class SettingError(ProtocolError, ValueError):
    """A setting (of the link, a transport, the mock colony, a fault plan) is out of range; the message names it."""


class SettingTypeError(SettingError, TypeError):
    """A setting is of the wrong kind (a fault plan that is no FaultPlan)."""


class UsageError(ProtocolError, RuntimeError):
    """An object was used out of order (a mock colony started twice, a cycle closed before it opened)."""


class EncodeError(ProtocolError, ValueError):
    """A message or value cannot be represented on the wire; the message names the field and value."""


class DecodeError(ProtocolError, ValueError):
    """Bytes received do not form a valid message of this schema."""


class ChecksumError(DecodeError):
    """A serial frame's CRC-16/CCITT-FALSE, or a command payload's CRC-8, does not match the bytes it covers."""


class UnknownMessageError(DecodeError, LookupError):
    """A CAN identifier or serial kind code names no message of this schema."""


class DecodeTypeError(DecodeError, TypeError):
    """A decoder was given data that is not bytes, bytearray or memoryview, or a kind or id that is not an int.

    Raised at each public decoder's entry, before anything is read: a caller's mistake, never
    counted as a dropped frame.
    """


class VersionMismatchError(ProtocolError, ValueError):
    """The peer's protocol version or schema hash differs from this host's; reflash or upgrade one side."""

    def __init__(self, message: str, *, expected: int | None = None, actual: int | None = None):
        super().__init__(message)
        self.expected = expected
        self.actual = actual


class FirmwareBuildError(ProtocolError, RuntimeError):
    """The C firmware could not be compiled or loaded to run in the mock (no C compiler, a compile error)."""


class LinkError(ProtocolError, OSError):
    """The link to the robots cannot go on: its receive thread died, or it was used after stop()."""


class TransportError(LinkError):
    """A bus or port failed (open, send, receive, bus-off); ``__cause__`` holds the driver's exception."""


class BusLogError(TransportError):
    """A bus log (a python-can listener) failed; the frame it was given was sent or received all the same."""


class LinkTimeoutError(LinkError, TimeoutError):
    """Robots did not answer within the time allowed; the message names them."""


class DuplicateRobotError(LinkError, ValueError):
    """Two robots with different unique ids answer on one robot id; the message names the id and both unique ids.

    Attributes:
        robot_id: the robot id two robots share.
        unique_ids: the unique ids heard on it, the first heard first.
    """

    def __init__(self, message: str, *, robot_id: int, unique_ids: tuple[int, ...]):
        super().__init__(message)
        self.robot_id = robot_id
        self.unique_ids = unique_ids
