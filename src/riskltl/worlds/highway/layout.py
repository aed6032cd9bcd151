"""The scene set-up in highway-env: what we put on its road at every reset, and the scripted parts.

This module owns :class:`HighwayLayout`: in the straight-road worlds the crosswalk marks and the
walker (``crossing``: it walks the scenario pedestrian's path at its speed after a delay drawn
uniformly from its ``delay_range_s`` with highway-env's seeded generator) or the obstacles and
the oncoming IDM vehicles (``construction``: the first ``oncoming_first_m`` east of the
obstacles, then gaps drawn from ``oncoming_gap_m``); the ego at the scenario's start (in the
intersection the vehicles within 20 m of it and in its own approach lane removed, the IDM ego of
the baseline); the traffic light's non-collidable stop-line bar, coloured by our light's phase.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from riskltl.vehicle.traffic_light import TrafficLight
from riskltl.worlds.highway.env import GREEN, RED, WALKER, WHITE
from riskltl.worlds.highway.frame import FREQ_HZ, HW_LENGTH_M, mirror
from riskltl.worlds.highway.handle import SimHandle
from riskltl.worlds.highway.proxies import HighwayPedestrian
from riskltl.worlds.highway.settings import BuiltScene, HighwaySettings

__all__ = ["HighwayLayout"]


class HighwayLayout:
    """The scene of one scenario in highway-env (see the module docstring)."""

    def __init__(self, sim: SimHandle, built: BuiltScene, hw: HighwaySettings, users: Sequence[Any],
                 light: TrafficLight | None, drives_itself: bool) -> None:
        self.sim, self.built, self.hw = sim, built, hw
        self.kind = hw.env
        self.users, self.light, self.drives_itself = users, light, drives_itself
        self.walker_delay_s = 0.0
        self.walker_path: tuple[np.ndarray, np.ndarray, float] | None = None
        self.signal: Any = None

    def reset(self) -> None:
        """Forget the last episode's walker and stop-line bar."""
        self.sim.walker, self.sim.walker_started, self.signal = None, False, None

    # ------------------------------------------------------ straight road
    def setup_straight(self, env: Any) -> None:
        """Walker, crosswalk marks, obstacles and oncoming traffic of the straight-road worlds
        (called by the environment at every reset)."""
        if self.kind == "crossing":
            self._crossing(env)
        if self.kind == "construction":
            self._construction(env)

    def _crossing(self, env: Any) -> None:
        from highway_env.vehicle.kinematics import Vehicle
        from highway_env.vehicle.objects import Landmark

        hw, rng, road = self.hw, env.np_random, env.road
        lane_w = float(hw.lane_width_m)
        peds = [u for u in self.users if isinstance(u, HighwayPedestrian)]
        if hw.crosswalk_x_m is not None:  # zebra stripes: non-collidable marks
            x0, x1 = hw.crosswalk_x_m
            y_lo, y_hi = hw.ego_lane_y_m - lane_w / 2, hw.ego_lane_y_m + 1.5 * lane_w
            for y in np.arange(y_lo + 0.5, y_hi, 1.0):
                mark = Landmark(road, mirror(((x0 + x1) / 2, y)), heading=0.0)
                mark.LENGTH, mark.WIDTH = float(x1 - x0), 0.5
                mark.collidable = False
                mark.riskltl_colour = WHITE
                road.objects.append(mark)
        for p in peds[:1]:
            a = np.array(p.path.points[0], dtype=float)
            b = np.array(p.path.points[-1], dtype=float)
            h = math.atan2(b[1] - a[1], b[0] - a[0])
            walker = Vehicle(road, mirror(a), heading=-h, speed=0.0)
            walker.LENGTH = walker.WIDTH = 0.8
            walker.diagonal = math.hypot(0.8, 0.8)
            walker.route = []
            walker.color = WALKER
            walker.MIN_SPEED = 0.0
            road.vehicles.append(walker)
            self.sim.walker = walker
            d0, d1 = p.delay_range_s
            self.walker_delay_s = float(rng.uniform(d0, d1)) if d1 > d0 else float(d0)
            self.walker_path = (a, b, float(p.speed_mps))

    def _construction(self, env: Any) -> None:
        from highway_env import utils
        from highway_env.vehicle.objects import Obstacle

        hw, rng, road = self.hw, env.np_random, env.road
        lane_w = float(hw.lane_width_m)
        for x, y in hw.obstacles:
            road.objects.append(Obstacle(road, mirror((x, y))))
        idm = utils.class_from_path(env.config["other_vehicles_type"])
        lane = road.network.get_lane(("b", "a", 0))
        x_obst = max([float(o[0]) for o in hw.obstacles], default=float(hw.road_x_m[0]))
        x = x_obst + float(rng.uniform(*hw.oncoming_first_m))
        for _ in range(int(hw.oncoming_vehicles)):
            if x >= hw.road_x_m[1] - 5:
                break
            s = lane.local_coordinates(np.array(mirror((x, hw.ego_lane_y_m + lane_w))))[0]
            v = idm(road, lane.position(s, 0.0), heading=lane.heading_at(s), speed=float(hw.oncoming_speed_mps),
                    target_speed=float(hw.oncoming_speed_mps), enable_lane_change=False)
            v.target_lane_index = ("b", "a", 0)
            v.route = []
            road.vehicles.append(v)
            x += float(rng.uniform(*hw.oncoming_gap_m))

    # ---------------------------------------------------------------- ego
    def place_ego(self) -> None:
        """Put highway-env's ego at the scenario's start (rear axle → centre, mirrored)."""
        sim = self.sim
        x0 = self.built.x0
        th = float(x0[2])
        centre = np.array([x0[0], x0[1]]) + HW_LENGTH_M / 2 * np.array([math.cos(th), math.sin(th)])
        ego = sim.ego
        ego.position = np.array(mirror(centre), dtype=float)
        ego.heading = -th
        ego.speed = float(x0[3])
        ego.lane_index = sim.road.network.get_closest_lane_index(ego.position, ego.heading)
        ego.lane = sim.road.network.get_lane(ego.lane_index)
        if self.kind == "intersection":
            own = ego.lane_index[:2]
            sim.road.vehicles = [v for v in sim.road.vehicles if v is ego or (
                np.linalg.norm(v.position - ego.position) >= 20.0 and tuple(v.lane_index[:2]) != tuple(own))]
            if self.light is not None:
                from highway_env.vehicle.objects import Landmark

                stop_y = self._stop_line_y()
                bar = Landmark(sim.road, mirror((float(x0[0]), stop_y)), heading=0.0)
                bar.LENGTH, bar.WIDTH = float(self.hw.lane_width_m), 0.6
                bar.collidable = False
                sim.road.objects.append(bar)
                self.signal = bar
                self.colour_signal()
        if self.drives_itself:
            self._make_idm_ego()

    def _stop_line_y(self) -> float:
        """The stop line: the lower edge of the map region labelled ``i`` (the intersection)."""
        ys = [float(np.min(r.vertices[:, 1])) for r in self.built.semantic_map.regions if r.label == "i"]
        return float(min(ys)) if ys else -4.0

    def _make_idm_ego(self) -> None:
        """Replace the ego by highway-env's IDM vehicle on the same route (the IDM baseline)."""
        from highway_env import utils

        sim = self.sim
        env = sim.env.unwrapped
        old = sim.ego
        idm_cls = utils.class_from_path(env.config["other_vehicles_type"])
        new = idm_cls(sim.road, old.position.copy(), heading=old.heading, speed=old.speed,
                      target_speed=8.0 if self.kind == "intersection" else 4.0, enable_lane_change=False)
        if self.kind == "intersection":
            new.plan_route_to("o1")
        else:
            new.route = [("a", "b", 0)]
        sim.road.vehicles[sim.road.vehicles.index(old)] = new
        env.controlled_vehicles = [new]
        env.action_type.controlled_vehicle = new

    # ----------------------------------------------------- scripted parts
    def colour_signal(self) -> None:
        """Colour the stop-line bar by our light's phase."""
        if self.signal is not None and self.light is not None:
            self.signal.riskltl_colour = GREEN if self.light.phase() == "green" else RED

    def walk(self, dt: float) -> None:
        """The walker's speed for the next step: its path's speed once started, until 1.5 m past the kerb."""
        sim = self.sim
        w = sim.walker
        if w is None:
            return
        t = sim.k / FREQ_HZ
        a, b, speed = self.walker_path  # type: ignore[misc]
        walked = float(np.dot(np.array(mirror(w.position)) - a, (b - a) / np.linalg.norm(b - a)))
        started = t + 1e-9 >= self.walker_delay_s
        sim.walker_started = started
        # walk on 1.5 m past the kerb onto the sidewalk, then stand
        w.speed = speed if started and walked < np.linalg.norm(b - a) + 1.5 and not w.crashed else 0.0
        w.action = {"steering": 0.0, "acceleration": 0.0}
