"""Keyboard driver: pedal smoothing and lane-change requests from injected pygame key events."""

import numpy as np
import pygame
import pytest
from fake_backend import fake_spec

from drivers import make_driver
from drivers.keyboard import KeyboardDriver, PedalFilter
from gtr2l.scenarios.frame import EgoState, Frame


def frame(t: float) -> Frame:
    return Frame(time=t, step=int(round(t * 10)), ego=EgoState(0.0, 0.0, 5.0, 0.0, 0.0))


def key(kind, k):
    return pygame.event.Event(kind, key=k, mod=0, unicode="", scancode=0)


def drive(driver, t0, steps, dt=0.1):
    out = []
    for i in range(steps):
        out.append(driver.act(frame(t0 + i * dt), np.zeros(27)))
    return out


def test_pedal_filter_ramps_and_springs_back():
    p = PedalFilter(apply_rate=2.0, release_rate=4.0)
    assert p.update(1.0, 0.1) == pytest.approx(0.2)  # 2.0/s * 0.1 s
    for _ in range(4):
        p.update(1.0, 0.1)
    assert p.value == pytest.approx(1.0)
    assert p.update(0.0, 0.1) == pytest.approx(0.6)  # released: 4.0/s back towards 0
    assert p.update(-1.0, 0.1) == pytest.approx(0.2)  # switching pedals passes through 0 at the release rate
    assert p.update(-1.0, 0.1) == pytest.approx(-0.2)


def test_keyboard_throttle_is_smoothed_and_brake_reverses():
    spec = fake_spec()
    kb = make_driver("keyboard", spec)
    assert isinstance(kb, KeyboardDriver) and kb.human
    kb.reset(spec)
    kb.handle_event(key(pygame.KEYDOWN, pygame.K_UP))
    actions = [o.action[0] for o in drive(kb, 0.0, 6)]
    assert actions[0] == pytest.approx(0.2)
    assert np.all(np.diff(actions) >= 0) and actions[-1] == pytest.approx(1.0)
    kb.handle_event(key(pygame.KEYUP, pygame.K_UP))
    kb.handle_event(key(pygame.KEYDOWN, pygame.K_s))  # WASD brake
    out = drive(kb, 0.6, 5)
    assert out[-1].action[0] < -0.2
    assert out[-1].raw["keys"] == ["s"]
    assert out[0].action.shape == (1,)


def test_keyboard_lane_change_held_for_one_decision_interval():
    spec = fake_spec(lane_change=True)
    kb = KeyboardDriver(spec)
    kb.handle_event(key(pygame.KEYDOWN, pygame.K_LEFT))
    kb.handle_event(key(pygame.KEYUP, pygame.K_LEFT))
    lanes = [o.action[1] for o in drive(kb, 1.0, 8)]
    n_held = round(spec.decision_interval / 0.1)
    assert all(a > 1 / 3 for a in lanes[:n_held])  # maps to L = +1 (left)
    assert all(a == 0 for a in lanes[n_held:])
    kb.handle_event(key(pygame.KEYDOWN, pygame.K_d))
    assert kb.act(frame(2.0), np.zeros(27)).action[1] < -1 / 3  # right


def test_focus_loss_releases_keys():
    kb = KeyboardDriver(fake_spec())
    kb.handle_event(key(pygame.KEYDOWN, pygame.K_w))
    kb.handle_event(pygame.event.Event(pygame.WINDOWFOCUSLOST))
    assert kb.target() == 0.0
