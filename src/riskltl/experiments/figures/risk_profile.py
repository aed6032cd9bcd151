"""Fig. risk_profile: the turn's risk curves for ``γ = 0.5`` and ``0.8``, split by rule.

``R`` of the plan from the current state at each decision is split exactly into the rules'
parts (:func:`riskltl.experiments.figures.common.rule_risks`): ``R = Σ_i R_i``. The figure
stacks the parts per ``γ`` and shades the decisions where the soft threshold binds
(``R = r_s``: the improved LP spends its whole soft budget) or the slack is used
(``R > r_s``). ``risk_profile.csv`` holds the numbers.
"""

from __future__ import annotations

import csv
import os
from typing import Any

import numpy as np

from riskltl.experiments.figures.common import fig, fmt, rule_risks, save, scenario_run, write_run
from riskltl.experiments.figures.measures import _user_column, rise, risk_curve

__all__ = ["RISK_PROFILE_RUNS", "RISK_PROFILE_SCENARIO", "risk_profile_part", "binding", "soft_threshold"]

#: The turn of Fig. risk_profile: the coarse turn (4 m cells). On the fine turn with γ = 0.5 the
#: goal's value (γ^t ≈ 0.001 ten steps ahead) is negligible against the slack's penalty, the plan
#: escapes the passing car northwards, where no move leads back to the target (docs/results.md).
RISK_PROFILE_SCENARIO = "unprotected_turn_coarse"

#: Fig. risk_profile: γ with its thresholds. For γ = 0.5 the thresholds are tuned down, as the
#: paper does, by the ratio of the discounted horizons (1 − 0.8) / (1 − 0.5) = 0.4.
RISK_PROFILE_RUNS: dict[float, tuple[str, ...]] = {
    0.8: (),
    0.5: ("synthesis.gamma=0.5", "synthesis.r_s=0.4", "synthesis.r_h=0.8"),
}

_COLOURS = ("tab:red", "tab:brown", "tab:blue", "tab:purple", "tab:olive", "tab:cyan")
BIND_TOL = 1e-6  # R within this of r_s counts as "at r_s"


def soft_threshold(sc: Any) -> float:
    """``r_s`` of a scenario's synthesis (the improved LP's default 1 when unset)."""
    return float(sc.spec.synthesis.r_s or 1.0)


def binding(R: np.ndarray, r_s: float) -> np.ndarray:
    """Per decision: ``"at"`` (``R = r_s`` within :data:`BIND_TOL`), ``"above"`` (slack used) or ``""``."""
    R = np.asarray(R, dtype=float)
    return np.where(np.abs(R - r_s) <= BIND_TOL, "at", np.where(R > r_s + BIND_TOL, "above", ""))


def _spans(times: np.ndarray, mask: np.ndarray, dt: float) -> list[tuple[float, float]]:
    out: list[tuple[float, float]] = []
    for t, m in zip(times, mask):
        if not m:
            continue
        if out and abs(out[-1][1] - t) < 1e-9:
            out[-1] = (out[-1][0], t + dt)
        else:
            out.append((t, t + dt))
    return out


def _panel(ax: Any, gamma: float, rr: Any, r_s: float, r_h: float) -> None:
    t, parts = rr.times, np.nan_to_num(rr.per_rule)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    te = np.append(t, t[-1] + dt)
    base = np.zeros(len(t))
    for i, name in enumerate(rr.names):
        if not np.any(parts[:, i] > 0):
            continue
        top = base + parts[:, i]
        ax.fill_between(te, np.append(base, base[-1]), np.append(top, top[-1]), step="post",
                        color=_COLOURS[i % len(_COLOURS)], alpha=0.55, lw=0, label=f"{name}")
        base = top
    ax.step(te, np.append(rr.total, rr.total[-1]), where="post", color="black", lw=1.4, label="R (total)")
    ax.axhline(r_s, color="black", ls="--", lw=0.8)
    ax.text(te[-1], r_s, f" r_s = {r_s:g}", va="bottom", ha="right", fontsize=7)
    b = binding(rr.total, r_s)
    for k, (a, e) in enumerate(_spans(t, b == "at", dt)):
        ax.axvspan(a, e, ymin=0.92, ymax=1.0, color="goldenrod", alpha=0.8, lw=0, label="R = r_s (soft threshold binds)" if k == 0 else None)
    for k, (a, e) in enumerate(_spans(t, b == "above", dt)):
        ax.axvspan(a, e, ymin=0.92, ymax=1.0, color="black", alpha=0.45, lw=0, label="R > r_s (slack used)" if k == 0 else None)
    ax.set_ylim(0, max(r_h, float(rr.total.max())) * 1.12)
    ax.set_ylabel("R of the plan")
    ax.set_title(f"γ = {gamma:g} (r_s = {r_s:g}, r_h = {r_h:g}): R split by rule", fontsize=9)


def _summary(rr: Any, r_s: float) -> dict[str, Any]:
    """Numbers for the index: the split at t = 0 and at the peak, and where r_s binds."""
    i_col = next((i for i, n in enumerate(rr.names) if "collision" in n.lower()), len(rr.names) - 1)
    col = rr.per_rule[:, i_col]
    b = binding(rr.total, r_s)
    at = rr.times[b == "at"]
    k = int(np.argmax(rr.total))
    pos = col[col > 0]
    return {"collision_rule": rr.names[i_col], "initial": rr.per_rule[0], "peak": rr.per_rule[k],
            "peak_time_s": float(rr.times[k]), "collision_initial": float(col[0]),
            "collision_max": float(col.max()), "collision_max_time_s": float(rr.times[int(np.argmax(col))]),
            "collision_growth": float(col.max() / col[0]) if col[0] > 0 else (np.inf if pos.size else 0.0),
            "binds": int((b == "at").sum()), "above": int((b == "above").sum()),
            "binds_from_s": float(at.min()) if at.size else None, "binds_to_s": float(at.max()) if at.size else None}


def risk_profile_part(out: str, quick: bool) -> list[str]:
    """The ``risk_profile`` part of ``riskltl reproduce``."""
    from riskltl.vehicle.road_user import OncomingVehicle

    runs = {}
    for gamma, ov in RISK_PROFILE_RUNS.items():
        sc, built, res = scenario_run(RISK_PROFILE_SCENARIO, ov)
        if ov:
            write_run(out, f"{RISK_PROFILE_SCENARIO}_gamma_{gamma:g}", sc, res, animate=False)
        runs[gamma] = (sc, res, rule_risks(RISK_PROFILE_SCENARIO, ov))
    f, axes = fig(len(runs) + 1, 1, figsize=(8, 3.0 * (len(runs) + 1)), sharex=True)
    ax = axes[0]
    measures = {}
    for gamma, (sc, res, rr) in runs.items():
        t, R = risk_curve(res)
        measures[gamma] = rise(t, R)
        ax.step(t, R, where="post", lw=2, label=f"γ = {gamma:g} (r_s = {soft_threshold(sc):g}, "
                                                f"r_h = {sc.spec.synthesis.r_h or 2:g})")
    res08 = runs[0.8][1]
    _, col = _user_column(res08, OncomingVehicle)
    ax2 = ax.twinx()
    ax2.plot(res08.column("time_s"), res08.column(f"{col}_gap_m"), ":", color="grey", label="gap ego–car (γ = 0.8)")
    ax2.set_ylabel("gap between the vehicles [m]", color="grey")
    ax.set_ylabel("risk R of the plan")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title("Fig. risk_profile — risk curves under different discount factors (unprotected turn)", fontsize=10)
    for a, (gamma, (sc, res, rr)) in zip(axes[1:], runs.items()):
        _panel(a, gamma, rr, soft_threshold(sc), float(sc.spec.synthesis.r_h or 2.0))
    axes[1].legend(loc="upper left", fontsize=7, ncol=2)
    axes[-1].set_xlabel("time [s]")
    f.tight_layout()
    save(f, os.path.join(out, "fig_risk_profile.png"))
    names = runs[0.8][2].names
    with open(os.path.join(out, "risk_profile.csv"), "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["gamma", "time_s", "R"] + [f"R_{n.replace(' ', '_')}" for n in names] + ["r_s", "soft_threshold"])
        for gamma, (sc, res, rr) in runs.items():
            r_s = soft_threshold(sc)
            for t, r, parts, b in zip(rr.times, rr.total, rr.per_rule, binding(rr.total, r_s)):
                w.writerow([gamma, t, r] + [float(p) for p in parts] + [r_s, b])
    return _index(runs, measures)


def _index(runs: dict[float, Any], measures: dict[float, dict[str, float]]) -> list[str]:
    names = next(iter(runs.values()))[2].names
    lines = ["## Fig. risk_profile — risk curves for γ = 0.5 and 0.8", "",
             f"Turn scenario `{RISK_PROFILE_SCENARIO}.toml` (4 m cells; docs/results.md says why not the fine turn);",
             "for γ = 0.5 the thresholds are tuned down (r_s = 0.4, r_h = 0.8: the ratio of the",
             "discounted horizons (1 − 0.8)/(1 − 0.5)), as the paper does. Measures of the rise towards the peak:",
             "`relative rise` = (max R − R(0)) / max R; `slope` = least-squares slope of R / max R from t = 0 to the",
             "peak [1/s].", "",
             "| γ | R(0) | max R | peak at [s] | relative rise | slope [1/s] | same behaviour: goal at [s] |",
             "|---|---|---|---|---|---|---|"]
    for gamma, m in measures.items():
        res = runs[gamma][1]
        lines.append(f"| {gamma:g} | {m['initial']:.3f} | {m['peak']:.3f} | {m['peak_time_s']:.1f} | "
                     f"{m['relative_rise']:.2f} | {m['slope_per_s']:.3f} | {fmt(res.summary['goal']['time_s'], 1)} |")
    lines += ["", "R split by rule (exact: R_i = Σ_z β(z) c_i(z) with the solution's occupation measure β from the",
              "current state; Σ_i R_i = R) and where the soft threshold binds (R = r_s):", "",
              "| γ | " + " | ".join(f"{n}: R(0)" for n in names) + " | peak: " + " / ".join(names)
              + " | collision growth (max / R(0)) | decisions at r_s (from–to [s]) | above r_s |",
              "|---|" + "---|" * (len(names) + 4)]
    for gamma, (sc, res, rr) in runs.items():
        s = _summary(rr, soft_threshold(sc))
        span = f"{s['binds']} ({fmt(s['binds_from_s'], 0)}–{fmt(s['binds_to_s'], 0)})" if s["binds"] else "0"
        lines.append(f"| {gamma:g} | " + " | ".join(f"{v:.3f}" for v in s["initial"]) + " | "
                     + " / ".join(f"{v:.3f}" for v in s["peak"]) + f" (t = {s['peak_time_s']:.0f} s) | "
                     f"{s['collision_growth']:.1f}× ({s['collision_initial']:.3f} → {s['collision_max']:.3f} at "
                     f"{s['collision_max_time_s']:.0f} s) | {span} | {s['above']} |")
    lines += ["", "CSV: [risk_profile.csv](risk_profile.csv) (per decision: R, its per-rule parts, r_s and whether R",
              "is at r_s or above it).", "",
              "Paper: the γ = 0.5 curve rises as the vehicles approach; the γ = 0.8 curve stays flatter.", "",
              "![risk profile](fig_risk_profile.png)", ""]
    return lines
