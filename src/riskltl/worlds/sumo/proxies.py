"""Proxies: the scenario's modelled road users whose truth comes from SUMO.

This module owns :class:`SumoPedestrian` (our pedestrian chain; its state from SUMO's persons:
of those on the crosswalk, the one furthest along our path — the ego lane before the opposite
lane — projected on the path; else ``waiting`` while a person who has not crossed yet stands
within ``waiting_radius_m`` of a crosswalk end; else ``off``), :class:`SumoLight` (our light,
its phase read from SUMO's signal of the ego's approach), :class:`SumoVehicle` (our oncoming
vehicle; its state from the SUMO vehicle that reaches its ``[sumo] conflict_zones`` entry first,
:class:`~riskltl.worlds.sumo.traffic.SumoTrafficMap`) and :func:`make_proxies`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from riskltl.errors import ScenarioError
from riskltl.vehicle.road_user import ChainData, OncomingVehicle, Pedestrian, rebuild_as
from riskltl.vehicle.traffic_light import TrafficLight
from riskltl.worlds.sumo.handle import SumoHandle
from riskltl.worlds.highway.traffic import checked_zone, path_entry_m
from riskltl.worlds.sumo.signal import sumo_colour
from riskltl.worlds.sumo.stream import CrosswalkGeometry, stream_chain, stream_sizes, stream_state
from riskltl.worlds.sumo.traffic import SumoTrafficMap

__all__ = ["SumoPedestrian", "SumoStreamPedestrian", "SumoLight", "SumoVehicle", "Proxies", "make_proxies", "sumo_heading"]


def sumo_heading(angle_deg: float) -> float:
    """Our heading [rad] (counter-clockwise from +x) of SUMO's angle (clockwise from north) [deg]."""
    return math.radians(90.0 - float(angle_deg))


class SumoPedestrian(Pedestrian):
    """Our pedestrian model whose truth is SUMO's persons at the crosswalk (module docstring)."""

    sim: SumoHandle | None = None

    def _chosen(self) -> tuple[str | None, float]:
        """The person standing for the model and its walked distance along our path [m]."""
        w = self.sim
        if w is None or w.traci is None:
            return None, super().walked_m()
        a = np.array(self.path.points[0], dtype=float)
        d = np.array(self.path.points[-1], dtype=float) - a
        L = self.path.length_m
        best: tuple[str | None, float] = (None, -1.0)
        for pid in w.on_crossing:
            p = np.array(w.traci.person.getPosition(pid))
            s = float(np.dot(p - a, d) / max(float(np.dot(d, d)), 1e-12)) * L
            s = min(L - 1e-3, max(1e-3, s))
            if s > best[1]:
                best = (pid, s)
        if best[0] is not None:
            return best
        if w.near_crossing:
            return w.near_crossing[0], 0.0
        return None, L

    def walked_m(self) -> float:
        return self._chosen()[1]

    def position(self) -> tuple[float, float] | None:
        w = self.sim
        if w is None or w.traci is None:
            return super().position()
        pid, _ = self._chosen()
        if pid is None:
            return None
        x, y = w.traci.person.getPosition(pid)
        return (float(x), float(y))

    def heading(self) -> float:
        w = self.sim
        pid = None if w is None or w.traci is None else self._chosen()[0]
        if pid is None:
            return super().heading()
        return sumo_heading(w.traci.person.getAngle(pid))  # type: ignore[union-attr]


class SumoStreamPedestrian(SumoPedestrian):
    """Our pedestrian as SUMO's stream of persons (:mod:`~riskltl.worlds.sumo.stream`): the chain
    is ``[sumo] pedestrian_stream``'s, the state the crosswalk's timeline now; ``position`` is
    :class:`SumoPedestrian`'s person."""

    stream: dict[str, dict[str, float]] = {}
    geometry: CrosswalkGeometry | None = None

    def chain_data(self) -> ChainData:
        return stream_chain(self.stream, self.name, self.label)

    def perceive(self, sim_state: Any = None) -> int:
        w = self.sim
        if w is None or w.traci is None or self.geometry is None:
            return 0
        J, K = stream_sizes(self.stream)
        return stream_state(w, self.geometry, J, K, self.step_s)

    def state_poses(self) -> list[Any]:
        """``off`` and ``clear`` states: nobody on the crosswalk (``None``); ``busy``: its middle."""
        J, K = stream_sizes(self.stream)
        return [None] * (1 + J) + [self.path.pose_at(self.path.length_m / 2)] * K


class SumoLight(TrafficLight):
    """Our light whose phase is SUMO's signal of the ego's approach (its program is ours)."""

    sim: SumoHandle | None = None
    tls: str = ""
    link: int = -1

    def phase(self, time_s: float | None = None) -> str:
        w = self.sim
        if time_s is not None or w is None or w.traci is None or self.link < 0:
            return super().phase(time_s)
        return sumo_colour(w.traci.trafficlight.getRedYellowGreenState(self.tls)[self.link])


class SumoVehicle(OncomingVehicle):
    """Our model vehicle standing for SUMO's traffic into its conflict zone (module docstring).

    ``driven_m`` places the model vehicle where it needs the same time to the zone as the most
    imminent SUMO vehicle; ``position`` (the body's centre) and ``heading`` are that vehicle's."""

    traffic: SumoTrafficMap | None = None

    @property
    def driven_m(self) -> float:
        w = self.traffic
        return self._driven_m if w is None else w.mapped_driven_m(self)

    def gone(self) -> bool:
        return self.driven_m >= self.path.length_m - 1e-12

    def perceive(self, sim_state: Any = None) -> int:
        return self.n_positions if self.gone() else self._segment_index(self.driven_m)

    def _vid(self) -> str | None:
        w = self.traffic
        return None if w is None or w.sim.traci is None else w.mapped_vehicle(self)

    def position(self) -> tuple[float, float] | None:
        vid = self._vid()
        if vid is None:
            return None
        t = self.traffic.sim.traci  # type: ignore[union-attr]
        x, y = t.vehicle.getPosition(vid)
        th, half = sumo_heading(t.vehicle.getAngle(vid)), t.vehicle.getLength(vid) / 2
        return (float(x) - half * math.cos(th), float(y) - half * math.sin(th))

    def heading(self) -> float:
        vid = self._vid()
        if vid is None:
            return super().heading()
        return sumo_heading(self.traffic.sim.traci.vehicle.getAngle(vid))  # type: ignore[union-attr]


def _vehicle(u: OncomingVehicle, zones: dict[str, list[list[float]]], traffic: SumoTrafficMap) -> SumoVehicle:
    zone = checked_zone("sumo", u.name, zones, "SUMO's traffic")
    v = rebuild_as(u, SumoVehicle)
    v.traffic = traffic
    v._zone = zone  # type: ignore[attr-defined]
    v._entry_m = path_entry_m(v, zone)  # type: ignore[attr-defined]
    return v


@dataclass
class Proxies:
    """The road users of a SUMO episode, in the scenario's order."""

    users: list[Any]
    light: SumoLight | None
    pedestrians: list[SumoPedestrian]
    vehicles: list[SumoVehicle]


def make_proxies(built_users: Sequence[Any], sim: SumoHandle,
                 zones: dict[str, list[list[float]]] | None = None,
                 stream: tuple[dict[str, dict[str, float]], CrosswalkGeometry] | None = None) -> Proxies:
    """Replace the pedestrians, vehicles and the light of ``built_users`` by proxies reading ``sim``
    (vehicles need their ``zones``, the ``[sumo] conflict_zones``; with ``stream`` — the
    ``[sumo] pedestrian_stream`` table and the crosswalk — pedestrians are
    :class:`SumoStreamPedestrian`)."""
    zones = dict(zones or {})
    for bad in sorted(set(zones) - {x.name for x in built_users}):
        raise ScenarioError(f"[sumo] conflict_zones.{bad}: no road user is named {bad!r}")
    traffic = SumoTrafficMap(sim)
    vehicles: list[SumoVehicle] = []
    users: list[Any] = []
    light: SumoLight | None = None
    peds: list[SumoPedestrian] = []
    for u in built_users:
        if isinstance(u, Pedestrian):
            p = rebuild_as(u, SumoPedestrian if stream is None else SumoStreamPedestrian)
            p.sim = sim
            if stream is not None:
                p.stream, p.geometry = stream  # type: ignore[attr-defined]
            peds.append(p)
            users.append(p)
        elif isinstance(u, TrafficLight):
            if light is not None:
                raise ScenarioError("SUMO world: one traffic light per scenario")
            switching = dict(p_green_to_next=u.p_green_to_next, p_yellow_to_red=u.p_yellow_to_red,
                             p_red_to_green=u.p_red_to_green) if u.model == "memoryless" else {}
            light = SumoLight(u.name, green_s=u.green_s, red_s=u.red_s, yellow_s=u.yellow_s, offset_s=u.offset_s,
                              step_s=u.step_s, green_label=u.green_label, position_xy=u.position_xy,
                              model=u.model, bin_s=u.bin_s, green_margin_s=u.green_margin_s, **switching)
            light.sim = sim
            users.append(light)
        elif isinstance(u, OncomingVehicle):
            v = _vehicle(u, zones, traffic)
            vehicles.append(v)
            users.append(v)
        else:
            users.append(u)
    return Proxies(users, light, peds, vehicles)
