"""A minimal Foxglove WebSocket client for the live-view tests.

foxglove-sdk 0.30 negotiates the subprotocol ``foxglove.sdk.v1`` (the successor of
``foxglove.websocket.v1``, whose message framing it keeps); the client offers both.

Written from the protocol's public specification: the server sends JSON text frames
(``serverInfo``, ``advertise`` with channels ``{id, topic, encoding, schemaName, schema}``); the
client sends ``subscribe`` with ``{id, channelId}`` pairs; each message arrives as a binary frame:
opcode 0x01, subscription id u32 LE, log time u64 LE ns, then the payload.
"""

from __future__ import annotations

import asyncio
import json
import struct
import threading
import time
from typing import Any

from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


class LiveClient:
    """Connects in a background thread, subscribes to ``topics`` as they are advertised and keeps
    every decoded message as ``(topic, log_time_ns, payload dict)``."""

    def __init__(self, url: str, topics: set[str]) -> None:
        self.url, self.topics = url, topics
        self.messages: list[tuple[str, int, dict[str, Any]]] = []
        self.advertised: dict[str, dict[str, Any]] = {}
        self.subprotocol: str | None = None
        self.connected = threading.Event()
        self._stop = threading.Event()
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._main, daemon=True)

    def _main(self) -> None:
        try:
            asyncio.run(self._run())
        except OSError as exc:  # connection refused: the server is not up (yet)
            self.error = exc
            self.connected.set()

    def __enter__(self) -> LiveClient:
        self._thread.start()
        assert self.connected.wait(10), "no connection to the live view"
        if self.error is not None:
            raise self.error
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(10)

    def wait_for(self, topic: str, n: int, timeout_s: float) -> list[dict[str, Any]]:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            got = [m for t, _, m in self.messages if t == topic]
            if len(got) >= n:
                return got
            time.sleep(0.05)
        return [m for t, _, m in self.messages if t == topic]

    async def _run(self) -> None:
        async with connect(self.url, subprotocols=SUBPROTOCOLS, max_size=None) as ws:  # type: ignore[list-item]
            self.subprotocol = ws.subprotocol
            self.connected.set()
            subs: dict[int, str] = {}
            while not self._stop.is_set():
                try:
                    frame = await asyncio.wait_for(ws.recv(), 0.2)
                except TimeoutError:
                    continue
                except ConnectionClosed:
                    break  # the flight ended and its server closed: what was received stays
                if isinstance(frame, str):
                    msg = json.loads(frame)
                    if msg.get("op") == "advertise":
                        new = []
                        for ch in msg["channels"]:
                            self.advertised[ch["topic"]] = ch
                            if ch["topic"] in self.topics:
                                sid = len(subs) + 1
                                subs[sid] = ch["topic"]
                                new.append({"id": sid, "channelId": ch["id"]})
                        if new:
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                    elif msg.get("op") == "status" and "unknown channel" in msg.get("message", "").lower():
                        # foxglove-sdk 0.30.3 can advertise a channel a moment before a client
                        # may subscribe to it; ask again, as a viewer would.
                        cid = int(msg["message"].rsplit(":", 1)[1])
                        sid = next(k for k, t in subs.items() if self.advertised[t]["id"] == cid)
                        await asyncio.sleep(0.05)
                        await ws.send(json.dumps({"op": "subscribe",
                                                  "subscriptions": [{"id": sid, "channelId": cid}]}))
                elif frame[0] == 0x01:
                    sid, log_time = struct.unpack_from("<IQ", frame, 1)
                    self.messages.append((subs[sid], log_time, json.loads(frame[13:])))


def free_port() -> int:
    """A TCP port nothing on this host listens on now."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def connect_when_up(port: int, topics: set[str], what: str, tries: int = 300) -> LiveClient:
    """A connected client on ``127.0.0.1:port``, retried every 50 ms while the server starts
    (AssertionError naming ``what`` when it never comes up); the caller exits it."""
    for _ in range(tries):
        try:
            return LiveClient(f"ws://127.0.0.1:{port}", topics).__enter__()
        except (AssertionError, OSError):
            time.sleep(0.05)
    raise AssertionError(f"{what} never came up")
