"""The six scenarios by name, their gymnasium ids, and `make_env`.

Backends are imported lazily, so using the highway scenario never needs SUMO and vice versa.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from gtr2l.scenarios.env import DrivingEnv
from gtr2l.scenarios.errors import ScenarioError
from gtr2l.scenarios.spec import ScenarioSpec


def _sumo(scenario: str) -> dict[str, Any]:
    """A SUMO scenario's backend and the facts its layout declares, read from there (their one home,
    gtr2l/scenarios/sumo/layouts.py): its flow options and whether the ego may change lanes. The layouts are
    plain data; SUMO itself is imported only when a backend is made."""
    from gtr2l.scenarios.sumo.layouts import LAYOUTS

    def make(**kwargs):
        from gtr2l.scenarios.sumo.backend import SumoBackend

        return SumoBackend(scenario, **kwargs)

    layout = LAYOUTS[scenario]
    return {"make_backend": make, "flows": layout.flows, "lane_change": layout.lane_change}


def _highway_backend(**kwargs):
    from gtr2l.scenarios.highway.backend import HighwayBackend

    kwargs.setdefault("a_max", SCENARIOS["highway"].a_max)  # passed in: the backend never reads the registry
    return HighwayBackend(**kwargs)


SCENARIOS: dict[str, ScenarioSpec] = {
    s.name: s
    for s in (
        ScenarioSpec(
            name="left-turn",
            env_id="gtr2l/LeftTurn-v0",
            paper_index=1,
            description="unprotected left turn at an unsignalised 4-way junction (oncoming + lateral flows)",
            sector_choice="soonest",
            version=2,
            **_sumo("left-turn"),
            omega1=10.0,
            time_limit=60.0,
        ),
        ScenarioSpec(
            name="crossing",
            env_id="gtr2l/Crossing-v0",
            paper_index=2,
            description="straight through an unsignalised junction against oncoming left-turners and lateral flows",
            sector_choice="soonest",
            version=2,
            **_sumo("crossing"),
            omega1=10.0,
            time_limit=60.0,
        ),
        ScenarioSpec(
            name="two-signals",
            env_id="gtr2l/TwoSignals-v0",
            paper_index=3,
            description="two signalised intersections 470 m apart, traffic from all directions, to a goal",
            sector_choice="soonest",
            version=2,
            **_sumo("two-signals"),
            has_goal_feature=True,
            has_light_feature=True,
            goal_reward=True,
            d_max=800.0,
            time_limit=150.0,
        ),
        ScenarioSpec(
            name="composite",
            env_id="gtr2l/Composite-v0",
            paper_index=4,
            description="junction -> roundabout -> junction -> right turn at a signal -> on-ramp -> highway to goal",
            sector_choice="soonest",
            sector_band="arc",  # the roundabout: the car ahead on the ring in the front sector
            version=4,  # 3: lighter traffic, 360 s limit (passable by the reference); 4: "arc" sector band
            **_sumo("composite"),
            has_goal_feature=True,
            has_light_feature=True,
            goal_reward=True,
            d_max=2600.0,
            v_max=25.0,
            time_limit=360.0,  # the reference driver needs 160-305 s (tuning seeds); 300 s in version 2
        ),
        ScenarioSpec(
            name="ped-left-turn",
            env_id="gtr2l/PedLeftTurn-v0",
            paper_index=5,
            description="unprotected urban left turn among 10-15 vehicles at 20-50 km/h and crossing pedestrians",
            sector_choice="soonest",
            version=2,
            **_sumo("ped-left-turn"),
            has_goal_feature=True,
            goal_reward=True,
            d_max=300.0,
            time_limit=90.0,
        ),
        ScenarioSpec(
            name="highway",
            env_id="gtr2l/HighwayEmergency-v0",
            paper_index=6,
            description="multi-lane highway, 15-25 vehicles at 40-70 km/h, one random emergency (stop or cut-in)",
            make_backend=_highway_backend,
            flows=("default",),
            lane_change=True,
            has_goal_feature=True,
            goal_reward=True,
            d_max=1000.0,
            v_max=25.0,
            a_max=5.0,
            time_limit=120.0,
        ),
    )
}

BY_ENV_ID = {s.env_id: s for s in SCENARIOS.values()}


def get_spec(name: str) -> ScenarioSpec:
    """Look up a scenario by CLI name or gymnasium id."""
    if name in SCENARIOS:
        return SCENARIOS[name]
    if name in BY_ENV_ID:
        return BY_ENV_ID[name]
    raise ScenarioError(f"unknown scenario {name!r}; choose one of: {', '.join(SCENARIOS)}")


def check_flow(spec: ScenarioSpec, flow: str | int | None) -> str:
    if flow is None:
        return spec.flows[0]
    flow = str(flow)
    if flow not in spec.flows:
        raise ScenarioError(f"unknown flow {flow!r} for scenario {spec.name!r}; choose one of: {', '.join(spec.flows)}")
    return flow


def make_env(name: str, flow: str | int | None = None, **options: Any) -> DrivingEnv:
    """Build scenario `name` (CLI name or gymnasium id) with the given flow option."""
    spec = get_spec(name)
    return DrivingEnv(spec, flow=check_flow(spec, flow), **options)


def _entry_point(env_id: str):
    def make(flow=None, **options):
        return make_env(env_id, flow=flow, **options)

    return make


def register_all() -> None:
    for spec in SCENARIOS.values():
        if spec.env_id not in gym.registry:
            gym.register(id=spec.env_id, entry_point=_entry_point(spec.env_id), disable_env_checker=True)
