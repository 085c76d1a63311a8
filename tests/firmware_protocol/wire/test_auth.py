"""Authenticated frames (wire.auth): the bytes the MAC covers, the tag, signing, verifying, freshness."""

import hashlib
import time

import pytest

from firmware_protocol.errors import EncodeError
from firmware_protocol.wire.auth import (
    FRESHNESS_EPOCH_S, auth_tag, freshness_now, mac_input, secure_command, secure_release, verify,
)
from firmware_protocol.wire.codec import encode_payload
from firmware_protocol.wire.messages import Command, Release
from firmware_protocol.wire.vocabulary import CommandFlags, MessageKind

KEY = bytes(range(1, 17))


def test_the_tag_is_keyed_blake2s_of_four_bytes_little_endian():
    data = b"colony protocol 3"
    digest = hashlib.blake2s(data, key=KEY, digest_size=4).digest()
    assert auth_tag(KEY, data) == int.from_bytes(digest, "little")
    assert auth_tag(bytearray(KEY), bytearray(data)) == auth_tag(KEY, data)


@pytest.mark.parametrize("key", [bytes(15), bytes(17), "0123456789abcdef", None])
def test_a_key_of_another_length_or_type_is_refused(key):
    with pytest.raises(EncodeError, match="16 bytes"):
        auth_tag(key, b"x")


def test_the_mac_covers_identifier_and_boot_id_little_endian_then_twelve_payload_bytes():
    signed = secure_command(Command(5, 0x1234, (120.0, -80.0), CommandFlags.ENABLE), KEY, 0xBEEF, 0x01020304)
    covered = mac_input(signed, 0xBEEF)
    identifier = (int(MessageKind.SECURE_COMMAND) << 5) | 5
    assert covered[:4] == bytes([identifier & 0xFF, identifier >> 8, 0xEF, 0xBE])
    payload = encode_payload(signed)
    assert len(payload) == 16 and covered[4:] == payload[:12] and len(covered) == 16
    release = secure_release(Release(5, 0xBEEF, 7, 9), KEY, 0xBEEF, 44)
    identifier = (int(MessageKind.SECURE_RELEASE) << 5) | 5
    assert mac_input(release, 0xBEEF)[:4] == bytes([identifier & 0xFF, identifier >> 8, 0xEF, 0xBE])


def test_signing_keeps_the_command_and_its_mac_verifies_only_for_its_key_and_boot():
    command = Command(5, 77, (120.0, -80.0), CommandFlags.ENABLE)
    signed = secure_command(command, KEY, 0x0102, 999)
    assert (signed.robot_id, signed.seq, signed.flags, signed.freshness) == (5, 77, CommandFlags.ENABLE, 999)
    assert signed.speed_mm_s.tolist() == [120.0, -80.0]
    assert signed.mac == auth_tag(KEY, mac_input(signed, 0x0102))
    assert verify(signed, KEY, 0x0102)
    assert not verify(signed, KEY, 0x0103)
    assert not verify(signed, bytes(range(2, 18)), 0x0102)

    release = secure_release(Release(5, 0x0102, 33, 78), KEY, 0x0102, 1000)
    assert release.release == Release(5, 0x0102, 33, 78) and release.freshness == 1000
    assert verify(release, KEY, 0x0102) and not verify(release, KEY, 0x0202)


def test_freshness_counts_10_ms_ticks_since_the_epoch_and_always_exceeds_the_previous():
    before = int((time.time() - FRESHNESS_EPOCH_S) * 100)
    now = freshness_now()
    assert before <= now <= before + 100  # within a second of the clock
    assert freshness_now(now + 1000) == now + 1001  # a value handed out ahead of the clock: one more
    assert freshness_now(0xFFFFFFFF) == 0  # u32: wraps
