"""A minimal Foxglove WebSocket client for the tests: advertise, subscribe, binary message data."""

from __future__ import annotations

import base64
import contextlib
import json
import struct
import time
from typing import Any

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from websockets.sync.client import connect

SUBPROTOCOL = "foxglove.sdk.v1"
"""What foxglove-sdk's server speaks (its Foxglove WebSocket protocol; the older "foxglove.websocket.v1" is refused)."""
MESSAGE_DATA = 0x01


class FoxgloveClient:
    """Connects to ``url``, learns the advertised channels, subscribes to topics and decodes messages."""

    def __init__(self, url: str, *, timeout_s: float = 30.0) -> None:
        self.timeout_s = timeout_s
        self._stack = contextlib.ExitStack()
        self.socket = self._stack.enter_context(connect(url, subprotocols=[SUBPROTOCOL], open_timeout=timeout_s,
                                                        max_size=None))
        self.channels: dict[str, dict[str, Any]] = {}
        self._subscriptions: dict[int, dict[str, Any]] = {}
        self._waiting: dict[str, list[tuple[int, Any]]] = {}

    def wait_for_channels(self, topics: set[str]) -> dict[str, dict[str, Any]]:
        """Read control messages until every topic in ``topics`` is advertised (bounded by the timeout)."""
        deadline = time.monotonic() + self.timeout_s
        while not topics <= set(self.channels):
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError(f"not advertised within {self.timeout_s} s: {sorted(topics - set(self.channels))}")
            self._take(self.socket.recv(timeout=remaining))
        return self.channels

    def subscribe(self, topic: str) -> None:
        channel = self.channels[topic]
        sid = len(self._subscriptions) + 1
        self._subscriptions[sid] = channel
        self.socket.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": sid, "channelId": channel["id"]}]}))

    def next_message(self, topic: str) -> tuple[int, Any]:
        """(log time ns, decoded message) of the next message on ``topic`` (bounded by the timeout)."""
        deadline = time.monotonic() + self.timeout_s
        while not self._waiting.get(topic):
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError(f"no message on {topic} within {self.timeout_s} s")
            self.pump(remaining)  # kept for whoever asks for its topic
        return self._waiting[topic].pop(0)

    def pump(self, timeout_s: float) -> bool:
        """Queue the next frame that comes within ``timeout_s``; whether one came."""
        try:
            frame = self.socket.recv(timeout=timeout_s)
        except TimeoutError:
            return False
        found = self._take(frame)
        if found is not None:
            self._waiting.setdefault(found[0]["topic"], []).append((found[1], decode(found[0], found[2])))
        return True

    def has(self, topic: str) -> bool:
        """Whether a message of ``topic`` is queued."""
        return bool(self._waiting.get(topic))

    def _take(self, frame: str | bytes) -> tuple[dict[str, Any], int, bytes] | None:
        if isinstance(frame, str):
            message = json.loads(frame)
            if message.get("op") == "advertise":
                for channel in message["channels"]:
                    self.channels[channel["topic"]] = channel
            return None
        if frame[0] != MESSAGE_DATA:
            return None
        sid, log_time = struct.unpack_from("<IQ", frame, 1)
        return self._subscriptions[sid], log_time, frame[13:]

    def close(self) -> None:
        self._stack.close()


def decode(channel: dict[str, Any], payload: bytes) -> Any:
    """A message by its channel's advertised encoding: protobuf (from the schema sent) or JSON."""
    if channel["encoding"] == "json":
        return json.loads(payload)
    files = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
    pool = descriptor_pool.DescriptorPool()
    for file in files.file:
        pool.Add(file)
    kind = message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))
    return kind.FromString(payload)
