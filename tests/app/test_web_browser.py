"""A real browser on the browser view: headless Debian Chromium opens the page of a running session.

It checks the page connected (the sim-time readout appears and advances in the DOM, the canvas changes),
that keys typed on the page drive the keyboard driver, that the page's Pause button and the P hotkey pause and
resume the session, and that closing the tab leaves the session running. Skipped (with the reason) where
chromium is not installed; .ci/run installs it.
"""

from __future__ import annotations

import re
import threading
import time

import pygame
import pytest
from fake_backend import OpenRoadBackend, fake_spec
from headless_chromium import Chromium, chromium_path
from polling import wait_until

from app.session import Session
from app.web import WebView
from drivers.keyboard import KeyboardDriver

pytestmark = pytest.mark.skipif(
    chromium_path() is None, reason="Debian chromium is not installed (apt-get install -y chromium; .ci/run does)"
)


def sim_time(browser: Chromium) -> float | None:
    m = re.search(r"sim time ([0-9.]+) s", browser.text())
    return float(m.group(1)) if m else None


def test_chromium_connects_sees_the_scene_move_drives_pauses_and_closes(tmp_path):
    view = WebView(port=0)
    spec = fake_spec(time_limit=600.0)
    session = Session(
        spec, seed=1, driver=KeyboardDriver(spec), views=[view], backend=OpenRoadBackend(n_cars=6, goal_x=5000.0)
    )
    errors: list[Exception] = []

    def loop():
        try:
            session.run()
        except Exception as exc:  # reported below
            errors.append(exc)

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    browser = Chromium(view.url)
    try:
        # connected, and the scene updates: the sim time shown in the page advances, the canvas changes
        t1 = browser.wait_for(lambda: sim_time(browser), timeout=60)
        assert t1 is not None, f"no sim time in the page: {browser.text()[:300]!r}"
        assert browser.wait_for(lambda: (sim_time(browser) or 0.0) > t1 + 1.0, timeout=30)
        assert len(view.server.get_clients()) == 1
        shot = tmp_path / "web.png"
        first = browser.screenshot(shot)
        time.sleep(1.0)
        assert browser.screenshot() != first
        assert first[:8] == b"\x89PNG\r\n\x1a\n"

        # keys typed on the page reach the keyboard driver (through the page script and the key bridge)
        browser.key("ArrowUp", down=True)
        assert wait_until(lambda: pygame.K_UP in session.driver.held, timeout=10)
        assert wait_until(lambda: session.frame.ego.accel > 0.5, timeout=10)
        browser.key("ArrowUp", down=False)
        assert wait_until(lambda: not session.driver.held, timeout=10)

        # the page's Pause button pauses the session; the P hotkey resumes it
        clicked = browser.evaluate(
            "(() => { const b = [...document.querySelectorAll('button')].find(b => b.innerText.trim() === 'Pause');"
            " if (b) b.click(); return !!b; })()"
        )
        assert clicked
        assert wait_until(lambda: session.paused, timeout=10)
        t_paused = session.frame.time
        assert browser.wait_for(lambda: "paused" in browser.text(), timeout=10)
        time.sleep(0.5)
        assert session.frame.time == t_paused
        browser.key("KeyP", down=True)
        browser.key("KeyP", down=False)
        assert wait_until(lambda: not session.paused, timeout=10)
        assert wait_until(lambda: session.frame.time > t_paused + 0.3, timeout=10)

        # closing the tab ends only that client
        browser.close_tab()
        assert wait_until(lambda: not view.server.get_clients(), timeout=20)
        t_closed = session.frame.time
        assert wait_until(lambda: session.frame.time > t_closed + 0.5, timeout=10)
        assert thread.is_alive() and not errors
    finally:
        browser.close()
        session.quit = True
        thread.join(timeout=10)
        view.close()
    assert not errors
