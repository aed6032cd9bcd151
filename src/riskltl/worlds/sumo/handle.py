"""The live SUMO of an episode: libsumo's start and close, the demand file, and the per-step reads.

This module owns :func:`require_sumo` (libsumo, or a clear error), :func:`demand_xml` (the
routes file: the ego's route and vehicle type, the seeded vehicle flows per approach and the
pedestrian flows across the crosswalk) and :class:`SumoHandle` (the running simulation: its
start with ``--seed``, its step, the persons on and at the crosswalk, and its close).

libsumo runs SUMO inside this process and is a module-level singleton: one SUMO per process.
:meth:`SumoHandle.start` closes a simulation left open before it starts a new one, and
:meth:`SumoHandle.close` is called at the end of every episode (``run_sumo`` does so in a
``finally``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from riskltl.errors import ScenarioError
from riskltl.worlds.sumo.network import CROSSING_ROUTES, INTERSECTION_ROUTES, JUNCTION, ego_edges
from riskltl.worlds.sumo.settings import SumoSettings

__all__ = ["require_sumo", "demand_xml", "SumoHandle", "EGO_ID", "CROSSING_EDGE", "WALKING_AREAS"]

#: SUMO's id of our ego vehicle.
EGO_ID = "ego"
#: The crosswalk's internal edge and the walking areas at its ends (netconvert's names).
CROSSING_EDGE = f":{JUNCTION}_c0"
WALKING_AREAS = (f":{JUNCTION}_w0", f":{JUNCTION}_w1")


def require_sumo() -> Any:
    """The libsumo module; a :class:`ScenarioError` naming the extra when it is missing."""
    try:
        import libsumo  # type: ignore[import-not-found]
    except ImportError as exc:
        raise ScenarioError("SUMO is not installed: pip install 'riskltl[sumo]' (eclipse-sumo==1.28.0, "
                            f"libsumo==1.28.0); import libsumo failed: {exc}") from exc
    return libsumo


def demand_xml(s: SumoSettings, ego_length_m: float, ego_width_m: float, horizon_s: float) -> str:
    """The routes file: the ego's type and route, vehicle flows by direction of travel (crossing:
    ``east`` behind the ego, ``west`` the opposite lane; intersection: straight through, ``south``
    the opposing traffic, see :data:`~riskltl.worlds.sumo.network.INTERSECTION_ROUTES`) and
    pedestrian flows across the crosswalk in both directions."""
    end = horizon_s + 60.0
    lines = ["<routes>",
             f'  <vType id="ego_type" length="{ego_length_m:g}" width="{ego_width_m:g}" minGap="0.5" '
             'guiShape="passenger" color="0,0,1"/>',
             '  <vType id="car" length="4.5" width="1.8" minGap="2.5" accel="2.6" decel="4.5" sigma="0.5"/>',
             f'  <route id="ego_route" edges="{" ".join(ego_edges(s))}"/>']
    routes = INTERSECTION_ROUTES if s.layout == "intersection" else CROSSING_ROUTES
    lines += [f'  <route id="{k}" edges="{" ".join(v)}"/>' for k, v in routes.items()]
    lane = "0" if s.layout == "intersection" else "1"
    unknown = sorted(set(s.vehicles_per_hour) - set(routes))
    if unknown:
        raise ScenarioError(f"[sumo] vehicles_per_hour.{unknown[0]}: no such flow in layout {s.layout!r}; "
                            f"known: {', '.join(routes)}")
    for approach, per_h in sorted(s.vehicles_per_hour.items()):
        if per_h > 0:
            lines.append(f'  <flow id="f_{approach}" type="car" route="{approach}" begin="0" end="{end:g}" '
                         f'probability="{min(1.0, per_h / 3600.0):.6g}" departLane="{lane}" departSpeed="max"/>')
    if s.pedestrians_per_hour > 0 and s.crosswalk_x_m and s.layout == "crossing":
        p = min(1.0, s.pedestrians_per_hour / 2 / 3600.0)
        near = 6.0  # persons appear on the sidewalk this far from the crosswalk
        x_east = s.crosswalk_x_m[1]
        ec_len = s.road_x_m[1] - x_east
        for pid, frm, to, dpos, apos in (("ps", "EC", "CE", ec_len - near, near),
                                         ("pn", "CE", "EC", near, ec_len - near)):
            lines.append(f'  <personFlow id="{pid}" begin="0" end="{end:g}" probability="{p:.6g}" '
                         f'departPos="{dpos:g}"><walk from="{frm}" to="{to}" arrivalPos="{apos:g}" '
                         f'speed="{s.pedestrian_speed_mps:g}"/></personFlow>')
    lines.append("</routes>")
    return "\n".join(lines) + "\n"


class SumoHandle:
    """The running SUMO of an episode (None-safe: ``traci`` is None before start and after close)."""

    def __init__(self) -> None:
        self.traci: Any = None
        self.step_s = 0.1
        self.crossed: set[str] = set()
        self.on_crossing: list[str] = []
        self.near_crossing: list[str] = []
        #: SUMO's time [s] at which each person not yet across stepped onto a walking area
        self.walk_in: dict[str, float] = {}

    def start(self, net: Path, routes: Path, seed: int, step_s: float, extra: tuple[str, ...] = ()) -> None:
        """Start SUMO (closing one left open) at its time 0; our time 0 is after the first :meth:`step`
        (SUMO refuses a negative begin), so SUMO's clock runs one step ahead of ours."""
        ls = require_sumo()
        try:
            ls.close()
        except Exception:  # nothing was running
            pass
        self.step_s = float(step_s)
        args = ["sumo", "-n", str(net), "-r", str(routes), "--step-length", f"{step_s:g}",
                "--begin", "0", "--seed", str(int(seed)), "--no-step-log", "true",
                "--no-warnings", "true", "--collision.check-junctions", "true", "--collision.action", "warn", "--collision.mingap-factor", "0",
                "--pedestrian.model", "striping", "--time-to-teleport", "-1", "--default.action-step-length",
                f"{step_s:g}", *extra]
        ls.start(args)
        self.traci = ls
        self.crossed, self.on_crossing, self.near_crossing, self.walk_in = set(), [], [], {}

    def step(self, crosswalk_ends: tuple[tuple[float, float], tuple[float, float]] | None, radius_m: float) -> None:
        """One SUMO step; then who is on the crosswalk and who waits near its ends."""
        t = self.traci
        t.simulationStep()
        self.on_crossing, self.near_crossing = [], []
        for pid in t.person.getIDList():
            road = t.person.getRoadID(pid)
            if road == CROSSING_EDGE:
                self.crossed.add(pid)
                self.on_crossing.append(pid)
            elif road in WALKING_AREAS and pid not in self.crossed:
                self.walk_in.setdefault(pid, float(t.simulation.getTime()))
            if road != CROSSING_EDGE and pid not in self.crossed and crosswalk_ends is not None:
                x, y = t.person.getPosition(pid)
                if min(math.hypot(x - a, y - b) for a, b in crosswalk_ends) <= radius_m:
                    self.near_crossing.append(pid)

    def time_s(self) -> float:
        """Our time [s]: SUMO's less the start step."""
        return float(self.traci.simulation.getTime()) - self.step_s

    def close(self) -> None:
        """Close SUMO (idempotent)."""
        if self.traci is not None:
            try:
                self.traci.close()
            except Exception:  # already closed
                pass
            self.traci = None
