"""Wire protocol between the host and the robots of a colony: bytes and buses, no simulation.

Sans-IO: everything here turns messages into bytes and bytes into messages; transports, the
link layer and its policy live elsewhere. The layout of every message is one table,
:data:`~firmware_protocol.wire.schema.LAYOUTS`; ``python -m firmware_protocol.generate`` produces
``colony.dbc``, the firmware's C sources under ``c/`` and ``docs/protocol.md`` from it.

Classic CAN::

    arbitration_id, data = encode_can(Command(robot_id=3, seq=41, speed_mm_s=(120.0, -80.0)))
    decoder, assembler = CanDecoder(), SensorAssembler()
    message = decoder.decode(arbitration_id, data, is_fd=False)
    report = assembler.push(message) if isinstance(message, (SensorLow, SensorHigh)) else None

Serial::

    wire = encode_frame(message, frame_seq=7)
    messages = SerialDecoder().feed(wire)

Running a colony (transports, the link and its policy; see ``docs/bridge.md``)::

    with Link(CanTransport(interface="socketcan", channel="can0")) as link:
        link.start()
        result = link.cycle(speeds_mm_s)   # (R, 2) mm/s in, CycleResult out

:mod:`firmware_protocol.mock` serves mock robots on a virtual bus or pseudo-terminals.

Values are physical: ``range_mm`` (7,) float32 mm, ``speed_mm_s`` (2,) float32 mm/s (left,
right), ``travel_mm`` (2,) float64 mm. Errors form one tree, see :mod:`~firmware_protocol.errors`.
"""

from firmware_protocol.host.assembler import SensorAssembler
from firmware_protocol.wire.can_codec import CLASSIC_MAX_LENGTH, CanDecoder, decode_can, encode_can, to_can_message
from firmware_protocol.wire.codec import decode_payload, encode_payload
from firmware_protocol.errors import (
    BusLogError,
    ChecksumError,
    DecodeError,
    DecodeTypeError,
    DuplicateRobotError,
    EncodeError,
    FirmwareBuildError,
    LinkError,
    LinkTimeoutError,
    ProtocolError,
    SettingError,
    SettingTypeError,
    TransportError,
    UnknownMessageError,
    UsageError,
    VersionMismatchError,
)
from firmware_protocol.wire.messages import (
    BLOCKED_RANGE_MM,
    NO_ECHO_RANGE_MM,
    Command,
    EmergencyStop,
    Heartbeat,
    Identity,
    Message,
    Odometry,
    ReceiveCounters,
    Release,
    SafetyCounters,
    SecureCommand,
    SecureRelease,
    Status,
    SensorHigh,
    SensorLow,
    SensorReport,
    message_type,
)
from firmware_protocol.host.counters import LinkCounters
from firmware_protocol.host.cycle_result import StopResult
from firmware_protocol.host.robot_diagnostics import RobotDiagnostics
from firmware_protocol.host.link import Link
from firmware_protocol.host.link_config import LinkConfig
from firmware_protocol.mock.physics import Physics
from firmware_protocol.host.robot_state import RobotStatus
from firmware_protocol.wire.scaling import OutOfRange, round_half_away
from firmware_protocol.wire.schema import (
    BROADCAST_ID,
    COLONY_ROBOT_IDS,
    LAYOUTS,
    MAX_ROBOT_ID,
    PROTOCOL_VERSION,
    RANGE_COUNT,
    RANGE_MAX_MM,
    SCHEMA_HASH,
    can_id,
    layout,
)
from firmware_protocol.wire.sequence import SeqEvent, SequenceTracker
from firmware_protocol.wire.serial_frame import MAX_FRAME_LENGTH, SerialDecoder, SerialFrame, decode_frame, encode_frame
from firmware_protocol.host.session import CycleResult, LinkSession
from firmware_protocol.transport import CanTransport, SerialTransport, Transport, TransportCounters
from firmware_protocol.wire.vocabulary import (
    CommandFlags,
    DropReason,
    HealthFlags,
    LatchReason,
    MessageKind,
    RangeSentinel,
    RobotState,
    SensorStatus,
    StopReason,
)

__all__ = [
    # messages
    "Message", "EmergencyStop", "Command", "SensorLow", "SensorHigh", "SensorReport", "Odometry",
    "Heartbeat", "Release", "Status", "ReceiveCounters", "SafetyCounters", "Identity", "SecureCommand",
    "SecureRelease", "message_type", "NO_ECHO_RANGE_MM", "BLOCKED_RANGE_MM",
    # vocabulary
    "MessageKind", "CommandFlags", "SensorStatus", "RobotState", "HealthFlags", "StopReason", "LatchReason",
    "RangeSentinel", "DropReason",
    # schema
    "PROTOCOL_VERSION", "SCHEMA_HASH", "LAYOUTS", "layout", "can_id", "BROADCAST_ID", "MAX_ROBOT_ID",
    "COLONY_ROBOT_IDS", "RANGE_COUNT", "RANGE_MAX_MM",
    # codecs
    "OutOfRange", "round_half_away", "encode_payload", "decode_payload",
    "encode_can", "decode_can", "to_can_message", "CanDecoder", "CLASSIC_MAX_LENGTH",
    "encode_frame", "decode_frame", "SerialFrame", "SerialDecoder", "MAX_FRAME_LENGTH",
    "SensorAssembler",
    # errors
    "ProtocolError", "EncodeError", "DecodeError", "DecodeTypeError", "ChecksumError", "UnknownMessageError",
    "VersionMismatchError", "FirmwareBuildError", "LinkError", "TransportError", "BusLogError", "LinkTimeoutError",
    "DuplicateRobotError",
    "SettingError", "SettingTypeError", "UsageError",
    # transports and the link
    "Transport", "TransportCounters", "CanTransport", "SerialTransport",
    "Link", "LinkConfig", "LinkSession", "CycleResult", "RobotStatus", "LinkCounters",
    "StopResult", "RobotDiagnostics",
    "SequenceTracker", "SeqEvent", "Physics",
]
