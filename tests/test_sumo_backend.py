"""SUMO backend pieces: net cache, road map, collision geometry, bad input, crash recovery."""

import dataclasses
import math
import shutil

import numpy as np
import pytest

from gtr2l.errors import UserError
from gtr2l.scenarios import ScenarioError, make_env
from gtr2l.scenarios.frame import COLLISION, PEDESTRIAN, RED_LIGHT, VEHICLE, Control, Frame, RoadUser
from gtr2l.scenarios.geometry import rectangles_overlap
from gtr2l.scenarios.sumo import backend as backend_module
from gtr2l.scenarios.sumo import binaries
from gtr2l.scenarios.sumo.backend import EGO_LENGTH, SumoBackend, SumoCrashError
from gtr2l.scenarios.sumo.binaries import load_libsumo
from gtr2l.scenarios.sumo.layouts import LAYOUTS
from gtr2l.scenarios.sumo.netbuild import NETS_DIR, build_net
from gtr2l.scenarios.sumo.simulation import DT


# -- geometry -------------------------------------------------------------------------------------------------
def test_rectangles_overlap_hand_cases():
    car = (0.0, 0.0, 0.0, 4.0, 2.0)  # x in [-2, 2], y in [-1, 1]
    assert rectangles_overlap(car, (3.9, 0.0, 0.0, 4.0, 2.0))  # bumpers overlap by 0.1 m
    assert not rectangles_overlap(car, (4.1, 0.0, 0.0, 4.0, 2.0))
    assert not rectangles_overlap(car, (0.0, 2.1, 0.0, 4.0, 2.0))  # side by side, 0.1 m apart
    # A 2 x 2 square rotated 45 degrees reaches sqrt(2) = 1.414 m ahead of and behind its centre along x:
    # centred 3.2 m ahead its corner is at x = 1.79 < 2 (overlap), centred 3.5 m ahead at 2.09 > 2 (clear).
    assert rectangles_overlap(car, (3.2, 0.0, math.pi / 4, 2.0, 2.0))
    assert not rectangles_overlap(car, (3.5, 0.0, math.pi / 4, 2.0, 2.0))
    # A pedestrian square just beyond the front-left corner: separated on both axes.
    assert not rectangles_overlap(car, (2.4, 1.4, 0.0, 0.5, 0.5))


def test_backend_frames_have_every_field():
    """Frames and road users are built without __init__ (frozen_instance): a field missed would break to_dict."""
    fields = {f.name for f in dataclasses.fields(RoadUser)}
    for name, flow in (("two-signals", "1"), ("ped-left-turn", "default")):
        b = SumoBackend(name, flow=flow)
        try:
            frames = [b.reset(0)] + [b.step(Control(1.0), observe=k % 2 == 0) for k in range(6)]
            for frame in frames:
                assert Frame.from_dict(frame.to_dict()) == frame
                assert all(set(a.__dict__) == fields for a in frame.actors)
            assert frames[0].actors and frames[-2].actors and not frames[-1].actors
            if name == "two-signals":
                assert frames[-1].lights
            else:
                assert {a.kind for a in frames[0].actors} == {VEHICLE, PEDESTRIAN}
        finally:
            b.close()


def _interval_by_steps(b, control, observe_every_step: bool = False):
    """One decision interval as five step() calls (as DrivingEnv stepped it before advance): its last Frame and
    all its events, stopping at a collision or the goal. Only the last step is observed unless asked."""
    events = []
    for k in range(5):
        frame = b.step(control, observe=observe_every_step or k == 4)
        events += frame.events
        if frame.collided or frame.reached_goal:
            break
    return frame, tuple(events)


def test_advance_is_the_steps_it_replaces():
    """advance(control, n) ends where n step() calls end, with their events, and stops at a collision."""
    b = SumoBackend("left-turn", flow="2")
    try:
        for seed in range(40):  # the first seed on which full throttle collides between two decision steps
            by_step = []
            b.reset(seed)
            while not by_step or not (by_step[-1][0].collided or by_step[-1][0].reached_goal):
                by_step.append(_interval_by_steps(b, Control(2.5)))
            if by_step[-1][0].collided and by_step[-1][0].step % 5:
                break
        assert by_step[-1][0].collided
        b.reset(seed)
        by_advance = [b.advance(Control(2.5), 5) for _ in by_step]
        assert by_advance == by_step
        assert by_step[-1][0].actors and by_step[-1][0].step % 5  # it stopped mid-interval, a complete Frame
    finally:
        b.close()


def test_an_ego_that_arrives_at_its_route_end_has_reached_its_goal(monkeypatch):
    """With a goal 5 m before its route's end (as S1 had), an ego faster than ~27 m/s can take its centre past
    the goal and its front past the end in one step, and SUMO removes it before it is read. That step must
    report the goal (it has driven past it), not a SumoCrashError. IDM drives each episode to 30 m before the
    goal, then the ego floors it."""
    import dataclasses

    from gtr2l.agents.idm import IDMDriver
    from gtr2l.scenarios.env import action_to_control
    from gtr2l.scenarios.registry import get_spec

    spec = get_spec("left-turn")
    driver = IDMDriver(spec)
    layouts = dict(backend_module.LAYOUTS)
    layouts["left-turn"] = dataclasses.replace(layouts["left-turn"], goal_before_end=5.0)
    monkeypatch.setattr(backend_module, "LAYOUTS", layouts)
    b = SumoBackend("left-turn", flow="1")
    arrived = load_libsumo().simulation.getArrivedIDList  # the vehicles SUMO removed at their route's end this step
    arrivals = []
    goals = 0
    try:
        for seed in range(30):
            frame = b.reset(seed)
            for _ in range(600):
                control = action_to_control(driver.act(frame), spec) if frame.goal_distance > 30 else Control(60.0)
                frame, events = b.advance(control, 5)
                if frame.collided or frame.reached_goal:
                    break
            assert frame.collided or frame.reached_goal
            goals += frame.reached_goal
            if frame.reached_goal and "ego" in arrived():  # gone before it was read: the goal seen as its arrival
                arrivals.append(frame.step)
        assert goals >= 2 and arrivals, (goals, arrivals)  # and some goals were seen only as the arrival
    finally:
        b.close()


# -- net cache ------------------------------------------------------------------------------------------------
def test_net_is_rebuilt_when_a_source_changes(tmp_path):
    nets = tmp_path / "nets"
    shutil.copytree(NETS_DIR / "left-turn", nets / "left-turn")
    cache = tmp_path / "cache"
    first = build_net("left-turn", nets_dir=nets, cache=cache)
    built = first.stat().st_mtime_ns
    assert build_net("left-turn", nets_dir=nets, cache=cache) == first and first.stat().st_mtime_ns == built
    edges = nets / "left-turn" / "left-turn.edg.xml"
    old = 'id="S2C" from="S" to="C" priority="3" numLanes="1" speed="13.89"'
    assert old in edges.read_text()
    edges.write_text(edges.read_text().replace(old, old.replace("13.89", "11.11")))
    second = build_net("left-turn", nets_dir=nets, cache=cache)
    assert second != first and second.is_file()
    assert 'speed="11.11"' in second.read_text() and 'speed="11.11"' not in first.read_text()


# -- road map ---------------------------------------------------------------------------------------------------
def test_left_turn_road_map():
    b = SumoBackend("left-turn")
    try:
        m = b.road_map()
        kinds = {lane.kind for lane in m.lanes}
        assert {"driving", "internal"} <= kinds
        assert any(a.kind == "junction" and a.id == "C" for a in m.areas)
        assert m.stop_lines == ()  # unsignalised
        assert m.route[0] == (1.6, -150.0) and m.goal == (-60.0, 1.6)  # the south arm's lane -> 60 m into the west exit
        assert m.bounds == (-150.0, -150.0, 150.0, 150.0)
        assert type(m).from_dict(m.to_dict()) == m
    finally:
        b.close()


# -- bad input ---------------------------------------------------------------------------------------------------
def test_bad_scenario_flow_and_option():
    with pytest.raises(ScenarioError, match="unknown scenario 'nope'.*left-turn"):
        make_env("nope")
    with pytest.raises(ScenarioError, match="unknown flow '3'.*1, 2"):
        make_env("left-turn", flow="3")
    with pytest.raises(UserError, match="unknown SUMO scenario"):
        SumoBackend("highway")
    with pytest.raises(UserError, match="unknown option.*colour"):
        SumoBackend("left-turn", colour="red")


def test_missing_sumo_binary_names_it_and_the_fix(monkeypatch, tmp_path):
    monkeypatch.setattr(binaries, "sumo_home", lambda: tmp_path)
    with pytest.raises(UserError, match="netconvert.*pip install eclipse-sumo"):
        binaries.sumo_binary("netconvert")


# -- crashes and one simulation per process -----------------------------------------------------------------
def test_crash_mid_episode_raises_clearly_and_reset_recovers():
    b = SumoBackend("left-turn")
    try:
        b.reset(3)
        b.step(Control(0.0))
        load_libsumo().close()  # the simulation dies under the backend
        with pytest.raises(SumoCrashError, match="SUMO failed.*reset"):
            b.step(Control(0.0))
        with pytest.raises(SumoCrashError, match="reset"):
            b.step(Control(0.0))
        frame = b.reset(3)
        assert frame.step == 0 and b.step(Control(0.0)).step == 1
    finally:
        b.close()


def test_a_second_backend_takes_over_the_process_simulation():
    first, second = SumoBackend("left-turn"), SumoBackend("left-turn", flow="2")
    try:
        first.reset(1)
        second.reset(2)  # first was never closed
        with pytest.raises(SumoCrashError, match="replaced by another SumoBackend"):
            first.step(Control(0.0))
        assert second.step(Control(0.0)).step == 1
        first.reset(1)
        assert first.step(Control(0.0)).step == 1
    finally:
        first.close()
        second.close()
    with pytest.raises(load_libsumo().FatalTraCIError):  # closing the owner closed the process's simulation
        load_libsumo().simulation.getTime()


def test_geometric_detection_catches_what_sumo_misses(monkeypatch):
    b = SumoBackend("left-turn", flow="2")
    try:
        monkeypatch.setattr(b.collisions, "sumo_reported", lambda: [])  # SUMO's own detector silenced
        events = []
        for seed in range(40):  # full throttle through the junction until some episode hits a foe
            frame = b.reset(seed)
            while not (events or frame.reached_goal):
                frame = b.step(Control(3.0))
                events += [e for e in frame.events if e.kind == COLLISION]
            if events:
                break
        assert events and events[0].detail.startswith("geometry:")
    finally:
        b.close()


# -- Scenario 3: lights, red-light violations, lane changes -------------------------------------------------------
def test_red_light_violation_exactly_when_crossing_on_red():
    """Driving at a constant 10 m/s through both signals: an event iff the front crossed a stop line on red."""
    b = SumoBackend("two-signals", flow="1")
    crossed = {"r": 0, "other": 0}
    try:
        for seed in range(4):
            prev = b.reset(seed)
            for _ in range(900):
                frame = b.step(Control(0.0))
                violations = [e for e in frame.events if e.kind == RED_LIGHT]
                for before, now in zip(prev.lights, frame.lights):
                    if before.distance > EGO_LENGTH / 2 >= now.distance:  # the front passed this stop line
                        on_red = before.state == "r"
                        crossed["r" if on_red else "other"] += 1
                        assert bool([e for e in violations if e.actor_id == before.id]) == on_red
                if frame.collided or frame.reached_goal:
                    break
                prev = frame
        assert crossed["r"] >= 1 and crossed["other"] >= 1, crossed
    finally:
        b.close()


def test_advance_reports_red_light_violations_as_stepping_does():
    """advance() reads a signal only near its stop line (and for the Frame it returns): driving through both
    signals of S3 it reports the same violations, and the same Frames, as observing every step does."""
    b = SumoBackend("two-signals", flow="1")
    violations = 0
    try:
        for seed in range(4):
            by_step = []
            b.reset(seed)
            while not by_step or not (by_step[-1][0].collided or by_step[-1][0].reached_goal):
                # every step observed: every light read every step
                by_step.append(_interval_by_steps(b, Control(0.0), observe_every_step=True))
                if by_step[-1][0].time > 120:
                    break
            b.reset(seed)
            by_advance = [b.advance(Control(0.0), 5) for _ in by_step]
            assert by_advance == by_step
            violations += sum(e.kind == RED_LIGHT for _, events in by_step for e in events)
        assert violations >= 1
    finally:
        b.close()


def test_two_signals_lights_and_road_map():
    b = SumoBackend("two-signals")
    try:
        frame = b.reset(0)
        assert [lt.id.split(":")[0] for lt in frame.lights] == ["J1", "J2"]
        assert frame.lights[1].distance - frame.lights[0].distance == pytest.approx(470.0, abs=25.0)
        assert all(lt.state in ("r", "y", "g") for lt in frame.lights)
        m = b.road_map()
        ids = {sl.light_id for sl in m.stop_lines}
        assert {lt.id for lt in frame.lights} <= ids  # the ego's signals have stop lines on the map
        assert len(m.stop_lines) == 2 * (
            2 * 3 + 2 * 2
        )  # per junction: two 3-lane arterial and two 2-lane side approaches
    finally:
        b.close()


def test_lane_change_is_executed_and_reported():
    b = SumoBackend("two-signals", flow="1")
    try:
        frame = b.reset(2)
        assert frame.ego.lane_index == 0 and frame.ego.lane_change == 0
        frame = b.step(Control(0.0, lane_change=-1))  # no lane to the right: ignored
        assert frame.ego.lane_change == 0
        frame = b.step(Control(0.0, lane_change=1))
        seen = [frame.ego.lane_change]
        for _ in range(40):
            frame = b.step(Control(0.0))
            seen.append(frame.ego.lane_change)
        assert frame.ego.lane_index == 1 and frame.ego.lane_change == 0 and 1 in seen
    finally:
        b.close()


# -- Scenario 5: pedestrians ------------------------------------------------------------------------------------
def test_pedestrians_are_road_users_and_crossings_are_mapped():
    b = SumoBackend("ped-left-turn", flow="default")
    try:
        frame = b.reset(0)
        walkers = [a for a in frame.actors if a.kind == PEDESTRIAN]
        assert walkers and all(a.speed <= 1.5 for a in walkers)  # 1.25 m/s x speed factor in [0.8, 1.2]
        assert any(1.0 <= a.speed for a in walkers)  # (others wait at a crossing or slow at a corner)
        m = b.road_map()
        kinds = {lane.kind for lane in m.lanes}
        assert {"driving", "sidewalk", "crossing"} <= kinds
        assert any(a.kind == "walkingarea" for a in m.areas)
        # The ego starts in the left driving lane (the sidewalk is lane 0) and cannot change onto the sidewalk.
        assert frame.ego.lane_index == 2
        frame = b.step(Control(0.0, lane_change=-1))
        for _ in range(30):
            frame = b.step(Control(0.0, lane_change=-1))
        assert frame.ego.lane_index == 1
        # The walkers listed (tracked from departures; arrivals dropped at the listing) are those person.getIDList
        # has in range, in order, also after some have arrived.
        person = load_libsumo().person
        walking_at_first = set(person.getIDList())
        for k in range(12):
            e = frame.ego
            front = e.x + math.cos(e.heading) * EGO_LENGTH / 2, e.y + math.sin(e.heading) * EGO_LENGTH / 2
            in_range = [p for p in person.getIDList() if math.dist(person.getPosition(p), front) <= 200.0]
            assert [a.id for a in frame.actors if a.kind == PEDESTRIAN] == in_range and len(in_range) > 3
            for _ in range(20):  # decision intervals, as DrivingEnv runs them: persons listed at their end only
                frame, _ = b.advance(Control(-3.0), 5)
        assert walking_at_first - set(person.getIDList()), "no pedestrian arrived during the test"
    finally:
        b.close()


def test_pedestrians_stay_within_the_motion_bounds():
    """The geometric check skips a watched walker while it cannot have closed on the ego: every walker must stay
    within motion_bounds.walker_reach(k) of where it was k steps before. The bound's walking part comes from the
    walker type (desiredMaxSpeed 1.25 m/s x speedFactor <= 1.2); walkers also jump ~2 m sideways when stepping
    onto a walking area or crossing (PEDESTRIAN_JUMP covers it)."""
    b = SumoBackend("ped-left-turn", flow="default")
    person = load_libsumo().person
    try:
        worst = 0.0
        for seed in (1, 11):
            b.reset(seed)
            assert b.motion_bounds.walker_step == pytest.approx(1.5 * DT)
            tracks: dict[str, list] = {}
            for _ in range(400):
                b.step(Control(-3.0), observe=False)  # the ego waits; the walkers walk
                for p in person.getIDList():
                    tracks.setdefault(p, []).append(person.getPosition(p))
            for track in tracks.values():
                for k in range(1, 11):
                    for a, z in zip(track, track[k:]):
                        worst = max(worst, math.dist(a, z) / b.motion_bounds.walker_reach(k))
        assert 0.2 < worst < 1.0  # some walkers jumped, none beyond the bound
    finally:
        b.close()


def test_composite_has_a_roundabout_and_one_signal():
    b = SumoBackend("composite", flow="mixed")
    try:
        m = b.road_map()
        assert sum(a.kind == "roundabout" for a in m.areas) == 1
        assert [stop.tls_id for stop in b.route.stops] == ["J3"]
        assert b.route.goal_s > 2000.0
    finally:
        b.close()


def test_driving_on_after_the_goal_ends_with_a_clear_error():
    b = SumoBackend("left-turn", warmup=0.0)
    try:
        b.reset(0)
        goal = False
        with pytest.raises(SumoCrashError, match="episode is over.*reset"):
            for _ in range(600):
                goal |= b.step(Control(1.0)).reached_goal
        assert goal
        assert b.reset(0).step == 0
    finally:
        b.close()


def test_pedestrian_overlap_is_a_collision_by_geometry(monkeypatch):
    b = SumoBackend("ped-left-turn", flow="default")
    try:
        frame = b.reset(0)
        monkeypatch.setattr(b.collisions, "sumo_reported", lambda: [])  # SUMO's own detector silenced
        walker = next(a for a in frame.actors if a.kind == PEDESTRIAN).id

        def put_in_front_of_ego(frame):  # 1 m ahead of the ego's centre: inside its footprint
            e = frame.ego
            x, y = e.x + math.cos(e.heading), e.y + math.sin(e.heading)
            load_libsumo().person.moveToXY(walker, "", x, y, keepRoute=2)

        put_in_front_of_ego(frame)
        frame = b.step(Control(-3.0))  # observed: lists the walker near the ego, so it is watched from now on
        put_in_front_of_ego(frame)
        frame = b.step(Control(-3.0), observe=False)
        hits = [e for e in frame.events if e.kind == COLLISION]
        assert [(e.actor_id, e.detail) for e in hits] == [(walker, "geometry:pedestrian")]
    finally:
        b.close()


# -- reading less each step: the ego's lane and the watched road users ------------------------------------------
def _drive(b, seed: int, controls, steps_per_call: int = 5):
    """Frames and events of one episode driven by `controls` (a Control per call), stopping at its end."""
    out = [b.reset(seed)]
    for control in controls:
        frame, events = b.advance(control, steps_per_call)
        out.append((frame, events))
        if frame.collided or frame.reached_goal:
            break
    return out


def test_reading_the_ego_lane_only_where_it_matters_changes_nothing():
    """The ego's lane is read on the steps where it can matter (a junction, a lane's end, a stop line, the
    goal, a lane change) and the route coordinate moves on by speed * DT elsewhere. Every Frame and event must
    be what the reference mode (the lane read every step) gives: through S3's two signals (red-light checks),
    S5's left turn (a junction, lane changes) and S1 up to its goal."""
    plans = {
        "two-signals": ("1", [Control(1.0)] * 30 + [Control(0.0)] * 60),
        "ped-left-turn": ("default", [Control(1.5), Control(1.5, 1)] * 6 + [Control(0.5)] * 60),
        "left-turn": ("1", [Control(2.0)] * 80),
    }
    for name, (flow, controls) in plans.items():
        fast, reference = SumoBackend(name, flow=flow), SumoBackend(name, flow=flow, reference=True)
        try:
            for seed in (0, 3):
                assert _drive(fast, seed, controls) == _drive(reference, seed, controls), (name, seed)
        finally:
            fast.close()
            reference.close()


def _plans(rng, lane_change: bool):
    """(controls, steps per call) of the drives compared: full throttle into traffic, an ego standing while
    traffic passes (long calls that outlast the watch and list afresh), and random controls."""
    random = [Control(float(rng.uniform(-4.0, 3.0)), int(rng.integers(-1, 2)) if lane_change else 0) for _ in range(60)]
    return (([Control(3.0)] * 80, 5), ([Control(-3.0)] * 10, 40), (random, int(rng.integers(1, 8))))


@pytest.mark.parametrize("name", list(LAYOUTS))
def test_the_fast_path_finds_what_the_reference_mode_finds(name, monkeypatch):
    """The default backend reads, between listings, only the road users that may have come close enough to touch
    the ego (by motion_bounds), the ego's lane and the signals only where they matter, and reuses standing
    vehicles' RoadUsers; the reference mode reads everything every step. On every SUMO scenario both must give
    the same Frames and events: with SUMO's own detector silenced (so geometry finds every collision) and under
    the paper's model where it applies, at unsignalised junctions (geometric overlaps are then `overlap` events,
    which end nothing, so many are compared)."""
    flow = LAYOUTS[name].flows[0]
    geometric = 0
    signalised = bool(SumoBackend(name, flow=flow).route.stops)
    for collision in ("physical",) if signalised else ("physical", "paper"):
        fast = SumoBackend(name, flow=flow, collision=collision)
        reference = SumoBackend(name, flow=flow, collision=collision, reference=True)
        if collision == "physical":
            for b in (fast, reference):
                monkeypatch.setattr(b.collisions, "sumo_reported", lambda: [])
        try:
            for seed in range(3):
                for controls, steps in _plans(np.random.default_rng([seed, 5]), LAYOUTS[name].lane_change):
                    a, b = _drive(fast, seed, controls, steps), _drive(reference, seed, controls, steps)
                    assert a == b, (name, collision, seed, steps)
                    geometric += sum(e.detail.startswith("geometry:") for _, events in a[1:] for e in events)
        finally:
            fast.close()
            reference.close()
    assert geometric >= 1, f"{name}: no geometric hit was compared"


@pytest.mark.parametrize(
    "name, flow", [("left-turn", "2"), ("two-signals", "2"), ("composite", "mixed"), ("ped-left-turn", "default")]
)
def test_vehicles_stay_within_the_motion_bounds(name, flow):
    """A watched vehicle is not read while it cannot have come close enough: every vehicle's front must stay
    within motion_bounds.vehicle_reach(k, v) of where it was, at speed v, k steps before, through junctions, the
    roundabout and highway lane changes, and no vehicle may go faster than the bound's speed cap. The bounds come
    from the vehicle types the scenario declares (S1-S2: FNI-RL's four types, accel <= 3, maxSpeed <= 15;
    S3-S5: "car", accel 2.6, SUMO's passenger maxSpeed)."""
    libsumo = load_libsumo()
    b = SumoBackend(name, flow=flow)
    try:
        b.reset(2)
        bounds = b.motion_bounds
        assert (bounds.vehicle_accel, bounds.vehicle_speed_cap) == (
            (3.0, 15.0) if name == "left-turn" else (2.6, pytest.approx(200 / 3.6))
        )
        tracks: dict[str, list] = {}
        for _ in range(300):
            b.step(Control(-3.0), observe=False)  # the ego waits at its start; the traffic drives
            for vid in libsumo.vehicle.getIDList():
                if vid != "ego":
                    tracks.setdefault(vid, []).append((libsumo.vehicle.getPosition(vid), libsumo.vehicle.getSpeed(vid)))
        worst = 0.0
        for track in tracks.values():
            assert max(v for _, v in track) <= bounds.vehicle_speed_cap
            for k in range(1, 11):
                for (a, v), (z, _) in zip(track, track[k:]):
                    worst = max(worst, math.dist(a, z) / bounds.vehicle_reach(k, v))
    finally:
        b.close()
    assert 0.3 < worst < 1.0, worst  # vehicles used much of the bound, none went beyond it
