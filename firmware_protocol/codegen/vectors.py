"""Golden vectors: messages at zero, minimum, maximum and typical values with their exact bytes.

``golden/vectors.json`` is written once by ``python -m firmware_protocol.generate --golden`` and
then checked in; the tests hold the Python codec and the C sources to it in both directions, so
a change of bytes is always a deliberate act. It also holds rounding cases of the one
physical-to-integer rule, for Python and C alike.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from firmware_protocol.wire.can_codec import encode_can
from firmware_protocol.wire.codec import encode_payload
from firmware_protocol.errors import EncodeError
from firmware_protocol.wire.messages import (
    Command, EmergencyStop, Heartbeat, Identity, Message, Odometry, ReceiveCounters, Release, SafetyCounters,
    SecureCommand, SecureRelease, SensorHigh, SensorLow, SensorReport, Status, message_type,
)
from firmware_protocol.wire.scaling import OutOfRange, to_code
from firmware_protocol.wire.schema import LAYOUTS, PROTOCOL_VERSION, SCHEMA_HASH, I16, I24, I32, U12, Field, RANGE_MAX_MM, Role
from firmware_protocol.wire.serial_frame import encode_frame
from firmware_protocol.wire.vocabulary import (
    CommandFlags, HealthFlags, LatchReason, MessageKind, RobotState, SensorStatus, StopReason,
)

__all__ = ["VECTORS_PATH", "golden_cases", "rounding_cases", "vectors_text", "load_vectors", "message_to_json", "message_from_json"]

VECTORS_PATH = Path(__file__).resolve().parents[1] / "golden" / "vectors.json"
_ALL_COMMAND = CommandFlags.ENABLE | CommandFlags.STOP
_ALL_STATUS = SensorStatus(sum(int(m) for m in SensorStatus))
_ALL_HEALTH = HealthFlags(0b11111)
_M = float(RANGE_MAX_MM)


def golden_cases() -> list[tuple[str, Message, int]]:
    """Return ``(name, message, frame_seq)`` for every kind at zero, minimum, maximum and typical values."""
    return [
        ("emergency_stop_zero", EmergencyStop(StopReason.OPERATOR), 0),
        ("emergency_stop_max", EmergencyStop(StopReason.LINK_LOST), 65535),
        ("emergency_stop_typical", EmergencyStop(StopReason.HOST_SHUTDOWN), 17),
        ("emergency_stop_unknown_reason", EmergencyStop(200), 18),
        ("command_zero", Command(1, 0, (0.0, 0.0), CommandFlags(0)), 0),
        ("command_min", Command(1, 0, (-32768.0, -32768.0), CommandFlags(0)), 0),
        ("command_max", Command(31, 65535, (32767.0, 32767.0), _ALL_COMMAND), 65535),
        ("command_typical", Command(3, 41, (120.0, -80.0), CommandFlags.ENABLE), 1234),
        ("command_stopping", Command(8, 7, (-3.0, 200.0), CommandFlags.STOP), 2),
        ("sensor_low_zero", SensorLow(1, 0, (0.0, 0.0, 0.0, 0.0)), 0),
        ("sensor_low_max", SensorLow(31, 65535, (_M, _M, _M, _M)), 65535),
        ("sensor_low_typical", SensorLow(5, 300, (251.0, 0.0, _M, 87.0), no_echo=0b0100, blocked=0b0010), 9),
        ("sensor_high_zero", SensorHigh(1, 0, (0.0, 0.0, 0.0)), 0),
        ("sensor_high_max", SensorHigh(31, 65535, (_M, _M, _M), _ALL_STATUS), 65535),
        ("sensor_high_typical", SensorHigh(5, 300, (1200.0, 0.0, 4.0), SensorStatus.MOTORS_ENABLED, blocked=0b010), 10),
        ("sensor_report_zero", SensorReport(1, 0, np.zeros(7)), 0),
        ("sensor_report_max", SensorReport(31, 65535, np.full(7, _M), _ALL_STATUS), 65535),
        (
            "sensor_report_typical",
            SensorReport(5, 300, (251.0, 0.0, _M, 87.0, 1200.0, 0.0, 4.0), SensorStatus.MOTORS_ENABLED,
                         no_echo=0b0000100, blocked=0b0100010),
            11,
        ),
        ("odometry_zero", Odometry(1, 0, (0.0, 0.0)), 0),
        ("odometry_min", Odometry(1, 0, (-8388608.0, -8388608.0)), 0),
        ("odometry_max", Odometry(31, 65535, (8388607.0, 8388607.0)), 65535),
        ("odometry_typical", Odometry(8, 40001, (15342.0, -87.0)), 40000),
        ("heartbeat_zero", Heartbeat(1, RobotState.BOOT, HealthFlags(0), 0, 0, 0, 0), 0),
        ("heartbeat_max", Heartbeat(31, RobotState.FAULT, _ALL_HEALTH, 65535, 65535, 255, 65535), 65535),
        (
            "heartbeat_typical",
            Heartbeat(2, RobotState.STOPPED, HealthFlags.WATCHDOG_TRIPPED, 4711, 0xBEEF, PROTOCOL_VERSION, SCHEMA_HASH),
            77,
        ),
        ("release_zero", Release(1, 0, 0, 0), 0),
        ("release_max", Release(31, 65535, 65535, 65535), 65535),
        ("release_typical", Release(4, 0xBEEF, 0x1234, 900), 5),
        ("status_zero", Status(1, 0, 0), 0),
        ("status_max", Status(31, 65535, 65535, LatchReason.STOP_INPUT, 15, 255, 255), 65535),
        ("status_typical", Status(6, 0xBEEF, 0x1235, LatchReason.WATCHDOG, 2, 0, 1), 21),
        ("receive_counters_zero", ReceiveCounters(1), 0),
        ("receive_counters_max", ReceiveCounters(31, 65535, 65535, 65535, 65535), 65535),
        ("receive_counters_typical", ReceiveCounters(7, 5000, 12, 3, 1), 33),
        ("safety_counters_zero", SafetyCounters(1), 0),
        ("safety_counters_max", SafetyCounters(31, 65535, 65535, 65535, 255, 255), 65535),
        ("safety_counters_typical", SafetyCounters(2, 40, 300, 7, 1, 0), 44),
        ("identity_zero", Identity(1, 0), 0),
        ("identity_max", Identity(31, 0xFFFFFFFF, 0xFFFFFF, 255), 65535),
        ("identity_typical", Identity(3, 0x9E3779B9, 0x0A1B2C, PROTOCOL_VERSION), 55),
        ("secure_command_min", SecureCommand(1, 0, (-32768.0, -32768.0), CommandFlags(0), 0, 0), 0),
        ("secure_command_zero", SecureCommand(1, 0, (0.0, 0.0), CommandFlags(0), 0, 0), 0),
        ("secure_command_max", SecureCommand(31, 65535, (32767.0, -32768.0), _ALL_COMMAND, 0xFFFFFFFF, 0xFFFFFFFF), 65535),
        ("secure_command_typical", SecureCommand(3, 41, (120.0, -80.0), CommandFlags.ENABLE, 123456789, 0x01234567), 66),
        ("secure_release_zero", SecureRelease(1, 0, 0, 0, 0, 0), 0),
        ("secure_release_max", SecureRelease(31, 65535, 65535, 65535, 0xFFFFFFFF, 0xFFFFFFFF), 65535),
        ("secure_release_typical", SecureRelease(4, 0xBEEF, 0x1234, 900, 123456790, 0x89ABCDEF), 67),
    ]


def _rounding_fields() -> list[Field]:
    return [
        Field("range_mm", U12, Role.PHYSICAL, "u12 with sentinels", unit="mm",
              sentinels=LAYOUTS[MessageKind.SENSOR_LOW].field("range_0_mm").sentinels),
        Field("speed_mm_s", I16, Role.PHYSICAL, "i16", unit="mm/s"),
        Field("travel_mm", I24, Role.PHYSICAL, "i24", unit="mm"),
        Field("wide_mm", I32, Role.PHYSICAL, "i32", unit="mm"),
        Field("tenth", I16, Role.PHYSICAL, "i16 at 0.1 per count", scale=0.1),
        Field("half_offset", I16, Role.PHYSICAL, "i16 at 0.5 per count from 1.0", scale=0.5, offset=1.0),
    ]


_ROUNDING_VALUES = (
    0.0, 0.5, -0.5, 1.5, -1.5, 2.5, -2.5, 0.49999999999999994, -0.49999999999999994, 2.4999999999999996,
    12.35, -12.35, 1.05, -7.25, 4093.4, 4093.5, -0.4, -0.6, 32767.49, 32767.5, -32768.5, -32768.49,
    8388607.4, 8388607.5, -8388608.5, -8388608.49,
    2147483647.4, 2147483647.5, -2147483648.5, 1e300, -1e300, math.nan, math.inf, -math.inf,
)


def rounding_cases() -> list[dict[str, Any]]:
    """Return physical-to-integer cases: value, field limits, and the code and status expected."""
    cases = []
    for f in _rounding_fields():
        for value in _ROUNDING_VALUES:
            counter: Counter[str] = Counter()
            try:
                code, status = to_code(value, f, OutOfRange.SATURATE, counter, "case"), "ok"
            except EncodeError:
                code, status = 0, "not_finite"
            if counter:
                status = "saturated"
            cases.append({
                "field": f.name, "value": float.hex(value), "scale": float.hex(f.scale), "offset": float.hex(f.offset),
                "min_code": f.min_code, "max_code": f.max_code, "code": code, "status": status,
            })
    return cases


def message_to_json(message: Message) -> dict[str, Any]:
    """Return the constructor arguments of ``message`` as JSON values."""
    out: dict[str, Any] = {}
    for name in message.__slots__:
        value = getattr(message, name)
        if isinstance(value, np.ndarray):
            value = value.tolist()
        elif isinstance(value, tuple):
            value = list(value)
        elif isinstance(value, int):
            value = int(value)
        out[name] = value
    return out


def message_from_json(kind: str, arguments: dict[str, Any]) -> Message:
    """Return the message of kind name ``kind`` built from :func:`message_to_json` output."""
    return message_type(MessageKind[kind])(**arguments)


def vectors_text() -> str:
    """Return the JSON text of the golden vectors as the codec produces them now."""
    cases = []
    for name, message, frame_seq in golden_cases():
        item = LAYOUTS[message.kind]
        payload = encode_payload(message)
        packed = int.from_bytes(payload, "little")
        codes = {}
        for f in item.signals:
            code = (packed >> f.start) & ((1 << f.wire.bits) - 1)
            if f.wire.signed and code >> (f.wire.bits - 1):
                code -= 1 << f.wire.bits
            codes[f.name] = code
        arbitration_id, data = encode_can(message)
        cases.append({
            "name": name,
            "kind": message.kind.name,
            "robot_id": message.robot_id,
            "message": message_to_json(message),
            "codes": codes,
            "can": {"id": arbitration_id, "data": data.hex(), "fd": item.fd_only},
            "serial": {"frame_seq": frame_seq, "bytes": encode_frame(message, frame_seq=frame_seq).hex()},
        })
    document = {
        "protocol_version": PROTOCOL_VERSION,
        "schema_hash": SCHEMA_HASH,
        "cases": cases,
        "rounding": rounding_cases(),
    }
    return json.dumps(document, indent=1) + "\n"


def load_vectors(path: Path = VECTORS_PATH) -> dict[str, Any]:
    """Return the checked-in golden vectors."""
    return json.loads(path.read_text(encoding="utf-8"))
