"""A small Foxglove WebSocket protocol client for the tests (``websockets``, sync API).

foxglove-sdk 0.30's server speaks the subprotocol ``foxglove.sdk.v1`` (the successor of
``foxglove.websocket.v1``, same framing): JSON text frames (``serverInfo``, ``advertise``, ...)
and binary ``messageData`` frames: opcode 0x01, uint32 subscription id, uint64 log time [ns],
payload. The client subscribes to every channel as it is advertised (subscription id = channel
id) and keeps every message.
"""

from __future__ import annotations

import base64
import json
import struct
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

SUBPROTOCOL = 'foxglove.sdk.v1'
_MESSAGE_DATA = 0x01
_HEADER = struct.Struct('<BIQ')


@dataclass
class Received:
    """Per topic: advertised channel and the (log time [ns], payload) of each message."""

    channel: dict[str, Any]
    messages: list[tuple[int, bytes]] = field(default_factory=list)

    def log_times(self) -> list[int]:
        return [t for t, _ in self.messages]

    def json(self) -> list[tuple[int, dict[str, Any]]]:
        return [(t, json.loads(p)) for t, p in self.messages]


class FoxgloveClient:
    """Connects to ``url`` and receives on a background thread until :meth:`close`."""

    def __init__(self, url: str, open_timeout: float = 10.0) -> None:
        self.subprotocol: str | None = None
        self.server_info: dict[str, Any] | None = None
        self.topics: dict[str, Received] = {}
        self._by_sub: dict[int, Received] = {}
        self._lock = threading.Lock()
        self._opened = threading.Event()
        self._stop = threading.Event()
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, args=(url, open_timeout), daemon=True)
        self._thread.start()
        self._opened.wait(open_timeout + 1.0)
        assert self.error is None, self.error
        assert self.subprotocol is not None, f'no connection to {url}'

    def _run(self, url: str, open_timeout: float) -> None:
        try:
            with connect(url, subprotocols=[SUBPROTOCOL], open_timeout=open_timeout,
                         max_size=None) as ws:
                self._ws = ws
                self.subprotocol = ws.subprotocol
                self._opened.set()
                while not self._stop.is_set():
                    try:
                        frame = ws.recv(timeout=0.2)
                    except TimeoutError:
                        continue
                    if isinstance(frame, str):
                        self._on_text(json.loads(frame))
                    elif frame and frame[0] == _MESSAGE_DATA:
                        _, sub_id, log_time = _HEADER.unpack_from(frame)
                        with self._lock:
                            self._by_sub[sub_id].messages.append(
                                (log_time, bytes(frame[_HEADER.size:])))
        except ConnectionClosed:
            pass
        except BaseException as exc:  # surfaced by the test through .error
            self.error = exc
        finally:
            self._opened.set()

    def _on_text(self, msg: dict[str, Any]) -> None:
        if msg['op'] == 'serverInfo':
            self.server_info = msg
        elif msg['op'] == 'advertise':
            subscriptions = []
            with self._lock:
                for channel in msg['channels']:
                    received = Received(channel)
                    self.topics[channel['topic']] = received
                    self._by_sub[channel['id']] = received
                    subscriptions.append({'id': channel['id'], 'channelId': channel['id']})
            self._ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subscriptions}))

    def wait_for_topics(self, topics: set[str], timeout: float = 10.0) -> None:
        deadline = time.monotonic() + timeout
        while not topics <= set(self.topics):
            assert self.error is None, self.error
            assert time.monotonic() < deadline, f'not advertised: {topics - set(self.topics)}'
            time.sleep(0.05)

    def close(self) -> None:
        """Stop receiving and close the connection (the ``with`` block of the thread)."""
        self._stop.set()
        self._thread.join(timeout=5.0)


def protobuf_class(channel: dict[str, Any]) -> Any:
    """Message class of a protobuf channel, built from the schema it advertised."""
    assert channel['encoding'] == 'protobuf' and channel['schemaEncoding'] == 'protobuf'
    return protobuf_class_from(channel['schemaName'], base64.b64decode(channel['schema']))


def protobuf_class_from(name: str, file_descriptor_set: bytes) -> Any:
    """Message class ``name`` from a serialized ``FileDescriptorSet``."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    files = descriptor_pb2.FileDescriptorSet.FromString(file_descriptor_set)
    pool = descriptor_pool.DescriptorPool()
    for file in files.file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))
