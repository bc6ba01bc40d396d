"""A scripted keyboard session drives S1 (SUMO) through injected pygame events; its recording replays to the
same frames, actions and key input."""

import numpy as np
import pygame
import pytest

from app.desktop import DesktopView
from app.recorder import Recorder
from app.replay import ReplayPlayer, load_recording
from app.session import Session
from drivers.keyboard import KeyboardDriver
from gtr2l.scenarios.registry import get_spec

SCRIPT = {
    0: [(pygame.KEYDOWN, pygame.K_UP)],  # accelerate for 2 s
    20: [(pygame.KEYUP, pygame.K_UP), (pygame.KEYDOWN, pygame.K_DOWN)],  # then brake for 1 s
    30: [(pygame.KEYUP, pygame.K_DOWN)],
}
STEPS = 40


def test_keyboard_session_on_s1_replays_to_the_same_frames(tmp_path):
    spec = get_spec("left-turn")
    paths = []

    def recorder(spec_, flow, seed, driver, road_map):
        paths.append(tmp_path / f"{spec_.name}-{driver}-{seed}.mcap")
        return Recorder(
            paths[-1],
            road_map,
            {"scenario": spec_.name, "flow": flow, "seed": seed, "driver": driver, "participant": "P-test"},
        )

    view = DesktopView((320, 180), window=False)  # only turns pygame events into driver input here
    session = Session(spec, seed=3, driver=KeyboardDriver(spec), recorder=recorder)
    frames, actions = [session.frame], []
    try:
        for k in range(STEPS):
            for kind, key in SCRIPT.get(k, ()):
                pygame.event.post(pygame.event.Event(kind, key=key, mod=0, unicode="", scancode=0))
            for item in view.handle_events():
                session.handle(item)
            session.step()
            frames.append(session.frame)
            actions.append(session.last_action.copy())
            if session.done:
                break
    finally:
        session.close()
        view.close()
    pedal = np.array([a[0] for a in actions])
    assert pedal[:20].min() > 0 and pedal[19] == pytest.approx(1.0)  # ramped up like a pedal, held
    assert pedal[29] < 0  # braking
    rec = load_recording(paths[0])
    assert rec.complete and rec.metadata["driver"] == "keyboard" and rec.metadata["participant"] == "P-test"
    assert list(rec.frames) == frames  # the recording replays to the same frames
    assert np.allclose([a["action"] for _, a in rec.actions], np.array(actions))
    keys = [tuple(i["raw"]["keys"]) for _, i in rec.inputs]
    assert keys[0] == ("up",) and keys[25] == ("down",) and keys[-1] == ()
    player = ReplayPlayer(rec)
    player.seek(rec.times[20])
    assert player.view_state()[0] == frames[20] and player.hud()["driver"] == "keyboard"
