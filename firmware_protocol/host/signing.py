"""The host's side of authentication: every command and release signed, freshness per robot increasing.

With ``LinkConfig.auth_key`` set the host sends :class:`SecureCommand` and :class:`SecureRelease`
instead of :class:`Command` and :class:`Release` (the emergency stop is never signed). The MAC
covers the robot's trusted boot id, so a frame of an earlier boot fails on the robot; the
freshness (:func:`~firmware_protocol.wire.auth.freshness_now`, 10 ms ticks and more than the
robot's previous) makes a replay within a boot old.
"""

from __future__ import annotations

from firmware_protocol.wire.auth import freshness_now, secure_command, secure_release
from firmware_protocol.wire.messages import Command, Message, Release

__all__ = ["Signer"]


class Signer:
    """Signs the host's commands and releases with one key; None signs nothing."""

    __slots__ = ("_key", "_freshness")

    def __init__(self, key: bytes | None):
        self._key = key
        self._freshness: dict[int, int] = {}

    @property
    def active(self) -> bool:
        """True when the host signs."""
        return self._key is not None

    def sign(self, message: Command | Release, boot_id: int | None) -> Message:
        """Return ``message`` as the robot in boot ``boot_id`` takes it (unchanged without a key)."""
        key = self._key
        if key is None:
            return message
        freshness = freshness_now(self._freshness.get(message.robot_id, 0))
        self._freshness[message.robot_id] = freshness
        boot = 0 if boot_id is None else boot_id
        if type(message) is Release:
            return secure_release(message, key, boot, freshness)
        return secure_command(message, key, boot, freshness)
