"""A bare viser client for tests: the websocket the page opens, speaking viser's wire format (msgpack maps).

viser counts a client as connected once it reports its camera (ViewerCameraMessage), and a browser changes a
GUI input by sending GuiUpdateMessage {uuid, updates}; this client does both, so a test can click the view's
buttons or fill its fields exactly as the page would, without a browser. `PageScene` reads what the server
sends back into the scene the page would draw, so view tests check what a browser receives rather than the
view's own attributes.
"""

from __future__ import annotations

import time
from collections import Counter

import msgspec
import numpy as np
import viser
import zstandard
from websockets.sync.client import connect

from app.viser_internals import gui_uuid


class ViserClient:
    def __init__(self, port: int, timeout: float = 10.0):
        self.ws = connect(
            f"ws://127.0.0.1:{port}", subprotocols=[f"viser-v{viser.__version__}"], max_size=None, open_timeout=timeout
        )
        self.send(
            {
                "type": "ViewerCameraMessage",
                "wxyz": [1.0, 0.0, 0.0, 0.0],
                "position": [0.0, -30.0, 30.0],
                "fov": 1.0,
                "near": 0.01,
                "far": 1000.0,
                "image_height": 720,
                "image_width": 1280,
                "look_at": [0.0, 0.0, 0.0],
                "up_direction": [0.0, 0.0, 1.0],
            }
        )

    def send(self, message: dict) -> None:
        self.ws.send(msgspec.msgpack.encode(message))

    def set_gui(self, handle, value) -> None:
        """Change a GUI input (or click a button: value True) as the browser does."""
        self.send({"type": "GuiUpdateMessage", "uuid": gui_uuid(handle), "updates": {"value": value}})

    def drain(self, seconds: float) -> int:
        """Read what the server streams for `seconds`; the number of websocket messages received."""
        n, deadline = 0, time.monotonic() + seconds
        while time.monotonic() < deadline:
            try:
                self.ws.recv(timeout=max(deadline - time.monotonic(), 0.01))
                n += 1
            except TimeoutError:
                break
        return n

    def close(self) -> None:
        self.ws.close()


def decode_frame(raw: bytes) -> list[dict]:
    """The messages of one websocket frame of viser's hybrid format: [8 B msgpack length][8 B compressed length]
    [zstd msgpack {messages, binaryBufferLengths}][8-byte aligned binary buffers]; placeholders
    {"__binary_index": i, "dtype": d} in the messages are replaced by flat numpy arrays."""
    size, packed = int.from_bytes(raw[:8], "little"), int.from_bytes(raw[8:16], "little")
    payload = msgspec.msgpack.decode(
        zstandard.ZstdDecompressor().decompress(raw[16 : 16 + packed], max_output_size=size)
    )
    buffers, offset = [], 16 + packed
    for length in payload["binaryBufferLengths"]:
        offset += (8 - offset % 8) % 8
        buffers.append(raw[offset : offset + length])
        offset += length

    def resolve(value):
        if isinstance(value, dict) and "__binary_index" in value:
            return np.frombuffer(buffers[value["__binary_index"]], dtype=value["dtype"])
        if isinstance(value, dict):
            return {k: resolve(v) for k, v in value.items()}
        return value

    return [resolve(m) for m in payload["messages"]]


class PageScene:
    """The scene nodes a page holds, by name, kept from the server's messages, and a count of them by type."""

    def __init__(self, client: ViserClient):
        self.client = client
        self.nodes: dict[str, dict] = {}  # name -> {"type", "props", "position", "wxyz", "visible"}
        self.sent: Counter = Counter()  # message type -> how many arrived since the last `sync`

    def sync(self, quiet: float = 0.3, timeout: float = 10.0) -> "PageScene":
        """Take in what the server sends until it has been quiet for `quiet` seconds."""
        self.sent.clear()
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                raw = self.client.ws.recv(timeout=quiet)
            except TimeoutError:
                break
            for message in decode_frame(raw):
                self._apply(message)
        return self

    def _apply(self, m: dict) -> None:
        kind, name = m.get("type", ""), m.get("name")
        self.sent[kind] += 1
        if name is None:
            return
        if "props" in m:  # a node created (or replaced)
            self.nodes[name] = {
                "type": kind,
                "props": dict(m["props"]),
                "position": (0.0, 0.0, 0.0),
                "wxyz": (1.0, 0.0, 0.0, 0.0),
                "visible": True,
            }  # a node's defaults until told
        node = self.nodes.get(name)
        if kind == "RemoveSceneNodeMessage":
            self.nodes.pop(name, None)
        elif node is None:
            return
        elif kind == "SceneNodeUpdateMessage":
            node["props"].update(m["updates"])
        elif kind == "SetPositionMessage":
            node["position"] = tuple(m["position"])
        elif kind == "SetOrientationMessage":
            node["wxyz"] = tuple(m["wxyz"])
        elif kind == "SetSceneNodeVisibilityMessage":
            node["visible"] = bool(m["visible"])

    def under(self, prefix: str) -> dict[str, dict]:
        """The nodes below `prefix` (e.g. "/actors/": one box per road user)."""
        return {name: node for name, node in self.nodes.items() if name.startswith(prefix)}

    def at(self, prefix: str, x: float, tol: float = 0.5) -> dict:
        """The one node below `prefix` whose position is at `x` (road users have no names on the page)."""
        (node,) = [n for n in self.under(prefix).values() if abs(n["position"][0] - x) < tol]
        return node
