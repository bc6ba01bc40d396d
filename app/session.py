"""One driving session: a scenario's backend driven step by step by a driver, scored, recorded and shown.

The session steps the backend one simulation step (dt = 0.1 s) at a time, so a human's input applies every
step while agent-type drivers re-decide once per decision interval (they hold their action themselves,
drivers/base.py). Each step it builds the observation (gtr2l.scenarios.observation) and, at the end of each
decision interval, the paper's reward and cost through the same `close_interval` that DrivingEnv uses.

`run()` paces the simulation in real time and draws at the display rate, handing each view the last two
Frames and the fraction of a step elapsed since the newer one (`alpha`) so motion is interpolated.
`run(realtime=False)` steps as fast as possible without views (the headless mode). Views turn input into
command strings (below) plus raw events for the driver; the session handles the commands: pause, restart with
the same or next seed, switch scenario or driver. A driver whose status is not ok (a device unplugged) pauses
the simulation with its message on screen until it recovers or the keyboard takes over (K).

Modes: "agent" (an agent drives; the RiskMonitor scores its action) and "human" (a person drives; the
RiskMonitor also asks the agent for its own suggestion -- the shadow -- and scores both). Replay of a recording
runs through the same views from app/replay.py.
"""

from __future__ import annotations

import time
import traceback
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol, Sequence

import numpy as np

from gtr2l.errors import UserError
from gtr2l.scenarios.env import action_to_control, close_interval, new_episode_flags
from gtr2l.scenarios.frame import Event, Frame, RoadMap
from gtr2l.scenarios.observation import build_observation
from gtr2l.scenarios.spec import ScenarioSpec

# Commands a view may return from handle_events() (besides raw events, which go to the driver).
QUIT = "quit"
PAUSE = "pause"  # toggle
RESTART = "restart"  # same seed
NEXT_SEED = "next-seed"
SCENARIO = "scenario:"  # + scenario name, or paper index 1..6
DRIVER = "driver:"  # + driver name, or "next"
SEED = "seed:"  # + an integer: restart with this seed (the browser view's seed field)

RECENT_EVENT_SECONDS = 4.0  # how long the view marks the road user an event names (an emergency's actor)
AUTO_NEXT_AFTER = 3.0  # seconds an agent session shows an episode's outcome before the next seed


class View(Protocol):
    def set_map(self, road_map: RoadMap, spec: ScenarioSpec | None) -> None: ...

    def draw(self, frame_prev: Frame, frame: Frame, alpha: float, risk, hud: dict) -> None: ...

    def handle_events(self) -> list: ...

    def close(self) -> None: ...


class SessionSetup(Protocol):
    """Builds what a session needs when the user switches scenario or driver (app/session_setup.py implements it)."""

    driver_names: Sequence[str]  # the order Tab cycles through

    def make_driver(self, name: str, spec: ScenarioSpec): ...

    def make_risk_monitor(self, spec: ScenarioSpec): ...  # -> RiskMonitor | None

    def notice(self, spec: ScenarioSpec, driver) -> str: ...  # persistent on-screen note ("" for none)

    def resolve_scenario(self, key: str) -> ScenarioSpec: ...


# (spec, flow, seed, driver name, road map) -> a Recorder (app/recorder/) or None
RecorderFactory = Callable[[ScenarioSpec, str, int, str, RoadMap], Any]


@dataclass
class EpisodeStats:
    """What the HUD and the log report about the episode so far."""

    ret: float = 0.0  # sum of r~ over decision intervals
    cost: float = 0.0
    outcome: str = ""  # "" while running; "collision" | "goal" | "time limit"
    flags: dict[str, bool] = field(default_factory=new_episode_flags)


class Session:
    """A live session; see the module docstring."""

    def __init__(
        self,
        spec: ScenarioSpec,
        flow: str | None = None,
        seed: int = 0,
        driver=None,
        views: Sequence[View] = (),
        recorder: RecorderFactory | None = None,
        risk_monitor=None,
        *,
        backend=None,
        setup: SessionSetup | None = None,
        auto_next: float | None = None,
        notice: str = "",
        fps: float = 60.0,
    ):
        self.spec = spec
        self.flow = spec.flows[0] if flow is None else str(flow)
        self.seed = int(seed)
        self.setup = setup
        if driver is None:
            assert setup is not None, "a Session needs a driver, or a setup to make one"
            driver = setup.make_driver(setup.driver_names[0], spec)
        self.driver = driver
        self.driver_choice = self.driver.name  # what the user asked for (the agent may fall back to IDM)
        self.flash_message, self._flash_until = "", 0.0
        self._driver_ok = True
        self.views = list(views)
        self.recorder_factory = recorder
        self.risk_monitor = risk_monitor
        self.backend = backend if backend is not None else spec.make_backend(flow=self.flow, **spec.options)
        self.auto_next = auto_next
        self.notice = notice
        self.fps = fps
        self.recorder = None
        self.recording_paths: list = []
        self.paused = False
        self.quit = False
        self.sim_seconds = 0.0  # simulated time over all episodes of this session
        self.sync_risk = False  # score risk on the stepping thread (headless), not the worker
        self.frame: Frame  # (both set by reset(), below)
        self.prev_frame: Frame
        self._new_backend = backend is None
        self.reset(self.seed)

    # -- episode control --------------------------------------------------------------------------------
    @property
    def mode(self) -> str:
        return "human" if getattr(self.driver, "human", False) else "agent"

    @property
    def steps_per_decision(self) -> int:
        return max(1, round(self.spec.decision_interval / self.backend.dt))

    def reset(self, seed: int) -> Frame:
        """Start an episode with this seed (same seed, same traffic); opens a new recording."""
        self._close_recorder()
        self.seed = int(seed)
        self.frame = self.backend.reset(self.seed)
        self.prev_frame = self.frame
        self.road_map = self.backend.road_map()
        if hasattr(self.driver, "road_map"):  # a driver that reads the map (the reference driver) gets it first
            self.driver.road_map = self.road_map
        self.driver.reset(self.spec)
        self.episode = EpisodeStats(flags=new_episode_flags())
        self._interval_events: list[Event] = []
        self.risk = None
        self.risk_history: list[tuple[float, float]] = []  # (t, f) per scored decision step
        self.event_marks: list[tuple[float, str]] = []
        self.event_log: list[tuple[float, Event]] = []
        self.last_action = np.zeros(self.spec.act_dim, dtype=np.float32)
        self._done_at: float | None = None
        if self.risk_monitor is not None:
            self.risk_monitor.clear()
        for view in self.views:
            view.set_map(self.road_map, self.spec)
        if self.recorder_factory is not None:
            self.recorder = self.recorder_factory(self.spec, self.flow, self.seed, self.driver.name, self.road_map)
            if self.recorder is not None:
                self.recording_paths.append(getattr(self.recorder, "path", None))
                self.recorder.write_frame(self.frame)
        return self.frame

    def restart(self, next_seed: bool = False) -> Frame:
        return self.reset(self.seed + 1 if next_seed else self.seed)

    def switch_scenario(self, spec: ScenarioSpec, flow: str | None = None) -> None:
        """Close this scenario's simulator (libsumo hosts one per process) and start `spec` with the same driver kind.

        If `spec` cannot start (its backend fails), the message is shown and the previous scenario comes back.
        """
        old_spec, old_flow = self.spec, self.flow
        self._close_recorder()
        self.backend.close()
        new_flow = spec.flows[0] if flow is None or str(flow) not in spec.flows else str(flow)
        try:
            self.backend = spec.make_backend(flow=new_flow, **spec.options)
            self.backend.reset(self.seed)
        except Exception as err:  # a scenario that cannot start must not end the session
            traceback.print_exc()
            self.flash(f"could not start {spec.name}: {err}")
            try:
                self.backend.close()
            except Exception:
                pass
            self.backend = old_spec.make_backend(flow=old_flow, **old_spec.options)
            self.reset(self.seed)
            return
        self.spec, self.flow = spec, new_flow
        if self.risk_monitor is not None:
            self.risk_monitor.close()
            self.risk_monitor = None
        if self.setup is not None:
            self.driver.close()
            try:
                self.driver = self.setup.make_driver(self.driver_choice, spec)
            except UserError as err:
                self.flash(str(err))
                self.driver_choice = "keyboard" if self.driver.human else "idm"
                self.driver = self.setup.make_driver(self.driver_choice, spec)
            self.risk_monitor = self.setup.make_risk_monitor(spec)
            self.notice = self.setup.notice(spec, self.driver)
        self.reset(self.seed)

    def switch_driver(self, name: str) -> None:
        """Hand the ego to another driver mid-episode (the recording goes on; actions name their driver)."""
        if self.setup is None or name == self.driver.name:
            return
        names = list(self.setup.driver_names)
        if name == "next":
            i = names.index(self.driver_choice) if self.driver_choice in names else -1
            candidates = [names[(i + k) % len(names)] for k in range(1, len(names))]
        else:
            candidates = [name]
        new = None
        for cand in candidates:
            try:
                new = self.setup.make_driver(cand, self.spec)
                name = cand
                break
            except UserError as err:  # e.g. no wheel plugged in: say so, try the next one
                self.flash(str(err))
        if new is None:
            return
        new.reset(self.spec)
        self.driver.close()
        self.driver = new
        self.driver_choice = name
        self.notice = self.setup.notice(self.spec, new)
        self._record_event("driver_switch", name)

    def flash(self, message: str, seconds: float = 5.0) -> None:
        """Show a short message on screen (a failed driver switch, ...)."""
        self.flash_message, self._flash_until = message, time.monotonic() + seconds

    # -- one simulation step -----------------------------------------------------------------------------
    def driver_ready(self) -> bool:
        """Whether the driver can drive now; a change (device lost / back) goes into the recording."""
        status = self.driver.status()
        if status.ok != self._driver_ok:
            self._driver_ok = status.ok
            self._record_event("device_back" if status.ok else "device_lost", status.message)
        return status.ok

    def _record_event(self, kind: str, detail: str = "") -> None:
        if self.recorder is not None:
            self.recorder.write_event(self.frame.time, {"kind": kind, "detail": detail, "time": self.frame.time})

    def step(self) -> Frame:
        """Advance one simulation step with the driver's action; score and record it."""
        frame = self.frame
        obs = build_observation(frame, self.spec)
        decision = frame.step % self.steps_per_decision == 0
        out = self.driver.act(frame, obs)
        action = np.clip(np.asarray(out.action, dtype=np.float32).reshape(-1), -1.0, 1.0)
        if decision and self.risk_monitor is not None:
            self._score(frame, obs, action)
        new = self.backend.step(action_to_control(action, self.spec))
        self.prev_frame, self.frame = frame, new
        self.last_action = action
        self.sim_seconds += self.backend.dt
        rec = self.recorder
        if rec is not None:
            rec.write_frame(new)
            rec.write_action(new.time, [float(v) for v in action], self.driver.name)  # exact, for re-simulation
            if out.raw:
                rec.write_input(new.time, out.raw)
        for ev in new.events:
            self.event_marks.append((new.time, ev.kind))
            self.event_log.append((new.time, ev))
            if rec is not None:
                rec.write_event(
                    new.time, {"kind": ev.kind, "detail": ev.detail, "actor_id": ev.actor_id, "time": new.time}
                )
        self._interval_events.extend(new.events)
        ends = new.collided or new.reached_goal or new.time >= self.spec.time_limit - 1e-9
        if new.step % self.steps_per_decision == 0 or ends:
            res = close_interval(new, self._interval_events, self.spec, self.episode.flags)
            self._interval_events = []
            self.episode.ret += res.outcome.reward
            self.episode.cost += res.outcome.cost
            if res.terminated or res.truncated:
                self.episode.outcome = "collision" if res.collision else ("goal" if res.goal else "time limit")
        self._poll_risk()
        return new

    @property
    def done(self) -> bool:
        return bool(self.episode.outcome)

    def _score(self, frame: Frame, obs: np.ndarray, action: np.ndarray) -> None:
        shadow = self.mode == "human"
        if self.sync_risk:
            self._take_risk(self.risk_monitor.compute(frame, obs, action, shadow))
        else:
            self.risk_monitor.submit(frame, obs, action, shadow)

    def _poll_risk(self) -> None:
        if self.risk_monitor is None or self.sync_risk:
            return
        risk = self.risk_monitor.latest()
        if risk is not None and risk is not self.risk and (self.risk is None or risk.time >= self.risk.time):
            self._take_risk(risk)

    def _take_risk(self, risk) -> None:
        self.risk = risk
        self.risk_history.append((risk.time, risk.f))
        if self.recorder is not None:
            self.recorder.write_risk(risk.time, risk)

    # -- the loops -----------------------------------------------------------------------------------------
    def handle(self, item) -> None:
        """Apply one command from a view, or pass a raw input event to the driver."""
        if not isinstance(item, str):
            self.driver.handle_event(item)
            return
        if item == QUIT:
            self.quit = True
        elif item == PAUSE:
            self.paused = not self.paused
            self._record_event("pause" if self.paused else "resume")
        elif item == RESTART:
            self.restart(next_seed=False)
        elif item == NEXT_SEED:
            self.restart(next_seed=True)
        elif item.startswith(SCENARIO) and self.setup is not None:
            spec = self.setup.resolve_scenario(item[len(SCENARIO) :])
            if spec.name != self.spec.name:
                self.switch_scenario(spec, self.flow)
        elif item.startswith(DRIVER):
            self.switch_driver(item[len(DRIVER) :])
        elif item.startswith(SEED) and item[len(SEED) :].isdigit():
            self.reset(int(item[len(SEED) :]))

    def run_headless(self, seconds: float) -> None:
        """Step as fast as possible for `seconds` of simulated time, starting the next seed after each episode."""
        self.sync_risk = True
        while self.sim_seconds < seconds - 1e-9 and not self.quit:
            if self.done:
                self.restart(next_seed=True)
            self.step()
        self._close_recorder()

    def run(self, seconds: float | None = None, on_frame: Callable[["Session"], None] | None = None) -> None:
        """Real-time loop: simulate at 1/dt Hz, draw every view at up to `fps`, until quit (or `seconds` simulated).

        `on_frame` is called after each drawn frame (used by scripted screenshots and tests).
        """
        dt = self.backend.dt
        acc = 0.0
        last = time.perf_counter()
        frame_period = 1.0 / self.fps
        try:
            while not self.quit and (seconds is None or self.sim_seconds < seconds - 1e-9):
                for view in self.views:
                    for item in view.handle_events():
                        self.handle(item)
                now = time.perf_counter()
                elapsed, last = now - last, now
                running = not self.paused and not self.done and self.driver_ready()
                if running:
                    acc = min(acc + elapsed, 5 * dt)  # never try to catch up more than half a second
                    while acc >= dt and not self.done:
                        self.step()
                        acc -= dt
                else:
                    acc = 0.0
                    self._poll_risk()
                if self.done and self.auto_next is not None and self.mode == "agent":
                    self._done_at = self._done_at or now
                    if now - self._done_at >= self.auto_next:
                        self.restart(next_seed=True)
                alpha = min(acc / dt, 1.0) if running else 1.0
                hud = self.hud()
                for view in self.views:
                    view.draw(self.prev_frame, self.frame, alpha, self.risk, hud)
                if on_frame is not None:
                    on_frame(self)
                if self.recorder is not None:
                    self.recorder.idle()  # the recording's encoding, out of the steps (before the loop sleeps)
                spare = frame_period - (time.perf_counter() - now)
                if spare > 0:
                    time.sleep(spare)
        finally:
            self._close_recorder()

    def close(self) -> None:
        self._close_recorder()
        if self.risk_monitor is not None:
            self.risk_monitor.close()
        self.driver.close()
        self.backend.close()
        for view in self.views:
            view.close()

    def _close_recorder(self) -> None:
        if self.recorder is not None:
            self.recorder.close()
            self.recorder = None

    # -- what the views show -------------------------------------------------------------------------------
    def hud(self) -> dict[str, Any]:
        f, spec = self.frame, self.spec
        light = f.next_light()
        status = self.driver.status()
        return {
            "scenario": spec.name,
            "paper_index": spec.paper_index,
            "description": spec.description,
            "flow": self.flow,
            "seed": self.seed,
            "driver": self.driver.name,
            "mode": self.mode,
            "time": f.time,
            "time_limit": spec.time_limit,
            "speed": f.ego.speed,
            "accel": f.ego.accel,
            "lane_change": f.ego.lane_change,
            "lane_index": f.ego.lane_index,
            "has_lane_change": spec.lane_change,
            "goal_distance": f.goal_distance,
            "light": None if light is None else {"id": light.id, "state": light.state, "distance": light.distance},
            "recording": None if self.recorder is None else str(getattr(self.recorder, "path", "")),
            "paused": self.paused,
            "status_message": "" if status.ok else status.message,
            "notice": self.notice,
            "flash": self.flash_message if time.monotonic() < self._flash_until else "",
            "outcome": self.episode.outcome,
            "return": self.episode.ret,
            "cost": self.episode.cost,
            "action": [float(v) for v in self.last_action],
            "a_max": spec.a_max,
            "risk_available": self.risk_monitor is not None,
            "f0": _agent_f0(self.risk_monitor),
            "risk_history": self.risk_history,
            "event_marks": self.event_marks,
            "recent_events": [
                {"time": t, "kind": e.kind, "detail": e.detail, "actor_id": e.actor_id}
                for t, e in self.event_log
                if f.time - t <= RECENT_EVENT_SECONDS
            ],
            "decision_interval": spec.decision_interval,
        }


def _agent_f0(monitor) -> float | None:
    """The risk threshold f0 the monitor's agent was trained with (its checkpoint's config); None without one."""
    return getattr(getattr(getattr(monitor, "agent", None), "config", None), "f0", None)
