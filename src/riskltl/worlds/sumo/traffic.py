"""The traffic mapping in SUMO: which of SUMO's vehicles a modelled vehicle stands for, and where.

This module owns :class:`SumoTrafficMap`, the SUMO version of
:class:`riskltl.worlds.highway.traffic.TrafficMap`: of SUMO's vehicles (the ego excluded) whose
ray along their heading from the front bumper meets a model vehicle's ``conflict_zones`` entry
(or whose front is inside it), the one that reaches it first (distance over ``max(speed, 1 m/s)``)
is mapped onto the model vehicle's path so that the model vehicle needs the same time to the
zone's edge; with none, the model vehicle is ``gone``. A vehicle heading the ego's way and behind
it is skipped (it follows the ego), and so are one that faces red or yellow and can still stop
before its stop line (SUMO's drivers obey the signal) and one that stands because the ego is in
its way (:data:`STOPPED_MPS`). The mapping is computed once per SUMO time step.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from riskltl.vehicle.road_user import OncomingVehicle
from riskltl.worlds.highway.traffic import ray_zone
from riskltl.worlds.sumo.handle import EGO_ID, SumoHandle

__all__ = ["SumoTrafficMap", "STOPPED_MPS", "YIELD_WAIT_S", "YIELD_RANGE_M", "YIELD_MARGIN_M"]

#: A SUMO vehicle slower than this [m/s], standing for at least ``YIELD_WAIT_S`` [s] (SUMO's
#: waiting time), whose path ahead (its half width plus ``YIELD_MARGIN_M`` [m] either side of the
#: ray along its heading) meets the ego's body within ``YIELD_RANGE_M`` [m], yields to the ego: SUMO's junction and car-following models keep it standing while the ego is
#: in its way, so it is not mapped onto a model vehicle (else both wait for each other).
STOPPED_MPS = 0.1
YIELD_WAIT_S = 1.0
YIELD_RANGE_M = 10.0
YIELD_MARGIN_M = 0.5


class SumoTrafficMap:
    """The per-step mapping of SUMO's vehicles onto the model vehicles (module docstring)."""

    def __init__(self, sim: SumoHandle) -> None:
        self.sim = sim
        self._mapped: dict[int, tuple[str | None, float]] = {}
        self._when = math.nan

    def reset(self) -> None:
        """Forget the mapping (a new episode)."""
        self._when = math.nan

    def mapped_vehicle(self, user: OncomingVehicle) -> str | None:
        """SUMO's id of the vehicle ``user`` stands for now (None: none heading into its zone)."""
        return self._mapping(user)[0]

    def mapped_driven_m(self, user: OncomingVehicle) -> float:
        """``driven_m`` of the model vehicle: as far before its zone entry as the real one needs [s]."""
        vid, tau = self._mapping(user)
        if vid is None:
            return user.path.length_m
        entry = float(user._entry_m)  # type: ignore[attr-defined]
        return float(min(user.path.length_m - 1e-3, max(0.0, entry - user.speed_mps * tau)))

    def _mapping(self, user: OncomingVehicle) -> tuple[str | None, float]:
        t = self.sim.traci
        if t is None:
            return None, math.inf
        now = float(t.simulation.getTime())
        if now != self._when:
            self._when, self._mapped = now, {}
        key = id(user)
        if key not in self._mapped:
            self._mapped[key] = self._imminent(user._zone)  # type: ignore[attr-defined]
        return self._mapped[key]

    def _stops_at_signal(self, vid: str) -> bool:
        """Whether SUMO's vehicle ``vid`` faces red or yellow at its next signal and can still stop
        (``v² / (2 decel)`` before the junction): SUMO's drivers obey the signal, so it does not come."""
        t = self.sim.traci
        nxt = t.vehicle.getNextTLS(vid)
        if not nxt:
            return False
        _, _, dist, state = nxt[0]
        v = float(t.vehicle.getSpeed(vid))
        return state in "rRyY" and float(dist) >= v * v / (2.0 * float(t.vehicle.getDecel(vid)))

    def _ego_box(self, front: np.ndarray, heading: np.ndarray) -> list[float]:
        """The axis-aligned box around SUMO's ego body ``[x_lo, x_hi, y_lo, y_hi]`` [m]."""
        t = self.sim.traci
        length, half_w = float(t.vehicle.getLength(EGO_ID)), float(t.vehicle.getWidth(EGO_ID)) / 2
        side = np.array([-heading[1], heading[0]]) * half_w
        rear = front - heading * length
        pts = np.array([front + side, front - side, rear + side, rear - side])
        return [float(pts[:, 0].min()), float(pts[:, 0].max()), float(pts[:, 1].min()), float(pts[:, 1].max())]

    def _imminent(self, zone: Sequence[Sequence[float]]) -> tuple[str | None, float]:
        """SUMO's vehicle that reaches ``zone`` first and its time to reach it [s]."""
        t = self.sim.traci
        ids = t.vehicle.getIDList()
        e_pos, e_dir = None, None
        if EGO_ID in ids:
            e_pos = np.array(t.vehicle.getPosition(EGO_ID))
            a = math.radians(90.0 - t.vehicle.getAngle(EGO_ID))
            e_dir = np.array([math.cos(a), math.sin(a)])
        best: tuple[str | None, float] = (None, math.inf)
        ego_box = self._ego_box(e_pos, e_dir) if e_pos is not None and e_dir is not None else None
        for vid in ids:
            if vid == EGO_ID:
                continue
            p = np.array(t.vehicle.getPosition(vid))
            a = math.radians(90.0 - t.vehicle.getAngle(vid))
            d = np.array([math.cos(a), math.sin(a)])
            if e_pos is not None and e_dir is not None and float(np.dot(d, e_dir)) > math.cos(math.radians(45)) \
                    and float(np.dot(p - e_pos, e_dir)) < 0:
                continue  # follows the ego
            if ego_box is not None and float(t.vehicle.getSpeed(vid)) < STOPPED_MPS \
                    and float(t.vehicle.getWaitingTime(vid)) >= YIELD_WAIT_S:
                m = float(t.vehicle.getWidth(vid)) / 2 + YIELD_MARGIN_M  # the path it sweeps
                ahead = ray_zone(p, d, [[ego_box[0] - m, ego_box[1] + m, ego_box[2] - m, ego_box[3] + m]])
                if ahead is not None and ahead <= YIELD_RANGE_M:
                    continue  # stands because the ego is in its way: it yields to the ego
            dist = ray_zone(p, d, zone)
            if dist is None or self._stops_at_signal(vid):
                continue
            tau = dist / max(float(t.vehicle.getSpeed(vid)), 1.0)
            if tau < best[1]:
                best = (vid, tau)
        return best
