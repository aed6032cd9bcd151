"""SUMO as the truth of one scenario: :class:`SumoWorld`, an external world of the closed loop.

This module owns :class:`SumoWorld`, a :class:`riskltl.worlds.protocol.ExternalWorld`: it checks
that the scenario can run in SUMO, builds (or reuses) its network, replaces its pedestrians and
light by proxies (:mod:`~riskltl.worlds.sumo.proxies`), and drives an episode — reset (SUMO
started with the episode's seed, the ego inserted, our light's program installed), step (our
bicycle moves the ego, ``vehicle.moveToXY(..., keepRoute=2)`` puts SUMO's ego vehicle there,
SUMO steps its own traffic and persons), the trace columns and the summary.
"""

from __future__ import annotations

import hashlib
import math
import time
from typing import Any

import numpy as np

from riskltl.errors import ScenarioError
from riskltl.worlds.highway.settings import BuiltScene
from riskltl.worlds.sumo.collisions import CollisionJudge
from riskltl.worlds.sumo.handle import EGO_ID, SumoHandle, demand_xml, require_sumo
from riskltl.worlds.sumo.network import (CROSS_EDGES, JUNCTION, Network, build_network, cache_dir, ego_edges,
                                         ego_lane)
from riskltl.worlds.sumo.proxies import make_proxies, sumo_heading
from riskltl.worlds.sumo.settings import SumoSettings
from riskltl.worlds.sumo.signal import apply_program, ego_link_index
from riskltl.worlds.sumo.stream import CrosswalkGeometry, stream_sizes

__all__ = ["SumoWorld"]


def _check(built: BuiltScene, ego_driver: str) -> SumoSettings:
    s = getattr(built.spec, "sumo", None)
    if s is None:
        raise ScenarioError(f"scenario {built.spec.name!r} has no [sumo] table: it cannot run in SUMO")
    if ego_driver not in ("planner", "sumo"):
        raise ScenarioError(f"SumoWorld: ego_driver must be 'planner' or 'sumo', got {ego_driver!r}")
    dt = float(built.bicycle.params.dt_s)
    if s.step_length_s is not None and abs(s.step_length_s - dt) > 1e-9:
        raise ScenarioError(f"[sumo] step_length_s = {s.step_length_s:g} s must equal simulation.dt_s = {dt:g} s "
                            "(SUMO steps once per control step)")
    return s


class SumoWorld:
    """SUMO as the truth of one scenario (an :class:`riskltl.worlds.protocol.ExternalWorld`).

    Parameters
    ----------
    built
        The built scenario (with a ``[sumo]`` table); its pedestrians and light are replaced by
        proxies (:attr:`users`).
    ego_driver
        ``"planner"`` (our bicycle, driven by our MPC input, sets SUMO's ego) or ``"sumo"``
        (SUMO's own driver model drives the ego along its route: it obeys the signal and right
        of way; the loop only records — a baseline).
    render, frame_every
        Keep frames: at reset and every ``frame_every``-th step our top-down picture drawn from
        SUMO's shapes (:func:`~riskltl.worlds.sumo.frames.sumo_frame`) goes into :attr:`frames`.
    """

    def __init__(self, built: BuiltScene, ego_driver: str = "planner", render: bool = False,
                 frame_every: int = 5) -> None:
        self.render, self.frame_every = bool(render), max(1, int(frame_every))
        self.frames: list[np.ndarray] = []
        self._trail: list[tuple[float, float]] = []
        self._k = 0
        self.settings = _check(built, ego_driver)
        require_sumo()
        self.built = built
        self.ego_driver = ego_driver
        self.drives_itself = ego_driver == "sumo"
        self.sim = SumoHandle()
        stream = None
        if self.settings.pedestrian_stream:
            stream_sizes(self.settings.pedestrian_stream)  # a bad table fails here, not mid-episode
            stream = (dict(self.settings.pedestrian_stream), CrosswalkGeometry.of(self.settings))
        proxies = make_proxies(built.users, self.sim, self.settings.conflict_zones, stream)
        self.users: list[Any] = proxies.users
        self.light = proxies.light
        self.vehicles = proxies.vehicles
        self._edges, self._lane = ego_edges(self.settings), ego_lane(self.settings)
        self.network: Network = build_network(self.settings, signalised=self.light is not None)
        self.judge = CollisionJudge(self.sim)
        self.dt_s = float(built.bicycle.params.dt_s)
        self.seed = 0
        self.x = np.asarray(built.x0, dtype=float).copy()
        self._rng = np.random.default_rng(0)
        self._step_ms: list[float] = []
        cw = self.settings.crosswalk_x_m
        lw = self.settings.lane_width_m
        y0, y1 = self.settings.ego_lane_y_m - lw / 2, self.settings.ego_lane_y_m + 1.5 * lw
        self._ends = None if not cw or self.settings.layout != "crossing" else (((cw[0] + cw[1]) / 2, y0), ((cw[0] + cw[1]) / 2, y1))

    def _routes_file(self) -> Any:
        fp = self.built.footprint
        text = demand_xml(self.settings, fp.ego_length_m, fp.ego_width_m, float(self.built.loop.duration_s))
        key = hashlib.sha256(text.encode()).hexdigest()[:16]
        path = cache_dir(self.settings) / self.network.key / f"demand-{key}.rou.xml"
        if not path.exists():
            tmp = path.with_suffix(f".tmp{id(self)}")
            tmp.write_text(text)
            tmp.replace(path)
        return path

    # ------------------------------------------------------------ the ego
    def _front(self, x: np.ndarray) -> tuple[float, float, float]:
        """SUMO's ego pose (front bumper's centre, angle clockwise from north [deg]) of our state."""
        fp = self.built.footprint
        ahead = fp.ego_length_m - fp.ego_rear_overhang_m
        th = float(x[2])
        return (float(x[0]) + ahead * math.cos(th), float(x[1]) + ahead * math.sin(th), 90.0 - math.degrees(th))

    def _place(self, x: np.ndarray) -> None:
        fx, fy, ang = self._front(x)
        self.sim.traci.vehicle.moveToXY(EGO_ID, self._edges[0], self._lane, fx, fy, ang, keepRoute=1)

    def _depart_pos(self, x: np.ndarray) -> float:
        """The front bumper's position along the ego's first edge [m]."""
        fx, fy, _ = self._front(x)
        s = self.settings
        if s.layout == "intersection":
            return fy - (float(s.junction_m[1]) - float(s.arm_length_m))
        return fx - float(s.road_x_m[0])

    def _sumo_state(self) -> np.ndarray:
        t, fp = self.sim.traci, self.built.footprint
        fx, fy = t.vehicle.getPosition(EGO_ID)
        th = sumo_heading(t.vehicle.getAngle(EGO_ID))
        ahead = fp.ego_length_m - fp.ego_rear_overhang_m
        return np.array([fx - ahead * math.cos(th), fy - ahead * math.sin(th), th, t.vehicle.getSpeed(EGO_ID)])

    # ------------------------------------------------- ExternalWorld API
    def reset(self, seed: int) -> np.ndarray:
        """Start SUMO with ``seed`` (plus ``[sumo] seed_offset``); return our ego state."""
        self.seed = int(seed)
        self._rng = np.random.default_rng(self.seed)
        self.judge.reset()
        self._step_ms = []
        self.sim.start(self.network.path, self._routes_file(), self.seed + int(self.settings.seed_offset), self.dt_s)
        t = self.sim.traci
        x0 = np.asarray(self.built.x0, dtype=float).copy()
        t.vehicle.add(EGO_ID, "ego_route", typeID="ego_type", depart="now", departLane=str(self._lane),
                      departPos=f"{max(0.1, self._depart_pos(x0)):.3f}", departSpeed=f"{max(0.0, float(x0[3])):.3f}")
        if not self.drives_itself:
            t.vehicle.setSpeedMode(EGO_ID, 0)
            t.vehicle.setLaneChangeMode(EGO_ID, 0)
            self._place(x0)
        self.sim.step(self._ends, float(self.settings.waiting_radius_m))  # our time 0 (SUMO time one step)
        if self.light is not None:
            cross = CROSS_EDGES if self.settings.layout == "intersection" else ()
            apply_program(t, JUNCTION, self.light, float(self.settings.signal_offset_s), self.dt_s, cross,
                          float(self.settings.clearance_s))
            self.light.tls = JUNCTION
            self.light.link = ego_link_index(t, JUNCTION, f"{self._edges[0]}_{self._lane}")
        self.x = self._sumo_state() if self.drives_itself else x0
        self.frames, self._trail, self._k = [], [], 0
        self._capture()
        return self.x.copy()

    def _capture(self) -> None:
        """Keep a frame now (with ``render``, every ``frame_every``-th step)."""
        if not self.render:
            return
        self._trail.append((float(self.x[0]), float(self.x[1])))
        if self._k % self.frame_every == 0:
            from riskltl.worlds.sumo.frames import sumo_frame

            self.frames.append(sumo_frame(self, np.array(self._trail), self._k * self.dt_s))

    def step(self, u: np.ndarray) -> np.ndarray:
        """Our bicycle moves the ego by ``u`` (ignored when SUMO drives), SUMO steps once; our ego state."""
        if not self.drives_itself:
            self.x = np.asarray(self.built.bicycle.step(self.x, np.asarray(u, dtype=float), self._rng), dtype=float)
            self._place(self.x)
        t0 = time.perf_counter()
        self.sim.step(self._ends, float(self.settings.waiting_radius_m))
        self._step_ms.append((time.perf_counter() - t0) * 1e3)
        self._k += 1
        if self.drives_itself:
            if EGO_ID not in self.sim.traci.vehicle.getIDList():  # arrived at the route's end
                return self.x.copy()
            self.x = self._sumo_state()
        self._capture()
        return self.x.copy()

    def row(self) -> dict[str, Any]:
        """Collision columns (geometric and SUMO's), the light as SUMO shows it, SUMO's counts."""
        t = self.sim.traci
        judged = self.judge.judge(self.built.footprint.ego_polygon(self.x))
        return {**judged, "sim_vehicles": max(0, len(t.vehicle.getIDList()) - 1),
                "sim_persons": len(t.person.getIDList()), "sim_on_crosswalk": len(self.sim.on_crossing),
                "sim_light": "" if self.light is None else self.light.phase(),
                **{f"sim_mapped_{v.name}": v._vid() or "" for v in self.vehicles}}

    def summary(self) -> dict[str, Any]:
        return {"simulator": "sumo", "layout": self.settings.layout, "seed": self.seed,
                "sumo_seed": self.seed + int(self.settings.seed_offset), "ego_driver": self.ego_driver,
                "network": str(self.network.path), "network_cached": self.network.cached, **self.judge.summary(),
                "persons_crossed": len(self.sim.crossed),
                "step_ms_median": float(np.median(self._step_ms)) if self._step_ms else None}

    def close(self) -> None:
        self.sim.close()
