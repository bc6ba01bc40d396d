"""A bare viser client for tests: the websocket the page opens, speaking viser's wire format (msgpack maps).

viser counts a client as connected once it reports its camera (ViewerCameraMessage), and a browser changes a
GUI input by sending GuiUpdateMessage {uuid, updates}; this client does both, so a test can click the view's
buttons or fill its fields exactly as the page would, without a browser.
"""
from __future__ import annotations

import time

import msgspec
import viser
from websockets.sync.client import connect


class ViserClient:
    def __init__(self, port: int, timeout: float = 10.0):
        self.ws = connect(f"ws://127.0.0.1:{port}", subprotocols=[f"viser-v{viser.__version__}"], max_size=None,
                          open_timeout=timeout)
        self.send({"type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0], "position": [0.0, -30.0, 30.0],
                   "fov": 1.0, "near": 0.01, "far": 1000.0, "image_height": 720, "image_width": 1280,
                   "look_at": [0.0, 0.0, 0.0], "up_direction": [0.0, 0.0, 1.0]})

    def send(self, message: dict) -> None:
        self.ws.send(msgspec.msgpack.encode(message))

    def set_gui(self, handle, value) -> None:
        """Change a GUI input (or click a button: value True) as the browser does."""
        self.send({"type": "GuiUpdateMessage", "uuid": handle._impl.uuid, "updates": {"value": value}})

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
