"""highway-env as the truth of one scenario: :class:`HighwayWorld`, an external world of the closed loop.

This module owns :class:`HighwayWorld`, a :class:`riskltl.worlds.protocol.ExternalWorld`: it checks
that the scenario can run in highway-env, replaces its road users by proxies
(:mod:`~riskltl.worlds.highway.proxies`), and drives an episode — reset (environment, scene,
ego), step (our input, the walker, highway-env's step, wrecks, the light's colour, frames), the
trace columns and the summary — composing the scene set-up (:class:`HighwayLayout`), the traffic
mapping (:class:`TrafficMap`), the ego adapter (:class:`EgoAdapter`) and the collision judge
(:class:`CollisionJudge`).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from riskltl.errors import ScenarioError
from riskltl.vehicle.traffic_light import TrafficLight
from riskltl.worlds.highway.collisions import CollisionJudge
from riskltl.worlds.highway.ego import EgoAdapter
from riskltl.worlds.highway.env import env_config, make_env, patch_object_colours, require_highway
from riskltl.worlds.highway.frame import FREQ_HZ, HW_LENGTH_M
from riskltl.worlds.highway.handle import SimHandle
from riskltl.worlds.highway.layout import HighwayLayout
from riskltl.worlds.highway.proxies import HighwayVehicle, make_proxies
from riskltl.worlds.highway.settings import BuiltScene, HighwaySettings
from riskltl.worlds.highway.traffic import TrafficMap

__all__ = ["HighwayWorld"]


def _check(built: BuiltScene, ego_driver: str) -> HighwaySettings:
    """The scenario's ``[highway]`` table, after checking that the scenario can run in highway-env."""
    hw = built.spec.highway
    if hw is None:
        raise ScenarioError(f"scenario {built.spec.name!r} has no [highway] table: it cannot run in highway-env")
    if ego_driver not in ("planner", "idm"):
        raise ScenarioError(f"HighwayWorld: ego_driver must be 'planner' or 'idm', got {ego_driver!r}")
    if abs(float(built.bicycle.params.dt_s) - 1.0 / FREQ_HZ) > 1e-9:
        raise ScenarioError(f"HighwayWorld: simulation.dt_s must be {1.0 / FREQ_HZ} s (highway-env at "
                            f"{FREQ_HZ} Hz), got {built.bicycle.params.dt_s}")
    if abs(built.bicycle.params.wheelbase_m - HW_LENGTH_M) > 1e-9 or built.footprint.ego_rear_overhang_m != 0:
        raise ScenarioError(
            f"HighwayWorld: highway-env's ego is a {HW_LENGTH_M:g} m bicycle referenced at the rear bumper: set "
            f"vehicle.wheelbase_m = {HW_LENGTH_M:g} and ego.rear_overhang_m = 0 (got "
            f"{built.bicycle.params.wheelbase_m:g} and {built.footprint.ego_rear_overhang_m:g})")
    return hw


class HighwayWorld:
    """highway-env as the truth of one scenario (an :class:`riskltl.worlds.protocol.ExternalWorld`).

    Parameters
    ----------
    built
        The built scenario (its ``spec.highway`` says which world); its road users are replaced
        by :class:`~riskltl.worlds.highway.proxies.HighwayPedestrian` /
        :class:`~riskltl.worlds.highway.proxies.HighwayVehicle` proxies (:attr:`users`); its
        traffic light stays our timer and is drawn.
    ego_driver
        ``"planner"`` (our MPC input drives the ego) or ``"idm"`` (highway-env's own IDM vehicle
        drives the ego along the scenario's route; the loop only records — a baseline).
    render
        Keep frames: every ``frame_every``-th step is rendered into :attr:`frames`.
    aeb
        Let the emergency brake override our acceleration (:meth:`EgoAdapter.emergency`).
    """

    def __init__(self, built: BuiltScene, ego_driver: str = "planner", render: bool = False,
                 frame_every: int = 5, aeb: bool = True) -> None:
        hw = _check(built, ego_driver)
        require_highway()
        self.built, self.hw = built, hw
        self.kind = hw.env
        self.drives_itself = ego_driver == "idm"
        self.ego_driver = ego_driver
        self.render, self.frame_every = bool(render), max(1, int(frame_every))
        self.aeb = bool(aeb)
        self.frames: list[np.ndarray] = []
        self.sim = SimHandle()
        self.traffic = TrafficMap(self.sim)
        proxies = make_proxies(built.users, hw, self.sim, self.traffic)
        self.users: list[Any] = proxies.users
        self.light: TrafficLight | None = proxies.light
        self._vehicle_users: list[HighwayVehicle] = proxies.vehicles
        self.layout = HighwayLayout(self.sim, built, hw, self.users, self.light, self.drives_itself)
        self.ego_adapter = EgoAdapter(self.sim, self.drives_itself, self.aeb)
        self.judge = CollisionJudge(self.sim)
        self.seed = 0
        self._step_ms: list[float] = []

    # ------------------------------------------------------------ helpers
    @property
    def env(self) -> Any:
        """highway-env's environment of the current episode (None before reset and after close)."""
        return self.sim.env

    @property
    def ego(self) -> Any:
        return self.sim.ego

    @property
    def road(self) -> Any:
        return self.sim.road

    @property
    def walker(self) -> Any:
        """highway-env's walker (the crossing world's pedestrian), or None."""
        return self.sim.walker

    @property
    def walker_started(self) -> bool:
        return self.sim.walker_started

    # ------------------------------------------------- ExternalWorld API
    def reset(self, seed: int) -> np.ndarray:
        """Start an episode with highway-env seeded by ``seed``; return our ego state."""
        sim = self.sim
        if sim.env is not None:
            sim.env.close()
        patch_object_colours()
        self.seed = int(seed)
        self.layout.reset()
        sim.env = make_env(self.kind, env_config(self.hw, self.kind, self.built.loop.duration_s,
                                                 self.layout.setup_straight), self.render)
        from highway_env.vehicle.behavior import IDMVehicle

        # the stock IDM reverses after hard braking (its MIN_SPEED is -40 m/s); seen here: a
        # reversing vehicle drove into the waiting ego. Traffic here never drives backwards.
        IDMVehicle.MIN_SPEED = 0.0
        sim.env.reset(seed=self.seed)
        sim.k = 0
        self.traffic.reset()
        self.ego_adapter.reset()
        self.judge.reset()
        self._step_ms = []
        self.frames = []
        if self.light is not None:
            self.light.reset()
        self.layout.place_ego()
        self._grab_frame(force=True)
        return self.ego_adapter.state()

    def step(self, u: np.ndarray) -> np.ndarray:
        """Send ``u = [φ, a]`` (ignored by the IDM ego) for one step of 0.1 s; return our ego state.

        With ``aeb`` (default) an obstacle in the lane ahead within braking distance overrides
        the acceleration with full braking (:meth:`EgoAdapter.emergency`)."""
        sim = self.sim
        action = self.ego_adapter.action(u)
        self.layout.walk(1.0 / FREQ_HZ)
        t0 = time.perf_counter()
        sim.env.step(action)
        self._step_ms.append((time.perf_counter() - t0) * 1e3)
        sim.k += 1
        self.judge.clear_wrecks()
        if self.light is not None:  # the light's truth is our timer; the loop steps it, we draw it
            self.layout.colour_signal()
        self._grab_frame()
        return self.ego_adapter.state()

    def _grab_frame(self, force: bool = False) -> None:
        if self.render and (force or self.sim.k % self.frame_every == 0):
            self.frames.append(np.asarray(self.sim.env.render()).copy())

    def row(self) -> dict[str, Any]:
        """``sim_collision``, ``sim_crash_with``, gaps to the true bodies [m] and the traffic count."""
        judged = self.judge.row()
        return {**judged, "sim_vehicles": len(self.sim.others()),
                "sim_light": "" if self.light is None else self.light.phase(), "sim_aeb": int(self.ego_adapter.braked)}

    def summary(self) -> dict[str, Any]:
        """Episode facts: world, seed, crash, smallest gaps [m], highway-env step time [ms]."""
        return {"simulator": "highway-env", "env": self.kind, "seed": self.seed, "ego_driver": self.ego_driver,
                **self.judge.summary(), "aeb_steps": self.ego_adapter.aeb_steps,
                "step_ms_median": float(np.median(self._step_ms)) if self._step_ms else None}

    def close(self) -> None:
        if self.sim.env is not None:
            self.sim.env.close()
            self.sim.env = None
