"""The SUMO route file of an episode, generated from the scenario layout, the flow option and the seed.

Background vehicles are SUMO's stochastic Krauss drivers of the layout's `vehicle_types` (layouts.VEHICLE_TYPES).
Probability flows (`probability` = chance of a vehicle per second) make arrivals random but determined by
SUMO's `--seed`; what depends on our own seed (the "mixed" rates, Scenario 5's vehicles) is drawn here with
numpy from the same seed, so one seed fixes the whole episode.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

import numpy as np

from gtr2l.scenarios.sumo.layouts import VEHICLE_TYPES, SumoLayout

EGO_ID = "ego"
EGO_ROUTE_ID = "ego_route"
EGO_TYPE = (
    '<vType id="ego" vClass="passenger" length="4.5" width="1.8" minGap="2.0" maxSpeed="40" accel="3" '
    'decel="4.5" emergencyDecel="9" sigma="0" color="1,0.1,0.1"/>'
)
PEDESTRIAN_TYPE = (
    '<vType id="walker" vClass="pedestrian" desiredMaxSpeed="1.25" '
    'speedFactor="normc(1,0.1,0.8,1.2)" color="0.2,0.5,1"/>'
)
FOREVER = 100000  # end time of vehicle flows, seconds
# SUMO expands person flows into single persons when it loads them (vehicle flows it expands lazily), so they
# stop after the longest episode: a 100000 s person flow makes start-up take seconds.
WALKERS_FOR = 600.0  # seconds after the ego enters


@dataclass(frozen=True)
class DeclaredType:
    """A vType of the route file, with what its XML says of a walker's speed (SUMO's getters do not)."""

    id: str
    desired_max_speed: float | None  # desiredMaxSpeed, m/s, where declared
    speed_factor_max: float  # the upper end of speedFactor (its normc clip, or its value; 1 if none)


def declared_types(layout: SumoLayout) -> tuple[list[DeclaredType], list[DeclaredType]]:
    """The background vehicle types and the person types this layout's route file declares (not the ego's)."""

    def parse(lines) -> list[DeclaredType]:
        out = []
        for t in ET.fromstring(f"<routes>{''.join(lines)}</routes>").iter("vType"):
            factor = t.get("speedFactor", "1")
            clipped = re.fullmatch(r"normc\(([^,]+),([^,]+),([^,]+),([^,)]+)\)", factor)
            desired = t.get("desiredMaxSpeed")
            out.append(
                DeclaredType(
                    t.attrib["id"],
                    None if desired is None else float(desired),
                    float(clipped.group(4) if clipped else factor),
                )
            )
        return out

    return parse(VEHICLE_TYPES[layout.vehicle_types]), parse([PEDESTRIAN_TYPE] if layout.walkers else [])


def approach_rates(layout: SumoLayout, flow: str, seed: int) -> dict[str, float]:
    """Vehicles per second entering at each approach for this flow option (and seed, for "mixed")."""
    if flow == "mixed":
        rng = np.random.default_rng([seed, 1])
        base = {a.name: float(rng.choice([layout.rate("1"), layout.rate("2")])) for a in layout.approaches}
    else:
        base = {a.name: layout.rate(flow) for a in layout.approaches}
    return {a.name: base[a.name] * a.rate_scale for a in layout.approaches}


def route_xml(layout: SumoLayout, flow: str, seed: int) -> str:
    """The route file's text: types, routes, then what departs, sorted by departure time as SUMO requires
    (pedestrian and vehicle flows begin at 0, Scenario 5's single vehicles after)."""
    lines = ["<routes>", f"    {EGO_TYPE}", *(f"    {t}" for t in VEHICLE_TYPES[layout.vehicle_types])]
    if layout.walkers:
        lines.append(f"    {PEDESTRIAN_TYPE}")
    lines.append(f'    <route id="{EGO_ROUTE_ID}" edges={quoteattr(" ".join(layout.ego_route))}/>')
    for a in layout.approaches:
        lines.append(f'    <routeDistribution id="{a.name}">')
        for k, (edges, weight) in enumerate(a.routes):
            lines.append(f'        <route id="{a.name}.{k}" edges={quoteattr(edges)} probability="{weight:g}"/>')
        lines.append("    </routeDistribution>")
    for w in layout.walkers:
        lines.append(
            f'    <personFlow id="{w.name}" type="walker" begin="0" end="{layout.warmup + WALKERS_FOR:g}" '
            f'probability="{w.rate:g}" '
            f'departPos="{w.depart_pos:g}">'
        )
        lines.append(f'        <walk from="{w.from_edge}" to="{w.to_edge}" arrivalPos="{w.arrival_pos:g}"/>')
        lines.append("    </personFlow>")
    if layout.vehicle_count is None:
        for name, rate in approach_rates(layout, flow, seed).items():
            lines.append(
                f'    <flow id="{name}" type="car" route="{name}" begin="0" end="{FOREVER}" '
                f'probability="{min(rate, 1.0):g}" departLane="best" departSpeed="max"/>'
            )
    else:
        lines += _episode_vehicles(layout, seed)
    lines.append("</routes>")
    return "\n".join(lines) + "\n"


def _episode_vehicles(layout: SumoLayout, seed: int) -> list[str]:
    """Scenario 5: N vehicles (N drawn from the seed) with desired speeds drawn from `layout.vehicle_speed`,
    departing around the moment the ego enters so that they surround it at the junction."""
    rng = np.random.default_rng([seed, 5])
    assert layout.vehicle_count is not None, "only layouts with a vehicle count have episode vehicles"
    lo, hi = layout.vehicle_count
    n = int(rng.integers(lo, hi + 1))
    departs = np.sort(rng.uniform(layout.warmup - 10.0, layout.warmup + 10.0, size=n))
    limit = 13.89
    out = []
    for k, t in enumerate(departs):
        a = layout.approaches[int(rng.integers(len(layout.approaches)))]
        speed = float(rng.uniform(*layout.vehicle_speed))
        out.append(
            f'    <vehicle id="v{k}" type="car" route="{a.name}" depart="{max(t, 0.0):.1f}" departLane="best" '
            f'departSpeed="{speed:.2f}" speedFactor="{speed / limit:.3f}"/>'
        )
    return out
