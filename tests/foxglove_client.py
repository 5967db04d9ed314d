"""A minimal Foxglove WebSocket protocol client for the tests (the `websockets` package, no foxglove code).

Protocol (foxglove.websocket.v1): the server sends JSON text frames "serverInfo" and "advertise" (channels
with id, topic, encoding, schemaName, schema, schemaEncoding); the client sends {"op": "subscribe",
"subscriptions": [{"id", "channelId"}]}; the server then sends binary frames: opcode 0x01, uint32
subscription id, uint64 log time (ns), payload; opcode 0x02 is a time broadcast (uint64 ns).
"""

from __future__ import annotations

import asyncio
import json
import struct
from collections.abc import Callable
from dataclasses import dataclass, field

import websockets

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]  # the SDK speaks the first


@dataclass
class Session:
    server_info: dict = field(default_factory=dict)
    channels: dict[str, dict] = field(default_factory=dict)  # topic -> advertised channel
    messages: list[tuple[str, int, bytes]] = field(default_factory=list)  # (topic, log time ns, payload)
    times: list[int] = field(default_factory=list)  # time broadcasts


async def _session(url: str, topics: list[str], done: Callable[[Session], bool], timeout_s: float) -> Session:
    out = Session()
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout_s
    while True:  # the server may still be starting
        try:
            # close_timeout: a session ends by closing while the server streams; websockets would wait 10 s
            # (its default) for the server's close frame behind the data already queued for this client
            ws = await websockets.connect(url, subprotocols=SUBPROTOCOLS, max_size=None, open_timeout=timeout_s,
                                          ping_interval=None, close_timeout=1.0)
            break
        except OSError:
            if loop.time() > end:
                raise
            await asyncio.sleep(0.2)
    async with ws:
        by_sub: dict[int, str] = {}
        while True:
            if loop.time() > end:
                counts = {t: sum(1 for m in out.messages if m[0] == t) for t in topics}
                raise TimeoutError(f"{url}: not done after {timeout_s} s; received {counts}")
            msg = await asyncio.wait_for(ws.recv(), max(0.1, end - loop.time()))
            if isinstance(msg, bytes):
                if msg[0] == 0x01 and by_sub:
                    sub, t_ns = struct.unpack_from("<IQ", msg, 1)
                    out.messages.append((by_sub[sub], t_ns, bytes(msg[13:])))
                    if done(out):
                        return out
                elif msg[0] == 0x02:
                    out.times.append(struct.unpack_from("<Q", msg, 1)[0])
                continue
            doc = json.loads(msg)
            if doc.get("op") == "serverInfo":
                out.server_info = doc
            elif doc.get("op") == "advertise":
                for ch in doc["channels"]:
                    out.channels[ch["topic"]] = ch
                if not by_sub and all(t in out.channels for t in topics):
                    subs = [{"id": i + 1, "channelId": out.channels[t]["id"]} for i, t in enumerate(topics)]
                    by_sub = {s["id"]: t for s, t in zip(subs, topics, strict=True)}
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))


def collect(url: str, topics: list[str], done: Callable[[Session], bool], timeout_s: float = 60.0) -> Session:
    """Connect, wait for ``topics`` to be advertised, subscribe, receive until ``done(session)``."""
    return asyncio.run(_session(url, topics, done, timeout_s))
