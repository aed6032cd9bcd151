"""The Table over seeds: each scenario run with seeds ``0 … N-1``, most-likely and sampled actions.

Every run is :func:`~riskltl.experiments.figures.common.scenario_run` of a bundled scenario with
``simulation.seed = k`` (the disturbance ``w``, the road users' draws and, with
``decision_rule = "sample"``, the actions all come from that seed). A row summarises one
scenario and one decision rule over the seeds: maximal and average risk as mean with a
Student-t 95 % interval (:func:`~riskltl.experiments.evaluation.statistics.mean_interval`), the
goal, collision and per-rule violation rates with Wilson 95 % intervals
(:func:`~riskltl.experiments.evaluation.statistics.wilson_interval`). Seed 0 is the file's own
seed, so its most-likely run is the one the figures draw.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from riskltl.experiments.figures.common import scenario_run

__all__ = ["DECISION_RULES", "seed_overrides", "seed_rows", "interval_text", "rate_text"]

#: The decision rules of the table: the policy's most likely action, and a sample of π(z, ·).
DECISION_RULES: tuple[str, ...] = ("most-likely", "sample")


def seed_overrides(seed: int, rule: str = "most-likely") -> tuple[str, ...]:
    """Overrides of the run with ``seed`` and decision ``rule`` (seed 0, most likely: none)."""
    ov: list[str] = []
    if rule != "most-likely":
        ov.append(f"simulation.decision_rule={rule}")
    if seed != 0:
        ov.append(f"simulation.seed={seed}")
    return tuple(ov)


def _collided(summary: dict[str, Any]) -> bool:
    return any(bool(c.get("collided")) for c in summary.get("collisions", {}).values())


def seed_rows(name: str, seeds: int, rules: Sequence[str] = DECISION_RULES) -> list[dict[str, Any]]:
    """One row per decision rule: ``name`` run with seeds ``0 … seeds-1``.

    Keys: ``scenario, decision_rule, seeds``; ``risk_max``, ``risk_mean`` as ``(mean, low, high)``;
    ``goal``, ``collision`` and ``violated: {rule name: …}`` as ``(k, n, low, high)``; ``goal_time_s``
    as ``(mean, low, high)`` over the runs that reached the goal; ``lp_ms`` the median over all
    solves of the runs; ``states`` the product states at the first decision of seed 0.
    """
    from riskltl.experiments.evaluation.statistics import mean_interval, wilson_interval

    if isinstance(seeds, bool) or not isinstance(seeds, (int, np.integer)) or seeds < 1:
        from riskltl.errors import ScenarioError

        raise ScenarioError(f"seed_rows: seeds must be a positive integer, got {seeds!r}")
    out = []
    for rule in rules:
        runs = [scenario_run(name, seed_overrides(k, rule))[2] for k in range(int(seeds))]
        sums = [r.summary for r in runs]
        n = len(sums)

        def rate(flags: list[bool]) -> tuple[int, int, float, float]:
            k = int(sum(flags))
            lo, hi = wilson_interval(k, n)
            return (k, n, lo, hi)

        names = [r["name"] for r in sums[0]["rules"]]
        viol = {m: rate([any(r["name"] == m and r["violated"] for r in s["rules"]) for s in sums]) for m in names}
        times = [float(s["goal"]["time_s"]) for s in sums if s["goal"]["reached"]]
        lp = [float(row["lp_ms"]) for res in runs for row in res.trace if row.get("lp_ms") is not None]
        out.append({
            "scenario": name, "decision_rule": rule, "seeds": n,
            "risk_max": mean_interval([float(s["risk_max"]) for s in sums]),
            "risk_mean": mean_interval([float(s["risk_mean"]) for s in sums]),
            "goal": rate([bool(s["goal"]["reached"]) for s in sums]),
            "collision": rate([_collided(s) for s in sums]),
            "violated": viol,
            "goal_time_s": mean_interval(times) if times else (float("nan"),) * 3,
            "lp_ms": float(np.median(lp)) if lp else None,
            "states": sums[0]["num_product_states"],
        })
    return out


def interval_text(m: tuple[float, float, float], nd: int = 2) -> str:
    """``mean ± half-width`` (``mean`` alone for one value)."""
    mean, lo, hi = m
    if not np.isfinite(mean):
        return "—"
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return f"{mean:.{nd}f}"
    return f"{mean:.{nd}f} ± {(hi - lo) / 2:.{nd}f}"


def rate_text(r: tuple[int, int, float, float]) -> str:
    """``k/n [low, high]`` with the Wilson interval in percent."""
    k, n, lo, hi = r
    return f"{k}/{n} [{100 * lo:.0f}–{100 * hi:.0f} %]"
