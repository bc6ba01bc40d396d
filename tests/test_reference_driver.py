"""The reference driver certifies the SUMO scenarios passable; both collision models detect a staged crash."""

import math
import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from gtr2l.scenarios import make_env
from gtr2l.scenarios.frame import COLLISION, OVERLAP, Control
from gtr2l.scenarios.sumo.backend import PAPER_CHECK_STEPS, SumoBackend, paper_rule_hit
from gtr2l.scenarios.sumo.binaries import load_libsumo
from gtr2l.scenarios.sumo.demand import EGO_ROUTE_ID
from gtr2l.training.evaluate import make_policy, run_episode


# Seeds 0..9 are tuning seeds, never the evaluation seeds of docs/results/scenarios.md. S4's episodes are up to 360 s
# of traffic each (a minute or two of CPU for ten): its seeds run in two processes (libsumo hosts one simulation per
# process), so that the check stays in the default suite.
@pytest.mark.parametrize("flow", ["1", "2"])
@pytest.mark.parametrize("name", ["left-turn", "crossing"])
def test_reference_driver_passes_s1_s2(name, flow):
    _assert_passes(name, flow, range(10))


@pytest.mark.parametrize("name", ["ped-left-turn", "two-signals", "composite"])
def test_reference_driver_passes_s3_s5(name):
    _assert_passes(name, None, range(10), processes=2 if name == "composite" else 1)


def reference_outcomes(name: str, flow: str | None, seeds) -> dict[int, str]:
    """Each seed's outcome ("goal", "collision", "violation", "timeout") with the reference driver driving."""
    env = make_env(name, flow=flow)
    try:
        policy = make_policy("reference", env, None, shield=False)
        outcomes = {}
        for seed in seeds:
            r = run_episode(env, policy, seed)
            outcomes[seed] = (
                "goal" if r.success else "collision" if r.collision else "violation" if r.violation else "timeout"
            )
        return outcomes
    finally:
        env.close()


def _assert_passes(name, flow, seeds, processes=1):
    seeds = list(seeds)
    if processes == 1:
        outcomes = reference_outcomes(name, flow, seeds)
    else:
        parts = [seeds[i::processes] for i in range(processes)]
        with ProcessPoolExecutor(processes, mp_context=multiprocessing.get_context("spawn")) as pool:
            outcomes = {}
            for part in pool.map(reference_outcomes, [name] * processes, [flow] * processes, parts):
                outcomes.update(part)
    passed = sum(o == "goal" for o in outcomes.values())
    assert passed >= len(outcomes) - 1, f"{name} flow {flow}: the reference driver failed {outcomes}"
    assert "collision" not in outcomes.values() or passed == len(outcomes) - 1


def _staged_crash(collision: str):
    """Full throttle into a vehicle standing on the ego's route 35 m ahead (no other traffic yet)."""
    b = SumoBackend("left-turn", flow="1", warmup=0.0, collision=collision)
    try:
        frame = b.reset(0)
        sumo = load_libsumo()
        sumo.vehicle.add("blocker", EGO_ROUTE_ID, typeID="ego", depart="now", departPos="110", departSpeed="0")
        sumo.vehicle.setSpeedMode("blocker", 0)
        sumo.vehicle.setSpeed("blocker", 0.0)
        seen = []
        for _ in range(120):
            frame = b.step(Control(3.0))
            seen += [(frame.step, e) for e in frame.events]
            if frame.collided:
                break
        return frame, seen
    finally:
        b.close()


def test_physical_collision_model_detects_a_staged_crash():
    frame, seen = _staged_crash("physical")
    hits = [e for _, e in seen if e.kind == COLLISION]
    assert frame.collided and hits[0].actor_id == "blocker"
    assert hits[0].detail.startswith(("geometry:", "sumo:"))


def test_paper_collision_model_detects_a_staged_crash_once_a_second():
    frame, seen = _staged_crash("paper")
    hits = [(step, e) for step, e in seen if e.kind == COLLISION]
    assert frame.collided and hits
    step, event = hits[0]
    if event.detail.startswith("paper:"):  # the distance rule is checked on whole seconds only
        assert step % PAPER_CHECK_STEPS == 0
    # the rule reads distances once a second: the overlap it did not count came first, as an overlap event
    assert all(e.kind in (COLLISION, OVERLAP) for _, e in seen)


def test_paper_rule_thresholds_by_hand():
    ego, heading = (0.0, 0.0), 0.0  # front bumper at the origin, heading east
    assert paper_rule_hit(ego, heading, [(1.9, 0.0)]) == "front"
    assert paper_rule_hit(ego, heading, [(2.1, 0.0)]) == ""
    assert paper_rule_hit(ego, heading, [(-1.4, 0.0)]) == "rear"
    assert paper_rule_hit(ego, heading, [(-1.6, 0.0)]) == ""
    assert paper_rule_hit(ego, heading, [(0.0, 0.9)]) == "side"
    assert paper_rule_hit(ego, heading, [(0.0, 1.1)]) == ""
    # zones turn with the ego: heading north, a bumper 1.9 m north is ahead
    assert paper_rule_hit(ego, math.pi / 2, [(0.0, 1.9)]) == "front"
    # 1.8 m at a bearing of 30 degrees is a side zone (threshold 1.0): no hit
    assert paper_rule_hit(ego, heading, [(1.8 * math.cos(0.52), 1.8 * math.sin(0.52))]) == ""


def test_collision_and_rate_options_are_checked():
    from gtr2l.errors import UserError

    with pytest.raises(UserError, match="collision model"):
        make_env("left-turn", collision="lenient")
    with pytest.raises(UserError, match="rate="):
        make_env("left-turn", rate=1.5)


def test_rate_option_changes_the_traffic_and_stays_deterministic():
    def departures(rate, seed):
        env = make_env("left-turn", flow="1", rate=rate)
        try:
            _, info = env.reset(seed=seed)
            return sorted(a.id for a in info["frame"].actors)
        finally:
            env.close()

    assert departures(0.1, 3) == departures(0.1, 3)
    assert len(departures(0.1, 3)) < len(departures(0.6, 3))


def test_paper_model_is_deterministic_per_seed():
    env = make_env("crossing", flow="2", collision="paper")
    try:
        runs = []
        for _ in range(2):
            obs, _ = env.reset(seed=4)
            trace = [obs]
            for _ in range(30):
                obs, reward, term, trunc, info = env.step(np.array([1.0], dtype=np.float32))
                trace.append(np.append(obs, reward))
                if term or trunc:
                    break
            runs.append(trace)
        assert len(runs[0]) == len(runs[1]) and all(np.array_equal(a, b) for a, b in zip(*runs))
    finally:
        env.close()


def _drive_through_a_car_standing_in_the_junction(collision: str):
    """The ego (no other traffic) drives its left turn through a car placed standing across its path."""
    b = SumoBackend("left-turn", flow="1", warmup=0.0, collision=collision)
    try:
        b.reset(0)
        sumo = load_libsumo()
        sumo.route.add("blocker_route", ["W2C", "C2E"])
        sumo.vehicle.add("blocker", "blocker_route", typeID="ego", depart="now", departPos="100", departSpeed="0")
        sumo.simulationStep()
        sumo.vehicle.setSpeedMode("blocker", 0)
        sumo.vehicle.setSpeed("blocker", 0.0)
        sumo.vehicle.moveToXY("blocker", "", 0, 1.0, -1.6, angle=90, keepRoute=2)
        seen = []
        for _ in range(150):
            frame = b.step(Control(1.0))
            seen += [e for e in frame.events]
            if frame.collided or frame.reached_goal:
                return frame, seen
        return frame, seen
    finally:
        b.close()


def test_the_paper_rule_misses_a_side_overlap_that_the_physical_model_counts():
    frame, seen = _drive_through_a_car_standing_in_the_junction("physical")
    assert frame.collided and [e.actor_id for e in seen if e.kind == COLLISION] == ["blocker"]
    frame, seen = _drive_through_a_car_standing_in_the_junction("paper")
    assert frame.reached_goal and not frame.collided  # drove through it, as the paper's rule allows
    assert any(e.kind == OVERLAP and e.actor_id == "blocker" for e in seen)  # reported, not counted


def test_paper_model_keeps_signals_and_unregulates_the_other_junctions(tmp_path):
    """collision="paper" builds S3 and S4: their signals stay signals, every other junction becomes unregulated."""
    import xml.etree.ElementTree as ET

    from gtr2l.scenarios.sumo.layouts import LAYOUTS
    from gtr2l.scenarios.sumo.netbuild import build_net

    for name, signals in (("two-signals", {"J1", "J2"}), ("composite", {"J3"})):
        net = ET.parse(build_net(name, LAYOUTS[name].netconvert_options, cache=tmp_path, junction_type="unregulated"))
        types = {j.get("id"): j.get("type") for j in net.getroot().iter("junction") if j.get("type") != "internal"}
        assert {j for j, t in types.items() if t == "traffic_light"} == signals
        assert all(t in ("unregulated", "dead_end") for j, t in types.items() if j not in signals), types
