"""A Foxglove WebSocket protocol client, written here against the published spec
(https://github.com/foxglove/ws-protocol/blob/main/docs/spec.md), on the `websockets` library.

It does what Foxglove does with a live connection: reads ``serverInfo``, subscribes to every
channel an ``advertise`` names (``subscribe`` with ``{id, channelId}`` per channel, several in
one message), and decodes each binary *message data* frame — opcode ``0x01``, the subscription
id (u32 LE), the log time (u64 LE), the payload — back to its channel. It reads until the
server closes the connection. Nothing of pushwatch or the foxglove-sdk is used.

The SDK's server speaks the spec under the subprotocol name ``foxglove.sdk.v1`` (the same
messages as ``foxglove.websocket.v1``, renamed in 2025); the client offers both, as current
Foxglove and Lichtblick releases do.
"""

from __future__ import annotations

import asyncio
import json
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import websockets
from websockets.asyncio.client import ClientConnection
from websockets.typing import Subprotocol

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
OP_MESSAGE_DATA = 0x01
UNKNOWN_CHANNEL = "Unknown channel ID:"
_HEADER = struct.Struct("<BIQ")


@dataclass
class Received:
    log_time_ns: int
    payload: bytes


@dataclass
class FoxgloveClient:
    url: str
    server_info: dict[str, Any] | None = None
    channels: dict[int, dict[str, Any]] = field(default_factory=dict)  # by channel id
    messages: dict[str, list[Received]] = field(default_factory=dict)  # by topic
    subprotocol: str | None = None
    resubscribed: int = 0  # subscriptions the server refused as too early (see _on_text)
    _by_subscription: dict[int, int] = field(default_factory=dict)  # subscription -> channel
    _next_subscription: int = 1
    on_connected: Callable[[], None] | None = None  # called once the handshake is done

    async def run(self, connect_timeout_s: float = 60.0) -> None:
        """Connect (retrying while the server is not up yet), then read until it closes."""
        ws = await self._connect(connect_timeout_s)
        self.subprotocol = ws.subprotocol
        if self.on_connected is not None:
            self.on_connected()
        try:
            async for frame in ws:
                if isinstance(frame, bytes):
                    self._on_binary(frame)
                else:
                    await self._on_text(ws, json.loads(frame))
        except websockets.ConnectionClosed:
            pass

    async def _connect(self, timeout_s: float) -> ClientConnection:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                offered = [Subprotocol(name) for name in SUBPROTOCOLS]
                return await websockets.connect(self.url, subprotocols=offered, max_size=None)
            except (OSError, websockets.InvalidHandshake):
                if time.monotonic() > deadline:
                    raise
                await asyncio.sleep(0.05)  # the server is starting

    async def _on_text(self, ws: ClientConnection, message: dict[str, Any]) -> None:
        op = message.get("op")
        if op == "serverInfo":
            self.server_info = message
        elif op == "advertise":
            subscriptions = []
            for channel in message["channels"]:
                self.channels[channel["id"]] = channel
                self.messages.setdefault(channel["topic"], [])
                sub, self._next_subscription = self._next_subscription, self._next_subscription + 1
                self._by_subscription[sub] = channel["id"]
                subscriptions.append({"id": sub, "channelId": channel["id"]})
            await ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
        elif op == "status" and str(message.get("message", "")).startswith(UNKNOWN_CHANNEL):
            # The SDK's server sends an advertise before it files the channel for the client;
            # a subscribe that comes back at once can find it missing (foxglove-sdk 0.30,
            # connected_client.rs: advertise_channels). Asking again is what it takes.
            channel_id = int(message["message"].removeprefix(UNKNOWN_CHANNEL).strip())
            subscription = next(s for s, c in self._by_subscription.items() if c == channel_id)
            self.resubscribed += 1
            again = [{"id": subscription, "channelId": channel_id}]
            await ws.send(json.dumps({"op": "subscribe", "subscriptions": again}))
        elif op == "unadvertise":
            for channel_id in message["channelIds"]:
                self.channels.pop(channel_id, None)

    def _on_binary(self, frame: bytes) -> None:
        if frame[0] != OP_MESSAGE_DATA:
            return  # time, service responses, ...: not used here
        _, subscription, log_time = _HEADER.unpack_from(frame)
        channel = self.channels[self._by_subscription[subscription]]
        self.messages[channel["topic"]].append(Received(log_time, frame[_HEADER.size :]))

    def decoded(self, topic: str) -> list[Any]:
        """Every message received on ``topic``, decoded as the channel's encoding says (JSON)."""
        channel = next(c for c in self.channels.values() if c["topic"] == topic)
        assert channel["encoding"] == "json", channel
        return [json.loads(r.payload) for r in self.messages[topic]]
