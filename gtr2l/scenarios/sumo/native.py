"""The one place that touches libsumo's private internals, and the libsumo calls the backend makes each step.

libsumo's public functions (`libsumo.vehicle.getPosition`, ...) are Python wrappers around SWIG functions in
`libsumo._libsumo` (`vehicle_getPosition`, ...); calling those directly skips a Python frame per call, which
matters in the loop over every vehicle of an observed step. `libsumo.simulationStep` is the native step plus a
pass over the step listeners kept in `libsumo._stepManager._stepListeners`; with none registered the native step
alone does the same. Both are private to the pinned libsumo (binaries.INSTALL_HINT): `missing_internals` lists
what this module relies on, and tests/test_sumo_native.py fails with that list if a new libsumo changes them.
Where one is absent the public wrapper is used, so the backend still runs (slower), with identical results.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType
from typing import Callable

# (domain, function) pairs the backend calls through `bind`; the native name is f"{domain}_{function}".
BOUND = (
    ("vehicle", "setSpeed"),
    ("vehicle", "getPosition"),
    ("vehicle", "getAngle"),
    ("vehicle", "getSpeed"),
    ("vehicle", "getAcceleration"),
    ("vehicle", "getIDList"),
    ("vehicle", "getLaneID"),
    ("vehicle", "getLaneIndex"),
    ("vehicle", "getLanePosition"),
    ("vehicle", "getRouteIndex"),
    ("vehicle", "getDistance"),
    ("vehicle", "getLateralLanePosition"),
    ("lane", "getLength"),
    ("simulation", "getDepartedIDList"),
    ("simulation", "getCollisions"),
    ("simulation", "getDepartedPersonIDList"),
    ("trafficlight", "getRedYellowGreenState"),
    ("person", "getPosition"),
    ("person", "getAngle"),
    ("person", "getSpeed"),
    ("person", "getIDList"),
)


def missing_internals(libsumo: ModuleType) -> list[str]:
    """The private libsumo names this module uses that `libsumo` lacks (empty on the pinned version)."""
    native = getattr(libsumo, "_libsumo", None)
    if native is None:
        return ["libsumo._libsumo"]
    missing = [
        f"libsumo._libsumo.{domain}_{name}"
        for domain, name in BOUND + (("simulation", "step"),)
        if not callable(getattr(native, f"{domain}_{name}", None))
    ]
    manager = getattr(libsumo, "_stepManager", None)
    if not isinstance(getattr(manager, "_stepListeners", None), dict):
        missing.append("libsumo._stepManager._stepListeners (a dict)")
    if not callable(getattr(manager, "manageStepListeners", None)):
        missing.append("libsumo._stepManager.manageStepListeners")
    return missing


def bind(libsumo: ModuleType, domain: str, name: str) -> Callable:
    """libsumo's `domain.name`, as its native SWIG function where there is one (same call, no wrapper frame)."""
    return getattr(getattr(libsumo, "_libsumo", None), f"{domain}_{name}", getattr(getattr(libsumo, domain), name))


def simulation_step(libsumo: ModuleType) -> Callable[[], None]:
    """A function doing what `libsumo.simulationStep()` does: the native step, then the step listeners if any
    are registered (libsumo.addStepListener); the public wrapper where the internals are not there."""
    manager = getattr(libsumo, "_stepManager", None)
    native_step = getattr(getattr(libsumo, "_libsumo", None), "simulation_step", None)
    listeners = getattr(manager, "_stepListeners", None)
    if native_step is None or not isinstance(listeners, dict):
        return libsumo.simulationStep

    def step(native_step=native_step, listeners=listeners, run=manager.manageStepListeners):
        native_step(0.0)
        if listeners:
            run(0.0)

    return step


@dataclass
class LibsumoCalls:
    """The libsumo functions the backend calls every step or for every road user, bound once per backend.
    Plain attributes, so a benchmark can wrap one (benchmarks/sumo_step.py records the ego's speeds)."""

    simulation_step: Callable
    set_speed: Callable
    ego: tuple[Callable, ...]  # vehicle getPosition, getAngle, getSpeed
    lane: tuple[Callable, ...]  # vehicle getLaneID, getLaneIndex, getLanePosition, getRouteIndex, getDistance,
    # getLateralLanePosition
    lane_length: Callable
    vehicles: tuple[Callable, ...]  # vehicle getPosition, getAngle, getSpeed, getAcceleration, getIDList
    persons: tuple[Callable, ...]  # person getPosition, getAngle, getSpeed, getIDList
    vehicles_departed: Callable
    persons_departed: Callable
    collisions: Callable
    light_state: Callable

    @classmethod
    def of(cls, libsumo: ModuleType) -> "LibsumoCalls":
        def many(domain: str, *names: str) -> tuple[Callable, ...]:
            return tuple(bind(libsumo, domain, name) for name in names)

        return cls(
            simulation_step=simulation_step(libsumo),
            set_speed=bind(libsumo, "vehicle", "setSpeed"),
            ego=many("vehicle", "getPosition", "getAngle", "getSpeed"),
            lane=many(
                "vehicle",
                "getLaneID",
                "getLaneIndex",
                "getLanePosition",
                "getRouteIndex",
                "getDistance",
                "getLateralLanePosition",
            ),
            lane_length=bind(libsumo, "lane", "getLength"),
            vehicles=many("vehicle", "getPosition", "getAngle", "getSpeed", "getAcceleration", "getIDList"),
            persons=many("person", "getPosition", "getAngle", "getSpeed", "getIDList"),
            vehicles_departed=bind(libsumo, "simulation", "getDepartedIDList"),
            persons_departed=bind(libsumo, "simulation", "getDepartedPersonIDList"),
            collisions=bind(libsumo, "simulation", "getCollisions"),
            light_state=bind(libsumo, "trafficlight", "getRedYellowGreenState"),
        )
