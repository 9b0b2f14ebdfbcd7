"""Foxglove's WebSocket server, from the foxglove-sdk: the only module that imports ``foxglove``.

:class:`WebSocketSink` starts the SDK's server (Foxglove's own implementation of its WebSocket
protocol, subprotocol ``foxglove.sdk.v1``, the same messages as the published
``foxglove.websocket.v1`` spec) on its own :class:`foxglove.Context`, so that several views in
one process (warm workers run one run after another) never share channels. The SDK is imported
when a sink is made, not when this module is: a run without a view never loads it.

Threads: the server runs on the SDK's own (Rust) threads. :meth:`WebSocketSink.log` only
queues a message for each subscribed client and returns (≈ 1.5 µs, GIL held, measured); the SDK
keeps at most ``backlog`` messages per client and drops the oldest when a client is slower than
the run, so a slow or stalled viewer never holds up the caller. Subscriptions are reported by
calling ``on_subscription(client_id, channel_id, subscribed)`` **on an SDK thread**: the caller
must only hand that over to its loop.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import foxglove
    import foxglove.websocket

__all__ = ["DEFAULT_BACKLOG", "SUBPROTOCOL", "SubscriptionHandler", "WebSocketSink"]

SUBPROTOCOL = "foxglove.sdk.v1"  # what the SDK's server accepts (the handshake refuses others)
DEFAULT_BACKLOG = 1024  # the SDK's default: messages queued per client before the oldest go
SubscriptionHandler = Callable[[int, int, bool], None]  # client id, channel id, subscribed


def _listener(handler: SubscriptionHandler) -> foxglove.websocket.ServerListener:
    """The SDK's ServerListener: subscriptions, passed on as they come (on SDK threads)."""
    from foxglove.websocket import ChannelView, Client, ServerListener

    class Listener(ServerListener):
        def on_subscribe(self, client: Client, channel: ChannelView) -> None:
            handler(int(client.id), int(channel.id), True)

        def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
            handler(int(client.id), int(channel.id), False)

    return Listener()


class WebSocketSink:
    """A Foxglove WebSocket server on ``host:port`` (0: any free port, see :attr:`port`)."""

    def __init__(
        self,
        *,
        host: str,
        port: int,
        name: str,
        on_subscription: SubscriptionHandler,
        backlog: int = DEFAULT_BACKLOG,
    ) -> None:
        import foxglove

        self._foxglove = foxglove
        self._context = foxglove.Context()
        self._channels: dict[int, foxglove.Channel] = {}
        self._server = foxglove.start_server(
            name=name,
            host=host,
            port=port,
            context=self._context,
            server_listener=_listener(on_subscription),
            message_backlog_size=backlog,
        )

    @property
    def port(self) -> int:
        return int(self._server.port)

    def add_channel(
        self, topic: str, *, schema_name: str, schema: bytes, schema_encoding: str = "jsonschema"
    ) -> int:
        """Advertise a JSON channel with its schema to every client; returns its id.

        An empty ``schema_name`` advertises a channel of JSON without a schema."""
        fg = self._foxglove
        described = (
            fg.Schema(name=schema_name, encoding=schema_encoding, data=schema)
            if schema_name
            else None
        )
        channel = fg.Channel(
            topic, schema=described, message_encoding="json", context=self._context
        )
        self._channels[channel.id()] = channel
        return int(channel.id())

    def log(self, channel_id: int, payload: bytes, log_time_ns: int) -> None:
        """Queue ``payload`` (the bytes as they are) for the channel's subscribed clients."""
        self._channels[channel_id].log(payload, log_time=log_time_ns)

    def stop(self) -> None:
        """Close every connection and the port; what was queued and not yet sent is lost."""
        self._server.stop()
        for channel in self._channels.values():
            channel.close()
        self._channels.clear()
