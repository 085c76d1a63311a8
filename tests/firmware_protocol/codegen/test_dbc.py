"""colony.dbc: cantools loads it and decodes the Python encoder's frames to the same values."""

from pathlib import Path

import cantools
from cantools.database.namedsignalvalue import NamedSignalValue
import pytest
from hypothesis import given
from protocol_strategies import PROPERTY, messages

import firmware_protocol
from firmware_protocol import MAX_ROBOT_ID, LAYOUTS, MessageKind, RangeSentinel, decode_can, encode_can, layout
from firmware_protocol.codegen.vectors import load_vectors
from firmware_protocol.wire.schema import Role

DBC = Path(firmware_protocol.__file__).parent / "colony.dbc"
DATABASE = cantools.database.load_file(DBC)


def test_database_has_one_frame_per_kind_and_every_robot_id_the_protocol_allows():
    robot_kinds = [item for item in LAYOUTS if item.kind is not MessageKind.EMERGENCY_STOP]
    assert len(DATABASE.messages) == 1 + len(robot_kinds) * MAX_ROBOT_ID
    for item in robot_kinds:
        for robot_id in (1, 9, MAX_ROBOT_ID):
            frame = DATABASE.get_message_by_name(f"{item.name}_{robot_id}")
            assert frame.frame_id == int(item.kind) << 5 | robot_id
    stop = DATABASE.get_message_by_frame_id(0)
    assert (stop.name, stop.length, stop.is_extended_frame) == ("EmergencyStop", 1, False)


def test_only_the_layouts_too_long_for_classic_can_are_fd():
    fd_names = {item.name for item in LAYOUTS if item.fd_only}
    assert fd_names == {"SensorReport", "SecureCommand", "SecureRelease"}
    for message in DATABASE.messages:
        assert message.is_fd == (message.name.rsplit("_", 1)[0] in fd_names), message.name


def _wire_values(message) -> dict[str, float]:
    item = layout(message.kind)
    packed = int.from_bytes(encode_can(message)[1], "little")
    values = {}
    for f in item.signals:
        code = (packed >> f.start) & ((1 << f.wire.bits) - 1)
        if f.wire.signed and code >> (f.wire.bits - 1):
            code -= 1 << f.wire.bits
        values[f.name] = code * f.scale + f.offset if f.role is Role.PHYSICAL else code
    return values


@PROPERTY
@given(messages)
def test_cantools_decodes_python_frames_to_the_same_physical_values(message):
    arbitration_id, data = encode_can(message)
    decoded = DATABASE.decode_message(arbitration_id, data, decode_choices=False)
    assert decoded == pytest.approx(_wire_values(message))


def test_cantools_decodes_a_command_to_its_speeds():
    from firmware_protocol import Command

    decoded = DATABASE.decode_message(*encode_can(Command(4, 12, (250.0, -125.0))))
    assert (decoded["left_speed_mm_s"], decoded["right_speed_mm_s"], decoded["seq"]) == (250, -125, 12)


def test_sentinels_and_enums_are_named_in_the_database():
    from firmware_protocol import SensorLow

    decoded = DATABASE.decode_message(*encode_can(SensorLow(1, 0, (0, 0, 0, 0), no_echo=0b1, blocked=0b10)))
    assert (str(decoded["range_0_mm"]), str(decoded["range_1_mm"])) == ("NO_ECHO", "BLOCKED")


def _python_values(message) -> dict[str, object]:
    """The Python codec's value of every DBC signal: physical floats, ints, or a sentinel's name."""
    ranges = getattr(message, "range_mm", ())
    first = 4 if message.kind is MessageKind.SENSOR_HIGH else 0
    no_echo, blocked = getattr(message, "no_echo", 0), getattr(message, "blocked", 0)
    values: dict[str, object] = {}
    for f in layout(message.kind).values:
        if f.name.startswith("range_"):
            i = int(f.name.split("_")[1]) - first
            sentinel = RangeSentinel.NO_ECHO if no_echo >> i & 1 else RangeSentinel.BLOCKED if blocked >> i & 1 else None
            values[f.name] = sentinel.name if sentinel else float(ranges[i])
        elif f.name.startswith(("left_", "right_")):
            vector = message.travel_mm if message.kind is MessageKind.ODOMETRY else message.speed_mm_s
            values[f.name] = float(vector[0 if f.name.startswith("left_") else 1])
        else:
            values[f.name] = int(getattr(message, f.name))
    return values


def _cantools_values(decoded: dict) -> dict[str, object]:
    return {
        name: value.name if isinstance(value, NamedSignalValue) and value.name in RangeSentinel.__members__
        else int(value.value) if isinstance(value, NamedSignalValue) else value
        for name, value in decoded.items()
    }


@pytest.mark.parametrize("case", load_vectors()["cases"], ids=lambda c: c["name"])
def test_cantools_decodes_every_golden_vector_to_the_python_codec_s_values(case):
    arbitration_id, data = case["can"]["id"], bytes.fromhex(case["can"]["data"])
    decoded = DATABASE.decode_message(arbitration_id, data)
    checksum = layout(MessageKind[case["kind"]]).checksum
    if checksum is not None:  # the DBC lists the CRC-8 byte: a bus tool shows it, the message does not carry it
        assert decoded.pop(checksum.name) == data[-1]
    assert _cantools_values(decoded) == _python_values(decode_can(arbitration_id, data, is_fd=case["can"]["fd"]))
