"""The SUMO backend (libsumo): Scenarios 1-5 behind the backend-neutral Frame.

Each episode starts libsumo with the episode's seed, lets background traffic run for `layout.warmup` seconds,
then inserts the ego on its route. The ego is driven by acceleration (its speed integrated here and set with
all of SUMO's safety checks off, speed mode 32) and, where the scenario has them, lane changes that SUMO
executes without checking the gaps (lane-change mode 0), so collisions and red-light running are possible and
are the driver's fault. Background traffic is SUMO's stochastic drivers.

Events each step:
- collision, under the default collision model "physical" (what a person sees): reported by SUMO
  (`--collision.action warn`, junction checks on, physical overlap only) or found by geometry (the ego's
  footprint overlapping any vehicle's or pedestrian's oriented rectangle). Under `collision="paper"` (the rule
  of the paper's SUMO setup, FNI-RL, for comparison with its tables): junctions are built `unregulated`, and a
  collision is one SUMO reports or, checked once per simulated second, a front bumper nearer to the ego's than
  2.0 m ahead, 1.5 m behind or 1.0 m to a side (`paper_rule_hit`); the geometric overlaps that rule misses are
  reported as `overlap` events, which end nothing;
- red-light violation: the ego's front crosses the stop line of its signalised lane while its signal is red;
- goal: the ego's centre reaches the goal point on its route (Frame distances are from the ego's centre).

Speed: DrivingEnv runs each decision interval as one `advance` call, which builds a Frame only for its last
step. The full list of road users within `SENSOR_RANGE` is read with getters for the Frames that are observed
(each decision step). In between, the geometric collision check reads with a getter only the road users that
may have come close enough to touch the ego since that listing, by bounds on how far SUMO moves them (the
`VEHICLE_*` and `PEDESTRIAN_*` constants); the vehicles departing and the pedestrians walking are kept from each
step's departures. The ego is read with getters too: its position, heading and speed every step, its lane
only where it matters (`_read_ego`). No subscriptions: measured with libsumo 1.28 on Scenario 5
(benchmarks/results/sumo_step.md), SUMO filling the ego's 9-variable subscription every step and reading it
cost ~15 µs per 0.5 s decision more than these getters; a 12 m vehicle context subscription around the ego
(filled, read and checked every step) ~20 µs per decision, where the watched vehicles' getters cost ~11; a
person context subscription ~10 µs a step even at 25 m.
"""
from __future__ import annotations

import bisect
import dataclasses
import math
import shutil
import tempfile
import weakref
from pathlib import Path

import numpy as np

from gtr2l.errors import UserError
from gtr2l.scenarios.frame import (COLLISION, GOAL, OVERLAP, PEDESTRIAN, RED_LIGHT, VEHICLE, Control, EgoState, Event,
                                   Frame, LightState, RoadMap, RoadUser)
from gtr2l.scenarios.geometry import rectangles_overlap
from gtr2l.scenarios.observation import SENSOR_RANGE
from gtr2l.scenarios.sumo.binaries import load_libsumo
from gtr2l.scenarios.sumo.demand import EGO_ID, EGO_ROUTE_ID, route_xml
from gtr2l.scenarios.sumo.layouts import LAYOUTS, SumoLayout
from gtr2l.scenarios.sumo.netbuild import build_net
from gtr2l.scenarios.sumo.roadmap import build_road_map, load_net, route_geometry

DT = 0.1
DEGREE = math.pi / 180.0  # SUMO angles are degrees clockwise from north: heading = (90 - angle) * DEGREE, the
# product math.radians computes (bit for bit), without its call in the loops below
STEPS_PER_SECOND = 10  # 1 / DT. Frame.time = step / 10, the double nearest that many tenths of a second: the
# value round(step * DT, 6) gives (checked for the first 2e6 steps) without round's decimal conversion
EGO_LENGTH, EGO_WIDTH = 4.5, 1.8
PEDESTRIAN_SIZE = 0.5  # footprint side used for pedestrians in the geometric check
# Centre-to-centre distance beyond which `rectangles_overlap` rejects a pedestrian by its bounding-circle test (the
# same expression), checked first so that most watched pedestrians cost one getter and no call.
PEDESTRIAN_TOUCH = 0.5 * (math.hypot(EGO_LENGTH, EGO_WIDTH) + math.hypot(PEDESTRIAN_SIZE, PEDESTRIAN_SIZE))
# A signal is read each step only while the ego is within LIGHT_WATCH + LIGHT_WATCH_STEPS steps of travel (at
# its speed) of the stop line, either side: the red-light check of the next step needs this step's state only
# if the ego can cross the line in one step (<= 2.5 m at 25 m/s; the margin covers speeding up and the route
# coordinate's jumps at edge ends). Farther away the state is read for the observed Frames only.
LIGHT_WATCH = 5.0
LIGHT_WATCH_STEPS = 3

LANE_MARGIN = 0.5  # m: slack on the estimates that decide whether the ego's lane is read this step (_lane_matters)
PERSON_WATCH = 25.0  # m: pedestrians this close to the ego's front at a listing are checked each step until the
# next one; the farther ones cannot touch it before the ego and they close FAR_PERSON_CLEAR (below), more than a
# 0.5 s decision interval allows below ~26 m/s; past that the road users are listed afresh (_geometric_hits)
# How far a SUMO pedestrian can get from where it was listed k steps before: at most PEDESTRIAN_JUMP +
# k * PEDESTRIAN_STEP. Walkers go <= 1.5 m/s (0.15 m a step) but jump sideways when they step onto the next lane
# or walking area: over 60 Scenario 5 episodes the largest displacement was 1.91 m in one step and 2.34 m in
# five (benchmarks/results/sumo_step.md; test_pedestrians_move_within_the_watch_bound). A watched pedestrian
# farther at the listing than the ego and it can have closed since is not read: it cannot touch the ego yet.
PEDESTRIAN_JUMP = 4.0
PEDESTRIAN_STEP = 0.5  # m per simulation step (5 m/s)
# Pedestrians farther than PERSON_WATCH from the ego's front at a listing are this far from touching it, at least
FAR_PERSON_CLEAR = PERSON_WATCH - EGO_LENGTH / 2 - PEDESTRIAN_TOUCH
# How far a SUMO vehicle's front can get from where it was listed k steps before at speed v: at most
# k*DT*v + VEHICLE_ACCEL*(k*DT)**2 (it speeds up by at most its vType's accel, 2.6 m/s² for our cars)
# + VEHICLE_LATERAL*k (a lane change moves it 3.2 m sideways over --lanechange.duration 1.5 s) + VEHICLE_JUMP
# (lane shapes that do not quite meet at a junction). test_vehicles_move_within_the_watch_bound measures it.
# Every vehicle listed within SENSOR_RANGE is watched, with how near it can have come since; those that may
# touch the ego are read with a getter each step. Farther ones cannot be closer than VEHICLE_SPEED_CAP allows.
VEHICLE_ACCEL = 4.0
VEHICLE_LATERAL = 0.3
VEHICLE_JUMP = 1.0
VEHICLE_SPEED_CAP = 55.6  # m/s: our car vType's maxSpeed, SUMO's passenger default (200 km/h = 55.56 m/s)
# An upper bound on any vehicle's `touch` (see _size) for vehicles never measured (those beyond SENSOR_RANGE):
# a 20 m x 3 m vehicle, longer than SUMO's default road vehicles (a trailer is 16.5 m); the scenarios have cars
LONGEST_TOUCH = 0.5 * (math.hypot(EGO_LENGTH, EGO_WIDTH) + math.hypot(20.0, 3.0) + 20.0)
SPEED_MODE_NO_CHECKS = 32  # no safe speed, no accel/decel bounds, ignore right of way and red lights
LANE_CHANGE_MODE_NONE = 0  # no lane changes of its own; ours are executed without regard to others
LANE_CHANGE_TIMEOUT = 5.0  # s: give up waiting for a requested lane change to finish
INSERT_WAIT = 4.0  # s the ego waits for its start position (under --max-depart-delay 5) before trying elsewhere
INSERT_ATTEMPTS = 8
COLLISION_MODELS = ("physical", "paper")
# The paper rule's front-bumper distance thresholds (m) by the other vehicle's bearing from the ego's heading:
# ahead within 10 degrees, behind within 10 degrees, and any other bearing (FNI-RL's check_collision).
PAPER_FRONT, PAPER_REAR, PAPER_SIDE = 2.0, 1.5, 1.0
PAPER_CHECK_STEPS = 10  # checked once per simulated second, as the paper's 1 s steps
LIGHT_STATE = {"r": "r", "R": "r", "u": "r", "y": "y", "Y": "y", "g": "g", "G": "g", "s": "g", "o": "g", "O": "g"}
SUMO_OPTIONS = (
    "--step-length", str(DT), "--no-step-log", "true", "--no-warnings", "true", "--duration-log.disable", "true",
    "--xml-validation", "never", "--collision.action", "warn", "--collision.check-junctions", "true",
    "--collision.mingap-factor", "0", "--time-to-teleport", "-1", "--max-depart-delay", "5",
    "--lanechange.duration", "1.5",
)


def paper_rule_hit(ego_front: tuple[float, float], heading: float, others: list[tuple[float, float]]) -> str:
    """The paper's (FNI-RL's) distance rule: "front", "rear" or "side" where the nearest front bumper in that
    zone is nearer to the ego's front bumper than the zone's threshold, else "". Zones are by bearing from the
    ego's heading (FNI-RL takes them in the map frame; its ego drives along the map's axes, where they agree)."""
    nearest = {"front": math.inf, "rear": math.inf, "side": math.inf}
    ex, ey = ego_front
    for x, y in others:
        d = math.hypot(x - ex, y - ey)
        bearing = abs(math.degrees((math.atan2(y - ey, x - ex) - heading + math.pi) % (2 * math.pi) - math.pi))
        zone = "front" if bearing <= 10.0 else "rear" if bearing >= 170.0 else "side"
        nearest[zone] = min(nearest[zone], d)
    for zone, limit in (("front", PAPER_FRONT), ("rear", PAPER_REAR), ("side", PAPER_SIDE)):
        if nearest[zone] < limit:
            return zone
    return ""


def light_watch(speed: float) -> float:
    """How near its stop line (either side, in route metres) the ego at `speed` has its signal read each step."""
    return LIGHT_WATCH + LIGHT_WATCH_STEPS * DT * speed


def frozen_instance(cls, fields: dict):
    """An instance of the frozen dataclass `cls` (no __post_init__) whose __dict__ is `fields`, all of its fields,
    built several times faster than through its __init__, which pays an object.__setattr__ per field; the result
    is the identical object. The backend builds a Frame and an EgoState per decision this way, and a RoadUser per
    road user in range (`_all_users` does the same inline). Callers pass a dict display: quicker than keyword
    arguments, and `fields` becomes the instance's own __dict__ (so pass a fresh one)."""
    obj = object.__new__(cls)
    object.__setattr__(obj, "__dict__", fields)
    return obj


class SumoCrashError(UserError, RuntimeError):
    """libsumo failed mid-episode (or the simulation was closed under us); `reset()` starts a fresh one."""


_owner: "SumoBackend | None" = None  # the backend whose simulation libsumo hosts now (one per process)


def _sumo_errors(libsumo) -> tuple[type[BaseException], ...]:
    return (libsumo.TraCIException, libsumo.FatalTraCIError)


class SumoBackend:
    """Scenario `scenario` ("left-turn", "crossing", "two-signals", "composite", "ped-left-turn") on SUMO."""

    dt = DT
    partial_frames = True  # step(control, observe=False) may leave out road users far from the ego

    def __init__(self, scenario: str, flow: str = "1", **options):
        if scenario not in LAYOUTS:
            raise UserError(f"unknown SUMO scenario {scenario!r}; choose one of: {', '.join(LAYOUTS)}")
        layout = LAYOUTS[scenario]
        flow = str(flow)
        if flow not in layout.flows:
            raise UserError(f"unknown flow {flow!r} for scenario {scenario!r}; choose one of: {', '.join(layout.flows)}")
        unknown = set(options) - {"warmup", "collision", "rate"}
        if unknown:
            raise UserError(f"unknown option(s) {', '.join(sorted(unknown))} for the SUMO backend; "
                            "valid: warmup, collision, rate")
        self.collision = str(options.get("collision", "physical"))
        if self.collision not in COLLISION_MODELS:
            raise UserError(f"unknown collision model {self.collision!r}; choose one of: {', '.join(COLLISION_MODELS)}")
        if options.get("rate") is not None:  # vehicles per second per approach instead of the flow option's
            if flow not in dict(layout.flow_rates) or not 0.0 < float(options["rate"]) <= 1.0:
                raise UserError(f"rate= needs a probability in (0, 1] and a flow of {', '.join(dict(layout.flow_rates))}")
            rates = {**dict(layout.flow_rates), flow: float(options["rate"])}
            layout = dataclasses.replace(layout, flow_rates=tuple(rates.items()))
        self.layout: SumoLayout = layout
        self.flow = flow
        self.warmup = float(options.get("warmup", layout.warmup))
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
        self._lengths: dict[str, tuple[float, float, float, float]] = {}
        self._bind_libsumo()

    # -- Backend protocol ----------------------------------------------------------------------------------
    def reset(self, seed: int) -> Frame:
        """Start a fresh simulation for this seed, run the warm-up, insert the ego; the first Frame."""
        self.launch(int(seed))
        v = self._sumo.vehicle
        v.setSpeedMode(EGO_ID, SPEED_MODE_NO_CHECKS)
        v.setLaneChangeMode(EGO_ID, LANE_CHANGE_MODE_NONE)
        self._step = 0
        self._speed = 0.0
        self._commanded_speed = 0.0
        self._lane_change = 0
        self._lane_change_target = -1
        self._lane_change_since = 0.0
        self._goal_reached = False
        self._light_states: dict[int, str] = {}
        self._s = None
        self._odometer = 0.0
        self._lane: tuple[str, int, int, float] = ("", 0, 0, 0.0)  # lane id, index, route index, lateral offset
        self._lane_left = -math.inf  # metres the ego's front can still go on its lane (-inf: in a junction)
        self._lane_read_at = -1  # the last step whose lane was read
        self._lengths = {}
        self._listed: dict[str, tuple[tuple[float, float], RoadUser]] = {}  # standing vehicles of the last listing
        # pedestrians near enough to touch the ego before the next listing: (id, listed distance from the ego's
        # centre minus PEDESTRIAN_TOUCH), with the ego's centre and step at that listing
        self._watched_persons: list[tuple[str, float]] = []
        self._watch_slack = math.inf  # the least of those distances
        self._watch_origin = (0.0, 0.0, 0)
        # vehicles listed within SENSOR_RANGE or departed since: (distance of its front from the ego's centre at
        # the listing minus its touch, id, speed), nearest first; the fastest of those speeds; and how near any
        # other vehicle can be (the same measure)
        self._watched_vehicles: list[tuple[float, str, float]] = []
        self._vehicle_top_speed = 0.0
        self._far_vehicle_clear = math.inf
        self._light_links: dict[int, int] = {}
        self._light_read_at: dict[int, int] = {}  # stop index -> step its light was last read
        # The pedestrians walking now, kept up to date from each step's departures and arrivals: person.getIDList
        # walks every person loaded (S5 loads its 10 minutes of walkers up front, ~250), which cost more per
        # decision than these two short lists per step. Sorted, it is the list getIDList returns (by id).
        self._persons: set[str] = set(self._person_getters[3]()) if self.layout.walkers else set()
        self._persons_in_order: list[str] | None = None  # sorted(self._persons), until it changes
        ego = self._read_ego(0.0, lane=True)
        self._s_start = self._s
        return self._frame(ego, self._track(ego), (), observe=True)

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
        set_speed, simulation_step, read_ego = self._set_speed, self._simulation_step, self._read_ego
        persons_departed = self._persons_departed
        try:
            last = steps - 1
            for k in range(steps):
                target = self._speed + accel * DT
                target = self._commanded_speed = target if target > 0.0 else 0.0  # max(0.0, target), NaN included
                set_speed(EGO_ID, target)
                if lane_change:
                    self._request_lane_change(lane_change)
                simulation_step()
                self._step += 1
                if walkers:  # this step's departures join the pedestrians walking (arrivals: see _all_users)
                    departed = persons_departed()
                    if departed:
                        self._persons.update(departed)
                        self._persons_in_order = None
                ego = read_ego(accel, lane=k == last or self._lane_change != 0)
                new = self._events(ego)
                prev_speed = self._track(ego)
                if new:
                    events += new
                    if any(e.kind == COLLISION or e.kind == GOAL for e in new):
                        break
            if self._lane_read_at != self._step:  # an event ended the interval on a step whose lane was not
                self._read_lane()  # read: its Frame's distances come from the exact route coordinate
                self._s_prev = self._s
            frame = self._frame(ego, prev_speed, new, observe or bool(new))
        except _sumo_errors(self._sumo) as err:
            self._abandon()
            if self._goal_reached:  # the ego drove on past its goal to the end of its route and left
                raise SumoCrashError("this episode is over (the ego passed its goal and left the road); "
                                     "call reset() to start a new one") from err
            raise SumoCrashError(f"SUMO failed at t={self._step * DT:.1f}s of the {self.layout.name!r} episode "
                                 f"({err}); call reset() to start a new episode") from err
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
                self._randomise_lights(seed)
            for _ in range(round(self.warmup / DT)):
                sumo.simulationStep()
            self._insert_ego(seed)
        except _sumo_errors(sumo) as err:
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
            sumo.vehicle.add(EGO_ID, EGO_ROUTE_ID, typeID="ego", depart="now", departLane=str(lay.ego_lane),
                             departPos=pos, departSpeed=speed)
            for _ in range(round(INSERT_WAIT / DT)):
                sumo.simulationStep()
                if EGO_ID in sumo.vehicle.getIDList():
                    return
            pos, speed = (pos, "max") if attempt == 0 else ("free", "max")
        raise SumoCrashError(f"the ego could not enter {lay.name!r} (its start lane stayed blocked for "
                             f"{INSERT_ATTEMPTS * INSERT_WAIT:.0f}s, seed {seed})")

    def _close_simulation(self) -> None:
        try:
            self._sumo.close()
        except _sumo_errors(self._sumo):
            pass  # nothing was running

    def _abandon(self) -> None:
        global _owner
        self._running = False
        self._close_simulation()
        if _owner is self:
            _owner = None

    def _not_running_reason(self) -> str:
        if self._taken_over:
            return ("this episode's simulation was replaced by another SumoBackend in this process (libsumo hosts "
                    "one simulation per process); call reset() to start a new episode")
        return "no SUMO episode is running; call reset() first"

    def _randomise_lights(self, seed: int) -> None:
        """Start every light at a seed-chosen point of its cycle, so arrivals meet every phase."""
        tls = self._sumo.trafficlight
        rng = np.random.default_rng([seed, 3])
        for tls_id in tls.getIDList():
            phases = tls.getAllProgramLogics(tls_id)[0].phases
            durations = [p.duration for p in phases]
            t = float(rng.uniform(0.0, sum(durations)))
            k = 0
            while t >= durations[k]:
                t -= durations[k]
                k += 1
            tls.setPhase(tls_id, k)
            tls.setPhaseDuration(tls_id, durations[k] - t)

    def _bind_libsumo(self) -> None:
        s = self._sumo
        # The SWIG functions behind libsumo's Python wrappers: the same calls without a Python frame each, which
        # matters in the loop over every vehicle of an observed step and in the calls made every step.
        native = getattr(s, "_libsumo", None)

        def bind(domain: str, name: str):
            return getattr(native, f"{domain}_{name}", getattr(getattr(s, domain), name))

        self._simulation_step = s.simulationStep  # the wrapper, which also runs any step listeners
        # libsumo.simulationStep is two Python calls around the native step plus a pass over the step listeners
        # (libsumo.addStepListener); with none registered, the native step alone does the same.
        manager, native_step = getattr(s, "_stepManager", None), getattr(native, "simulation_step", None)
        listeners = getattr(manager, "_stepListeners", None)
        if native_step is not None and isinstance(listeners, dict):
            def simulation_step(native_step=native_step, listeners=listeners, run=manager.manageStepListeners):
                native_step(0.0)
                if listeners:
                    run(0.0)
            self._simulation_step = simulation_step
        self._set_speed = bind("vehicle", "setSpeed")
        self._ego_getters = tuple(bind("vehicle", name) for name in ("getPosition", "getAngle", "getSpeed"))
        self._lane_getters = tuple(bind("vehicle", name) for name in ("getLaneID", "getLaneIndex", "getLanePosition",
                                                                      "getRouteIndex", "getDistance",
                                                                      "getLateralLanePosition"))
        self._lane_length = bind("lane", "getLength")
        self._vehicles_departed = bind("simulation", "getDepartedIDList")
        self._collisions = bind("simulation", "getCollisions")
        self._light_state = bind("trafficlight", "getRedYellowGreenState")
        self._vehicle_getters = tuple(bind("vehicle", name)
                                      for name in ("getPosition", "getAngle", "getSpeed", "getAcceleration", "getIDList"))
        self._person_getters = tuple(bind("person", name) for name in ("getPosition", "getAngle", "getSpeed", "getIDList"))
        self._persons_departed = bind("simulation", "getDepartedPersonIDList")
        self._lane_lengths: dict[str, float] = {}

    # -- per-step reading ----------------------------------------------------------------------------------
    def _read_ego(self, accel: float, lane: bool) -> dict:
        """The ego's state this step (read with getters); also advances its route coordinate self._s (front bumper).

        Its position, heading and speed are read every step; its lane (id, index, position, route index, odometer,
        lateral offset) when `lane` (the step whose Frame is built, or a lane change under way) and on every step
        where the ego may leave its lane or its route coordinate decides an event (`_lane_matters`). On the other
        steps the ego is on the lane of the last reading, so those fields are unchanged, and self._s moves on by
        this step's travel, speed * DT, as SUMO moves it along its lane. `accel` (the interval's control) bounds
        the next step's travel. Frames, events and observations are those of reading every step (tested); six
        getters where needed cost less than SUMO filling a 9-variable subscription every step (measured in
        benchmarks/results/sumo_step.md).
        """
        get_position, get_angle, get_speed = self._ego_getters
        try:
            front = get_position(EGO_ID)
        except self._sumo.TraCIException:  # gone: arrived at the end of its route (after the goal) or removed
            if not self._goal_reached and EGO_ID in self._sumo.simulation.getArrivedIDList():
                return self._past_the_end()
            raise self._sumo.TraCIException("the ego vehicle left the simulation") from None
        heading = (90.0 - get_angle(EGO_ID)) * DEGREE
        speed = get_speed(EGO_ID)
        if lane or self._lane_matters(speed, accel):
            self._read_lane()
        else:
            self._s += speed * DT
            self._lane_left -= speed * DT
        lane_id, lane_index, route_index, lat = self._lane
        fx, fy = front
        c, s = math.cos(heading), math.sin(heading)
        return {"front": front, "x": fx - c * EGO_LENGTH / 2, "y": fy - s * EGO_LENGTH / 2, "heading": heading,
                "speed": speed, "lane_id": lane_id, "lane_index": lane_index, "route_index": route_index, "lat": lat}

    def _lane_matters(self, speed: float, accel: float) -> bool:
        """Whether this step's lane must be read although no Frame is built from it: the ego may have left its
        lane by the next step (so the last step on a lane before a junction is read, and the junction's steps
        continue from it by the odometer), or its route coordinate may reach its goal or come within the light
        watch of a stop line (where `_track` and the red-light check read it). Estimates carry LANE_MARGIN."""
        travel = speed * DT
        following = speed + accel * DT  # the next step's commanded speed: SUMO drives the ego at most that fast
        following = (following if following > 0.0 else 0.0) * DT
        if self._lane_left - travel - following <= LANE_MARGIN:
            return True
        s = self._s + travel
        if not self._goal_reached and s - EGO_LENGTH / 2 + LANE_MARGIN >= self.route.goal_s:
            return True
        reach = light_watch(speed) + LANE_MARGIN
        for stop in self.route.stops:
            if -reach <= stop.s - s <= reach:
                return True
        return False

    def _read_lane(self) -> None:
        """Read the ego's lane fields this step and set its route coordinate from them (inside a junction, by
        the odometer since the last step, which was read too)."""
        get_lane_id, get_lane_index, get_lane_position, get_route_index, get_odometer, get_lat = self._lane_getters
        lane_id, lane_pos, route_index = get_lane_id(EGO_ID), get_lane_position(EGO_ID), get_route_index(EGO_ID)
        odometer = get_odometer(EGO_ID)
        in_junction = lane_id.startswith(":")
        if in_junction and self._s is not None:
            self._s += odometer - self._odometer
        else:
            self._s = self.route.starts[route_index] + lane_pos
        if in_junction:  # read every step until out
            self._lane_left = -math.inf
        else:
            length = self._lane_lengths.get(lane_id)
            if length is None:
                length = self._lane_lengths[lane_id] = self._lane_length(lane_id)
            self._lane_left = length - lane_pos
        self._odometer = odometer
        self._lane = (lane_id, get_lane_index(EGO_ID), route_index, get_lat(EGO_ID))
        self._lane_read_at = self._step

    def _past_the_end(self) -> dict:
        """The ego's state in the step it arrived at the end of its route before its goal was seen: the goal
        lies `goal_before_end` metres before that end, and a fast ego (> ~27 m/s with the 5 m of S1 and S2) can
        take its centre past the goal and its front past the end in one step, after which SUMO has removed it.
        Its state is then the last one read, moved on by this step's speed along its heading (so the goal
        check that follows sees it past the goal, which it is)."""
        last, v = self._last_ego, self._commanded_speed
        d = v * DT
        c, s = math.cos(last["heading"]), math.sin(last["heading"])
        fx, fy = last["front"]
        self._s += d
        self._odometer += d
        self._lane_read_at = self._step
        return {**last, "front": (fx + c * d, fy + s * d), "x": last["x"] + c * d, "y": last["y"] + s * d, "speed": v}

    def _request_lane_change(self, direction: int) -> None:
        if self._lane_change:
            return
        ego = self._last_ego
        if ego["lane_id"].startswith(":"):
            return  # no lane changes inside a junction
        target = ego["lane_index"] + direction
        lowest, highest = self.route.driving_lanes[ego["route_index"]]
        if lowest <= target <= highest:
            self._sumo.vehicle.changeLane(EGO_ID, target, 1.0)
            self._lane_change, self._lane_change_target = direction, target
            self._lane_change_since = self._step * DT

    def _update_lane_change(self, ego: dict) -> None:
        done = ego["lane_index"] == self._lane_change_target and abs(ego["lat"]) < 0.05
        if done or self._step * DT - self._lane_change_since > LANE_CHANGE_TIMEOUT:
            self._lane_change, self._lane_change_target = 0, -1

    def _geometric_hits(self, ego: dict, skip: set[str] | tuple[()]) -> list[tuple[str, str]]:
        """(id, kind) of the road users whose footprint overlaps the ego's, of those that may have come close
        enough since the last listing (read with getters; the vehicles first, by id). Vehicle positions are front
        bumpers; most users are rejected on the distance alone. A road user not watched is farther than it can
        have come; when the time since the listing would let one come near, the road users are listed afresh."""
        cx, cy = ego["x"], ego["y"]
        ox, oy, listed_at = self._watch_origin
        k = self._step - listed_at
        moved = math.hypot(cx - ox, cy - oy)  # the ego's centre since the listing
        t = k * DT
        spread = VEHICLE_ACCEL * t * t + VEHICLE_JUMP + VEHICLE_LATERAL * k  # every vehicle's reach but k*DT*v
        departed = self._vehicles_departed()
        if departed:
            self._watch_departures(departed, ox, oy)
        if (self._far_vehicle_clear <= moved + t * VEHICLE_SPEED_CAP + spread
                or (self.layout.walkers and FAR_PERSON_CLEAR <= moved + PEDESTRIAN_JUMP + k * PEDESTRIAN_STEP)):
            self._all_users(ego)  # a road user not watched might be near by now: watch afresh from here
            moved, k, t, spread = 0.0, 0, 0.0, VEHICLE_JUMP
        me = (cx, cy, ego["heading"], EGO_LENGTH, EGO_WIDTH)  # the ego's footprint
        hits = []
        watched = self._watched_vehicles
        reach = moved + spread  # how much nearer a watched vehicle can be, but for t * its speed
        top = reach + t * self._vehicle_top_speed  # ... and at most this much nearer
        if watched and watched[0][0] <= top:  # (nearest first)
            hits = self._vehicle_hits(me, reach, top, t, skip)
        if self._watched_persons:
            # how much closer a pedestrian can be than it was at the listing (ego's and its own displacement)
            reach = moved + PEDESTRIAN_JUMP + k * PEDESTRIAN_STEP + 1e-6
            if self._watch_slack <= reach:
                hits += self._pedestrian_hits(me, reach, skip)
        return hits

    def _vehicle_hits(self, me: tuple, reach: float, top: float, t: float,
                      skip: set[str] | tuple[()]) -> list[tuple[str, str]]:
        """The watched vehicles (read with getters) whose footprint overlaps the ego's `me`, of those within
        `reach` + t * their speed (at most `top`) of touching it at the listing, sorted by id (the order SUMO
        lists vehicles in)."""
        get_pos, get_angle = self._vehicle_getters[:2]
        cx, cy = me[0], me[1]
        sizes = self._lengths
        hits = []
        for clear, vid, speed in self._watched_vehicles:
            if clear > top:
                break  # nearest first: none of the rest can reach either
            if clear > reach + t * speed or vid in skip:
                continue
            try:
                x, y = get_pos(vid)
            except self._sumo.TraCIException:  # it left the simulation since the listing
                continue
            length, width, _, touch = sizes[vid]
            if (x - cx) ** 2 + (y - cy) ** 2 > touch * touch:  # its front farther from our centre than can touch
                continue
            h = (90.0 - get_angle(vid)) * DEGREE  # its angle, read only when this close
            footprint = (x - math.cos(h) * 0.5 * length, y - math.sin(h) * 0.5 * length, h, length, width)
            if rectangles_overlap(me, footprint):
                hits.append((vid, VEHICLE))
        if len(hits) > 1:
            hits.sort()
        return hits

    def _watch_departures(self, departed, ox: float, oy: float) -> None:
        """Watch the vehicles that entered this step, measured from the watch's origin like the listed ones (their
        reach is counted from the listing, which only overstates it)."""
        get_pos, _, get_speed = self._vehicle_getters[:3]
        watched = self._watched_vehicles
        for vid in departed:
            if vid == EGO_ID:
                continue
            x, y = get_pos(vid)
            speed = get_speed(vid)
            touch = (self._lengths.get(vid) or self._size(vid))[3]
            bisect.insort(watched, (math.hypot(x - ox, y - oy) - touch, vid, speed))
            if speed > self._vehicle_top_speed:
                self._vehicle_top_speed = speed

    def _pedestrian_hits(self, me: tuple, reach: float, skip: set[str] | tuple[()]) -> list[tuple[str, str]]:
        """The watched pedestrians (read with getters) whose footprint overlaps the ego's `me`, of those within
        `reach` of touching it at the listing."""
        get_pos, get_angle = self._person_getters[:2]
        cx, cy = me[0], me[1]
        touch2 = PEDESTRIAN_TOUCH * PEDESTRIAN_TOUCH
        hits = []
        for pid, slack in self._watched_persons:
            if slack > reach:
                continue
            try:
                x, y = get_pos(pid)
            except self._sumo.TraCIException:  # arrived since the last listing
                continue
            dx, dy = x - cx, y - cy
            if dx * dx + dy * dy > touch2 or pid in skip:
                continue
            footprint = (x, y, (90.0 - get_angle(pid)) * DEGREE, PEDESTRIAN_SIZE, PEDESTRIAN_SIZE)
            if rectangles_overlap(me, footprint):
                hits.append((pid, PEDESTRIAN))
        return hits

    def _all_users(self, ego: dict) -> list[RoadUser]:
        """Every road user within SENSOR_RANGE of the ego's front, read with getters (observed frames only).
        Written for speed: it runs over every vehicle of the simulation, and builds each RoadUser as
        `frozen_instance` does, inline. A vehicle standing still at the same spot as in the last listing is the
        same RoadUser (same position means it did not move since, so its speed is 0 and its heading unchanged):
        queues cost one getter per vehicle, not four. Pedestrians within PERSON_WATCH are watched until the
        next listing (see _geometric_hits)."""
        ex, ey = ego["front"]
        get_pos, get_angle, get_speed, get_acc, get_ids = self._vehicle_getters
        sizes, cos, sin = self._lengths, math.cos, math.sin
        new, set_fields = object.__new__, object.__setattr__
        r2 = SENSOR_RANGE * SENSOR_RANGE
        last, standing = self._listed, {}
        out = []
        append = out.append
        cx, cy, hypot = ego["x"], ego["y"], math.hypot
        watched, top, far2 = [], 0.0, math.inf
        for vid in get_ids():
            front = get_pos(vid)
            x, y = front
            dx, dy = x - ex, y - ey
            d2 = dx * dx + dy * dy
            if d2 > r2 or vid == EGO_ID:
                if d2 < far2 and vid != EGO_ID:
                    far2 = d2
                continue
            seen = last.get(vid)
            if seen is not None and seen[0] == front:
                standing[vid] = seen
                append(seen[1])
                watched.append((hypot(x - cx, y - cy) - sizes[vid][3], vid, 0.0))
                continue
            length, width, half, touch = sizes.get(vid) or self._size(vid)
            h = (90.0 - get_angle(vid)) * DEGREE
            speed, acc = get_speed(vid), get_acc(vid)
            user = new(RoadUser)
            set_fields(user, "__dict__", {"id": vid, "kind": VEHICLE, "x": x - cos(h) * half, "y": y - sin(h) * half,
                                          "speed": speed, "heading": h, "length": length, "width": width,
                                          "accel": acc})
            if speed == 0.0 and acc == 0.0:
                standing[vid] = (front, user)
            append(user)
            watched.append((hypot(x - cx, y - cy) - touch, vid, speed))
            if speed > top:
                top = speed
        self._listed = standing
        watched.sort()
        self._watched_vehicles, self._vehicle_top_speed = watched, top
        # a vehicle beyond SENSOR_RANGE of the ego's front is this far from touching it, at least
        self._far_vehicle_clear = math.sqrt(far2) - EGO_LENGTH / 2 - LONGEST_TOUCH
        self._watch_origin = (cx, cy, self._step)
        if self.layout.walkers:
            get_pos, get_angle, get_speed, _ = self._person_getters
            watch2, watched, least = PERSON_WATCH * PERSON_WATCH, [], math.inf
            if self._persons_in_order is None:
                self._persons_in_order = sorted(self._persons)
            for pid in self._persons_in_order:
                try:
                    x, y = get_pos(pid)
                except self._sumo.TraCIException:  # arrived (or was removed) since the last listing
                    self._persons.discard(pid)
                    self._persons_in_order = None
                    continue
                dx, dy = x - ex, y - ey
                d2 = dx * dx + dy * dy
                if d2 <= r2:
                    user = new(RoadUser)
                    set_fields(user, "__dict__", {"id": pid, "kind": PEDESTRIAN, "x": x, "y": y, "speed": get_speed(pid),
                                                  "heading": (90.0 - get_angle(pid)) * DEGREE, "length": PEDESTRIAN_SIZE,
                                                  "width": PEDESTRIAN_SIZE, "accel": 0.0})
                    append(user)
                    if d2 <= watch2:
                        slack = hypot(x - cx, y - cy) - PEDESTRIAN_TOUCH
                        watched.append((pid, slack))
                        if slack < least:
                            least = slack
            self._watched_persons = watched
            self._watch_slack = least
        return out

    def _size(self, vid: str) -> tuple[float, float, float, float]:
        """(length, width, half the length, touch) of a vehicle, read once per episode. `touch` bounds how far
        its front bumper can be from the ego's centre while the two footprints overlap: overlapping rectangles
        have centres at most the sum of their half-diagonals apart (rectangles_overlap's first test), and its
        front is half its length from its centre."""
        length, width = self._sumo.vehicle.getLength(vid), self._sumo.vehicle.getWidth(vid)
        touch = 0.5 * (math.hypot(EGO_LENGTH, EGO_WIDTH) + math.hypot(length, width) + length)
        size = self._lengths[vid] = (length, width, 0.5 * length, touch)
        return size

    # -- events ----------------------------------------------------------------------------------------------
    def _events(self, ego: dict) -> tuple[Event, ...]:
        events: list[Event] = []
        hit: set[str] | tuple[()] = ()
        collisions = self._collisions()  # an empty tuple nearly every step
        if collisions:
            hit = set()
            for c in collisions:
                if c.collider == EGO_ID or c.victim == EGO_ID:
                    other = c.victim if c.collider == EGO_ID else c.collider
                    hit.add(other)
                    events.append(Event(COLLISION, f"sumo:{c.type}", other))
        overlap = COLLISION if self.collision == "physical" else OVERLAP
        for uid, kind in self._geometric_hits(ego, hit):
            events.append(Event(overlap, f"geometry:{kind}", uid))
        if self.collision == "paper" and self._step % PAPER_CHECK_STEPS == 0 and not hit:
            zone = self._paper_rule(ego)
            if zone:
                events.append(Event(COLLISION, f"paper:{zone}"))
        if self.route.stops:
            s_prev = self._s_prev
            for k, stop in enumerate(self.route.stops):
                if s_prev < stop.s <= self._s and self._light_states.get(k) == "r":
                    events.append(Event(RED_LIGHT, stop.tls_id, stop.light_id(self._stop_link(stop, self._last_ego))))
        if not self._goal_reached and self._s - EGO_LENGTH / 2 >= self.route.goal_s:
            self._goal_reached = True
            events.append(Event(GOAL))
        return tuple(events) if events else ()

    def _paper_rule(self, ego: dict) -> str:
        """The zone whose threshold the paper's distance rule finds broken this step, or "" (see paper_rule_hit)."""
        get_pos = self._vehicle_getters[0]
        others = [get_pos(vid) for vid in self._vehicle_getters[4]() if vid != EGO_ID]
        return paper_rule_hit(ego["front"], ego["heading"], others)

    def _stop_link(self, stop, ego: dict) -> int:
        on_approach = ego["route_index"] == stop.edge_index and not ego["lane_id"].startswith(":")
        return stop.link_for_lane(ego["lane_index"]) if on_approach else stop.nominal_link

    # -- the Frame -------------------------------------------------------------------------------------------
    def _track(self, ego: dict) -> float:
        """Per-step bookkeeping after the events: each light's state (the red-light check of the next step
        reads it), the ego's speed, lane change and last state. Returns the previous step's speed."""
        reach = light_watch(ego["speed"])
        for k, stop in enumerate(self.route.stops):
            if -reach <= stop.s - self._s <= reach:  # the ego may cross its stop line next step
                self._read_light(k, stop, ego)
        prev_speed = self._speed
        self._speed = ego["speed"]
        if self._lane_change:
            self._update_lane_change(ego)
        self._last_ego = ego
        self._s_prev = self._s
        return prev_speed

    def _read_light(self, k: int, stop, ego: dict) -> None:
        """The state of the ego's signal at stop k this step (and which of its links that is)."""
        link = self._light_links[k] = self._stop_link(stop, ego)
        self._light_states[k] = LIGHT_STATE.get(self._light_state(stop.tls_id)[link], "g")
        self._light_read_at[k] = self._step

    def _frame(self, ego: dict, prev_speed: float, events: tuple[Event, ...], observe: bool) -> Frame:
        """The Frame of this step (after `_track`), listing the road users in range if `observe`."""
        for k, stop in enumerate(self.route.stops):
            if self._light_read_at.get(k) != self._step:  # not read by _track: too far to matter until now
                self._read_light(k, stop, ego)
        actors = tuple(self._all_users(ego)) if observe else ()
        centre = self._s - EGO_LENGTH / 2  # distances in the Frame are from the ego's centre, like its x, y
        lights = tuple([frozen_instance(LightState, {"id": stop.light_id(self._light_links[k]), "x": stop.point[0],
                                                     "y": stop.point[1], "state": self._light_states[k],
                                                     "distance": stop.s - centre})
                        for k, stop in enumerate(self.route.stops)])
        speed = self._speed
        state = frozen_instance(EgoState, {
            "x": ego["x"], "y": ego["y"], "speed": speed, "accel": (speed - prev_speed) / DT if self._step else 0.0,
            "heading": ego["heading"], "length": EGO_LENGTH, "width": EGO_WIDTH, "lane_id": ego["lane_id"],
            "lane_index": ego["lane_index"], "lane_change": self._lane_change, "route_progress": self._s - self._s_start,
        })
        return frozen_instance(Frame, {
            "time": self._step / STEPS_PER_SECOND, "step": self._step, "ego": state, "actors": actors,
            "lights": lights, "goal_distance": max(self.route.goal_s - centre, 0.0), "events": events,
        })
