"""highway-env itself: the optional import, our environments and their configuration.

This module owns everything that touches highway-env's classes directly rather than its
objects: :func:`require_highway` (the optional extra, an offscreen SDL driver), the straight
two-way road environment of the ``crossing`` and ``construction`` worlds (defined on first use),
the configuration of an episode's environment (:func:`env_config`, :func:`make_env`) and the
patch that lets road objects carry their own colour.
"""

from __future__ import annotations

import os
from typing import Any, Callable

from riskltl.errors import MissingExtraError
from riskltl.worlds.highway.frame import FREQ_HZ
from riskltl.worlds.highway.settings import HighwaySettings

__all__ = ["require_highway", "env_config", "make_env", "patch_object_colours", "RED", "GREEN", "WHITE", "WALKER"]

#: Colours (RGB) of the light's stop-line bar, the crosswalk marks and the walker.
RED, GREEN, WHITE, WALKER = (220, 40, 40), (40, 190, 60), (235, 235, 235), (240, 130, 20)


def require_highway() -> Any:
    """Import highway-env (with an offscreen SDL driver) or raise :class:`MissingExtraError`."""
    os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")  # "dummy" renders black frames
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import gymnasium  # noqa: F401
        import highway_env  # noqa: F401
    except ImportError as exc:
        raise MissingExtraError(
            f"highway-env is not installed ({exc}); install the extra: pip install 'riskltl[highway]'"
        ) from None
    return highway_env


def env_config(hw: HighwaySettings, kind: str, duration_s: float, setup: Callable[[Any], None]) -> dict[str, Any]:
    """highway-env's configuration of an episode of world ``kind`` lasting ``duration_s`` [s];
    ``setup(env)`` populates the straight-road worlds at every reset."""
    cfg: dict[str, Any] = {
        "action": {"type": "ContinuousAction", "dynamical": False, "longitudinal": True, "lateral": True},
        "simulation_frequency": FREQ_HZ, "policy_frequency": FREQ_HZ,
        "duration": float(duration_s) + 5.0,
        "screen_width": int(hw.screen_px[0]), "screen_height": int(hw.screen_px[1]),
        "scaling": float(hw.scaling_px_per_m), "offscreen_rendering": True,
        "show_trajectories": False, "real_time_rendering": False,
        # nobody reads highway-env's observation (the loop reads the world's state itself); its stock
        # Kinematics observation of 15 sorted vehicles (a pandas table per step, no random draws) cost
        # half of each step's time. The time attribute costs nothing (and has no array space, so gymnasium's
        # passive checker is off); the dynamics are the same.
        "observation": {"type": "AttributesObservation", "attributes": ["time"]},
    }
    if hw.view_centre_m is not None:
        cfg["centering_position"] = [0.5, 0.5]
    if kind == "intersection":
        cfg.update({"spawn_probability": float(hw.spawn_per_s) / FREQ_HZ,
                    "initial_vehicle_count": int(hw.initial_vehicles), "destination": "o1"})
    else:
        cfg.update({"road_x_m": list(hw.road_x_m), "ego_lane_y_m": float(hw.ego_lane_y_m),
                    "lane_width_m": float(hw.lane_width_m), "riskltl_setup": setup})
    return cfg


def make_env(kind: str, config: dict[str, Any], render: bool) -> Any:
    """A new highway-env environment of world ``kind`` (``rgb_array`` frames with ``render``)."""
    import gymnasium as gym

    mode = "rgb_array" if render else None
    if kind == "intersection":
        return gym.make("intersection-v2", render_mode=mode, config=config, disable_env_checker=True)
    cls = _env_classes()["straight"]
    return cls(config=config, render_mode=mode)


_ENV_CLASSES: dict[str, Any] = {}


def _env_classes() -> dict[str, Any]:
    """Our two highway-env environments (defined on first use: highway-env is optional)."""
    if _ENV_CLASSES:
        return _ENV_CLASSES
    require_highway()
    from highway_env.envs.common.abstract import AbstractEnv
    from highway_env.road.lane import LineType, StraightLane
    from highway_env.road.road import Road, RoadNetwork

    class _StraightRoadEnv(AbstractEnv):
        """A straight two-way road along x (ours): ego lane eastbound, opposite lane westbound."""

        @classmethod
        def default_config(cls) -> dict:
            cfg = super().default_config()
            cfg.update({"observation": {"type": "Kinematics"},
                        "action": {"type": "ContinuousAction", "dynamical": False},
                        "road_x_m": [-50.0, 150.0], "ego_lane_y_m": 2.0, "lane_width_m": 4.0,
                        "duration": 60.0, "riskltl_setup": None})
            return cfg

        def _reset(self) -> None:
            c = self.config
            x0, x1 = c["road_x_m"]
            w = c["lane_width_m"]
            y_ego = -c["ego_lane_y_m"]          # mirrored
            y_opp = -(c["ego_lane_y_m"] + w)
            net = RoadNetwork()
            C, S, N = LineType.CONTINUOUS_LINE, LineType.STRIPED, LineType.NONE
            net.add_lane("a", "b", StraightLane([x0, y_ego], [x1, y_ego], width=w, line_types=(S, C),
                                                speed_limit=10.0))
            net.add_lane("b", "a", StraightLane([x1, y_opp], [x0, y_opp], width=w, line_types=(N, C),
                                                speed_limit=10.0))
            self.road = Road(network=net, np_random=self.np_random, record_history=False)
            self.controlled_vehicles = []
            ego = self.action_type.vehicle_class(self.road, [0.0, y_ego], heading=0.0, speed=0.0)
            self.road.vehicles.append(ego)
            self.controlled_vehicles.append(ego)
            setup = c.get("riskltl_setup")
            if setup is not None:
                setup(self)

        def _reward(self, action: Any) -> float:
            return 0.0

        def _is_terminated(self) -> bool:
            return bool(self.vehicle.crashed)

        def _is_truncated(self) -> bool:
            return self.time >= self.config["duration"]

    _ENV_CLASSES["straight"] = _StraightRoadEnv
    return _ENV_CLASSES


def patch_object_colours() -> None:
    """Let road objects carry their own colour (``obj.riskltl_colour``) when drawn."""
    from highway_env.road.graphics import RoadObjectGraphics

    if getattr(RoadObjectGraphics, "_riskltl_patched", False):
        return
    original = RoadObjectGraphics.get_color.__func__  # type: ignore[attr-defined]

    def get_color(cls: Any, object_: Any, transparent: bool = False) -> Any:
        colour = getattr(object_, "riskltl_colour", None)
        return colour if colour is not None else original(cls, object_, transparent)

    RoadObjectGraphics.get_color = classmethod(get_color)  # type: ignore[method-assign, assignment]
    RoadObjectGraphics._riskltl_patched = True  # type: ignore[attr-defined]
