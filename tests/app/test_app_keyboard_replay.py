"""A scripted keyboard session (pygame events injected into the real event queue) drives S1; its recording holds
exactly the frames the session showed, and the recorded actions re-simulate the same frames on the same seed."""

import pygame
import pytest

from app.desktop import DesktopView
from app.recorder import Recorder
from app.replay import load_recording
from app.session import Session
from drivers import make_driver
from gtr2l.scenarios.env import action_to_control
from gtr2l.scenarios.registry import get_spec

pytest.importorskip("libsumo")

# (step, key, down): throttle for 2 s, coast, brake, throttle again
SCRIPT = [
    (0, pygame.K_UP, True),
    (20, pygame.K_UP, False),
    (30, pygame.K_s, True),
    (38, pygame.K_s, False),
    (45, pygame.K_w, True),
]
STEPS = 70


def test_keyboard_session_records_and_replays_the_same_frames(tmp_path):
    spec = get_spec("left-turn")
    view = DesktopView((640, 480), window=False)
    paths = []

    def recorder(sp, flow, seed, driver, road_map):
        paths.append(tmp_path / f"kbd-{seed}.mcap")
        return Recorder(paths[-1], road_map, {"scenario": sp.name, "flow": flow, "seed": seed, "driver": driver})

    session = Session(spec, seed=3, driver=make_driver("keyboard", spec), views=[view], recorder=recorder)
    shown = [session.frame]
    pedal = []
    script = list(SCRIPT)
    for k in range(STEPS):
        while script and script[0][0] == k:
            _, key, down = script.pop(0)
            pygame.event.post(pygame.event.Event(pygame.KEYDOWN if down else pygame.KEYUP, key=key, mod=0, unicode=""))
        for item in view.handle_events():
            session.handle(item)
        if session.done:
            break
        session.step()
        shown.append(session.frame)
        pedal.append(session.last_action[0])
    assert max(pedal) > 0.5 and min(pedal) < -0.3  # the injected keys really drove the car
    session.close()  # ends the recording

    rec = load_recording(paths[0])
    assert rec.metadata["driver"] == "keyboard" and rec.complete
    assert list(rec.frames) == shown
    actions = [a["action"] for _, a in rec.actions]
    assert len(actions) == len(shown) - 1 and {a["driver"] for _, a in rec.actions} == {"keyboard"}
    assert rec.inputs and "pedal" in rec.inputs[0][1]["raw"]

    backend = spec.make_backend(flow=rec.metadata["flow"], **spec.options)  # a fresh simulation of the scenario
    try:
        frame = backend.reset(int(rec.metadata["seed"]))  # same seed + recorded actions -> the same drive
        replayed = [frame] + [backend.step(action_to_control(a, spec)) for a in actions]
    finally:
        backend.close()
    assert replayed == shown
