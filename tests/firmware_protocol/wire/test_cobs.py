"""COBS: known encodings, round trips, no zero in the output, strict decoding."""

import pytest
from hypothesis import given
from hypothesis import strategies as st
from protocol_strategies import PROPERTY

from firmware_protocol.wire.cobs import cobs_decode, cobs_encode, cobs_max_encoded_length
from firmware_protocol.errors import DecodeError


@pytest.mark.parametrize(
    ("raw", "encoded"),
    [
        (b"", b"\x01"),
        (b"\x00", b"\x01\x01"),
        (b"\x00\x00", b"\x01\x01\x01"),
        (b"\x11\x22\x00\x33", b"\x03\x11\x22\x02\x33"),
        (b"\x11\x22\x33\x44", b"\x05\x11\x22\x33\x44"),
        (b"\x11\x00\x00\x00", b"\x02\x11\x01\x01\x01"),
        (bytes(range(1, 255)), b"\xff" + bytes(range(1, 255)) + b"\x01"),
    ],
)
def test_known_encodings(raw, encoded):
    assert cobs_encode(raw) == encoded
    assert cobs_decode(encoded) == raw


@PROPERTY
@given(st.binary(max_size=600))
def test_round_trip_without_zeros_and_within_the_bound(raw):
    encoded = cobs_encode(raw)
    assert 0 not in encoded
    assert len(encoded) <= cobs_max_encoded_length(len(raw))
    assert cobs_decode(encoded) == raw


@pytest.mark.parametrize("bad", [b"", b"\x00", b"\x03\x11", b"\x02\x00", b"\x05\x11\x22"])
def test_malformed_frames_raise_decode_error(bad):
    with pytest.raises(DecodeError):
        cobs_decode(bad)
