"""The schema table: consistent layouts, a stable hash that moves with any change."""

import dataclasses

import pytest

from firmware_protocol import CanDecoder, EncodeError, SensorAssembler, SerialDecoder
from firmware_protocol.wire import schema
from firmware_protocol.wire.crc import crc16
from firmware_protocol.wire.schema import LAYOUTS, SCHEMA_HASH, Field, MessageLayout, Role, U8, canonical_definition
from firmware_protocol.wire.vocabulary import Direction, MessageKind


def test_layouts_are_ordered_by_kind_and_fill_their_payloads_exactly():
    assert [item.kind for item in LAYOUTS] == list(MessageKind)
    for item in LAYOUTS:
        assert sum(f.wire.bits for f in item.fields) == 8 * item.length
        assert item.length <= 8 or item.fd_only


def test_heartbeat_keeps_version_and_hash_first():
    names = [f.name for f in schema.layout(MessageKind.HEARTBEAT).fields]
    assert names[:2] == ["protocol_version", "schema_hash"]


def test_schema_hash_is_the_crc_of_the_canonical_definition():
    assert SCHEMA_HASH == crc16(canonical_definition().encode("ascii"))
    assert 0 <= SCHEMA_HASH <= 0xFFFF


def test_canonical_definition_changes_when_a_field_changes():
    before = canonical_definition()
    command = schema.layout(MessageKind.COMMAND)
    changed = dataclasses.replace(command.fields[0], scale=0.5)
    original = schema.LAYOUTS
    try:
        schema.LAYOUTS = (original[0], dataclasses.replace(command, fields=(changed, *command.fields[1:])), *original[2:])
        assert canonical_definition() != before
    finally:
        schema.LAYOUTS = original
    assert canonical_definition() == before


def test_a_layout_that_does_not_fill_its_payload_is_refused():
    with pytest.raises(ValueError, match="bits"):
        MessageLayout(MessageKind.COMMAND, "Bad", Direction.HOST_TO_ROBOT, 2, (Field("x", U8, Role.COUNT, "x"),), "bad")


def test_classic_layouts_longer_than_eight_bytes_are_refused():
    fields = tuple(Field(f"x{i}", U8, Role.COUNT, "x") for i in range(12))
    with pytest.raises(ValueError, match="fd_only"):
        MessageLayout(MessageKind.COMMAND, "Bad", Direction.HOST_TO_ROBOT, 12, fields, "bad")


def test_identifiers_split_back_into_kind_and_robot():
    for kind in MessageKind:
        for robot in range(schema.MAX_ROBOT_ID + 1):
            assert schema.split_can_id(schema.can_id(kind, robot)) == (int(kind), robot)
            assert schema.can_id(kind, robot) < 1 << 11


@pytest.mark.parametrize("value", [1, 8, 31])
def test_robot_ids_are_ints_1_to_31(value):
    assert schema.is_robot_id(value) and schema.checked_robot_ids([value, 2]) == frozenset({value, 2})


@pytest.mark.parametrize("value", [0, 32, -1, True, 3.0, "3", None])
def test_anything_else_is_no_robot_id(value):
    assert not schema.is_robot_id(value)


@pytest.mark.parametrize("owner", [CanDecoder, SerialDecoder, SensorAssembler])
@pytest.mark.parametrize("bad", [[0, 1], [32], [True], ["3", 4]])
def test_every_robot_id_set_is_checked_alike(owner, bad):
    with pytest.raises(EncodeError) as excinfo:
        owner(robot_ids=bad)
    with pytest.raises(EncodeError) as expected:
        schema.checked_robot_ids(bad)
    assert str(excinfo.value) == str(expected.value) and "1..31" in str(excinfo.value)
