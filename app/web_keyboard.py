"""Driving with the keyboard from the browser page (issue 7 item 3).

viser 1.1.1 has no key-up events: its only keyboard API is a command-palette hotkey that fires on a key press
(`GuiApi.add_command(hotkey=...)`, used in app/web.py for pause / restart / seed / driver / camera). A pedal
needs to know how long a key is held, so the view sends the page this small script (viser's
`RunJavascriptMessage`, the message viser itself uses to load plotly.js). It listens to keydown/keyup for
the arrows and WASD (in the capture phase, so viser's own WASD/arrow camera moves do not fire while driving),
and writes the key state into a text field of this client's GUI panel (label `KEYS_LABEL`); viser sends that
field's value to the server like any other GUI input (throttled to one message per 50 ms, latest wins).

The value carries the held keys *and* a press counter per key -- ``"ArrowUp:3,KeyA:1|ArrowUp"`` -- so a tap
that starts and ends inside one 50 ms window is still seen as a press (lane changes are taps). `KeyBridge`
turns successive values into the pygame KEYDOWN/KEYUP events drivers/keyboard.py understands, so a browser
drives through the same KeyboardDriver as the desktop window. A window blur, a closed tab or a lost
connection releases every key: the car never keeps accelerating on its own.
"""

from __future__ import annotations

import json

import pygame

KEYS_LABEL = "keys held"

# browser KeyboardEvent.code -> pygame key, the ones KeyboardDriver reads
KEY_CODES: dict[str, int] = {
    "ArrowUp": pygame.K_UP,
    "ArrowDown": pygame.K_DOWN,
    "ArrowLeft": pygame.K_LEFT,
    "ArrowRight": pygame.K_RIGHT,
    "KeyW": pygame.K_w,
    "KeyS": pygame.K_s,
    "KeyA": pygame.K_a,
    "KeyD": pygame.K_d,
}

_SCRIPT = """
(() => {
  if (window.__gtr2lKeys) return;
  const CODES = new Set(%(codes)s);
  const LABEL = %(label)s;
  const held = new Set();
  const presses = {};
  window.__gtr2lKeys = { held, presses, sent: 0 };
  const findInput = () => {
    for (const label of document.querySelectorAll("label")) {
      if (label.textContent !== LABEL) continue;
      let node = label;
      for (let up = 0; up < 6 && node; up++, node = node.parentElement) {
        const input = node.querySelector("input");
        if (input) return input;
      }
    }
    return null;
  };
  const send = () => {
    const input = findInput();
    if (!input) return;
    const counts = Object.keys(presses).sort().map((c) => c + ":" + presses[c]).join(",");
    const value = counts + "|" + [...held].sort().join(",");
    const setValue = Object.getOwnPropertyDescriptor(HTMLInputElement.prototype, "value").set;
    setValue.call(input, value);
    input.dispatchEvent(new Event("input", { bubbles: true }));
    window.__gtr2lKeys.sent += 1;
  };
  const typing = (t) => t && (t.tagName === "INPUT" || t.tagName === "TEXTAREA" || t.isContentEditable);
  const onKey = (down) => (event) => {
    if (!CODES.has(event.code) || typing(event.target)) return;
    event.preventDefault();
    event.stopImmediatePropagation();
    if (down) {
      if (held.has(event.code)) return;  // auto-repeat
      held.add(event.code);
      presses[event.code] = (presses[event.code] || 0) + 1;
    } else if (!held.delete(event.code)) {
      return;
    }
    send();
  };
  window.addEventListener("keydown", onKey(true), true);
  window.addEventListener("keyup", onKey(false), true);
  window.addEventListener("blur", () => { if (held.size) { held.clear(); send(); } });
})();
"""


def page_script() -> str:
    """The JavaScript the view sends every client (idempotent: a second run does nothing)."""
    return _SCRIPT % {"codes": json.dumps(sorted(KEY_CODES)), "label": json.dumps(KEYS_LABEL)}


def parse(value: str) -> tuple[dict[str, int], frozenset[str]]:
    """A bridge value ``"code:count,...|code,..."`` as (press counts, held codes); unknown codes dropped."""
    counts_part, _, held_part = value.partition("|")
    counts: dict[str, int] = {}
    for item in filter(None, counts_part.split(",")):
        code, _, n = item.partition(":")
        if code in KEY_CODES and n.isdigit():
            counts[code] = int(n)
    held = frozenset(c for c in held_part.split(",") if c in KEY_CODES)
    return counts, held


class KeyBridge:
    """One browser client's keys: turns each new bridge value into pygame KEYDOWN/KEYUP events."""

    def __init__(self) -> None:
        self.counts: dict[str, int] = {}
        self.held: frozenset[str] = frozenset()

    def update(self, value: str) -> list:
        counts, held = parse(value)
        events = []
        for code in sorted(set(counts) | set(self.counts) | held | self.held):
            down = code in self.held
            for _ in range(max(counts.get(code, 0) - self.counts.get(code, 0), 0)):
                if down:  # pressed again after a release we did not see: release it first
                    events.append(_event(pygame.KEYUP, code))
                events.append(_event(pygame.KEYDOWN, code))
                down = True
            if down != (code in held):
                events.append(_event(pygame.KEYDOWN if code in held else pygame.KEYUP, code))
        self.counts = {**self.counts, **counts}
        self.held = held
        return events

    def release_all(self) -> list:
        """KEYUP for every held key (the tab closed, the connection dropped)."""
        events = [_event(pygame.KEYUP, code) for code in sorted(self.held)]
        self.held = frozenset()
        return events


def _event(kind: int, code: str):
    return pygame.event.Event(kind, key=KEY_CODES[code], code=code, source="web")
