"""A headless Debian Chromium driven over the Chrome DevTools protocol, for the browser-view tests.

Chromium is started with `--remote-debugging-port=0` (it picks a free port and writes it to
DevToolsActivePort in its profile directory); the test talks to the page target over a websocket
(the `websockets` package viser already depends on): evaluate JavaScript, send key events, take screenshots.
"""

from __future__ import annotations

import base64
import json
import shutil
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

from polling import wait_until
from websockets.sync.client import connect

FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--enable-unsafe-swiftshader",
    "--window-size=1280,800",
)
KEY_CODES = {"ArrowUp": 38, "ArrowDown": 40, "ArrowLeft": 37, "ArrowRight": 39, "KeyP": 80}


def chromium_path() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


class Chromium:
    """One headless browser with one page open at `url`."""

    def __init__(self, url: str, timeout: float = 30.0):
        exe = chromium_path()
        if exe is None:
            raise RuntimeError("chromium is not installed (apt-get install -y chromium)")
        self.profile = Path(tempfile.mkdtemp(prefix="gtr2l-chromium-"))
        self.proc = subprocess.Popen(
            [exe, *FLAGS, f"--user-data-dir={self.profile}", "--remote-debugging-port=0", url],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        port = self._devtools_port(timeout)
        deadline = time.monotonic() + timeout
        while True:
            targets = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{port}/json", timeout=5).read())
            pages = [t for t in targets if t.get("type") == "page"]
            if pages or time.monotonic() > deadline:
                break
            time.sleep(0.2)
        self.target_id = pages[0]["id"]
        self.ws = connect(pages[0]["webSocketDebuggerUrl"], max_size=64 * 1024 * 1024, open_timeout=timeout)
        self._id = 0

    def _devtools_port(self, timeout: float) -> int:
        marker = self.profile / "DevToolsActivePort"
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if marker.exists() and marker.read_text().strip():
                return int(marker.read_text().split()[0])
            if self.proc.poll() is not None:
                raise RuntimeError(f"chromium exited with code {self.proc.returncode}")
            time.sleep(0.1)
        raise TimeoutError("chromium did not open its DevTools port")

    def call(self, method: str, **params):
        self._id += 1
        self.ws.send(json.dumps({"id": self._id, "method": method, "params": params}))
        while True:
            reply = json.loads(self.ws.recv(timeout=30))
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})

    def evaluate(self, expression: str):
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        return result.get("result", {}).get("value")

    def text(self) -> str:
        return self.evaluate("document.body ? document.body.innerText : ''") or ""

    def key(self, code: str, down: bool) -> None:
        """A real key event, as if typed on the page (Input.dispatchKeyEvent)."""
        self.call(
            "Input.dispatchKeyEvent",
            type="keyDown" if down else "keyUp",
            code=code,
            key=code.replace("Key", "").lower() if code.startswith("Key") else code,
            windowsVirtualKeyCode=KEY_CODES.get(code, 0),
        )

    def screenshot(self, path: Path | None = None) -> bytes:
        png = base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
        if path is not None:
            Path(path).write_bytes(png)
        return png

    def wait_for(self, predicate, timeout: float = 20.0, interval: float = 0.2):
        """Poll `predicate()` until it returns something truthy; return it (or the last value at timeout)."""
        return wait_until(predicate, timeout, interval)

    def close_tab(self) -> None:
        """Close the page, as a user closing the browser tab (the browser keeps running)."""
        self._id += 1
        self.ws.send(json.dumps({"id": self._id, "method": "Page.close", "params": {}}))

    def close(self) -> None:
        try:
            self.ws.close()
        finally:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
            shutil.rmtree(self.profile, ignore_errors=True)


def main(argv=None) -> int:
    """Screenshot a running browser view once its sim time reaches --at (how docs/web_view.png was made)."""
    import argparse
    import re

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("url")
    ap.add_argument("png", type=Path)
    ap.add_argument("--at", type=float, default=5.0, help="simulated seconds shown in the page to wait for")
    ap.add_argument("--size", default="1280,800")
    ap.add_argument("--pause", action="store_true", help="click the page's Pause button first (a still scene)")
    args = ap.parse_args(argv)
    global FLAGS
    FLAGS = tuple(f for f in FLAGS if not f.startswith("--window-size")) + (f"--window-size={args.size}",)
    browser = Chromium(args.url, timeout=60)
    try:

        def shown() -> float:
            m = re.search(r"sim time ([0-9.]+) s", browser.text())
            return float(m.group(1)) if m else -1.0

        browser.wait_for(lambda: shown() >= args.at, timeout=120, interval=0.05)
        if args.pause:
            browser.evaluate(
                "[...document.querySelectorAll('button')].find(b => b.innerText.trim() === 'Pause').click()"
            )
            time.sleep(3.0)  # a software-rendered page needs a moment to draw the still scene
        browser.evaluate("document.querySelectorAll('.mantine-Notification-closeButton').forEach(b => b.click())")
        time.sleep(0.3)
        browser.screenshot(args.png)
        print(f"wrote {args.png} at sim time {shown():.1f} s")
    finally:
        browser.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
