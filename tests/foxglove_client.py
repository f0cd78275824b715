"""A plain client of the Foxglove WebSocket protocol (the `websockets` package, nothing of the
Foxglove SDK), as a test sees the foxglove node: the server's JSON operations, subscribed
message frames, time frames and service answers, collected by a reader thread.

Frames (binary, little endian): 0x01 message data (uint32 subscription id, uint64 log time
[ns], payload), 0x02 time (uint64 [ns]), 0x03 service call response (uint32 service id,
uint32 call id, uint32 encoding length, encoding, payload). The client sends 0x01 client
message data (uint32 channel id, payload) and 0x02 service call requests (same layout as
the response).
"""
from __future__ import annotations

import json
import struct
import threading
import time
from contextlib import ExitStack
from dataclasses import dataclass, field

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


class ServiceCallFailed(RuntimeError):
    """The server answered a service call with serviceCallFailure (its message)."""


@dataclass
class Frame:
    log_time_ns: int
    payload: bytes


@dataclass
class FoxgloveClient:
    url: str
    server_info: dict = field(default_factory=dict)
    channels: dict[str, dict] = field(default_factory=dict)   # topic -> advertised channel
    services: dict[str, dict] = field(default_factory=dict)   # name -> advertised service
    frames: dict[str, list[Frame]] = field(default_factory=dict)  # topic -> received frames
    times_ns: list[int] = field(default_factory=list)
    statuses: list[dict] = field(default_factory=list)
    closed: str = ""

    def __post_init__(self) -> None:
        self._stack = ExitStack()
        self._ws = self._stack.enter_context(connect(
            self.url, subprotocols=SUBPROTOCOLS, open_timeout=10, max_size=None))
        self.subprotocol = self._ws.subprotocol
        self._lock = threading.Condition()
        self._subscriptions: dict[int, str] = {}
        self._answers: dict[int, bytes | str] = {}
        self._next_id = 1
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    # -- receiving -----------------------------------------------------------------------
    def _read(self) -> None:
        try:
            for message in self._ws:
                with self._lock:
                    if isinstance(message, str):
                        self._on_json(json.loads(message))
                    else:
                        self._on_binary(message)
                    self._lock.notify_all()
        except ConnectionClosed as exc:
            self.closed = str(exc)
        with self._lock:
            self.closed = self.closed or "closed"
            self._lock.notify_all()

    def _on_json(self, op: dict) -> None:
        kind = op["op"]
        if kind == "serverInfo":
            self.server_info = op
        elif kind == "advertise":
            self.channels.update({c["topic"]: c for c in op["channels"]})
        elif kind == "advertiseServices":
            self.services.update({s["name"]: s for s in op["services"]})
        elif kind == "serviceCallFailure":
            self._answers[op["callId"]] = op["message"]
        elif kind == "status":
            self.statuses.append(op)

    def _on_binary(self, data: bytes) -> None:
        if data[0] == 0x01:
            sub_id, log_time = struct.unpack_from("<IQ", data, 1)
            self.frames.setdefault(self._subscriptions[sub_id], []).append(
                Frame(log_time, bytes(data[13:])))
        elif data[0] == 0x02:
            self.times_ns.append(struct.unpack_from("<Q", data, 1)[0])
        elif data[0] == 0x03:
            _service, call_id, n = struct.unpack_from("<III", data, 1)
            self._answers[call_id] = bytes(data[13 + n:])

    def wait_for(self, predicate, timeout_s: float) -> bool:
        """Wait until ``predicate()`` (evaluated under the reader's lock) holds."""
        deadline = time.monotonic() + timeout_s
        with self._lock:
            while not predicate():
                left = deadline - time.monotonic()
                if left <= 0 or self.closed:
                    return bool(predicate())
                self._lock.wait(min(left, 0.5))
        return True

    # -- sending -------------------------------------------------------------------------
    def _id(self) -> int:
        with self._lock:
            self._next_id += 1
            return self._next_id

    def subscribe(self, topic: str) -> None:
        sub_id = self._id()
        with self._lock:
            self._subscriptions[sub_id] = topic
            channel_id = self.channels[topic]["id"]
        self._ws.send(json.dumps({"op": "subscribe",
                                  "subscriptions": [{"id": sub_id, "channelId": channel_id}]}))

    def advertise(self, topic: str, schema_name: str, encoding: str = "cdr") -> int:
        channel_id = self._id()
        self._ws.send(json.dumps({"op": "advertise", "channels": [
            {"id": channel_id, "topic": topic, "encoding": encoding,
             "schemaName": schema_name}]}))
        return channel_id

    def publish(self, channel_id: int, payload: bytes) -> None:
        self._ws.send(b"\x01" + struct.pack("<I", channel_id) + payload)

    def call(self, service: str, payload: bytes, timeout_s: float = 10.0) -> bytes:
        """The CDR response of a service call; ServiceCallFailed with the server's message."""
        call_id = self._id()
        encoding = b"cdr"
        self._ws.send(b"\x02" + struct.pack("<III", self.services[service]["id"], call_id,
                                            len(encoding)) + encoding + payload)
        if not self.wait_for(lambda: call_id in self._answers, timeout_s):
            raise TimeoutError(f"no answer to {service} within {timeout_s} s ({self.closed})")
        answer = self._answers.pop(call_id)
        if isinstance(answer, str):
            raise ServiceCallFailed(answer)
        return answer

    def close(self) -> None:
        self._stack.close()
        self._reader.join(timeout=5)
