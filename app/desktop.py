"""The desktop view (pygame-ce): a top-down map that follows the ego, road users as oriented shapes, the HUD,
and the risk overlay (gauge, f time series, road users coloured by their share of the risk, the world model's
predicted ego path with its uncertainty band).

It implements the session's View protocol: `set_map(road_map, spec)` once per episode, `draw(frame_prev, frame,
alpha, risk, hud)` every display frame (positions interpolated between the two Frames), `handle_events()`
returning command strings (app/session.py) plus the raw events a driver needs. The replay player sets
`replay = True`: arrows then seek and [ ] change speed, and `hud["timeline"]` draws the timeline bar.

The static map comes pre-rendered in tiles per zoom level (app/map_tiles.py), so a frame blits a few surfaces,
draws a few dozen polygons and the panels.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

import numpy as np
import pygame

from app import hud as hud_panels
from app import session as cmd
from app import theme
from app.map_tiles import ZOOMS, MapTiles
from gtr2l.scenarios.frame import PEDESTRIAN, Frame, RoadMap

DEFAULT_ZOOM = ZOOMS.index(6.0)
LOOK_AHEAD = 0.12  # the camera sits this fraction of the screen height ahead of the ego
VIEW_CENTRE_Y = 0.56  # the camera's point on screen: the middle of the band between the top cards and the f series
SCENARIO_KEYS = {getattr(pygame, f"K_{i}"): str(i) for i in hud_panels.SCENARIO_DIGITS}


def has_display() -> bool:
    """Whether a window can open here (an X or Wayland display, or an SDL driver chosen explicitly)."""
    if os.environ.get("SDL_VIDEODRIVER"):
        return True
    if os.name == "nt" or os.uname().sysname == "Darwin":
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class DesktopView:
    """A pygame window (or an offscreen surface with `window=False`) drawing one session or replay."""

    def __init__(self, size: tuple[int, int] = (1280, 720), *, window: bool = True, title: str = "GTR2L Driving Lab"):
        pygame.display.init()
        pygame.font.init()
        self.size = size
        if window:
            self.screen = pygame.display.set_mode(size)
            pygame.display.set_caption(title)
        else:
            self.screen = pygame.Surface(size)
        self.window = window
        self.fonts = theme.Fonts()
        self.panels = hud_panels.Panels(self.fonts)
        self.overlay = True
        self.overlay_hint = True  # "O to show" while the overlay is off; a trial that hides the overlay clears it
        self.show_help = False
        self.replay = False
        self.show_fps = False  # F2
        self.zoom = DEFAULT_ZOOM
        self.tiles: MapTiles | None = None
        self.road_map: RoadMap | None = None
        self._look = (0.0, 0.0)
        self._frame_times: list[float] = []
        self._last_draw: float | None = None
        self.fps = 0.0

    # -- View protocol --------------------------------------------------------------------------------------
    def set_map(self, road_map: RoadMap, spec=None) -> None:
        """Use this road network (pre-renders the tiles around the start when it is new)."""
        if self.road_map is not road_map and (self.road_map is None or self.road_map != road_map):
            self.tiles = MapTiles(road_map)
            self.tiles.warm(self.zoom, road_map.route, self.size)
        self.road_map = road_map

    def handle_events(self) -> list:
        """Commands for the session / replay player, and raw events for the driver."""
        out: list = []
        for ev in pygame.event.get():
            if ev.type == pygame.QUIT:
                out.append(cmd.QUIT)
            elif ev.type == pygame.KEYDOWN:
                out.extend(self._key(ev))
            elif ev.type == pygame.MOUSEWHEEL:
                self.zoom_by(1 if ev.y > 0 else -1)
            elif ev.type == pygame.MOUSEBUTTONDOWN and ev.button == 1 and self.replay:
                frac = self.panels.timeline_fraction(ev.pos)
                if frac is not None:
                    out.append(f"seek-to-fraction:{frac:.5f}")
            else:
                out.append(ev)
        return out

    def _key(self, ev) -> list:
        k = ev.key
        if k in (pygame.K_ESCAPE, pygame.K_q):
            return [cmd.QUIT]
        if k in (pygame.K_F1, pygame.K_h):
            self.show_help = not self.show_help
            return []
        if k == pygame.K_o:
            self.overlay = not self.overlay
            return []
        if k == pygame.K_F2:
            self.show_fps = not self.show_fps
            return []
        if k in (pygame.K_PLUS, pygame.K_EQUALS, pygame.K_KP_PLUS):
            self.zoom_by(1)
            return []
        if k in (pygame.K_MINUS, pygame.K_KP_MINUS):
            self.zoom_by(-1)
            return []
        if k == pygame.K_SPACE:
            return [cmd.PAUSE]
        if self.replay:
            seek = {
                pygame.K_LEFT: "seek:-5",
                pygame.K_RIGHT: "seek:5",
                pygame.K_HOME: "seek-to-fraction:0",
                pygame.K_END: "seek-to-fraction:1",
                pygame.K_LEFTBRACKET: "speed:down",
                pygame.K_RIGHTBRACKET: "speed:up",
                pygame.K_n: "moment:next",
                pygame.K_b: "moment:previous",
            }
            return [seek[k]] if k in seek else [ev]
        if k == pygame.K_r:
            return [cmd.RESTART]
        if k == pygame.K_n:
            return [cmd.NEXT_SEED]
        if k in SCENARIO_KEYS:
            return [cmd.SCENARIO + SCENARIO_KEYS[k]]
        if k == pygame.K_TAB:
            return [cmd.DRIVER + "next"]
        if k == pygame.K_k:
            return [cmd.DRIVER + "keyboard"]
        if k == pygame.K_g:
            return [cmd.DRIVER + "agent"]
        return [ev]

    def zoom_by(self, steps: int) -> None:
        self.zoom = min(max(self.zoom + steps, 0), len(ZOOMS) - 1)

    def draw(self, frame_prev: Frame | None, frame: Frame, alpha: float, risk, hud: dict) -> None:
        """Draw one display frame and show it."""
        self.render(frame_prev, frame, alpha, risk, hud)
        if self.window:
            pygame.display.flip()

    def render(self, frame_prev: Frame | None, frame: Frame, alpha: float, risk, hud: dict) -> pygame.Surface:
        """Draw into the screen surface without presenting it (benchmarks and tests use this)."""
        now = time.perf_counter()
        if self._last_draw is not None:
            self._frame_times = (self._frame_times + [now - self._last_draw])[-30:]
            self.fps = len(self._frame_times) / max(sum(self._frame_times), 1e-6)
        self._last_draw = now
        screen = self.screen
        w, h = self.size
        prev = frame_prev if frame_prev is not None else frame
        ego = _lerp_pose(prev.ego, frame.ego, alpha)
        ppm = ZOOMS[self.zoom]
        cx, cy = self._camera(ego, ppm)
        ox, oy = int(round(w / 2 - cx * ppm)), int(round(h * VIEW_CENTRE_Y + cy * ppm))
        to_px = lambda x, y: (x * ppm + ox, -y * ppm + oy)  # noqa: E731

        screen.fill(theme.BACKGROUND)
        if self.tiles is not None:
            self.tiles.blit(screen, self.zoom, ox, oy)
        self._draw_lights(screen, frame, to_px, ppm)
        self._draw_goal(screen, to_px, ppm)
        overlay = self.overlay and risk is not None
        if overlay and len(risk.path) >= 2:
            self._draw_path(screen, risk, to_px, ppm, frame, ego)
        self._draw_users(screen, prev, frame, alpha, ppm, ox, oy, risk.actor_risk if overlay else {})
        self._draw_ego(screen, frame.ego, ego, to_px, ppm)
        self._draw_event_actors(screen, prev, frame, alpha, hud, to_px, ppm)

        self.panels.draw_hud(screen, hud)
        self.panels.draw_status(screen, hud, self.fps if self.show_fps else None)
        if self.overlay:
            self.panels.draw_risk_card(screen, hud, risk)
            self.panels.draw_series(screen, hud)
        elif self.overlay_hint:
            tip = self.fonts.text("risk overlay off · O to show · F1 help", 13, theme.TEXT_DIM)
            screen.blit(tip, (hud_panels.MARGIN, h - hud_panels.MARGIN - tip.get_height()))
        if hud.get("timeline") is not None:
            self.panels.draw_timeline(screen, hud["timeline"], self.overlay)
        self._draw_banners(screen, hud)
        if self.show_help:
            self.panels.draw_help(screen, self.replay)
        return screen

    def screenshot(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        pygame.image.save(self.screen, str(path))
        return path

    def close(self) -> None:
        if self.window:
            pygame.display.quit()

    # -- scene ------------------------------------------------------------------------------------------------
    def _camera(self, ego, ppm: float) -> tuple[float, float]:
        """Follow the ego, looking ahead along its heading (smoothed so turns do not swing the view)."""
        x, y, hd = ego
        ahead = LOOK_AHEAD * self.size[1] / ppm
        tx, ty = ahead * math.cos(hd), ahead * math.sin(hd)
        lx, ly = self._look
        k = 0.12
        self._look = (lx + (tx - lx) * k, ly + (ty - ly) * k)
        return x + self._look[0], y + self._look[1]

    def _draw_lights(self, screen, frame: Frame, to_px, ppm: float) -> None:
        states = {lt.id: lt.state for lt in frame.lights}
        if self.road_map is not None:
            for sl in self.road_map.stop_lines:
                state = states.get(sl.light_id)
                if state is None:
                    continue
                w = max(2, int(0.6 * ppm))
                pygame.draw.line(screen, theme.LIGHT.get(state, theme.STOP_LINE), to_px(*sl.a), to_px(*sl.b), w)
        r = max(3, int(0.9 * ppm))
        for lt in frame.lights:
            px = to_px(lt.x, lt.y)
            pygame.draw.circle(screen, (10, 12, 14), px, r + 2)
            pygame.draw.circle(screen, theme.LIGHT.get(lt.state, theme.TEXT_DIM), px, r)

    def _draw_goal(self, screen, to_px, ppm: float) -> None:
        if self.road_map is None or self.road_map.goal is None:
            return
        gx, gy = to_px(*self.road_map.goal)
        r = max(6, int(2.2 * ppm))
        pygame.draw.circle(screen, theme.OK, (gx, gy), r, 3)
        pygame.draw.circle(screen, theme.OK, (gx, gy), max(2, r // 3))
        lab = self.fonts.text("goal", 13, theme.OK, True)
        screen.blit(lab, lab.get_rect(midbottom=(gx, gy - r - 2)))

    def _draw_path(self, screen, risk, to_px, ppm: float, frame: Frame, ego_pose) -> None:
        """The predicted ego path over m* decision steps, its ±1σ band (plus half the ego's width)."""
        # the path starts at the pose scored; shift it to where the ego is drawn now
        dx, dy = ego_pose[0] - risk.path[0][0], ego_pose[1] - risk.path[0][1]
        pts = [(x + dx, y + dy) for x, y in risk.path]
        half = 0.5 * frame.ego.width
        left, right = [], []
        for i, (x, y) in enumerate(pts):
            j0, j1 = max(i - 1, 0), min(i + 1, len(pts) - 1)
            tx, ty = pts[j1][0] - pts[j0][0], pts[j1][1] - pts[j0][1]
            n = math.hypot(tx, ty)
            nx, ny = (-ty / n, tx / n) if n > 1e-6 else (-math.sin(ego_pose[2]), math.cos(ego_pose[2]))
            s = half + (risk.path_sigma[i] if i < len(risk.path_sigma) else 0.0)
            left.append(to_px(x + nx * s, y + ny * s))
            right.append(to_px(x - nx * s, y - ny * s))
        poly = left + right[::-1]
        xs, ys = [p[0] for p in poly], [p[1] for p in poly]
        x0, y0 = int(min(xs)) - 2, int(min(ys)) - 2
        bw, bh = int(max(xs)) - x0 + 4, int(max(ys)) - y0 + 4
        if bw <= 0 or bh <= 0 or bw > 4 * self.size[0] or bh > 4 * self.size[1]:
            return
        colour = theme.risk_colour(risk.f)
        band = pygame.Surface((bw, bh), pygame.SRCALPHA)
        pygame.draw.polygon(band, (*colour, 70), [(px - x0, py - y0) for px, py in poly])
        screen.blit(band, (x0, y0))
        centre = [to_px(x, y) for x, y in pts]
        pygame.draw.lines(screen, colour, False, centre, max(2, int(0.25 * ppm)))
        end = centre[-1]
        pygame.draw.circle(screen, colour, end, max(3, int(0.5 * ppm)))

    def _draw_users(
        self, screen, prev: Frame, frame: Frame, alpha: float, ppm: float, ox: int, oy: int, actor_risk: dict
    ) -> None:
        """Every other road user at its interpolated pose; corners for all of them in one numpy pass."""
        actors = frame.actors
        if not actors:
            return
        prev_by_id = {a.id: a for a in prev.actors}
        poses = np.array([_lerp_pose(prev_by_id.get(a.id), a, alpha) for a in actors])
        px, py = poses[:, 0] * ppm + ox, -poses[:, 1] * ppm + oy
        w, h = self.size
        visible = (px > -60) & (px < w + 60) & (py > -60) & (py < h + 60)
        if not visible.any():
            return
        idx = np.flatnonzero(visible)
        poses = poses[idx]
        dims = np.array([(actors[i].length, actors[i].width) for i in idx])
        bodies = _boxes_px(poses, dims, ppm, ox, oy)
        glass = None
        if ppm >= 3:
            c, s_ = np.cos(poses[:, 2]), np.sin(poses[:, 2])
            centre = poses.copy()
            centre[:, 0] += 0.18 * dims[:, 0] * c
            centre[:, 1] += 0.18 * dims[:, 0] * s_
            glass = _boxes_px(centre, dims * (0.22, 0.8), ppm, ox, oy)
        for k, i in enumerate(idx):
            a = actors[i]
            share = actor_risk.get(a.id, 0.0)
            if a.kind == PEDESTRIAN:
                colour = theme.actor_colour(theme.PEDESTRIAN, share)
                r = max(3, int(0.45 * ppm))
                x, y, hd = poses[k]
                centre_px = (px[i], py[i])
                pygame.draw.circle(screen, colour, centre_px, r)
                tip = (centre_px[0] + 0.7 * ppm * math.cos(hd), centre_px[1] - 0.7 * ppm * math.sin(hd))
                pygame.draw.line(screen, colour, centre_px, tip, max(1, r // 2))
                if share >= 0.02:
                    pygame.draw.circle(screen, colour, centre_px, r + 4, 2)
                continue
            colour = theme.actor_colour(theme.VEHICLE, share)
            pygame.draw.polygon(screen, colour, bodies[k].tolist())
            if glass is not None:
                pygame.draw.polygon(screen, theme.VEHICLE_DARK, glass[k].tolist())
            if share >= 0.02:
                halo = _boxes_px(poses[k : k + 1], dims[k : k + 1] + 1.2, ppm, ox, oy)[0]
                pygame.draw.polygon(screen, colour, halo.tolist(), 2)

    def _draw_ego(self, screen, state, pose, to_px, ppm: float) -> None:
        x, y, hd = pose
        pts = [to_px(*p) for p in _box(x, y, hd, state.length, state.width)]
        pygame.draw.polygon(screen, theme.EGO, pts)
        pygame.draw.polygon(screen, theme.EGO_OUTLINE, pts, 2)
        if ppm >= 3:
            glass = _box(
                x + 0.18 * state.length * math.cos(hd),
                y + 0.18 * state.length * math.sin(hd),
                hd,
                0.22 * state.length,
                0.8 * state.width,
            )
            pygame.draw.polygon(screen, (30, 70, 120), [to_px(*p) for p in glass])
        if state.lane_change:
            side = 1 if state.lane_change > 0 else -1
            ax = x + side * -math.sin(hd) * (state.width / 2 + 1.2)
            ay = y + side * math.cos(hd) * (state.width / 2 + 1.2)
            pygame.draw.circle(screen, theme.WARN, to_px(ax, ay), max(3, int(0.5 * ppm)))

    def _draw_event_actors(self, screen, prev: Frame, frame: Frame, alpha: float, hud: dict, to_px, ppm: float):
        """A labelled ring around the road user a recent event names (the emergency's actor, a collision partner)."""
        by_id = {a.id: a for a in frame.actors}
        prev_by_id = {a.id: a for a in prev.actors}
        for ev in hud.get("recent_events", ()):
            a = by_id.get(ev.get("actor_id"))
            if a is None:
                continue
            x, y, _ = _lerp_pose(prev_by_id.get(a.id), a, alpha)
            col = theme.EVENT_COLOUR.get(ev["kind"], theme.WARN)
            cx, cy = to_px(x, y)
            r = max(10, int(0.75 * max(a.length, 2.0) * ppm))
            pygame.draw.circle(screen, col, (cx, cy), r, 2)
            label = theme.EVENT_LABEL.get(ev["kind"], ev["kind"])
            if ev.get("detail"):
                label = f"{label}: {ev['detail'].replace('_', '-')}"
            txt = self.fonts.text(label, 13, col, True)
            box = txt.get_rect(midbottom=(cx, cy - r - 5)).inflate(12, 6)
            hud_panels.card(screen, box)
            screen.blit(txt, txt.get_rect(center=box.center))

    def _draw_banners(self, screen, hud: dict) -> None:
        if hud.get("status_message"):
            self.panels.draw_banner(screen, "Driver not ready - paused", [hud["status_message"]], theme.DANGER)
        elif hud.get("outcome"):
            outcome = hud["outcome"]
            title = {"collision": "Collision", "goal": "Goal reached", "time limit": "Time limit"}.get(outcome, outcome)
            colour = {"collision": theme.DANGER, "goal": theme.OK}.get(outcome, theme.WARN)
            lines = [
                f"cost {hud.get('cost', 0.0):.0f}"
                if "return" not in hud
                else f"return {hud['return']:+.1f} · cost {hud.get('cost', 0.0):.0f}"
            ]
            if hud.get("mode") == "agent" and not hud.get("timeline"):
                lines.append("next seed in a moment · R same seed · N next seed")
            elif not hud.get("timeline"):
                lines.append("R restart this seed · N next seed")
            self.panels.draw_banner(screen, title, lines, colour)


def _lerp_pose(a, b, alpha: float) -> tuple[float, float, float]:
    """Pose between two states of the same road user (heading by the short way round)."""
    if a is None:
        return b.x, b.y, b.heading
    dh = (b.heading - a.heading + math.pi) % (2 * math.pi) - math.pi
    return a.x + (b.x - a.x) * alpha, a.y + (b.y - a.y) * alpha, a.heading + dh * alpha


# corners of a unit box (half-length 1, half-width 1), slightly pointed at the front, in drawing order
_UNIT_BOX = np.array([(0.86, -1.0), (1.0, -0.82), (1.0, 0.82), (0.86, 1.0), (-1.0, 1.0), (-1.0, -1.0)])


def _boxes_px(poses: np.ndarray, dims: np.ndarray, ppm: float, ox: int, oy: int) -> np.ndarray:
    """Screen corners [N, 6, 2] of N oriented boxes: poses [N, 3] (x, y, heading), dims [N, 2] (length, width)."""
    c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    lx = _UNIT_BOX[None, :, 0] * dims[:, 0:1] / 2
    ly = _UNIT_BOX[None, :, 1] * dims[:, 1:2] / 2
    wx = poses[:, 0:1] + c * lx - s * ly
    wy = poses[:, 1:2] + s * lx + c * ly
    return np.stack([wx * ppm + ox, -wy * ppm + oy], axis=-1)


def _box(x: float, y: float, hd: float, length: float, width: float):
    """Corners of an oriented rectangle centred on (x, y), slightly pointed at the front."""
    c, s = math.cos(hd), math.sin(hd)
    hl, hw = length / 2, width / 2
    corners = ((hl, hw * 0.82), (hl * 1.0, -hw * 0.82), (hl * 0.86, -hw), (-hl, -hw), (-hl, hw), (hl * 0.86, hw))
    order = (2, 1, 0, 5, 4, 3)
    return [(x + c * corners[k][0] - s * corners[k][1], y + s * corners[k][0] + c * corners[k][1]) for k in order]
