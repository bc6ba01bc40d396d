"""What every part of the SUMO backend shares: the simulation step, SUMO's options and its angle convention."""

from __future__ import annotations

import math
from types import ModuleType

DT = 0.1
STEPS_PER_SECOND = 10  # 1 / DT. Frame.time = step / 10, the double nearest that many tenths of a second: the
# value round(step * DT, 6) gives (checked for the first 2e6 steps) without round's decimal conversion
DEGREE = math.pi / 180.0  # SUMO angles are degrees clockwise from north: heading = (90 - angle) * DEGREE, the
# product math.radians computes (bit for bit), without its call in the loops over road users
LANE_CHANGE_DURATION = 1.5  # s, SUMO's --lanechange.duration (a lane change moves a vehicle sideways over it)
SUMO_OPTIONS = (
    "--step-length",
    str(DT),
    "--no-step-log",
    "true",
    "--no-warnings",
    "true",
    "--duration-log.disable",
    "true",
    "--xml-validation",
    "never",
    "--collision.action",
    "warn",
    "--collision.check-junctions",
    "true",
    "--collision.mingap-factor",
    "0",
    "--time-to-teleport",
    "-1",
    "--max-depart-delay",
    "5",
    "--lanechange.duration",
    f"{LANE_CHANGE_DURATION:g}",
)


def sumo_errors(libsumo: ModuleType) -> tuple[type[BaseException], ...]:
    """The exceptions libsumo raises when a call fails or the simulation is gone."""
    return (libsumo.TraCIException, libsumo.FatalTraCIError)
