"""Colours, fonts and the text cache shared by the desktop view's map, scene and panels (one dark theme)."""

from __future__ import annotations

import pygame

BACKGROUND = (20, 25, 31)
GRASS = (29, 41, 34)
ASPHALT = (50, 56, 64)
JUNCTION = (54, 60, 68)
SIDEWALK = (78, 84, 92)
CURB = (96, 103, 112)
MARKING = (196, 203, 212)
MARKING_DIM = (132, 139, 148)
ROUTE = (46, 86, 136)  # the ego's route, a blue tint over the asphalt
STOP_LINE = (225, 229, 234)

EGO = (88, 166, 255)
EGO_OUTLINE = (235, 244, 255)
VEHICLE = (142, 152, 164)
VEHICLE_DARK = (70, 78, 88)
PEDESTRIAN = (240, 216, 168)
LIGHT = {"r": (248, 81, 73), "y": (227, 179, 65), "g": (63, 185, 80)}
LIGHT_NAME = {"r": "red", "y": "yellow", "g": "green"}

PANEL = (13, 17, 23, 214)  # RGBA card background
PANEL_EDGE = (48, 54, 61)
TEXT = (230, 237, 243)
TEXT_DIM = (139, 148, 158)
ACCENT = (88, 166, 255)
OK = (63, 185, 80)
WARN = (227, 179, 65)
DANGER = (248, 81, 73)
REC = (235, 64, 52)

EVENT_COLOUR = {
    "collision": DANGER,
    "red_light_violation": (255, 120, 90),
    "goal_reached": OK,
    "emergency": WARN,
    "timeout": TEXT_DIM,
    "driver_switch": ACCENT,
}
EVENT_LABEL = {
    "collision": "collision",
    "red_light_violation": "red light",
    "goal_reached": "goal",
    "emergency": "emergency",
    "timeout": "time limit",
    "driver_switch": "driver",
}


def risk_colour(r: float) -> tuple[int, int, int]:
    """Green -> amber -> red for a risk in [0, 1] (amber at 0.25, red from 0.5 = the paper's f0)."""
    r = min(max(r, 0.0), 1.0)
    if r < 0.25:
        return _mix(OK, WARN, r / 0.25)
    return _mix(WARN, DANGER, min((r - 0.25) / 0.25, 1.0))


def actor_colour(base: tuple[int, int, int], r: float) -> tuple[int, int, int]:
    """A road user's colour: its base colour below a visible share of the risk, then amber -> red."""
    if r < 0.02:
        return base
    t = min(r / 0.15, 1.0)
    hot = _mix(WARN, DANGER, min(r / 0.3, 1.0))
    return _mix(base, hot, t)


def _mix(a, b, t: float) -> tuple[int, int, int]:
    r, g, b_ = (int(round(x + (y - x) * t)) for x, y in zip(a, b))
    return r, g, b_


class Fonts:
    """Sans-serif fonts by size, and a cache of rendered text (most labels repeat frame after frame)."""

    def __init__(self) -> None:
        if not pygame.font.get_init():
            pygame.font.init()
        self._paths = {False: _find_font(False), True: _find_font(True)}
        self._fonts: dict[tuple[int, bool], pygame.font.Font] = {}
        self._text: dict[tuple, pygame.Surface] = {}

    def font(self, size: int, bold: bool = False) -> pygame.font.Font:
        key = (size, bold)
        if key not in self._fonts:
            self._fonts[key] = pygame.font.Font(self._paths[bold], size)
        return self._fonts[key]

    def text(self, s: str, size: int = 15, colour=TEXT, bold: bool = False) -> pygame.Surface:
        key = (s, size, colour, bold)
        surf = self._text.get(key)
        if surf is None:
            if len(self._text) > 1500:
                self._text.clear()
            surf = self.font(size, bold).render(s, True, colour)
            self._text[key] = surf
        return surf


def _find_font(bold: bool) -> str | None:
    """DejaVu Sans (or Liberation Sans) when installed, else pygame's bundled font."""
    for name in ("dejavusans", "liberationsans", "freesans", "arial"):
        try:
            path = pygame.font.match_font(name, bold=bold)
        except Exception:  # fc-list missing
            path = None
        if path:
            return path
    return None
