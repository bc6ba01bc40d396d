"""The traffic lights on the ego's route: their states, red-light violations, and the seed's start phases.

A signal is read each step only while the ego is within `ego.light_watch(speed)` of its stop line (either side, in
route metres): the red-light check of the next step needs this step's state only if the ego can cross the line
in one step. Farther away the state is read for the Frames only. `RouteLights(reference=True)` reads every
signal every step; tests/test_sumo_backend.py checks both give the same events and Frames.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from gtr2l.scenarios.frame import RED_LIGHT, Event, LightState
from gtr2l.scenarios.sumo.ego import EgoReading, light_watch
from gtr2l.scenarios.sumo.roadmap import RouteGeometry, SignalStop

LIGHT_STATE = {"r": "r", "R": "r", "u": "r", "y": "y", "Y": "y", "g": "g", "G": "g", "s": "g", "o": "g", "O": "g"}


def stop_link(stop: SignalStop, ego: EgoReading) -> int:
    """Which of the stop's signal links is the ego's: its lane's on the approach edge, else the nominal one."""
    on_approach = ego.route_index == stop.edge_index and not ego.lane_id.startswith(":")
    return stop.link_for_lane(ego.lane_index) if on_approach else stop.nominal_link


class RouteLights:
    """The state of the ego's signal at each stop line of its route, as last read."""

    def __init__(self, route: RouteGeometry, light_state: Callable[[str], str], reference: bool = False):
        self.stops = route.stops
        self._light_state, self.reference = light_state, reference

    def start(self) -> None:
        self.states: dict[int, str] = {}  # stop index -> "r" | "y" | "g"
        self._links: dict[int, int] = {}
        self._read_at: dict[int, int] = {}  # stop index -> step its light was last read

    def watch(self, step: int, s: float, ego: EgoReading) -> None:
        """Read this step the signals whose stop line the ego (front at route coordinate `s`) may cross next step."""
        reach = light_watch(ego.speed)
        for k, stop in enumerate(self.stops):
            if self.reference or -reach <= stop.s - s <= reach:
                self._read(k, stop, ego, step)

    def violations(self, s_prev: float, s: float, last: EgoReading) -> list[Event]:
        """Red-light events of the ego's front moving from `s_prev` to `s` this step (`last`: the reading of the
        step before, when the states were read)."""
        return [
            Event(RED_LIGHT, stop.tls_id, stop.light_id(stop_link(stop, last)))
            for k, stop in enumerate(self.stops)
            if s_prev < stop.s <= s and self.states.get(k) == "r"
        ]

    def for_frame(self, step: int, ego: EgoReading, centre: float) -> tuple[LightState, ...]:
        """Every signal on the route for this step's Frame (those not read this step are read now); `centre` is
        the route coordinate of the ego's centre."""
        for k, stop in enumerate(self.stops):
            if self._read_at.get(k) != step:  # not read by watch(): too far to matter until now
                self._read(k, stop, ego, step)
        return tuple(
            [
                LightState(stop.light_id(self._links[k]), stop.point[0], stop.point[1], self.states[k], stop.s - centre)
                for k, stop in enumerate(self.stops)
            ]
        )

    def _read(self, k: int, stop: SignalStop, ego: EgoReading, step: int) -> None:
        link = self._links[k] = stop_link(stop, ego)
        self.states[k] = LIGHT_STATE.get(self._light_state(stop.tls_id)[link], "g")
        self._read_at[k] = step


def randomise_lights(libsumo, seed: int) -> None:
    """Start every light at a seed-chosen point of its cycle, so arrivals meet every phase."""
    tls = libsumo.trafficlight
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
