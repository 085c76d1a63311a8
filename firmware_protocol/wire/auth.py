"""Authenticated commands: a freshness value and a truncated keyed BLAKE2s MAC (AUTOSAR SecOC's shape).

A robot built with a 16-byte key obeys only :class:`SecureCommand` and :class:`SecureRelease`
frames (the emergency stop excepted) whose ``mac`` is the first 4 bytes of keyed BLAKE2s
(``digest_size=4``) over::

    identifier (u16 little-endian: kind << 5 | robot id) || boot_id (u16 little-endian) || payload[0:12]

and whose ``freshness`` is larger than the last one it took in this boot. The boot id in the MAC
makes a frame of an earlier boot fail; the freshness makes a replay within a boot old. Hosts use
a 10 ms timestamp (:func:`freshness_now`), so a restarted host is fresh too. The C firmware
computes the same tag (``colony_auth_tag`` in ``c/colony_auth.c``); both are checked against
:mod:`hashlib`.
"""

from __future__ import annotations

import hashlib
import time

from firmware_protocol.errors import EncodeError
from firmware_protocol.wire.codec import encode_payload
from firmware_protocol.wire.host_messages import Release, SecureCommand, SecureRelease
from firmware_protocol.wire.schema import can_id

__all__ = [
    "KEY_BYTES", "TAG_BYTES", "FRESHNESS_EPOCH_S", "auth_tag", "freshness_now", "mac_input",
    "secure_command", "secure_release", "verify",
]

KEY_BYTES = 16
"""Length of a robot's authentication key."""
TAG_BYTES = 4
"""Length of the truncated MAC a frame carries."""
FRESHNESS_EPOCH_S = 1_767_225_600
"""2026-01-01 00:00 UTC: freshness counts 10 ms ticks from here (2**32 ticks last 497 days)."""
_SIGNED_BYTES = 12


def _checked_key(key: object) -> bytes:
    if not isinstance(key, (bytes, bytearray)) or len(key) != KEY_BYTES:
        raise EncodeError(f"an authentication key must be {KEY_BYTES} bytes, got {key!r:.40}")
    return bytes(key)


def auth_tag(key: bytes, data: bytes) -> int:
    """Return the 4-byte keyed BLAKE2s of ``data`` as an unsigned little-endian int."""
    digest = hashlib.blake2s(bytes(data), key=_checked_key(key), digest_size=TAG_BYTES).digest()
    return int.from_bytes(digest, "little")


def mac_input(message: SecureCommand | SecureRelease, boot_id: int) -> bytes:
    """Return the bytes the MAC of ``message`` covers, for a robot in boot ``boot_id``."""
    payload = encode_payload(message)
    return can_id(message.kind, message.robot_id).to_bytes(2, "little") + boot_id.to_bytes(2, "little") + payload[:_SIGNED_BYTES]


def freshness_now(previous: int = 0) -> int:
    """Return a freshness value: 10 ms ticks since :data:`FRESHNESS_EPOCH_S`, and more than ``previous``."""
    ticks = int((time.time() - FRESHNESS_EPOCH_S) * 100)
    return max(previous + 1, ticks) & 0xFFFFFFFF


def secure_command(command, key: bytes, boot_id: int, freshness: int) -> SecureCommand:
    """Return ``command`` (a :class:`~firmware_protocol.wire.messages.Command`) signed for boot ``boot_id``."""
    unsigned = SecureCommand(command.robot_id, command.seq, command.speed_mm_s, command.flags, freshness, 0)
    mac = auth_tag(key, mac_input(unsigned, boot_id))
    return SecureCommand(command.robot_id, command.seq, command.speed_mm_s, command.flags, freshness, mac)


def secure_release(release: Release, key: bytes, boot_id: int, freshness: int) -> SecureRelease:
    """Return ``release`` signed; its own ``boot_id`` is the boot the MAC covers."""
    unsigned = SecureRelease(release.robot_id, release.boot_id, release.session, release.first_seq, freshness, 0)
    mac = auth_tag(key, mac_input(unsigned, boot_id))
    return SecureRelease(release.robot_id, release.boot_id, release.session, release.first_seq, freshness, mac)


def verify(message: SecureCommand | SecureRelease, key: bytes, boot_id: int) -> bool:
    """True when ``message``'s MAC is the one ``key`` gives for boot ``boot_id`` (freshness is the robot's to judge)."""
    return message.mac == auth_tag(key, mac_input(message, boot_id))
