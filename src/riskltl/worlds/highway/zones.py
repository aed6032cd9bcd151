"""Conflict zones whose truth is highway-env's traffic: :class:`HighwayZone`.

This module owns the perception of a :class:`~riskltl.vehicle.conflict_zone.ConflictZone` in
highway-env: every real vehicle of the road (not the ego, not the walker, not one following the
ego in its own direction) becomes a :class:`~riskltl.vehicle.conflict_zone.ZoneVehicle` — its
mirrored position, heading and speed, and its route ahead as waypoints sampled along its planned
lanes (:func:`route_waypoints`) — so a vehicle that turns is judged on the path it will drive,
one standing inside the zone (yielding to a third one) reads ``occupied_stopped``, and the first
of several vehicles in a row gives the arrival bin. The zone's state is computed once per
highway-env step.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from riskltl.vehicle.conflict_zone import ConflictZone, ZoneVehicle
from riskltl.worlds.highway.frame import mirror
from riskltl.worlds.highway.handle import SimHandle

__all__ = ["HighwayZone", "route_waypoints", "zone_vehicles", "FOLLOW_COS"]

#: A vehicle behind the ego whose heading is within 45° of the ego's follows it (not a conflict).
FOLLOW_COS = math.cos(math.radians(45))
#: Spacing of the sampled route waypoints [m].
ROUTE_STEP_M = 1.0


def route_waypoints(v: Any, reach_m: float) -> tuple[tuple[float, float], ...]:
    """Waypoints (our frame) every ``ROUTE_STEP_M`` along the vehicle's planned lanes, up to ``reach_m`` [m] ahead.

    A vehicle without a lane (highway-env's walker) gets none: it is taken to keep its heading.
    """
    lane = getattr(v, "lane", None)
    index = getattr(v, "lane_index", None)
    if lane is None or index is None:
        return ()
    net = v.road.network
    route = list(getattr(v, "route", None) or [])
    if not route or tuple(route[0][:2]) != tuple(index[:2]):
        route = [index] + [r for r in route if tuple(r[:2]) != tuple(index[:2])]
    s0 = float(lane.local_coordinates(v.position)[0])
    pts = []
    for d in np.arange(ROUTE_STEP_M, reach_m + ROUTE_STEP_M, ROUTE_STEP_M):
        pos, _ = net.position_heading_along_route(route, s0 + float(d), 0.0, index)
        pts.append(mirror(pos))
    return tuple(pts)


def zone_vehicles(sim: SimHandle, horizon_s: float, margin_m: float = 10.0) -> list[ZoneVehicle]:
    """The real vehicles a conflict zone perceives (see the module docstring).

    A vehicle's route is sampled as far as it drives within ``horizon_s`` [s] at its speed, plus
    ``margin_m`` [m] (none for a standing one: it is no arrival, and inside a zone or not by its
    position).
    """
    ego = sim.ego
    e_pos = np.array(mirror(ego.position))
    e_dir = np.array([math.cos(-ego.heading), math.sin(-ego.heading)])
    out = []
    for v in sim.others():
        p = np.array(mirror(v.position))
        h = -float(v.heading)
        d = np.array([math.cos(h), math.sin(h)])
        if float(np.dot(d, e_dir)) > FOLLOW_COS and float(np.dot(p - e_pos, e_dir)) < 0:
            continue  # follows the ego
        speed = max(0.0, float(v.speed))
        route = route_waypoints(v, speed * horizon_s + margin_m) if speed > 0 else ()
        out.append(ZoneVehicle(float(p[0]), float(p[1]), h, speed, route or None))
    return out


class HighwayZone(ConflictZone):
    """The scenario's conflict zone whose truth is highway-env's traffic (see the module docstring).

    The vehicles are read once per highway-env step and shared by every zone of the episode
    (their routes sampled for the longest horizon among them, :attr:`shared_horizon_s`).
    """

    sim: SimHandle | None = None
    #: horizon [s] the shared vehicle list is sampled for (set by the proxies: the zones' longest)
    shared_horizon_s: float = 0.0

    def perceive(self, sim_state: Any = None) -> int:
        if sim_state is not None or self.sim is None or self.sim.env is None:
            return super().perceive(sim_state)
        key = (id(self.sim.env), self.sim.k)
        shared = getattr(self.sim, "zone_vehicles", None)
        if shared is None or shared[0] != key:
            shared = (key, zone_vehicles(self.sim, max(self.shared_horizon_s, self.horizon_s) + 1.0,
                                         10.0 + self.margin_m))
            self.sim.zone_vehicles = shared  # type: ignore[attr-defined]
        mine = getattr(self, "_cached", None)
        if mine is None or mine[0] != key:
            self.vehicles = shared[1]
            self._cached = (key, self.perceive_vehicles(self.vehicles))
        return int(self._cached[1])
