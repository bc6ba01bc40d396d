"""The SUMO backend (libsumo): Scenarios 1-5 behind the backend-neutral Frame.

Each episode starts libsumo with the episode's seed, lets background traffic run for `layout.warmup` seconds,
then inserts the ego on its route. The ego is driven by acceleration (its speed integrated here and set with
all of SUMO's safety checks off, speed mode 32) and, where the scenario has them, lane changes that SUMO
executes without checking the gaps (lane-change mode 0), so collisions and red-light running are possible and
are the driver's fault. Background traffic is SUMO's stochastic drivers.

Events each step: collisions (collisions.py: SUMO's own and geometric overlaps, or the paper's rule under
`collision="paper"`); a red-light violation when the ego's front crosses the stop line of its signalised lane
while its signal is red (lights.py); the goal when the ego's centre reaches the goal point on its route (Frame
distances are from the ego's centre).

This module is the simulation's lifecycle and the step loop; the parts it drives:
- ego.py: the ego's reading each step (`EgoReading`), its route coordinate and lane changes;
- collisions.py: collision detection, and the bounds on SUMO's motion that let it skip far road users;
- lights.py: the signals on the route;
- frames.py: the road users around the ego and the Frame;
- native.py: the libsumo functions it calls, and the one place that uses libsumo's private internals.
DrivingEnv runs each decision interval as one `advance` call, which builds a Frame only for its last step. The
parts read less than everything each step (the ego's lane, far road users, far signals) where that cannot
change a Frame or an event; `SumoBackend(..., reference=True)` reads everything every step, and
tests/test_sumo_backend.py checks both give the same Frames and events on every scenario.
"""

from __future__ import annotations

import dataclasses
import shutil
import tempfile
import weakref
from pathlib import Path

import numpy as np

from gtr2l.errors import UserError
from gtr2l.scenarios.frame import COLLISION, GOAL, Control, Event, Frame, RoadMap
from gtr2l.scenarios.sumo.binaries import load_libsumo
from gtr2l.scenarios.sumo.collisions import (
    COLLISION_MODELS,
    PAPER_CHECK_STEPS,
    CollisionChecks,
    CollisionWatch,
    MotionBounds,
    VehicleSizes,
    declared_bounds,
    paper_rule_hit,
)
from gtr2l.scenarios.sumo.demand import EGO_ID, EGO_ROUTE_ID, route_xml
from gtr2l.scenarios.sumo.ego import (
    EGO_LENGTH,
    EGO_WIDTH,
    LANE_CHANGE_MODE_NONE,
    SPEED_MODE_NO_CHECKS,
    EgoReading,
    EgoTracker,
)
from gtr2l.scenarios.sumo.frames import Surroundings, build_frame, frozen_instance
from gtr2l.scenarios.sumo.layouts import LAYOUTS, SumoLayout
from gtr2l.scenarios.sumo.lights import RouteLights, light_watch, randomise_lights
from gtr2l.scenarios.sumo.native import LibsumoCalls
from gtr2l.scenarios.sumo.netbuild import build_net
from gtr2l.scenarios.sumo.roadmap import build_road_map, load_net, route_geometry
from gtr2l.scenarios.sumo.simulation import DT, SUMO_OPTIONS, sumo_errors

__all__ = [
    "COLLISION_MODELS",
    "DT",
    "EGO_LENGTH",
    "EGO_WIDTH",
    "LANE_CHANGE_MODE_NONE",
    "PAPER_CHECK_STEPS",
    "SPEED_MODE_NO_CHECKS",
    "SumoBackend",
    "SumoCrashError",
    "frozen_instance",
    "light_watch",
    "paper_rule_hit",
]

INSERT_WAIT = 4.0  # s the ego waits for its start position (under --max-depart-delay 5) before trying elsewhere
INSERT_ATTEMPTS = 8
OPTIONS = ("warmup", "collision", "rate", "reference")


class SumoCrashError(UserError, RuntimeError):
    """libsumo failed mid-episode (or the simulation was closed under us); `reset()` starts a fresh one."""


_owner: "SumoBackend | None" = None  # the backend whose simulation libsumo hosts now (one per process)


class SumoBackend:
    """Scenario `scenario` ("left-turn", "crossing", "two-signals", "composite", "ped-left-turn") on SUMO.

    Options: `warmup` (s of traffic before the ego enters), `collision` ("physical" or "paper"), `rate` (veh/s
    per approach instead of the flow option's), `reference` (read everything every step: the plain path the
    tests compare the default one with; same Frames and events, slower)."""

    dt = DT
    partial_frames = True  # step(control, observe=False) may leave out road users far from the ego

    def __init__(self, scenario: str, flow: str = "1", **options):
        if scenario not in LAYOUTS:
            raise UserError(f"unknown SUMO scenario {scenario!r}; choose one of: {', '.join(LAYOUTS)}")
        layout = LAYOUTS[scenario]
        flow = str(flow)
        if flow not in layout.flows:
            raise UserError(
                f"unknown flow {flow!r} for scenario {scenario!r}; choose one of: {', '.join(layout.flows)}"
            )
        unknown = set(options) - set(OPTIONS)
        if unknown:
            raise UserError(
                f"unknown option(s) {', '.join(sorted(unknown))} for the SUMO backend; valid: {', '.join(OPTIONS)}"
            )
        self.collision = str(options.get("collision", "physical"))
        if self.collision not in COLLISION_MODELS:
            raise UserError(f"unknown collision model {self.collision!r}; choose one of: {', '.join(COLLISION_MODELS)}")
        if options.get("rate") is not None:  # vehicles per second per approach instead of the flow option's
            if flow not in dict(layout.flow_rates) or not 0.0 < float(options["rate"]) <= 1.0:
                raise UserError(
                    f"rate= needs a probability in (0, 1] and a flow of {', '.join(dict(layout.flow_rates))}"
                )
            rates = {**dict(layout.flow_rates), flow: float(options["rate"])}
            layout = dataclasses.replace(layout, flow_rates=tuple(rates.items()))
        self.layout: SumoLayout = layout
        self.flow = flow
        self.warmup = float(options.get("warmup", layout.warmup))
        self.reference = bool(options.get("reference", False))
        self._sumo = load_libsumo()
        junction_type = "unregulated" if self.collision == "paper" else None
        self.net_path: Path = build_net(layout.name, layout.netconvert_options, junction_type=junction_type)
        self._net = load_net(self.net_path)
        self.route = route_geometry(self._net, layout)
        self._road_map: RoadMap | None = None
        self._workdir = Path(tempfile.mkdtemp(prefix=f"gtr2l-{layout.name}-"))
        self._cleanup = weakref.finalize(self, shutil.rmtree, self._workdir, True)
        self._running = False
        self._taken_over = False  # set when another SumoBackend of this process replaced our simulation
        # The parts, bound to libsumo once; each is started afresh by reset().
        sumo, reference = self._sumo, self.reference
        self.calls = LibsumoCalls.of(sumo)
        self.ego = EgoTracker(sumo, self.calls, self.route, reference)
        self.lights = RouteLights(self.route, self.calls.light_state, reference)
        self._sizes = VehicleSizes(sumo)
        walkers = bool(layout.walkers)
        surroundings = self.surroundings = Surroundings(sumo, self.calls, self._sizes, walkers, reference)
        # (a lambda over the part, not over self: the backend stays out of reference cycles, so its finalizer
        # removes its work folder as soon as it is dropped)
        watch = CollisionWatch(sumo, self.calls, self._sizes, lambda ego, step: surroundings.list(ego, step), walkers)
        surroundings.watch = watch
        self.collisions = CollisionChecks(sumo, self.calls, self.collision, watch, self._sizes, reference)

    # -- Backend protocol ----------------------------------------------------------------------------------
    def reset(self, seed: int) -> Frame:
        """Start a fresh simulation for this seed, run the warm-up, insert the ego; the first Frame."""
        self.launch(int(seed))
        v = self._sumo.vehicle
        v.setSpeedMode(EGO_ID, SPEED_MODE_NO_CHECKS)
        v.setLaneChangeMode(EGO_ID, LANE_CHANGE_MODE_NONE)
        self._step = 0
        self._sizes.start()
        self.collisions.watch.start(declared_bounds(self._sumo, self.layout))
        self.surroundings.start()
        self.lights.start()
        ego = self.ego.start()
        return self._frame(ego, self._track(ego), (), observe=True)

    @property
    def motion_bounds(self) -> MotionBounds:
        """How far SUMO can move this scenario's road users (collisions.MotionBounds; known after a reset)."""
        bounds = self.collisions.watch.bounds
        assert bounds is not None, "the motion bounds are known after a reset"
        return bounds

    def step(self, control: Control, observe: bool = True) -> Frame:
        """Apply the ego control for one simulation step. With observe=False the Frame lists no road users
        (unless an event happened): for steps whose Frames are read only for their events."""
        return self.advance(control, 1, observe)[0]

    def advance(self, control: Control, steps: int, observe: bool = True) -> tuple[Frame, tuple[Event, ...]]:
        """Hold `control` for `steps` simulation steps, or until one with a collision or the goal: the Frame of
        the last of them (listing road users if `observe` or if it had an event) and the events of them all, in
        order. DrivingEnv runs a decision interval as one call, so the steps before the last build no Frame."""
        if not self._running:
            raise SumoCrashError(self._not_running_reason())
        accel = float(control.accel)
        lane_change = int(np.sign(control.lane_change)) if control.lane_change and self.layout.lane_change else 0
        events: list[Event] = []
        walkers = bool(self.layout.walkers)
        set_speed, simulation_step = self.calls.set_speed, self.calls.simulation_step
        ego_state, persons_departed = self.ego, self.surroundings.persons_departed
        try:
            last = steps - 1
            for k in range(steps):
                target = ego_state.speed + accel * DT
                target = ego_state.commanded_speed = target if target > 0.0 else 0.0  # max(0.0, target), NaN too
                set_speed(EGO_ID, target)
                if lane_change:
                    ego_state.request_lane_change(lane_change, self._step)
                simulation_step()
                self._step += 1
                if walkers:
                    persons_departed()
                ego = ego_state.read(self._step, accel, lane=k == last or ego_state.lane_change != 0)
                new = self._events(ego)
                prev_speed = self._track(ego)
                if new:
                    events += new
                    if any(e.kind == COLLISION or e.kind == GOAL for e in new):
                        break
            ego_state.read_lane_if_stale(self._step)
            frame = self._frame(ego, prev_speed, new, observe or bool(new))
        except sumo_errors(self._sumo) as err:
            self._abandon()
            if ego_state.goal_reached:  # the ego drove on past its goal to the end of its route and left
                raise SumoCrashError(
                    "this episode is over (the ego passed its goal and left the road); call reset() to start a new one"
                ) from err
            raise SumoCrashError(
                f"SUMO failed at t={self._step * DT:.1f}s of the {self.layout.name!r} episode "
                f"({err}); call reset() to start a new episode"
            ) from err
        return frame, tuple(events)

    def road_map(self) -> RoadMap:
        if self._road_map is None:
            self._road_map = build_road_map(self._net, self.layout, self.route)
        return self._road_map

    def close(self) -> None:
        global _owner
        if _owner is self:
            self._close_simulation()
            _owner = None
        self._running = False
        self._cleanup()

    # -- one step --------------------------------------------------------------------------------------------
    def _events(self, ego: EgoReading) -> tuple[Event, ...]:
        """This step's events: collisions, red-light violations (of the front's move since the last step), goal."""
        events = self.collisions.events(ego, self._step)
        tracker = self.ego
        if self.route.stops:
            events += self.lights.violations(tracker.s_prev, tracker.s, tracker.last)
        if not tracker.goal_reached and tracker.s - EGO_LENGTH / 2 >= self.route.goal_s:
            tracker.goal_reached = True
            events.append(Event(GOAL))
        return tuple(events) if events else ()

    def _track(self, ego: EgoReading) -> float:
        """Per-step bookkeeping after the events: the signals the ego may cross next step (the red-light check
        of the next step reads them), then the ego's. Returns the previous step's speed."""
        self.lights.watch(self._step, self.ego.s, ego)
        return self.ego.moved_to(ego, self._step)

    def _frame(self, ego: EgoReading, prev_speed: float, events: tuple[Event, ...], observe: bool) -> Frame:
        """The Frame of this step (after `_track`), listing the road users in range if `observe`."""
        tracker = self.ego
        centre = tracker.s - EGO_LENGTH / 2  # distances in the Frame are from the ego's centre, like its x, y
        lights = self.lights.for_frame(self._step, ego, centre)
        actors = tuple(self.surroundings.list(ego, self._step)) if observe else ()
        return build_frame(
            self._step,
            ego,
            tracker.speed,
            prev_speed,
            tracker.lane_change,
            tracker.s - tracker.s_start,
            max(self.route.goal_s - centre, 0.0),
            actors,
            lights,
            events,
        )

    # -- simulation lifecycle ------------------------------------------------------------------------------
    def sumo_command(self, seed: int, route_file: Path) -> list[str]:
        return ["sumo", "-n", str(self.net_path), "-r", str(route_file), "--seed", str(seed), *SUMO_OPTIONS]

    def launch(self, seed: int) -> None:
        """Start libsumo for this seed (closing whatever simulation the process hosts), set the lights' phases,
        run the warm-up and insert the ego. Public so benchmarks can step the same episode raw."""
        global _owner
        if _owner is not None and _owner is not self:
            _owner._running = False
            _owner._taken_over = True
        self._close_simulation()
        _owner = self
        self._running = False
        self._taken_over = False
        route_file = self._workdir / "episode.rou.xml"
        route_file.write_text(route_xml(self.layout, self.flow, seed))
        sumo = self._sumo
        try:
            sumo.start(self.sumo_command(seed, route_file))
            if self.layout.random_light_phase:
                randomise_lights(sumo, seed)
            for _ in range(round(self.warmup / DT)):
                sumo.simulationStep()
            self._insert_ego(seed)
        except sumo_errors(sumo) as err:
            self._close_simulation()
            raise SumoCrashError(f"SUMO failed to start the {self.layout.name!r} episode (seed {seed}): {err}") from err
        self._running = True

    def _insert_ego(self, seed: int) -> None:
        """Insert the ego at its start; while traffic blocks that, retry every INSERT_WAIT seconds, first at the
        same spot at the highest safe speed, then at any free spot of its start lane (deterministic, like the
        rest of the episode). The waits stay under --max-depart-delay, which would drop the pending ego."""
        sumo, lay = self._sumo, self.layout
        pos, speed = f"{lay.ego_depart_pos:g}", f"{lay.ego_depart_speed:g}"
        for attempt in range(INSERT_ATTEMPTS):
            if EGO_ID in sumo.simulation.getPendingVehicles():
                sumo.vehicle.remove(EGO_ID)
            sumo.vehicle.add(
                EGO_ID,
                EGO_ROUTE_ID,
                typeID="ego",
                depart="now",
                departLane=str(lay.ego_lane),
                departPos=pos,
                departSpeed=speed,
            )
            for _ in range(round(INSERT_WAIT / DT)):
                sumo.simulationStep()
                if EGO_ID in sumo.vehicle.getIDList():
                    return
            pos, speed = (pos, "max") if attempt == 0 else ("free", "max")
        raise SumoCrashError(
            f"the ego could not enter {lay.name!r} (its start lane stayed blocked for "
            f"{INSERT_ATTEMPTS * INSERT_WAIT:.0f}s, seed {seed})"
        )

    def _close_simulation(self) -> None:
        try:
            self._sumo.close()
        except sumo_errors(self._sumo):
            pass  # nothing was running

    def _abandon(self) -> None:
        global _owner
        self._running = False
        self._close_simulation()
        if _owner is self:
            _owner = None

    def _not_running_reason(self) -> str:
        if self._taken_over:
            return (
                "this episode's simulation was replaced by another SumoBackend in this process (libsumo hosts "
                "one simulation per process); call reset() to start a new episode"
            )
        return "no SUMO episode is running; call reset() first"
