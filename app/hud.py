"""The desktop view's 2-D panels: the HUD card, the risk card (gauge of the path risk, its alarm and lead, the
kinematic TTC beside it, f / ĉ / σ̂ / m* / b, the shadow agent's
suggestion), the scrolling f time series with events marked (paper Fig. 7), the replay timeline, banners and
the help overlay. Each takes the `hud` dict a Session (or the replay player) builds and the latest Risk.
"""

from __future__ import annotations

import math

import pygame

from app import theme
from app.theme import Fonts
from gtr2l.scenarios.registry import SCENARIOS

MARGIN = 14
CARD_W = 300
SERIES_H = 132
SERIES_WINDOW = 40.0  # seconds of f shown
TIMELINE_H = 46
# the digit keys that switch scenario: each registered scenario's paper index (a 7th scenario gets key 7)
SCENARIO_DIGITS = tuple(sorted(s.paper_index for s in SCENARIOS.values() if 1 <= s.paper_index <= 9))
F0 = 0.5  # the paper's risk threshold f0: marked where the session has no agent of its own to read it from


def risk_threshold(hud: dict) -> float:
    """The f0 to mark on the gauge and the series: the loaded agent's (its checkpoint's config), else the paper's."""
    f0 = hud.get("f0")
    return F0 if f0 is None else float(f0)


HELP = [
    ("Space", "pause / resume"),
    ("R / N", "restart this seed / next seed"),
    (f"{SCENARIO_DIGITS[0]} - {SCENARIO_DIGITS[-1]}", f"scenario {SCENARIO_DIGITS[0]}-{SCENARIO_DIGITS[-1]}"),
    ("Tab", "next driver (agent, keyboard, wheel, IDM, reference)"),
    ("K / G", "keyboard takes over / GTR2L agent drives"),
    ("W / Up", "accelerate (keyboard driver)"),
    ("S / Down", "brake"),
    ("A D / Left Right", "lane change left / right"),
    ("O", "risk overlay on / off"),
    ("+ / - , wheel", "zoom"),
    ("F1 / H  ·  F2", "this help  ·  frame rate"),
    ("Esc / Q", "quit"),
]
REPLAY_HELP = [
    ("Space", "play / pause"),
    ("Left / Right", "seek -5 s / +5 s"),
    ("Home / End", "start / end"),
    ("[ / ]", "slower / faster (x0.25 - x8)"),
    ("N / B", "next / previous event (collision, emergency, near miss, risk peak)"),
    ("click timeline", "seek"),
    ("O", "risk overlay on / off"),
    ("+ / - , wheel", "zoom"),
    ("F1 / H", "this help"),
    ("Esc / Q", "quit"),
]


_CARDS: dict[tuple[int, int], pygame.Surface] = {}


def risk_lines(risk) -> list[tuple[str, str]]:
    """The warning lines of the risk overlay, worded once for the desktop card and the browser view.

    (text, level), level "danger" | "warn" | "dim". What the model predicts along the path (calibrated
    probability, its alarm, the lead "risk in ~1.5 s") and, labelled, the kinematic TTC beside it; where the
    TTC channel warns and the model does not, a line says so rather than hiding the gap. A recording made
    before the path probability existed has no lines.
    """
    if risk is None or risk.p_collision is None:
        return []
    if risk.calibrated and risk.horizon_s:
        what = f"P(crash ≤ {risk.horizon_s:g} s)"
    else:
        what = "path risk (uncalibrated)"
    lines = [
        (f"model: {what} {risk.p_collision:.2f} (alarm {risk.alarm_threshold:.2f})", "danger" if risk.alarm else "dim")
    ]
    if risk.lead_s is not None:
        lines.append((f"model: risk in ~{risk.lead_s:.1f} s", "danger" if risk.alarm else "warn"))
    if risk.ttc_s is not None:
        lines.append((f"kinematic TTC {risk.ttc_s:.1f} s", "danger" if risk.ttc_alarm else "dim"))
    if risk.ttc_alarm and not risk.alarm:
        lines.append(("TTC warns, the world model does not", "warn"))
    return lines


def shown_risk(risk) -> tuple[float, str]:
    """The gauge's value and label: the path probability the overlay shows, or f for an older recording."""
    if risk.p_collision is None:
        return risk.f, "risk f"
    return risk.p_collision, "P(collision)" if risk.calibrated else "path risk"


def card(screen: pygame.Surface, rect: pygame.Rect) -> None:
    """A translucent rounded card (one pre-drawn surface per size)."""
    surf = _CARDS.get(rect.size)
    if surf is None:
        if len(_CARDS) > 64:
            _CARDS.clear()
        surf = pygame.Surface(rect.size, pygame.SRCALPHA)
        pygame.draw.rect(surf, theme.PANEL, surf.get_rect(), border_radius=10)
        pygame.draw.rect(surf, theme.PANEL_EDGE, surf.get_rect(), width=1, border_radius=10)
        _CARDS[rect.size] = surf
    screen.blit(surf, rect.topleft)


def fmt_time(t: float) -> str:
    t = max(t, 0.0)
    m, s = divmod(t, 60.0)
    return f"{int(m):02d}:{s:04.1f}"


def lane_text(hud: dict) -> str:
    lc = hud.get("lane_change", 0)
    state = {1: "changing left", -1: "changing right"}.get(lc, "keeping lane")
    if not hud.get("has_lane_change", False):
        return f"lane {hud.get('lane_index', 0) + 1} (no lane changes)"
    return f"lane {hud.get('lane_index', 0) + 1} · {state}"


def driver_label(hud: dict) -> str:
    name = hud.get("driver", "")
    return {
        "agent": "GTR2L agent",
        "idm": "IDM (rule-based)",
        "reference": "reference driver (ground truth)",
        "keyboard": "keyboard",
        "wheel": "steering wheel",
        "can": "CAN wheel rig",
    }.get(name, name)


class Panels:
    """Draws the panels; keeps the few static surfaces (gauge track, help) pre-rendered."""

    def __init__(self, fonts: Fonts):
        self.fonts = fonts
        self._gauge_track: pygame.Surface | None = None
        self._help: dict[bool, pygame.Surface] = {}
        self.timeline_rect: pygame.Rect | None = None
        self._series_area: pygame.Surface | None = None
        self._layers: dict[str, list] = {}

    # -- HUD (always on) ---------------------------------------------------------------------------------
    def draw_hud(self, screen: pygame.Surface, hud: dict) -> None:
        t = self.fonts.text
        rect = pygame.Rect(MARGIN, MARGIN, CARD_W, 236)
        card(screen, rect)
        x, y = rect.x + 16, rect.y + 12
        idx = hud.get("paper_index", 0)
        title = f"S{idx} · {hud.get('scenario', '')}" if idx else str(hud.get("scenario", ""))
        screen.blit(t(title, 17, theme.TEXT, True), (x, y))
        mode = hud.get("mode", "")
        badge = t(mode.upper(), 12, theme.BACKGROUND, True)
        bw = badge.get_width() + 14
        colour = {"agent": theme.ACCENT, "human": theme.WARN, "replay": theme.OK}.get(mode, theme.TEXT_DIM)
        br = pygame.Rect(rect.right - 16 - bw, y + 1, bw, 20)
        pygame.draw.rect(screen, colour, br, border_radius=10)
        screen.blit(badge, badge.get_rect(center=br.center))
        y += 26
        screen.blit(t(f"driver: {driver_label(hud)}", 14, theme.TEXT_DIM), (x, y))
        y += 26
        kmh = hud.get("speed", 0.0) * 3.6
        big = t(f"{kmh:.0f}", 44, theme.TEXT, True)
        screen.blit(big, (x, y))
        screen.blit(t("km/h", 14, theme.TEXT_DIM), (x + big.get_width() + 6, y + 26))
        self._accel_bar(screen, pygame.Rect(x + 128, y + 8, 140, 34), hud)
        y += 58
        rows = [lane_text(hud)]
        gd = hud.get("goal_distance", math.inf)
        if gd is not None and math.isfinite(gd):
            rows.append(f"goal in {gd:.0f} m")
        light = hud.get("light")
        for row in rows:
            screen.blit(t(row, 14, theme.TEXT), (x, y))
            y += 20
        if light is not None:
            col = theme.LIGHT.get(light["state"], theme.TEXT_DIM)
            pygame.draw.circle(screen, col, (x + 6, y + 9), 6)
            screen.blit(
                t(
                    f"next light {theme.LIGHT_NAME.get(light['state'], light['state'])} in {light['distance']:.0f} m",
                    14,
                    theme.TEXT,
                ),
                (x + 18, y),
            )
            y += 20
        else:
            screen.blit(t("no traffic light ahead", 14, theme.TEXT_DIM), (x, y))
            y += 20
        y = rect.bottom - 46
        pygame.draw.line(screen, theme.PANEL_EDGE, (x, y - 6), (rect.right - 16, y - 6))
        screen.blit(t(f"time {hud.get('time', 0.0):5.1f} / {hud.get('time_limit', 0.0):.0f} s", 14, theme.TEXT), (x, y))
        seed = t(f"seed {hud.get('seed', '')} · flow {hud.get('flow', '')}", 14, theme.TEXT_DIM)
        screen.blit(seed, (rect.right - 16 - seed.get_width(), y))
        y += 20
        score = f"cost {hud.get('cost', 0.0):.0f}"
        if "return" in hud:
            score = f"return {hud['return']:+.1f} · {score}"
        screen.blit(t(score, 14, theme.TEXT_DIM), (x, y))

    def _accel_bar(self, screen, rect: pygame.Rect, hud: dict) -> None:
        """Acceleration as a bar around zero (brake left, throttle right) with its value."""
        a, a_max = hud.get("accel", 0.0), max(hud.get("a_max", 3.0), 1e-6)
        t = self.fonts.text
        screen.blit(t(f"{a:+.1f} m/s²", 14, theme.TEXT), (rect.x, rect.y))
        bar = pygame.Rect(rect.x, rect.y + 22, rect.w, 8)
        pygame.draw.rect(screen, theme.PANEL_EDGE, bar, border_radius=4)
        mid = bar.centerx
        frac = max(-1.0, min(1.0, a / a_max))
        w = int(abs(frac) * bar.w / 2)
        colour = theme.OK if frac >= 0 else theme.DANGER
        fill = pygame.Rect(mid, bar.y, w, bar.h) if frac >= 0 else pygame.Rect(mid - w, bar.y, w, bar.h)
        pygame.draw.rect(screen, colour, fill, border_radius=4)
        pygame.draw.line(screen, theme.TEXT_DIM, (mid, bar.y - 2), (mid, bar.bottom + 1))

    # -- top centre: recording, pause, notices ---------------------------------------------------------------
    def draw_status(self, screen: pygame.Surface, hud: dict, fps: float | None = None) -> None:
        w, _ = screen.get_size()
        t = self.fonts.text
        pills = []
        if hud.get("recording"):
            pills.append(("REC  " + str(hud["recording"]).replace("\\", "/").rsplit("/", 1)[-1], theme.REC, True))
        if hud.get("paused"):
            pills.append(("PAUSED", theme.WARN, False))
        x = w // 2 - sum(t(p[0], 13, theme.TEXT, True).get_width() + 36 for p in pills) // 2
        for label, colour, dot in pills:
            txt = t(label, 13, theme.TEXT, not dot)
            r = pygame.Rect(x, MARGIN, txt.get_width() + 28 + (10 if dot else 0), 26)
            card(screen, r)
            cx = r.x + 14
            if dot:
                pygame.draw.circle(screen, colour, (cx, r.centery), 5)
                cx += 12
            screen.blit(txt, (cx, r.y + 5))
            x = r.right + 8
        y = MARGIN + 34
        notice = hud.get("notice")
        if notice:
            self._pill(screen, notice, theme.WARN, y)
            y += 32
        if hud.get("flash"):
            self._pill(screen, hud["flash"], theme.TEXT, y)
            y += 32
        if fps:
            s = t(f"{fps:.0f} fps", 12, theme.TEXT_DIM)
            screen.blit(s, (MARGIN, screen.get_height() - SERIES_H - MARGIN - 20))

    def _pill(self, screen, text: str, colour, y: int) -> None:
        w, _ = screen.get_size()
        txt = self.fonts.text(text, 14, colour, True)
        r = pygame.Rect(0, y, txt.get_width() + 28, 28)
        r.centerx = w // 2
        card(screen, r)
        screen.blit(txt, txt.get_rect(center=r.center))

    def draw_banner(self, screen: pygame.Surface, title: str, lines: list[str], colour) -> None:
        """A message in the middle of the screen (device unplugged, episode over)."""
        w, h = screen.get_size()
        t = self.fonts.text
        head = t(title, 26, colour, True)
        body = [t(s, 15, theme.TEXT) for s in lines]
        bw = max([head.get_width()] + [b.get_width() for b in body]) + 56
        bh = 30 + head.get_height() + sum(b.get_height() + 6 for b in body) + 22
        r = pygame.Rect(0, 0, bw, bh)
        r.center = (w // 2, int(h * 0.36))
        card(screen, r)
        pygame.draw.rect(screen, colour, (r.x, r.y + 10, 4, r.h - 20), border_radius=2)
        y = r.y + 22
        screen.blit(head, head.get_rect(midtop=(r.centerx, y)))
        y += head.get_height() + 10
        for b in body:
            screen.blit(b, b.get_rect(midtop=(r.centerx, y)))
            y += b.get_height() + 6

    # -- risk overlay: the card ----------------------------------------------------------------------------
    def _layer(self, name: str, key, rect: pygame.Rect, screen: pygame.Surface, draw) -> None:
        """Blit a panel redrawn only when `key` changes (risk: once per decision step; series: per sim step).

        The panel is drawn with screen coordinates into a transparent, screen-sized layer kept for it.
        """
        entry = self._layers.get(name)
        if entry is None or entry[0].get_size() != screen.get_size():
            entry = self._layers[name] = [pygame.Surface(screen.get_size(), pygame.SRCALPHA), None, None]
        surf, old_key, old_rect = entry
        if key != old_key or rect != old_rect:
            if old_rect is not None:
                surf.fill((0, 0, 0, 0), old_rect)
            surf.fill((0, 0, 0, 0), rect)
            draw(surf)
            entry[1], entry[2] = key, rect.copy()
        screen.blit(surf, rect.topleft, area=rect)

    def draw_risk_card(self, screen: pygame.Surface, hud: dict, risk) -> None:
        w, _ = screen.get_size()
        human = hud.get("mode") == "human"
        extra = 20 * len(risk_lines(risk))
        rect = pygame.Rect(w - MARGIN - CARD_W, MARGIN, CARD_W, (336 if human else 250) + extra)
        if risk is None:
            rect.h = 74
        key = (
            None if risk is None else (id(risk), risk.time, risk.f, risk.p_collision),
            human,
            hud.get("risk_available"),
            hud.get("a_max"),
            hud.get("decision_interval"),
            hud.get("f0"),
        )
        self._layer("risk", key, rect, screen, lambda surf: self._risk_card(surf, hud, risk, rect))

    def _risk_card(self, screen: pygame.Surface, hud: dict, risk, rect: pygame.Rect) -> None:
        t = self.fonts.text
        human = hud.get("mode") == "human"
        card(screen, rect)
        x = rect.x + 16
        screen.blit(t("world-model risk", 15, theme.TEXT, True), (x, rect.y + 12))
        if risk is None:
            msg = "waiting for the first decision step" if hud.get("risk_available") else "no world model loaded"
            screen.blit(t(msg, 14, theme.TEXT_DIM), (x, rect.y + 44))
            return
        value, label = shown_risk(risk)
        self._gauge(
            screen,
            (rect.x + 84, rect.y + 112),
            value,
            label,
            risk_threshold(hud) if risk.p_collision is None else risk.alarm_threshold,
        )
        gx = rect.x + 164
        rows = [
            *([("f(s^m, a^m)", f"{risk.f:.2f}", risk.f)] if risk.p_collision is not None else []),
            ("ĉ  cost", f"{risk.cost:.2f}", risk.cost),
            ("σ̂  uncert.", f"{risk.sigma:.2f}", risk.sigma),
            ("b  barrier", f"{risk.barrier:.2f}", risk.barrier),
        ]
        y = rect.y + 44
        for name, text, frac in rows:
            screen.blit(t(name, 13, theme.TEXT_DIM), (gx, y))
            v = t(text, 13, theme.TEXT, True)
            screen.blit(v, (rect.right - 16 - v.get_width(), y))
            bar = pygame.Rect(gx, y + 18, rect.right - 16 - gx, 4)
            pygame.draw.rect(screen, theme.PANEL_EDGE, bar, border_radius=2)
            pygame.draw.rect(
                screen, theme.risk_colour(frac), (bar.x, bar.y, int(bar.w * min(max(frac, 0), 1)), 4), border_radius=2
            )
            y += 30 if len(rows) < 4 else 24
        steps = "step" if risk.m_star == 1 else "steps"
        screen.blit(t(f"m*  {risk.m_star} {steps}", 13, theme.TEXT_DIM), (gx, y))
        y = rect.y + 160
        colours = {"danger": theme.DANGER, "warn": theme.WARN, "dim": theme.TEXT_DIM}
        for text, level in risk_lines(risk):
            screen.blit(t(text, 13, colours[level], level != "dim"), (x, y))
            y += 20
        screen.blit(
            t(f"variance: aleatoric {risk.aleatoric:.2f} · epistemic {risk.epistemic:.2f}", 13, theme.TEXT_DIM), (x, y)
        )
        y += 20
        horizon = risk.m_star * hud.get("decision_interval", 0.5)
        screen.blit(t(f"path: predicted {horizon:.1f} s ahead, band ±1σ", 13, theme.TEXT_DIM), (x, y))
        y += 20
        screen.blit(t("road users tinted by their share of the risk", 13, theme.TEXT_DIM), (x, y))
        y += 20
        screen.blit(t(f"world model {risk.latency_ms:.1f} ms per decision", 12, theme.TEXT_DIM), (x, y))
        if human:
            self._shadow(screen, pygame.Rect(rect.x, y + 26, rect.w, 90), hud, risk)

    def _gauge(self, screen, centre: tuple[int, int], f: float, label: str, mark: float) -> None:
        """A half-ring gauge of a risk in [0, 1] with its alarm threshold marked."""
        r_out, r_in = 62, 48
        if self._gauge_track is None:
            surf = pygame.Surface((2 * r_out + 4, r_out + 4), pygame.SRCALPHA)
            pygame.draw.polygon(surf, theme.PANEL_EDGE, _ring((r_out + 2, r_out + 2), r_in, r_out, 0.0, 1.0))
            self._gauge_track = surf
        screen.blit(self._gauge_track, (centre[0] - r_out - 2, centre[1] - r_out - 2))
        frac = min(max(f, 0.0), 1.0)
        if frac > 0.005:
            pygame.draw.polygon(screen, theme.risk_colour(frac), _ring(centre, r_in, r_out, 0.0, frac))
        a, c = math.pi * (1 - min(max(mark, 0.0), 1.0)), centre
        pygame.draw.line(
            screen,
            theme.TEXT_DIM,
            (c[0] + (r_in - 4) * math.cos(a), c[1] - (r_in - 4) * math.sin(a)),
            (c[0] + (r_out + 2) * math.cos(a), c[1] - (r_out + 2) * math.sin(a)),
            2,
        )
        val = self.fonts.text(f"{f:.2f}", 26, theme.TEXT, True)
        screen.blit(val, val.get_rect(midbottom=(centre[0], centre[1] + 2)))
        lab = self.fonts.text(label, 13, theme.TEXT_DIM)
        screen.blit(lab, lab.get_rect(midtop=(centre[0], centre[1] + 6)))

    def _shadow(self, screen, rect: pygame.Rect, hud: dict, risk) -> None:
        """The person's action next to the agent's suggestion, each with its risk (as the gauge shows it)."""
        t = self.fonts.text
        x = rect.x + 16
        pygame.draw.line(screen, theme.PANEL_EDGE, (x, rect.y - 4), (rect.right - 16, rect.y - 4))
        screen.blit(t("shadow agent suggests", 14, theme.TEXT, True), (x, rect.y + 2))
        yours = risk.action or hud.get("action") or [0.0]
        rows = [("you", yours, shown_risk(risk)[0]), ("agent", risk.shadow_action, risk.shadow_f)]
        y = rect.y + 28
        for name, act, f in rows:
            screen.blit(t(name, 13, theme.TEXT_DIM), (x, y))
            if act is None:
                y += 26
                continue
            bar = pygame.Rect(x + 50, y + 5, 120, 8)
            pygame.draw.rect(screen, theme.PANEL_EDGE, bar, border_radius=4)
            frac = max(-1.0, min(1.0, act[0]))
            w = int(abs(frac) * bar.w / 2)
            fill = (
                pygame.Rect(bar.centerx, bar.y, w, bar.h)
                if frac >= 0
                else pygame.Rect(bar.centerx - w, bar.y, w, bar.h)
            )
            pygame.draw.rect(screen, theme.OK if frac >= 0 else theme.DANGER, fill, border_radius=4)
            pygame.draw.line(screen, theme.TEXT_DIM, (bar.centerx, bar.y - 2), (bar.centerx, bar.bottom + 1))
            lane = ""
            if len(act) > 1:
                lane = " ←" if act[1] > 1 / 3 else (" →" if act[1] < -1 / 3 else "")
            acc = t(f"{act[0] * hud.get('a_max', 3.0):+.1f}{lane}", 13, theme.TEXT)
            screen.blit(acc, (bar.right + 8, y))
            if f is not None:
                ft = t(f"risk {f:.2f}", 13, theme.risk_colour(f), True)
                screen.blit(ft, (rect.right - 16 - ft.get_width(), y))
            y += 26

    # -- risk overlay: the time series (paper Fig. 7) ---------------------------------------------------------
    def series_rect(self, screen: pygame.Surface) -> pygame.Rect:
        w, h = screen.get_size()
        return pygame.Rect(MARGIN, h - MARGIN - SERIES_H, w - 2 * MARGIN, SERIES_H)

    def draw_series(self, screen: pygame.Surface, hud: dict) -> None:
        """f over the last SERIES_WINDOW seconds, threshold f0 dashed, events as labelled vertical marks."""
        rect = self.series_rect(screen)
        hist, marks = hud.get("risk_history", ()), hud.get("event_marks", ())
        key = (hud.get("time", 0.0), len(hist), hist[-1] if hist else None, len(marks), hud.get("f0"))
        self._layer("series", key, rect, screen, lambda surf: self._series(surf, hud, rect))

    def _series(self, screen: pygame.Surface, hud: dict, rect: pygame.Rect) -> None:
        t = self.fonts.text
        plot = pygame.Rect(rect.x + 44, rect.y + 30, rect.w - 58, rect.h - 52)
        sy = lambda v: plot.bottom - min(max(v, 0.0), 1.0) * plot.h  # noqa: E731
        screen.blit(self._series_background(rect, plot, sy, risk_threshold(hud)), rect.topleft)
        now = hud.get("time", 0.0)
        t1 = max(now, SERIES_WINDOW)
        t0 = t1 - SERIES_WINDOW
        sx = lambda tt: plot.x + (tt - t0) / SERIES_WINDOW * plot.w  # noqa: E731
        for k in range(int(math.ceil(t0 / 10.0)) * 10, int(t1) + 1, 10):
            xx = sx(k)
            pygame.draw.line(screen, theme.PANEL_EDGE, (xx, plot.bottom), (xx, plot.bottom + 4))
            lab = t(f"{k} s", 11, theme.TEXT_DIM)
            screen.blit(lab, lab.get_rect(midtop=(xx, plot.bottom + 5)))
        pts = [(sx(tt), sy(f)) for tt, f in hud.get("risk_history", ()) if t0 <= tt <= now + 1e-6]
        if len(pts) >= 2:
            area = self._series_area
            if area is None or area.get_size() != plot.size:
                area = self._series_area = pygame.Surface(plot.size, pygame.SRCALPHA)
            area.fill((0, 0, 0, 0))
            local = [(px - plot.x, py - plot.y) for px, py in pts]
            pygame.draw.polygon(area, (*theme.WARN, 50), [(local[0][0], plot.h)] + local + [(local[-1][0], plot.h)])
            screen.blit(area, plot.topleft)
            pygame.draw.aalines(screen, theme.WARN, False, pts)
            pygame.draw.lines(screen, theme.WARN, False, pts, 2)
        if pts:
            pygame.draw.circle(screen, theme.risk_colour(hud["risk_history"][-1][1]), pts[-1], 4)
        label_right = -1e9
        for tt, kind in hud.get("event_marks", ()):
            if not (t0 <= tt <= now + 1e-6):
                continue
            xx = sx(tt)
            col = theme.EVENT_COLOUR.get(kind, theme.TEXT_DIM)
            pygame.draw.line(screen, col, (xx, plot.y), (xx, plot.bottom), 2)
            if xx > label_right:
                lab = t(theme.EVENT_LABEL.get(kind, kind), 11, col, True)
                lx = xx + 4 if xx + 4 + lab.get_width() <= rect.right - 6 else xx - 4 - lab.get_width()
                screen.blit(lab, (lx, plot.y))
                label_right = max(xx, lx + lab.get_width()) + 8

    def _series_background(self, rect: pygame.Rect, plot: pygame.Rect, sy, f0: float) -> pygame.Surface:
        """The card, title, axis labels and dashed f0 line (static for a screen size and f0), drawn once."""
        key = (rect.size, plot.size, f0)
        if getattr(self, "_series_bg_key", None) != key:
            t = self.fonts.text
            surf = pygame.Surface(rect.size, pygame.SRCALPHA)
            card(surf, surf.get_rect())
            surf.blit(t("potential risk f over time", 13, theme.TEXT, True), (14, 8))
            hint = t("O overlay · F1 help", 12, theme.TEXT_DIM)
            surf.blit(hint, (rect.w - 14 - hint.get_width(), 8))
            dx, dy = -rect.x, -rect.y
            for v in (0.0, 0.5, 1.0):
                surf.blit(t(f"{v:.1f}", 11, theme.TEXT_DIM), (14, sy(v) - 7 + dy))
            pygame.draw.line(
                surf, theme.PANEL_EDGE, (plot.x + dx, plot.bottom + dy), (plot.right + dx, plot.bottom + dy)
            )
            y0 = sy(f0) + dy
            for xx in range(plot.x, plot.right, 12):
                pygame.draw.line(surf, theme.TEXT_DIM, (xx + dx, y0), (min(xx + 6, plot.right) + dx, y0))
            surf.blit(t("f0", 11, theme.TEXT_DIM), (plot.right - 14 + dx, y0 - 15))
            self._series_bg, self._series_bg_key = surf, key
        return self._series_bg

    # -- replay timeline -------------------------------------------------------------------------------------
    def draw_timeline(self, screen: pygame.Surface, timeline: dict, overlay: bool) -> None:
        w, h = screen.get_size()
        bottom = h - MARGIN - (SERIES_H + 10 if overlay else 0)
        rect = pygame.Rect(MARGIN, bottom - TIMELINE_H, w - 2 * MARGIN, TIMELINE_H)
        card(screen, rect)
        t = self.fonts.text
        now, dur = timeline.get("time", 0.0), max(timeline.get("duration", 0.0), 1e-6)
        icon = "▶" if not timeline.get("playing", False) else "❚❚"
        screen.blit(t(icon, 16, theme.TEXT, True), (rect.x + 14, rect.y + 12))
        label = t(f"{fmt_time(now)} / {fmt_time(dur)}", 14, theme.TEXT)
        screen.blit(label, (rect.x + 44, rect.y + 13))
        speed = t(f"×{timeline.get('speed', 1.0):g}", 14, theme.ACCENT, True)
        screen.blit(speed, (rect.right - 14 - speed.get_width(), rect.y + 13))
        bar = pygame.Rect(rect.x + 60 + label.get_width(), rect.centery - 3, 0, 6)
        bar.w = rect.right - 30 - speed.get_width() - bar.x
        pygame.draw.rect(screen, theme.PANEL_EDGE, bar, border_radius=3)
        frac = min(max(now / dur, 0.0), 1.0)
        pygame.draw.rect(screen, theme.ACCENT, (bar.x, bar.y, int(bar.w * frac), bar.h), border_radius=3)
        for tt, kind in timeline.get("events", ()):
            xx = bar.x + bar.w * min(max(tt / dur, 0.0), 1.0)
            pygame.draw.line(
                screen, theme.EVENT_COLOUR.get(kind, theme.TEXT_DIM), (xx, bar.y - 7), (xx, bar.bottom + 6), 2
            )
        pygame.draw.circle(screen, theme.TEXT, (bar.x + bar.w * frac, bar.centery), 8)
        self.timeline_rect = bar.inflate(0, 24)

    def timeline_fraction(self, pos: tuple[int, int]) -> float | None:
        """Where on the timeline (0..1) a click at `pos` landed, or None when it missed the bar."""
        r = self.timeline_rect
        if r is None or not r.collidepoint(pos):
            return None
        return min(max((pos[0] - r.x) / max(r.w, 1), 0.0), 1.0)

    # -- help ---------------------------------------------------------------------------------------------------
    def draw_help(self, screen: pygame.Surface, replay: bool) -> None:
        if replay not in self._help:
            t = self.fonts.text
            entries = REPLAY_HELP if replay else HELP
            surf = pygame.Surface((560, 86 + 28 * len(entries)), pygame.SRCALPHA)
            pygame.draw.rect(surf, (13, 17, 23, 238), surf.get_rect(), border_radius=14)
            pygame.draw.rect(surf, theme.PANEL_EDGE, surf.get_rect(), width=1, border_radius=14)
            surf.blit(t("Keys" + (" (replay)" if replay else ""), 22, theme.TEXT, True), (28, 22))
            y = 66
            for key, what in entries:
                k = t(key, 15, theme.ACCENT, True)
                surf.blit(k, (28, y))
                surf.blit(t(what, 15, theme.TEXT), (210, y))
                y += 28
            self._help[replay] = surf
        surf = self._help[replay]
        screen.blit(surf, surf.get_rect(center=screen.get_rect().center))


def _ring(c, r_in: float, r_out: float, a: float, b: float, n: int = 48):
    """Polygon of a half-ring band from fraction a to b (0 = left end, 1 = right end)."""
    angs = [math.pi * (1 - (a + (b - a) * k / n)) for k in range(n + 1)]
    outer = [(c[0] + r_out * math.cos(t), c[1] - r_out * math.sin(t)) for t in angs]
    inner = [(c[0] + r_in * math.cos(t), c[1] - r_in * math.sin(t)) for t in reversed(angs)]
    return outer + inner
