"""CRC-16/CCITT-FALSE against its catalogue check value and in pieces."""

from hypothesis import given
from hypothesis import strategies as st
from protocol_strategies import PROPERTY

from firmware_protocol.wire.crc import crc16


def test_catalogue_check_value():
    assert crc16(b"123456789") == 0x29B1


def test_empty_input_is_the_initial_value():
    assert crc16(b"") == 0xFFFF


@PROPERTY
@given(st.binary(max_size=64), st.binary(max_size=64))
def test_checksumming_in_pieces_equals_checksumming_at_once(head, tail):
    assert crc16(tail, crc16(head)) == crc16(head + tail)


@PROPERTY
@given(st.binary(min_size=1, max_size=32))
def test_appending_the_crc_big_endian_leaves_a_zero_residue(data):
    assert crc16(data + crc16(data).to_bytes(2, "big")) == 0
