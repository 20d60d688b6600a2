"""A minimal viser websocket client for protocol tests (viser 1.1.1's wire format; pin the version).

Server -> client frames: [8 B msgpack size][8 B zstd size][zstd(msgpack {"messages": [...]})][binary buffers].
Client -> server frames: one msgpack dict with a ``type`` key, as the browser sends them.
"""

from __future__ import annotations

import asyncio
import time

import msgspec
import viser
import websockets
import zstandard


def decode_window(raw: bytes) -> list[dict]:
    n = int.from_bytes(raw[:8], "little")
    c = int.from_bytes(raw[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(raw[16:16 + c], max_output_size=n)
    return list(msgspec.msgpack.decode(inner)["messages"])


class ViserWsClient:
    """Connect, collect every message the server sends, send client messages."""

    def __init__(self, port: int):
        self.port = port
        self.messages: list[dict] = []
        self._ws = None
        self._reader = None

    async def __aenter__(self) -> "ViserWsClient":
        self._ws = await websockets.connect(f"ws://127.0.0.1:{self.port}",
                                            subprotocols=[f"viser-v{viser.__version__}"], max_size=None)
        self._reader = asyncio.create_task(self._read())
        await self.wait_for(lambda m: m.get("type") == "ReplayDoneMessage")
        # The browser reports its camera first; viser registers the client (and routes GUI callbacks) then.
        await self.send("ViewerCameraMessage", wxyz=(1.0, 0.0, 0.0, 0.0), position=(2.0, 1.5, 2.0), fov=1.0, near=0.01,
                        far=100.0, image_height=720, image_width=1280, look_at=(0.4, 0.0, 0.9), up_direction=(0.0, 0.0, 1.0))
        return self

    async def __aexit__(self, *exc) -> None:
        await self.close()

    async def close(self) -> None:
        if self._reader is not None:
            self._reader.cancel()
        if self._ws is not None:
            await self._ws.close()

    async def _read(self) -> None:
        try:
            async for raw in self._ws:
                self.messages.extend(decode_window(raw))
        except (websockets.ConnectionClosed, asyncio.CancelledError):
            pass

    async def send(self, type_: str, **fields) -> None:
        await self._ws.send(msgspec.msgpack.encode({"type": type_, **fields}))

    async def wait_for(self, pred, timeout_s: float = 10.0, start: int = 0) -> dict:
        deadline = time.monotonic() + timeout_s
        seen = start
        while True:
            for m in self.messages[seen:]:
                if pred(m):
                    return m
            seen = len(self.messages)
            if time.monotonic() > deadline:
                raise TimeoutError("no matching message from the server")
            await asyncio.sleep(0.005)

    def find(self, type_: str, **props) -> dict:
        for m in self.messages:
            if m.get("type") == type_ and all(m.get("props", {}).get(k) == v or m.get(k) == v for k, v in props.items()):
                return m
        raise KeyError(f"no {type_} with {props}")

    def markdown_uuid(self, startswith: str) -> str:
        for m in self.messages:
            if m.get("type") == "GuiMarkdownMessage" and m["props"]["_markdown"].startswith(startswith):
                return m["uuid"]
        raise KeyError(f"no markdown starting with {startswith!r}")

    def drag(self, name: str, poses) -> list:
        """Messages of one gizmo drag: start, one update per (position, wxyz), end."""
        out = [("TransformControlsDragStartMessage", dict(name=name, owner=""))]
        out += [("TransformControlsUpdateMessage", dict(name=name, owner="", position=tuple(map(float, p)),
                                                        wxyz=tuple(map(float, w)))) for p, w in poses]
        out.append(("TransformControlsDragEndMessage", dict(name=name, owner="")))
        return out
