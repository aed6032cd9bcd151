"""The summary of a closed-loop run: goal, rule violations, collisions, distances, risk, sizes, timings.

This module owns :class:`RunStats` (what a run counts and times while it drives) and
:func:`summarise`, which turns the trace rows, the events and those statistics into the run's
``summary`` (the keys are listed in ``docs/simulation.md``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from riskltl.vehicle.traffic_light import TrafficLight
from riskltl.worlds.events import Event
from riskltl.worlds.scene import LoopScene

__all__ = ["RunStats", "summarise", "intervals"]


def _zero_counts() -> dict[str, int]:
    return {"rebuilds": 0, "lp_infeasible": 0, "lp_error": 0, "unavailable_action": 0,
            "mpc_failures": 0, "solves": 0, "decisions": 0}


@dataclass
class RunStats:
    """What a run counts and times: product sizes and build times, LP and MPC times [ms], the
    risk and value at each decision, fallback and failure counts, violating decisions per rule."""

    sizes: list[int] = field(default_factory=list)
    build_ms: list[float] = field(default_factory=list)
    lp_ms: list[float] = field(default_factory=list)
    mpc_ms: list[float] = field(default_factory=list)
    risks: list[float] = field(default_factory=list)
    values: list[float] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=_zero_counts)
    viol_decisions: list[int] = field(default_factory=list)


def intervals(times: np.ndarray, flags: np.ndarray, dt: float) -> list[list[float]]:
    """Maximal runs of True rows as ``[start_s, end_s)`` (each row lasts ``dt``)."""
    out: list[list[float]] = []
    start = None
    for t, f in zip(times, flags):
        if f and start is None:
            start = float(t)
        elif not f and start is not None:
            out.append([start, float(t)])
            start = None
    if start is not None:
        out.append([start, float(times[-1]) + dt])
    return out


def summarise(scene: LoopScene, rows: list[dict[str, Any]], events: list[Event], status: str,
              goal_time: float | None, stats: RunStats) -> dict[str, Any]:
    """The run's summary (JSON-ready; keys in ``docs/simulation.md``) from its trace rows and statistics."""
    sizes, build_ms, lp_ms, mpc_ms = stats.sizes, stats.build_ms, stats.lp_ms, stats.mpc_ms
    risks, values, counts, viol_decisions = stats.risks, stats.values, stats.counts, stats.viol_decisions
    dt = scene.dt_s
    times = np.array([r["time_s"] for r in rows], dtype=float)
    rules = []
    for i, r in enumerate(scene.rules):
        flags = np.array([bool(row.get(f"viol_rule{i}")) for row in rows])
        iv = intervals(times, flags, dt)
        rules.append({
            "name": r.label, "formula": r.formula, "severity": r.severity, "column": f"viol_rule{i}",
            "violated": bool(flags.any()), "violating_steps": int(flags.sum()),
            "violation_time_s": round(float(flags.sum()) * dt, 9), "first_violation_s": iv[0][0] if iv else None,
            "intervals_s": iv, "violating_decisions": int(viol_decisions[i]),
        })
    collisions, min_gap, min_centre = {}, {}, {}
    for u, col in zip(scene.users, scene.user_columns):
        gaps = np.array([np.nan if row.get(f"{col}_gap_m") is None else row[f"{col}_gap_m"] for row in rows])
        hit = np.nan_to_num(gaps, nan=np.inf) <= 0.0
        iv = intervals(times, hit, dt)
        collisions[u.name] = {"collided": bool(hit.any()), "first_s": iv[0][0] if iv else None, "intervals_s": iv}
        min_gap[u.name] = float(np.nanmin(gaps)) if np.isfinite(gaps).any() else None
        ux = np.array([np.nan if row.get(f"{col}_x_m") is None else row[f"{col}_x_m"] for row in rows])
        uy = np.array([np.nan if row.get(f"{col}_y_m") is None else row[f"{col}_y_m"] for row in rows])
        ex = np.array([row["x_m"] for row in rows]) + scene.offset_m * np.cos([row["theta_rad"] for row in rows])
        ey = np.array([row["y_m"] for row in rows]) + scene.offset_m * np.sin([row["theta_rad"] for row in rows])
        d = np.where(np.isfinite(gaps), np.hypot(ux - ex, uy - ey), np.nan)
        min_centre[u.name] = float(np.nanmin(d)) if np.isfinite(d).any() and not isinstance(u, TrafficLight) else None
    last = rows[-1] if rows else {}
    fallbacks = counts["lp_infeasible"] + counts["lp_error"] + counts["unavailable_action"]
    return {
        "status": status,
        "goal": {"formula": scene.goal_dfa.formula, "reached": goal_time is not None, "time_s": goal_time},
        "rules": rules,
        "collisions": collisions,
        "min_distance_m": min_gap,
        "min_centre_distance_m": min_centre,
        "risk_max": max(risks) if risks else None,
        "risk_mean": float(np.mean(risks)) if risks else None,
        "risk_initial": risks[0] if risks else None,
        "value_initial": values[0] if values else None,
        "decisions": counts["decisions"],
        "solves": counts["solves"],
        "num_product_states": sizes[0] if sizes else None,
        "product_states": sizes,
        "product_build_ms": build_ms,
        "lp_ms_median": float(np.median(lp_ms)) if lp_ms else None,
        "lp_ms_max": float(np.max(lp_ms)) if lp_ms else None,
        "mpc_ms_median": float(np.median(mpc_ms)) if mpc_ms else None,
        "mpc_ms_max": float(np.max(mpc_ms)) if mpc_ms else None,
        "rebuilds": counts["rebuilds"],
        "num_fallbacks": fallbacks,
        "fallbacks": {k: counts[k] for k in ("lp_infeasible", "lp_error", "unavailable_action")},
        "mpc_failures": counts["mpc_failures"],
        "steps": len(rows) - 1,
        "duration_s": float(times[-1]) if len(times) else 0.0,
        "final_state": [last.get("x_m"), last.get("y_m"), last.get("theta_rad"), last.get("v_mps")],
        "stopped": bool(rows) and abs(float(last["v_mps"])) <= scene.loop.stop_speed_mps,
        "events": [asdict(e) for e in events],
        "config": {
            "dt_s": dt,
            "synthesis": asdict(scene.synthesis),
            "loop": asdict(scene.loop),
            "footprint": asdict(scene.footprint),
            "ego_point_offset_m": scene.offset_m,
            "users": [u.name for u in scene.users],
            "rules": [{"name": r.label, "formula": r.formula, "severity": r.severity, "field": r.field is not None}
                      for r in scene.rules],
        },
    }
