"""Proxies: the scenario's modelled road users whose truth comes from highway-env.

This module owns :class:`HighwayPedestrian` (the chain is the model's; the walked distance is
the walker's true position projected on the path) and :class:`HighwayVehicle` (placed where it
needs the same time to its conflict zone as the most imminent real vehicle,
:class:`~riskltl.worlds.highway.traffic.TrafficMap`), and :func:`make_proxies`, which replaces a
built scenario's road users by them (checking the ``conflict_zones``); conflict zones become
:class:`~riskltl.worlds.highway.zones.HighwayZone` (their state read from every real vehicle);
lights stay our timers.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from riskltl.errors import ScenarioError
from riskltl.vehicle.conflict_zone import ConflictZone
from riskltl.vehicle.road_user import OncomingVehicle, Pedestrian, rebuild_as
from riskltl.vehicle.traffic_light import TrafficLight
from riskltl.worlds.highway.frame import mirror
from riskltl.worlds.highway.handle import SimHandle
from riskltl.worlds.highway.settings import HighwaySettings
from riskltl.worlds.highway.traffic import TrafficMap, checked_zone, path_entry_m
from riskltl.worlds.highway.zones import HighwayZone

__all__ = ["HighwayPedestrian", "HighwayVehicle", "Proxies", "make_proxies"]


class HighwayPedestrian(Pedestrian):
    """The scenario's pedestrian model whose truth is a walker in highway-env.

    The chain is the model's; the walked distance is the walker's true position projected on
    the path (0 before it starts), its position the true one.
    """

    sim: SimHandle | None = None

    def walked_m(self) -> float:
        w = self.sim
        if w is None or w.walker is None:
            return super().walked_m()
        p = np.array(mirror(w.walker.position))
        a = np.array(self.path.points[0], dtype=float)
        b = np.array(self.path.points[-1], dtype=float)
        d = b - a
        s = float(np.dot(p - a, d) / max(np.dot(d, d), 1e-12)) * self.path.length_m
        if not w.walker_started:
            return 0.0
        return float(min(self.path.length_m, max(1e-6, s)))

    def position(self) -> tuple[float, float] | None:
        w = self.sim
        if w is None or w.walker is None:
            return super().position()
        return mirror(w.walker.position)

    def heading(self) -> float:
        w = self.sim
        if w is None or w.walker is None:
            return super().heading()
        return -float(w.walker.heading)


class HighwayVehicle(OncomingVehicle):
    """The scenario's model vehicle standing for highway-env's traffic (see the module docstring).

    ``driven_m`` places the model vehicle where it needs the same time to the conflict zone as
    the most imminent real vehicle; ``position`` and ``heading`` are that real vehicle's.
    """

    traffic: TrafficMap | None = None

    @property
    def driven_m(self) -> float:
        w = self.traffic
        if w is None:
            return self._driven_m
        return w.mapped_driven_m(self)

    def gone(self) -> bool:
        return self.driven_m >= self.path.length_m - 1e-12

    def perceive(self, sim_state: Any = None) -> int:
        if self.gone():
            return self.n_positions
        return self._segment_index(self.driven_m)

    def position(self) -> tuple[float, float] | None:
        w = self.traffic
        v = None if w is None else w.mapped_vehicle(self)
        if v is None:
            return None
        return mirror(v.position)

    def heading(self) -> float:
        w = self.traffic
        v = None if w is None else w.mapped_vehicle(self)
        return super().heading() if v is None else -float(v.heading)


@dataclass
class Proxies:
    """The road users of a highway-env episode: in the scenario's order, the light among them."""

    users: list[Any]
    light: TrafficLight | None
    vehicles: list[HighwayVehicle]


def make_proxies(built_users: Sequence[Any], hw: HighwaySettings, sim: SimHandle, traffic: TrafficMap) -> Proxies:
    """Replace pedestrians and vehicles of ``built_users`` by proxies reading ``sim`` and ``traffic``."""
    users: list[Any] = []
    light: TrafficLight | None = None
    vehicles: list[HighwayVehicle] = []
    for u in built_users:
        if isinstance(u, Pedestrian):
            p = rebuild_as(u, HighwayPedestrian)
            p.sim = sim
            users.append(p)
        elif isinstance(u, OncomingVehicle):
            zone = checked_zone("highway", u.name, hw.conflict_zones, "the real traffic")
            for bad in sorted(set(hw.conflict_zones) - {x.name for x in built_users}):
                raise ScenarioError(f"[highway] conflict_zones.{bad}: no road user is named {bad!r}")
            v = rebuild_as(u, HighwayVehicle)
            v.traffic = traffic
            v._zone = zone  # type: ignore[attr-defined]
            v._entry_m = path_entry_m(v, zone)  # type: ignore[attr-defined]
            vehicles.append(v)
            users.append(v)
        elif isinstance(u, ConflictZone):
            z = copy.copy(u)
            z.__class__ = HighwayZone
            z.sim = sim  # type: ignore[attr-defined]
            users.append(z)
        else:
            if isinstance(u, TrafficLight):
                light = u
            users.append(u)
    zones = [u for u in users if isinstance(u, HighwayZone)]
    for z in zones:
        z.shared_horizon_s = max(x.horizon_s for x in zones)
    return Proxies(users, light, vehicles)
