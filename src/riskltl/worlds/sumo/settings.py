"""What the SUMO adapter reads of a scenario, declared as protocols of the worlds layer.

This module owns :class:`SumoSettings` (a scenario's ``[sumo]`` table: the road, the flows, the
step, the cache) and :class:`SumoScenario` (the scenario's name and that table). The
experiments layer's ``SumoSpec`` and ``ScenarioSpec`` satisfy them; the adapter never imports
that layer. The planning objects it reads are :class:`riskltl.worlds.highway.settings.BuiltScene`'s.
"""

from __future__ import annotations

from typing import Protocol

__all__ = ["SumoSettings", "SumoScenario"]


class SumoSettings(Protocol):
    """A scenario's ``[sumo]`` table (coordinates in our frame, y up) [m, s, 1/h]."""

    #: ``"crossing"`` (a straight two-way road, a crosswalk) or ``"intersection"`` (four arms).
    layout: str
    road_x_m: list[float]
    ego_lane_y_m: float
    lane_width_m: float
    sidewalk_width_m: float
    crosswalk_x_m: list[float] | None
    junction_m: list[float]
    arm_length_m: float
    speed_limit_mps: float
    vehicles_per_hour: dict[str, float]
    pedestrians_per_hour: float
    pedestrian_speed_mps: float
    seed_offset: int
    step_length_s: float | None
    signal_offset_s: float
    clearance_s: float
    cross_stop_offset_m: float
    conflict_zones: dict[str, list[list[float]]]
    waiting_radius_m: float
    pedestrian_stream: dict[str, dict[str, float]]
    walking_speed_mps: float | None
    walking_area_s: float
    cache_dir: str | None


class SumoScenario(Protocol):
    """The scenario's name and its ``[sumo]`` table (None: it cannot run in SUMO)."""

    name: str
    sumo: SumoSettings | None
