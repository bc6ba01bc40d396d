"""The SUMO backend (libsumo): Scenarios 1-5 behind the backend-neutral Frame.

Each episode starts libsumo with the episode's seed, lets background traffic run for `layout.warmup` seconds,
then inserts the ego on its route. The ego is driven by acceleration (its speed integrated here and set with
all of SUMO's safety checks off, speed mode 32) and, where the scenario has them, lane changes that SUMO
executes without checking the gaps (lane-change mode 0), so collisions and red-light running are possible and
are the driver's fault. Background traffic is SUMO's stochastic drivers.

Events each step:
- collision: reported by SUMO (`--collision.action warn`, junction checks on, physical overlap only) or found
  by geometry (the ego's footprint overlapping any vehicle's or pedestrian's oriented rectangle);
- red-light violation: the ego's front crosses the stop line of its signalised lane while its signal is red;
- goal: the ego's centre reaches the goal point on its route (Frame distances are from the ego's centre).

Speed: per step, the vehicles near the ego come from a libsumo context subscription (within `NEAR_RADIUS`)
and the pedestrians from getters on those within `PERSON_WATCH` at the last observed step, for the geometric
collision check. The full list of road users within `SENSOR_RANGE` is read with getters only for frames that are
observed (`step(control, observe=True)`, the default; DrivingEnv observes every fifth step). Measured with
libsumo 1.28: a 200 m context subscription costs SUMO about 1 µs per vehicle in range per step plus the Python
conversion, more than SUMO's own stepping of small scenarios; a person context subscription ~8 µs per step
even at 12 m.
"""
from __future__ import annotations

import math
import shutil
import tempfile
import weakref
from pathlib import Path

import numpy as np

from gtr2l.errors import UserError
from gtr2l.scenarios.frame import (COLLISION, GOAL, PEDESTRIAN, RED_LIGHT, VEHICLE, Control, EgoState, Event, Frame,
                                   LightState, RoadMap, RoadUser)
from gtr2l.scenarios.geometry import rectangles_overlap
from gtr2l.scenarios.observation import SENSOR_RANGE
from gtr2l.scenarios.sumo.binaries import load_libsumo
from gtr2l.scenarios.sumo.demand import EGO_ID, EGO_ROUTE_ID, route_xml
from gtr2l.scenarios.sumo.layouts import LAYOUTS, SumoLayout
from gtr2l.scenarios.sumo.netbuild import build_net
from gtr2l.scenarios.sumo.roadmap import build_road_map, load_net, route_geometry

DT = 0.1
STEPS_PER_SECOND = 10  # 1 / DT. Frame.time = step / 10, the double nearest that many tenths of a second: the
# value round(step * DT, 6) gives (checked for the first 2e6 steps) without round's decimal conversion
NEAR_RADIUS = 12.0  # metres (front to front) around the ego read every step for the collision check: two cars
# touch within 9.4 m front to front, plus 2.5 m a step at 25 m/s closing speed
EGO_LENGTH, EGO_WIDTH = 4.5, 1.8
PEDESTRIAN_SIZE = 0.5  # footprint side used for pedestrians in the geometric check
# Centre-to-centre distance beyond which `rectangles_overlap` rejects a pedestrian by its bounding-circle test (the
# same expression), checked first so that most watched pedestrians cost one getter and no call.
PEDESTRIAN_TOUCH = 0.5 * (math.hypot(EGO_LENGTH, EGO_WIDTH) + math.hypot(PEDESTRIAN_SIZE, PEDESTRIAN_SIZE))
PERSON_WATCH = 25.0  # m: pedestrians this close at an observed step are checked each step until the next one
# (the ego covers <= 12.5 m in a 0.5 s decision interval at 25 m/s, a pedestrian <= 0.75 m)
SPEED_MODE_NO_CHECKS = 32  # no safe speed, no accel/decel bounds, ignore right of way and red lights
LANE_CHANGE_MODE_NONE = 0  # no lane changes of its own; ours are executed without regard to others
LANE_CHANGE_TIMEOUT = 5.0  # s: give up waiting for a requested lane change to finish
INSERT_WAIT = 4.0  # s the ego waits for its start position (under --max-depart-delay 5) before trying elsewhere
INSERT_ATTEMPTS = 8
LIGHT_STATE = {"r": "r", "R": "r", "u": "r", "y": "y", "Y": "y", "g": "g", "G": "g", "s": "g", "o": "g", "O": "g"}
SUMO_OPTIONS = (
    "--step-length", str(DT), "--no-step-log", "true", "--no-warnings", "true", "--duration-log.disable", "true",
    "--xml-validation", "never", "--collision.action", "warn", "--collision.check-junctions", "true",
    "--collision.mingap-factor", "0", "--time-to-teleport", "-1", "--max-depart-delay", "5",
    "--lanechange.duration", "1.5",
)


def frozen_instance(cls, fields: dict):
    """An instance of the frozen dataclass `cls` (no __post_init__) whose __dict__ is `fields`, all of its fields,
    built several times faster than through its __init__, which pays an object.__setattr__ per field; the result
    is the identical object. The backend builds a Frame, an EgoState and a RoadUser per road user in range every
    observed step, which through __init__ is the largest part of its overhead. Callers pass a dict display:
    quicker than keyword arguments, and `fields` becomes the instance's own __dict__ (so pass a fresh one)."""
    obj = object.__new__(cls)
    object.__setattr__(obj, "__dict__", fields)
    return obj


def road_user(id: str, kind: str, x: float, y: float, speed: float, heading: float, length: float, width: float,
              accel: float = 0.0) -> RoadUser:
    """A RoadUser through `frozen_instance`, with positional arguments for the per-road-user loop."""
    return frozen_instance(RoadUser, {"id": id, "kind": kind, "x": x, "y": y, "speed": speed, "heading": heading,
                                      "length": length, "width": width, "accel": accel})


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
        unknown = set(options) - {"warmup"}
        if unknown:
            raise UserError(f"unknown option(s) {', '.join(sorted(unknown))} for the SUMO backend; valid: warmup")
        self.layout: SumoLayout = layout
        self.flow = flow
        self.warmup = float(options.get("warmup", layout.warmup))
        self._sumo = load_libsumo()
        self.net_path: Path = build_net(layout.name, layout.netconvert_options)
        self._net = load_net(self.net_path)
        self.route = route_geometry(self._net, layout)
        self._road_map: RoadMap | None = None
        self._workdir = Path(tempfile.mkdtemp(prefix=f"gtr2l-{layout.name}-"))
        self._cleanup = weakref.finalize(self, shutil.rmtree, self._workdir, True)
        self._running = False
        self._taken_over = False  # set when another SumoBackend of this process replaced our simulation
        self._lengths: dict[str, tuple[float, float, float]] = {}
        self._bind_libsumo()

    # -- Backend protocol ----------------------------------------------------------------------------------
    def reset(self, seed: int) -> Frame:
        """Start a fresh simulation for this seed, run the warm-up, insert the ego; the first Frame."""
        self.launch(int(seed))
        v, tc = self._sumo.vehicle, self._sumo.constants
        v.setSpeedMode(EGO_ID, SPEED_MODE_NO_CHECKS)
        v.setLaneChangeMode(EGO_ID, LANE_CHANGE_MODE_NONE)
        v.subscribe(EGO_ID, list(self._v))
        v.subscribeContext(EGO_ID, tc.CMD_GET_VEHICLE_VARIABLE, NEAR_RADIUS, list(self._v[:3]))
        self._step = 0
        self._speed = 0.0
        self._lane_change = 0
        self._lane_change_target = -1
        self._lane_change_since = 0.0
        self._goal_reached = False
        self._light_states: dict[int, str] = {}
        self._s = None
        self._odometer = 0.0
        self._lengths = {}
        self._listed: dict[str, tuple[tuple[float, float], RoadUser]] = {}  # standing vehicles of the last listing
        self._watched_persons: list[str] = []  # pedestrians near enough to touch the ego before the next listing
        ego = self._read_ego()
        self._s_start = self._s
        return self._frame(ego, (), observe=True)

    def step(self, control: Control, observe: bool = True) -> Frame:
        """Apply the ego control for one simulation step. With observe=False the Frame lists no road users
        (unless an event happened): DrivingEnv passes it for the steps inside a decision interval, whose Frames
        it reads only for their events."""
        if not self._running:
            raise SumoCrashError(self._not_running_reason())
        target = max(0.0, self._speed + float(control.accel) * DT)
        try:
            self._set_speed(EGO_ID, target)
            if control.lane_change and self.layout.lane_change:
                self._request_lane_change(int(np.sign(control.lane_change)))
            self._simulation_step()
            self._step += 1
            ego = self._read_ego()
            events = self._events(ego)
            frame = self._frame(ego, events, observe or bool(events))
        except _sumo_errors(self._sumo) as err:
            self._abandon()
            if self._goal_reached:  # the ego drove on past its goal to the end of its route and left
                raise SumoCrashError("this episode is over (the ego passed its goal and left the road); "
                                     "call reset() to start a new one") from err
            raise SumoCrashError(f"SUMO failed at t={self._step * DT:.1f}s of the {self.layout.name!r} episode "
                                 f"({err}); call reset() to start a new episode") from err
        return frame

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
        self._set_speed = bind("vehicle", "setSpeed")
        self._ego_results = bind("vehicle", "getSubscriptionResults")
        self._near_results = bind("vehicle", "getContextSubscriptionResults")
        self._collisions = bind("simulation", "getCollisions")
        self._light_state = bind("trafficlight", "getRedYellowGreenState")
        self._vehicle_getters = tuple(bind("vehicle", name)
                                      for name in ("getPosition", "getAngle", "getSpeed", "getAcceleration", "getIDList"))
        self._person_getters = tuple(bind("person", name) for name in ("getPosition", "getAngle", "getSpeed", "getIDList"))
        tc = s.constants
        # The ego's subscription (the first three are also read for the vehicles near it).
        self._v = (tc.VAR_POSITION, tc.VAR_ANGLE, tc.VAR_SPEED, tc.VAR_LANE_ID, tc.VAR_LANE_INDEX,
                   tc.VAR_LANEPOSITION, tc.VAR_ROUTE_INDEX, tc.VAR_DISTANCE, tc.VAR_LANEPOSITION_LAT)

    # -- per-step reading ----------------------------------------------------------------------------------
    def _read_ego(self) -> dict:
        """The ego's subscribed state this step; also advances its route coordinate self._s (front bumper)."""
        r = self._ego_results(EGO_ID)
        if not r:  # gone: arrived at the end of its route (after the goal) or removed
            raise self._sumo.TraCIException("the ego vehicle left the simulation")
        pos_k, ang_k, spd_k, lane_k, idx_k, lpos_k, ridx_k, dist_k, lat_k = self._v
        angle = r[ang_k]
        heading = math.radians(90.0 - angle)
        fx, fy = r[pos_k]
        c, s = math.cos(heading), math.sin(heading)
        lane_id = r[lane_k]
        odometer = r[dist_k]
        if lane_id.startswith(":") and self._s is not None:  # inside a junction: continue by the odometer
            self._s += odometer - self._odometer
        else:
            self._s = self.route.starts[r[ridx_k]] + r[lpos_k]
        self._odometer = odometer
        return {"front": (fx, fy), "x": fx - c * EGO_LENGTH / 2, "y": fy - s * EGO_LENGTH / 2, "heading": heading,
                "speed": r[spd_k], "lane_id": lane_id, "lane_index": r[idx_k], "route_index": r[ridx_k],
                "lat": r[lat_k]}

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
        if not self._lane_change:
            return
        done = ego["lane_index"] == self._lane_change_target and abs(ego["lat"]) < 0.05
        if done or self._step * DT - self._lane_change_since > LANE_CHANGE_TIMEOUT:
            self._lane_change, self._lane_change_target = 0, -1

    def _geometric_hits(self, ego: dict, skip: set[str]) -> list[tuple[str, str]]:
        """(id, kind) of the road users whose footprint overlaps the ego's: the vehicles within NEAR_RADIUS (the
        ego's context subscription) and the pedestrians that were within PERSON_WATCH at the last observed step
        (read with getters: a person context subscription costs SUMO ~8 µs a step, several times more). Vehicle
        positions are front bumpers; most users are rejected on the distance alone (pedestrians by
        rectangles_overlap's own first test, done before building their footprint)."""
        fx, fy = ego["front"]
        me = (ego["x"], ego["y"], ego["heading"], EGO_LENGTH, EGO_WIDTH)
        hits = []
        pos_k, ang_k = self._v[:2]
        sizes = self._lengths
        for vid, r in self._near_results(EGO_ID).items():
            if vid == EGO_ID or vid in skip:
                continue
            x, y = r[pos_k]
            length, width, _ = sizes.get(vid) or self._size(vid)
            reach = EGO_LENGTH + length + 0.5 * (EGO_WIDTH + width)  # front-to-front distance that can touch
            if (x - fx) ** 2 + (y - fy) ** 2 > reach * reach:
                continue
            h = math.radians(90.0 - r[ang_k])
            footprint = (x - math.cos(h) * 0.5 * length, y - math.sin(h) * 0.5 * length, h, length, width)
            if rectangles_overlap(me, footprint):
                hits.append((vid, VEHICLE))
        if self._watched_persons:
            get_pos, get_angle = self._person_getters[:2]
            cx, cy = me[0], me[1]
            touch2 = PEDESTRIAN_TOUCH * PEDESTRIAN_TOUCH
            for pid in self._watched_persons:
                try:
                    x, y = get_pos(pid)
                except self._sumo.TraCIException:  # arrived since the last listing
                    continue
                dx, dy = x - cx, y - cy
                if dx * dx + dy * dy > touch2 or pid in skip:
                    continue
                footprint = (x, y, math.radians(90.0 - get_angle(pid)), PEDESTRIAN_SIZE, PEDESTRIAN_SIZE)
                if rectangles_overlap(me, footprint):
                    hits.append((pid, PEDESTRIAN))
        return hits

    def _all_users(self, ex: float, ey: float) -> list[RoadUser]:
        """Every road user within SENSOR_RANGE of the ego's front (ex, ey), read with getters (observed frames
        only). Written for speed: it runs over every vehicle of the simulation. A vehicle standing still at the
        same spot as in the last listing is the same RoadUser (same position means it did not move this step,
        so its speed is 0 and its heading unchanged): queues cost one getter per vehicle, not four."""
        get_pos, get_angle, get_speed, get_acc, get_ids = self._vehicle_getters
        sizes, cos, sin, rad = self._lengths, math.cos, math.sin, math.radians
        r2 = SENSOR_RANGE * SENSOR_RANGE
        last, standing = self._listed, {}
        out = []
        append = out.append
        for vid in get_ids():
            front = get_pos(vid)
            x, y = front
            dx, dy = x - ex, y - ey
            if dx * dx + dy * dy > r2 or vid == EGO_ID:
                continue
            seen = last.get(vid)
            if seen is not None and seen[0] == front:
                standing[vid] = seen
                append(seen[1])
                continue
            length, width, half = sizes.get(vid) or self._size(vid)
            h = rad(90.0 - get_angle(vid))
            speed, acc = get_speed(vid), get_acc(vid)
            user = road_user(vid, VEHICLE, x - cos(h) * half, y - sin(h) * half, speed, h, length, width, acc)
            if speed == 0.0 and acc == 0.0:
                standing[vid] = (front, user)
            append(user)
        self._listed = standing
        if self.layout.walkers:
            get_pos, get_angle, get_speed, get_ids = self._person_getters
            watch2, watched = PERSON_WATCH * PERSON_WATCH, []
            for pid in get_ids():
                x, y = get_pos(pid)
                dx, dy = x - ex, y - ey
                d2 = dx * dx + dy * dy
                if d2 <= r2:
                    append(road_user(pid, PEDESTRIAN, x, y, get_speed(pid), rad(90.0 - get_angle(pid)),
                                     PEDESTRIAN_SIZE, PEDESTRIAN_SIZE))
                    if d2 <= watch2:
                        watched.append(pid)
            self._watched_persons = watched
        return out

    def _size(self, vid: str) -> tuple[float, float, float]:
        """(length, width, half the length) of a vehicle, read once per episode."""
        length, width = self._sumo.vehicle.getLength(vid), self._sumo.vehicle.getWidth(vid)
        size = self._lengths[vid] = (length, width, 0.5 * length)
        return size

    # -- events ----------------------------------------------------------------------------------------------
    def _events(self, ego: dict) -> tuple[Event, ...]:
        events: list[Event] = []
        hit: set[str] = set()
        for c in self._collisions():
            if c.collider == EGO_ID or c.victim == EGO_ID:
                other = c.victim if c.collider == EGO_ID else c.collider
                hit.add(other)
                events.append(Event(COLLISION, f"sumo:{c.type}", other))
        for uid, kind in self._geometric_hits(ego, hit):
            events.append(Event(COLLISION, f"geometry:{kind}", uid))
        s_prev = self._s_prev
        for k, stop in enumerate(self.route.stops):
            if s_prev < stop.s <= self._s and self._light_states.get(k) == "r":
                events.append(Event(RED_LIGHT, stop.tls_id, stop.light_id(self._stop_link(stop, self._last_ego))))
        if not self._goal_reached and self._s - EGO_LENGTH / 2 >= self.route.goal_s:
            self._goal_reached = True
            events.append(Event(GOAL))
        return tuple(events)

    def _stop_link(self, stop, ego: dict) -> int:
        on_approach = ego["route_index"] == stop.edge_index and not ego["lane_id"].startswith(":")
        return stop.link_for_lane(ego["lane_index"]) if on_approach else stop.nominal_link

    # -- the Frame -------------------------------------------------------------------------------------------
    def _frame(self, ego: dict, events: tuple[Event, ...], observe: bool) -> Frame:
        actors = tuple(self._all_users(*ego["front"])) if observe else ()
        centre = self._s - EGO_LENGTH / 2  # distances in the Frame are from the ego's centre, like its x, y
        lights = []
        for k, stop in enumerate(self.route.stops):
            link = self._stop_link(stop, ego)
            state = LIGHT_STATE.get(self._light_state(stop.tls_id)[link], "g")
            self._light_states[k] = state
            lights.append(frozen_instance(LightState, {"id": stop.light_id(link), "x": stop.point[0], "y": stop.point[1],
                                                       "state": state, "distance": stop.s - centre}))
        prev_speed, speed = self._speed, ego["speed"]
        self._speed = speed
        self._update_lane_change(ego)
        self._last_ego = ego
        self._s_prev = self._s
        state = frozen_instance(EgoState, {
            "x": ego["x"], "y": ego["y"], "speed": speed, "accel": (speed - prev_speed) / DT if self._step else 0.0,
            "heading": ego["heading"], "length": EGO_LENGTH, "width": EGO_WIDTH, "lane_id": ego["lane_id"],
            "lane_index": ego["lane_index"], "lane_change": self._lane_change, "route_progress": self._s - self._s_start,
        })
        return frozen_instance(Frame, {
            "time": self._step / STEPS_PER_SECOND, "step": self._step, "ego": state, "actors": actors,
            "lights": tuple(lights), "goal_distance": max(self.route.goal_s - centre, 0.0), "events": events,
        })
