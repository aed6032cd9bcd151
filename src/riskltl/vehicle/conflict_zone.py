"""Conflict-zone road users: one chain per zone of the ego's corridor, whatever traffic fills it.

A conflict zone is a polygon of the ego's corridor where other traffic can meet it (SPEC §7).
Its chain's state summarises every real vehicle heading into it:

* ``clear`` — nothing inside, nothing arriving within the horizon;
* ``arrive_k`` (``k = 1 … K``) — the first arrival is due in ``((k-1)·bin_s, k·bin_s]`` [s];
* ``occupied_moving`` — a vehicle is inside and at least one inside moves;
* ``occupied_stopped`` — vehicles are inside, all standing.

The occupied states carry the label ``v_<name>`` (so a rule ``G !(ego_in_zone & v_<name>)``
charges the ego for entering an occupied zone). :meth:`ConflictZone.perceive_vehicles` maps the
world's ground truth — each vehicle as position [m], heading [rad], speed [m/s] and optionally
its route ahead — to that state, so the same chain serves one car or a stream of them.

The chain is given (an ``(S, S)`` matrix or an :class:`~riskltl.vehicle.estimation.EstimatedChain`
of the same states, e.g. counted on calibration episodes) or, by default, a structural prior:
``clear → arrive_K`` with ``p_arrive`` per step, arrivals count down one bin per step (for
``bin_s = step_s``), ``arrive_1 → occupied_moving``, which clears with ``p_clear`` or stops with
``p_stop`` per step; a stopped zone starts moving again with ``p_clear``.

Examples
--------
>>> zone = ConflictZone("zone", [(0, -2), (4, -2), (4, 2), (0, 2)], step_s=1.0, n_arrival_bins=3)
>>> zone.chain_data().state_names
('clear', 'arrive_1', 'arrive_2', 'arrive_3', 'occupied_moving', 'occupied_stopped')
>>> names = zone.chain_data().state_names
>>> names[zone.perceive_vehicles([ZoneVehicle(-15.0, 0.0, 0.0, 10.0)])]  # 1.5 s to the zone
'arrive_2'
>>> names[zone.perceive_vehicles([ZoneVehicle(2.0, 0.0, 0.0, 0.0)])]
'occupied_stopped'
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
import scipy.sparse as sp

from riskltl.errors import ModelError
from riskltl.vehicle.road_user import ChainData, ConditionedChainData, RoadUser, _chain, _positive, _probability
from riskltl.vehicle.semantic_map import _check_atom

__all__ = ["ConflictZone", "ZoneVehicle"]


@dataclass(frozen=True)
class ZoneVehicle:
    """One real vehicle as the zone perceives it.

    Attributes
    ----------
    x_m, y_m
        Position [m] (the body's reference point).
    heading_rad
        Heading [rad].
    speed_mps
        Speed [m/s] (>= 0).
    route
        Optional waypoints ``(x, y)`` [m] ahead of the vehicle (a turning vehicle's path); without
        it the vehicle is taken to keep its heading.
    """

    x_m: float
    y_m: float
    heading_rad: float
    speed_mps: float
    route: tuple[tuple[float, float], ...] | None = None


def _inside(poly: np.ndarray, x: float, y: float) -> bool:
    """Crossing-number test; points on the boundary count as inside."""
    inside = False
    n = len(poly)
    for k in range(n):
        (x1, y1), (x2, y2) = poly[k], poly[(k + 1) % n]
        cross = (x2 - x1) * (y - y1) - (y2 - y1) * (x - x1)
        if abs(cross) <= 1e-12 and min(x1, x2) - 1e-12 <= x <= max(x1, x2) + 1e-12 \
                and min(y1, y2) - 1e-12 <= y <= max(y1, y2) + 1e-12:
            return True
        if (y1 > y) != (y2 > y) and x < x1 + (y - y1) * (x2 - x1) / (y2 - y1):
            inside = not inside
    return inside


def _first_hit(a: np.ndarray, b: np.ndarray, poly: np.ndarray) -> float | None:
    """Fraction ``t ∈ [0, 1]`` along segment ``a → b`` where it first meets the polygon's boundary."""
    d = b - a
    best: float | None = None
    n = len(poly)
    for k in range(n):
        p, q = poly[k], poly[(k + 1) % n]
        e = q - p
        den = d[0] * e[1] - d[1] * e[0]
        if abs(den) < 1e-15:
            continue
        w = p - a
        t = (w[0] * e[1] - w[1] * e[0]) / den
        u = (w[0] * d[1] - w[1] * d[0]) / den
        if -1e-12 <= t <= 1 + 1e-12 and -1e-12 <= u <= 1 + 1e-12 and (best is None or t < best):
            best = max(0.0, float(t))
    return best


class ConflictZone(RoadUser):
    """A conflict zone of the ego's corridor as a road user (see the module docstring).

    Parameters
    ----------
    name
        Name of the zone; the occupied label is ``v_<name>`` unless ``label`` is given.
    polygon
        The zone's vertices ``(x, y)`` [m] (at least 3).
    step_s
        Planning step [s].
    n_arrival_bins
        ``K``, the number of time-to-arrival bins (default 3).
    bin_s
        Width of one arrival bin [s] (default ``step_s``); the horizon is ``K·bin_s``.
    stopped_speed_mps
        A vehicle at or below this speed [m/s] is standing (default 0.5).
    margin_m
        A vehicle within this distance [m] of the zone's boundary counts as inside (its body
        reaches in; default 0: its reference point must be inside).
    transitions
        The chain: an ``(S, S)`` row-stochastic matrix, or an
        :class:`~riskltl.vehicle.estimation.EstimatedChain` with this zone's ``S`` states (one
        region; several regions: use :meth:`conditioned_chain`). Default: the structural prior.
    p_arrive, p_clear, p_stop
        Structural prior: per-step probabilities that a clear zone sees an arrival (0.1), that
        an occupied zone clears (0.5), that a moving occupant stops (0.1).
    label
        The occupied label (default ``v_<name>``).
    min_probability
        Planning sparsity: transition probabilities below this (default 0: none) are dropped and
        the row renormalised (an estimate with a prior ``α > 0`` is dense; the closed loop
        rebuilds its product when the truth takes a dropped transition). The largest entry of
        a row is always kept.
    region_of_ego_state
        ``ρ``, one region index per ego state, for an estimate with several ego regions
        (:meth:`set_ego_regions`); the chain is then an ego-conditioned one.
    """

    def __init__(
        self,
        name: str,
        polygon: Sequence[Sequence[float]],
        step_s: float = 1.0,
        n_arrival_bins: int = 3,
        bin_s: float | None = None,
        stopped_speed_mps: float = 0.5,
        margin_m: float = 0.0,
        transitions: Any = None,
        p_arrive: float = 0.1,
        p_clear: float = 0.5,
        p_stop: float = 0.1,
        label: str | None = None,
        min_probability: float = 0.0,
        region_of_ego_state: Sequence[int] | np.ndarray | None = None,
    ) -> None:
        super().__init__(name, step_s)
        w = self._what()
        try:
            poly = np.asarray(polygon, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ModelError(f"{w}: polygon must be a sequence of (x, y) points [m]") from exc
        if poly.ndim != 2 or poly.shape[1] != 2 or len(poly) < 3 or not np.all(np.isfinite(poly)):
            raise ModelError(f"{w}: polygon needs at least 3 finite (x, y) vertices, got shape {poly.shape}")
        self.polygon = poly
        if isinstance(n_arrival_bins, bool) or not isinstance(n_arrival_bins, (int, np.integer)) or n_arrival_bins < 1:
            raise ModelError(f"{w}: n_arrival_bins must be a positive integer, got {n_arrival_bins!r}")
        self.n_arrival_bins = int(n_arrival_bins)
        self.bin_s = self.step_s if bin_s is None else _positive(f"{w}: bin_s", bin_s)
        self.stopped_speed_mps = float(stopped_speed_mps)
        self.margin_m = float(margin_m)
        if not (math.isfinite(self.stopped_speed_mps) and self.stopped_speed_mps >= 0):
            raise ModelError(f"{w}: stopped_speed_mps must be a finite number >= 0, got {stopped_speed_mps!r}")
        if not (math.isfinite(self.margin_m) and self.margin_m >= 0):
            raise ModelError(f"{w}: margin_m must be a finite number >= 0, got {margin_m!r}")
        self.p_arrive = _probability(f"{w}: p_arrive", p_arrive)
        self.p_clear = _probability(f"{w}: p_clear", p_clear)
        self.p_stop = _probability(f"{w}: p_stop", p_stop)
        if self.p_clear + self.p_stop > 1:
            raise ModelError(f"{w}: p_clear + p_stop must be <= 1, got {self.p_clear} + {self.p_stop}")
        self.label = _check_atom(w, f"v_{name}" if label is None else label)
        self.transitions = self._check_transitions(transitions)
        self.min_probability = _probability(f"{w}: min_probability", min_probability)
        if self.min_probability >= 0.5:
            raise ModelError(f"{w}: min_probability must be < 0.5, got {min_probability!r}")
        self.region_of_ego_state: np.ndarray | None = None
        if region_of_ego_state is not None:
            self.set_ego_regions(region_of_ego_state)
        self.vehicles: list[ZoneVehicle] = []

    # ------------------------------------------------------------ chain
    @property
    def horizon_s(self) -> float:
        """``K·bin_s`` [s]: arrivals later than this read as ``clear``."""
        return self.n_arrival_bins * self.bin_s

    def state_names(self) -> list[str]:
        """``clear, arrive_1 … arrive_K, occupied_moving, occupied_stopped``."""
        return ["clear"] + [f"arrive_{k}" for k in range(1, self.n_arrival_bins + 1)] + ["occupied_moving",
                                                                                         "occupied_stopped"]

    @property
    def num_states(self) -> int:
        """``K + 3``."""
        return self.n_arrival_bins + 3

    def _labels(self) -> list[frozenset[str]]:
        return [frozenset()] * (self.n_arrival_bins + 1) + [frozenset({self.label})] * 2

    def _check_transitions(self, transitions: Any) -> Any:
        if transitions is None:
            return None
        w, S = self._what(), self.num_states
        if hasattr(transitions, "counts") and hasattr(transitions, "transitions"):
            if transitions.num_states != S:
                raise ModelError(f"{w}: the estimated chain has {transitions.num_states} states, the zone {S}")
            return transitions
        try:
            T = np.asarray(transitions, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ModelError(f"{w}: transitions must be an ({S}, {S}) matrix or an EstimatedChain") from exc
        if T.shape != (S, S):
            raise ModelError(f"{w}: transitions must have shape ({S}, {S}), got {T.shape}")
        if np.any(~np.isfinite(T)) or np.any(T < 0) or np.any(np.abs(T.sum(axis=1) - 1) > 1e-9):
            raise ModelError(f"{w}: transitions must be row-stochastic (entries >= 0, rows sum to 1)")
        return T

    def _prior(self) -> np.ndarray:
        K, S = self.n_arrival_bins, self.num_states
        mv, st = K + 1, K + 2
        T = np.zeros((S, S))
        T[0, 0], T[0, K] = 1 - self.p_arrive, self.p_arrive
        shift = max(1, round(self.step_s / self.bin_s))     # bins passed per planning step
        for k in range(1, K + 1):
            T[k, mv if k - shift < 1 else k - shift] = 1.0
        T[mv, 0], T[mv, st], T[mv, mv] = self.p_clear, self.p_stop, 1 - self.p_clear - self.p_stop
        T[st, mv], T[st, st] = self.p_clear, 1 - self.p_clear
        return T

    def matrix(self) -> np.ndarray:
        """The chain's ``(S, S)`` matrix (one region)."""
        T = self.transitions
        if T is None:
            return self._prior()
        if isinstance(T, np.ndarray):
            return T
        if T.num_regions != 1:
            raise ModelError(f"{self._what()}: the estimate has {T.num_regions} ego regions; use conditioned_chain")
        return np.asarray(T.transitions[0])

    @property
    def num_regions(self) -> int:
        """``R``, the number of ego regions of the chain (1 unless an estimate has several)."""
        T = self.transitions
        return 1 if T is None or isinstance(T, np.ndarray) else int(T.num_regions)

    def region_names(self) -> tuple[str, ...]:
        """Names of the ego regions (``("all",)`` for an unconditioned chain)."""
        T = self.transitions
        return ("all",) if T is None or isinstance(T, np.ndarray) else tuple(T.regions)

    def set_ego_regions(self, region_of_ego_state: Sequence[int] | np.ndarray) -> None:
        """Set ``ρ``: one region index in ``[0, R)`` per ego state."""
        w = self._what()
        rho = np.asarray(region_of_ego_state)
        if rho.ndim != 1 or rho.size == 0 or not np.issubdtype(rho.dtype, np.integer):
            raise ModelError(f"{w}: region_of_ego_state must be a non-empty 1-D integer array, got {rho.dtype} "
                             f"of shape {rho.shape}")
        if rho.min() < 0 or rho.max() >= self.num_regions:
            raise ModelError(f"{w}: region_of_ego_state holds {int(rho.min())}..{int(rho.max())}, the chain has "
                             f"{self.num_regions} ego region(s) {list(self.region_names())}")
        self.region_of_ego_state = rho.astype(np.int64)

    def kernels(self) -> list[np.ndarray]:
        """The planning kernels, one ``(S, S)`` per ego region, after :attr:`min_probability`."""
        T = self.transitions
        mats = [self.matrix()] if T is None or isinstance(T, np.ndarray) else [np.asarray(m) for m in T.transitions]
        return [self._sparsify(m) for m in mats]

    def _sparsify(self, T: np.ndarray) -> np.ndarray:
        if self.min_probability <= 0:
            return T
        keep = T >= self.min_probability
        keep[np.arange(len(T)), np.argmax(T, axis=1)] = True
        out = np.where(keep, T, 0.0)
        return out / out.sum(axis=1, keepdims=True)

    def chain_data(self) -> ChainData:
        mats = self.kernels()
        labels, names, init = self._labels(), self.state_names(), self.perceive()
        rows = [{j: float(mats[0][i, j]) for j in np.flatnonzero(mats[0][i])} for i in range(self.num_states)]
        base = _chain(rows, init, labels, names, self.name)
        if len(mats) == 1:
            return base
        if self.region_of_ego_state is None:
            raise ModelError(f"{self._what()}: the chain has {len(mats)} ego regions {list(self.region_names())}; "
                             "set the region of every ego state (set_ego_regions) or use conditioned_chain")
        return ConditionedChainData(base.transitions, base.initial, base.labels, base.state_names, base.name,
                                    transitions_by_region=tuple(sp.csr_array(m) for m in mats),
                                    region_of_ego_state=self.region_of_ego_state,
                                    region_names=self.region_names())

    def conditioned_chain(self, region_of_ego_state: Sequence[int] | np.ndarray) -> Any:
        """The ego-conditioned chain (:class:`~riskltl.mdp.conditioned.ConditionedChain`) of an estimate."""
        from riskltl.mdp.conditioned import ConditionedChain

        T = self.transitions
        mats = [self.matrix()] if T is None or isinstance(T, np.ndarray) else list(T.transitions)
        return ConditionedChain(mats, region_of_ego_state, initial=self.perceive(),
                                labels=[sorted(x) for x in self._labels()], state_names=self.state_names(),
                                name=self.name)

    # ------------------------------------------------------- perception
    def observe(self, vehicles: Sequence[ZoneVehicle | Sequence[float]]) -> None:
        """Store the current ground truth (what :meth:`perceive` reads without an argument)."""
        self.vehicles = [self._vehicle(v) for v in vehicles]

    def perceive(self, sim_state: Any = None) -> int:
        """The zone state of ``sim_state`` (a sequence of vehicles), or of the last :meth:`observe`."""
        return self.perceive_vehicles(self.vehicles if sim_state is None else sim_state)

    def _vehicle(self, v: Any) -> ZoneVehicle:
        if isinstance(v, ZoneVehicle):
            return v
        try:
            x, y, h, s = (float(c) for c in v)
        except (TypeError, ValueError) as exc:
            raise ModelError(f"{self._what()}: a vehicle must be a ZoneVehicle or (x [m], y [m], heading [rad], "
                             f"speed [m/s]), got {v!r}") from exc
        return ZoneVehicle(x, y, h, s)

    def occupies(self, v: ZoneVehicle) -> bool:
        """Whether the vehicle is inside the zone (within ``margin_m``)."""
        if _inside(self.polygon, v.x_m, v.y_m):
            return True
        if self.margin_m == 0:
            return False
        return self._boundary_distance(v.x_m, v.y_m) <= self.margin_m

    def _boundary_distance(self, x: float, y: float) -> float:
        p, q = self.polygon, np.roll(self.polygon, -1, axis=0)
        d = q - p
        t = np.clip(((x - p[:, 0]) * d[:, 0] + (y - p[:, 1]) * d[:, 1]) / np.maximum((d ** 2).sum(axis=1), 1e-30), 0, 1)
        return float(np.min(np.hypot(p[:, 0] + t * d[:, 0] - x, p[:, 1] + t * d[:, 1] - y)))

    def arrival_s(self, v: ZoneVehicle) -> float:
        """Time [s] until the vehicle reaches the zone along its route (or its heading); ``inf`` if never
        within the horizon or standing.

        With ``margin_m > 0`` the vehicle arrives where its path first comes within ``margin_m`` of
        the zone (the band where :meth:`occupies` counts it inside), also on a path that only grazes
        the band; a path that crosses the zone's boundary arrives ``margin_m`` before the crossing
        at the latest.
        """
        if v.speed_mps <= self.stopped_speed_mps:
            return math.inf
        reach = v.speed_mps * self.horizon_s + self.margin_m
        pts = [np.array([v.x_m, v.y_m])]
        if v.route:
            pts += [np.asarray(p, dtype=float) for p in v.route]
        else:
            n = max(1, math.ceil(reach))       # the heading ray, every metre or less
            d = np.array([math.cos(v.heading_rad), math.sin(v.heading_rad)])
            pts += [pts[0] + (k * reach / n) * d for k in range(1, n + 1)]
        travelled = 0.0
        for a, b in zip(pts[:-1], pts[1:]):
            seg = float(np.hypot(*(b - a)))
            if seg <= 0:
                continue
            hits = []
            t = _first_hit(a, b, self.polygon)
            if t is not None:
                hits.append(travelled + t * seg - self.margin_m)
            if self.margin_m > 0 and self._within_margin(b):
                lo, hi = 0.0, 1.0
                for _ in range(30):
                    mid = 0.5 * (lo + hi)
                    lo, hi = (lo, mid) if self._within_margin(a + mid * (b - a)) else (mid, hi)
                hits.append(travelled + hi * seg)
            if hits:
                return max(0.0, min(hits)) / v.speed_mps
            travelled += seg
            if travelled > reach:
                break
        return math.inf

    def _within_margin(self, p: np.ndarray) -> bool:
        return _inside(self.polygon, float(p[0]), float(p[1])) or \
            self._boundary_distance(float(p[0]), float(p[1])) <= self.margin_m

    def perceive_vehicles(self, vehicles: Sequence[ZoneVehicle | Sequence[float]]) -> int:
        """The zone's chain state for these vehicles (see the module docstring)."""
        vs = [self._vehicle(v) for v in vehicles]
        inside = [v for v in vs if self.occupies(v)]
        K = self.n_arrival_bins
        if inside:
            return K + 1 if any(v.speed_mps > self.stopped_speed_mps for v in inside) else K + 2
        t = min((self.arrival_s(v) for v in vs), default=math.inf)
        if t > self.horizon_s + 1e-9:
            return 0
        return max(1, math.ceil(t / self.bin_s - 1e-9))

    def position(self) -> tuple[float, float] | None:
        """The zone is not a body: ``None`` (collisions are judged on the real vehicles)."""
        return None

    def state_poses(self) -> list[Any]:
        """No pose per state (the zone's risk is its label): all ``None``."""
        return [None] * self.num_states
