"""colony.dbc: cantools loads it and decodes the Python encoder's frames to the same values."""

from pathlib import Path

import cantools
import pytest
from hypothesis import given
from protocol_strategies import PROPERTY, messages

import firmware_protocol
from firmware_protocol import COLONY_ROBOT_IDS, LAYOUTS, MessageKind, encode_can, layout
from firmware_protocol.wire.schema import Role

DBC = Path(firmware_protocol.__file__).parent / "colony.dbc"
DATABASE = cantools.database.load_file(DBC)


def test_database_has_one_frame_per_kind_and_robot():
    robot_kinds = [item for item in LAYOUTS if item.kind is not MessageKind.EMERGENCY_STOP]
    assert len(DATABASE.messages) == 1 + len(robot_kinds) * len(COLONY_ROBOT_IDS)
    stop = DATABASE.get_message_by_frame_id(0)
    assert (stop.name, stop.length, stop.is_extended_frame) == ("EmergencyStop", 1, False)


def test_only_the_single_frame_sensor_report_is_fd():
    for message in DATABASE.messages:
        assert message.is_fd == message.name.startswith("SensorReport"), message.name


def _wire_values(message) -> dict[str, float]:
    item = layout(message.kind)
    packed = int.from_bytes(encode_can(message)[1], "little")
    values = {}
    for f in item.values:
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
