"""highway-env's `Road` for a straight highway, with the neighbour search done for all vehicles at once.

`Road.neighbour_vehicles` (the leader and follower of a vehicle in a lane, asked by every IDM/MOBIL vehicle
several times a step) projects each vehicle on the lane one at a time and takes about half of a simulation step.
On lanes that are straight and run along +x the projection is just (x - x_start, y - y_lane), so this subclass
computes it for every vehicle with one numpy expression, with the same rule as highway-env: a vehicle counts
when it is on the lane (within half a lane width + 1 m laterally, and within the lane's length +- one vehicle
length), the leader is the nearest at or ahead of the asking vehicle, the follower the nearest behind it.
"""

from __future__ import annotations

import numpy as np
from highway_env.road.lane import AbstractLane, StraightLane
from highway_env.road.road import LaneIndex, Road, RoadNetwork

ON_LANE_MARGIN = 1.0  # m, highway-env's margin for neighbour search


class StraightHighway(Road):
    """A Road whose lanes are straight, along +x; the vehicle positions are cached between steps."""

    def __init__(self, network: RoadNetwork, np_random: np.random.Generator):
        for lane in network.lanes_list():
            if not isinstance(lane, StraightLane) or not np.allclose(lane.direction, (1.0, 0.0)):
                raise ValueError("StraightHighway needs straight lanes along +x")
        super().__init__(network=network, np_random=np_random)
        self._xy: np.ndarray | None = None

    def positions_changed(self) -> None:
        """Call after vehicles moved or were replaced."""
        self._xy = None

    def step(self, dt: float) -> None:
        """Integrate every vehicle (collisions are the backend's business: only the ego's are checked)."""
        for vehicle in self.vehicles:
            vehicle.step(dt)
        self._xy = None

    def neighbour_vehicles(self, vehicle, lane_index: LaneIndex = None):
        lane_index = lane_index or vehicle.lane_index
        if not lane_index:
            return None, None
        if self._xy is None:
            self._xy = np.array([v.position for v in self.vehicles], dtype=float).reshape(-1, 2)
        lane = self.network.get_lane(lane_index)
        s_all = self._xy[:, 0] - lane.start[0]
        on = (
            (np.abs(self._xy[:, 1] - lane.start[1]) <= lane.width / 2 + ON_LANE_MARGIN)
            & (s_all >= -AbstractLane.VEHICLE_LENGTH)
            & (s_all < lane.length + AbstractLane.VEHICLE_LENGTH)
        )
        for i, v in enumerate(self.vehicles):
            if v is vehicle:
                on[i] = False
                break
        s = float(vehicle.position[0] - lane.start[0])
        ahead = np.flatnonzero(on & (s_all >= s))
        behind = np.flatnonzero(on & (s_all < s))
        front = self.vehicles[ahead[np.argmin(s_all[ahead])]] if len(ahead) else None
        rear = self.vehicles[behind[np.argmax(s_all[behind])]] if len(behind) else None
        return front, rear
