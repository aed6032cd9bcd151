"""Our pedestrian as SUMO's stream of persons at the crosswalk: the states, the perception, the chain.

This module owns the ``stream`` model of the crossing (``[sumo] pedestrian_stream``). The
scenario's own chain (``waiting → cross_0 → cross_1 → off``) describes one person; SUMO sends a
stream of them, so the model's ``off`` is not absorbing and a person on the sidewalk 5 m away is
not as imminent as one stepping off the kerb. The stream's states summarise the crosswalk's
future as far as the persons now in SUMO fix it:

``off``
    The crosswalk is empty and nobody steps on it within ``J`` steps.
``clear_j`` (j = 1..J)
    The crosswalk is empty; the next person steps on it in j steps (within ``(j-1, j]`` steps).
``busy_k`` (k = 1..K)
    Someone is on the crosswalk; it is clear in k steps (``K``: k steps or more), counting the
    persons on it and those who step on before it would be clear.

Timing (:func:`crosswalk_timeline`): a person on the crosswalk needs its remaining length over
the walking speed; a person on the way to it (not crossed yet) needs its distance along the
sidewalk to the crosswalk's edge over the walking speed, plus the time on the walking area
(``walking_area_s``, less the time already spent there). The walking speed and the walking-area
time are SUMO's, measured on calibration seeds (``[sumo] walking_speed_mps``, ``walking_area_s``).

The label (``p``: someone on the crosswalk) is on the ``busy`` states only, so the rule
``G(p -> !c)`` means what it meant for the single-person chain: the ego is not in the crosswalk
while a person is on it. The transition probabilities are SUMO's: :func:`estimate_stream`
counts the perceived state's transitions between decision steps in SUMO runs without the ego
(SUMO's persons have priority on the crosswalk and do not react to the ego) over the given
seeds, plus one pseudo-count on each state's countdown successor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, Sequence

from riskltl.errors import ScenarioError
from riskltl.vehicle.road_user import ChainData, _chain
from riskltl.worlds.sumo.handle import CROSSING_EDGE, WALKING_AREAS, SumoHandle
from riskltl.worlds.sumo.settings import SumoSettings

__all__ = ["CrosswalkGeometry", "stream_names", "stream_sizes", "crosswalk_timeline", "stream_state",
           "stream_chain", "estimate_stream", "countdown_successor"]


@dataclass(frozen=True)
class CrosswalkGeometry:
    """The crosswalk in our frame and SUMO's walking: ``x`` range, ``y`` range (kerb to kerb) [m],
    the persons' mean walking speed [m/s] and their time on a walking area [s]."""

    x_lo: float
    x_hi: float
    y_lo: float
    y_hi: float
    speed_mps: float
    walking_area_s: float

    @classmethod
    def of(cls, s: SumoSettings) -> "CrosswalkGeometry":
        """The crossing layout's crosswalk (``[sumo]`` table ``s``)."""
        if s.layout != "crossing" or not s.crosswalk_x_m:
            raise ScenarioError("[sumo] pedestrian_stream needs layout 'crossing' with crosswalk_x_m, got "
                                f"layout {s.layout!r}, crosswalk_x_m {s.crosswalk_x_m!r}")
        y_lo = float(s.ego_lane_y_m) - float(s.lane_width_m) / 2
        speed = float(s.walking_speed_mps if s.walking_speed_mps is not None else s.pedestrian_speed_mps)
        return cls(float(s.crosswalk_x_m[0]), float(s.crosswalk_x_m[1]), y_lo, y_lo + 2 * float(s.lane_width_m),
                   speed, float(s.walking_area_s))

    @property
    def crossing_s(self) -> float:
        """Time to walk across [s]."""
        return (self.y_hi - self.y_lo) / self.speed_mps


def stream_names(J: int, K: int) -> list[str]:
    """The states: ``off``, ``clear_1..J``, ``busy_1..K``."""
    return ["off"] + [f"clear_{j}" for j in range(1, J + 1)] + [f"busy_{k}" for k in range(1, K + 1)]


def stream_sizes(names: Iterable[str]) -> tuple[int, int]:
    """``(J, K)`` of a table's state names; a :class:`ScenarioError` unless they are exactly
    :func:`stream_names` ``(J, K)``."""
    names = list(names)
    J = sum(1 for n in names if n.startswith("clear_"))
    K = sum(1 for n in names if n.startswith("busy_"))
    if J < 1 or K < 1 or sorted(names) != sorted(stream_names(J, K)):
        raise ScenarioError("[sumo] pedestrian_stream: the states must be off, clear_1..J and busy_1..K "
                            f"(J, K >= 1), got {', '.join(names) or 'none'}")
    return J, K


def countdown_successor(name: str) -> str:
    """The state that follows ``name`` when nobody new turns up: one step of the countdown."""
    kind, _, n = name.partition("_")
    if kind == "clear":
        return f"clear_{int(n) - 1}" if int(n) > 1 else "busy_K"
    if kind == "busy":
        return f"busy_{int(n) - 1}" if int(n) > 1 else "off"
    return "off"


def crosswalk_timeline(sim: SumoHandle, geo: CrosswalkGeometry) -> tuple[bool, float, float]:
    """``(occupied, clear_s, next_entry_s)`` now: whether someone is on the crosswalk, when it is
    clear of everyone on it or stepping on before then [s] (0 when empty), and when the next
    person steps on [s] (``inf``: nobody on the way)."""
    t = sim.traci
    now = float(t.simulation.getTime())
    on: list[tuple[float, float]] = []
    coming: list[tuple[float, float]] = []
    for pid in t.person.getIDList():
        road = t.person.getRoadID(pid)
        x, y = t.person.getPosition(pid)
        if road == CROSSING_EDGE:
            north = math.cos(math.radians(float(t.person.getAngle(pid)))) > 0
            left = (geo.y_hi - y) if north else (y - geo.y_lo)
            on.append((0.0, max(0.0, left) / geo.speed_mps))
        elif pid not in sim.crossed:
            if road in WALKING_AREAS:
                e = max(0.0, geo.walking_area_s - (now - sim.walk_in.get(pid, now)))
            else:
                along = geo.x_lo - x if x < geo.x_lo else x - geo.x_hi if x > geo.x_hi else 0.0
                e = along / geo.speed_mps + geo.walking_area_s
            coming.append((e, e + geo.crossing_s))
    clear = 0.0
    if on:
        clear = max(b for _, b in on)
        for a, b in sorted(coming):
            if a <= clear:
                clear = max(clear, b)
    later = [a for a, _ in coming if a > clear] if on else [a for a, _ in coming]
    return bool(on), clear, (min(later) if later else math.inf)


def stream_state(sim: SumoHandle, geo: CrosswalkGeometry, J: int, K: int, step_s: float) -> int:
    """The index (in :func:`stream_names` order) of the stream state now."""
    occupied, clear, entry = crosswalk_timeline(sim, geo)
    if occupied:
        return 1 + J + min(K, max(1, math.ceil(clear / step_s - 1e-9))) - 1
    j = math.ceil(entry / step_s - 1e-9) if math.isfinite(entry) else J + 1
    return 0 if j > J else max(1, j)


def stream_chain(table: dict[str, dict[str, float]], name: str, label: str) -> ChainData:
    """The chain of the table (rows: state → {next state: probability}); ``label`` on ``busy`` states."""
    J, K = stream_sizes(table)
    names = stream_names(J, K)
    index = {n: i for i, n in enumerate(names)}
    rows: list[dict[int, float]] = []
    for n in names:
        row = table[n]
        bad = sorted(set(row) - set(index))
        if bad:
            raise ScenarioError(f"[sumo] pedestrian_stream.{n}: unknown next state {bad[0]!r}")
        if any(p < 0 for p in row.values()) or abs(sum(row.values()) - 1.0) > 1e-6:
            raise ScenarioError(f"[sumo] pedestrian_stream.{n}: probabilities must be >= 0 and sum to 1, got "
                                f"{sum(row.values()):.6g}")
        rows.append({index[m]: float(p) for m, p in row.items() if p > 0})
    labels = [frozenset()] * (1 + J) + [frozenset({label})] * K
    return _chain(rows, 0, labels, names, name)


def estimate_stream(world: Any, seeds: Sequence[int], J: int, K: int, duration_s: float,
                    decimals: int = 3) -> dict[str, dict[str, float]]:
    """The stream chain's transition table from SUMO's persons in ``world`` (a
    :class:`~riskltl.worlds.sumo.world.SumoWorld` of a crossing), no ego, over ``seeds``.

    Each run lasts ``duration_s``; the state is read every SUMO step and a transition counted
    between states one decision step (``world.built`` road users' ``step_s``) apart, from every
    SUMO step (overlapping pairs). One pseudo-count goes to each state's
    :func:`countdown_successor`. Probabilities are rounded to ``decimals`` (the largest entry of
    a row takes the rounding rest)."""
    geo = CrosswalkGeometry.of(world.settings)
    names = stream_names(J, K)
    step_s = float(world.built.loop.decision_period_s)
    lag = max(1, int(round(step_s / world.dt_s)))
    counts = [[0.0] * len(names) for _ in names]
    for i, n in enumerate(names):
        succ = countdown_successor(n).replace("busy_K", f"busy_{K}")
        counts[i][names.index(succ)] += 1.0
    routes = world._routes_file()
    for seed in seeds:
        world.sim.start(world.network.path, routes, int(seed) + int(world.settings.seed_offset), world.dt_s)
        try:
            seen: list[int] = []
            for _ in range(int(round(duration_s / world.dt_s))):
                world.sim.step(None, 0.0)
                seen.append(stream_state(world.sim, geo, J, K, step_s))
        finally:
            world.sim.close()
        for a, b in zip(seen, seen[lag:]):
            counts[a][b] += 1.0
    table: dict[str, dict[str, float]] = {}
    for i, n in enumerate(names):
        total = sum(counts[i])
        row = {names[j]: round(c / total, decimals) for j, c in enumerate(counts[i]) if round(c / total, decimals) > 0}
        top = max(row, key=lambda m: row[m])
        row[top] = round(row[top] + 1.0 - sum(row.values()), decimals)
        table[n] = row
    return table
