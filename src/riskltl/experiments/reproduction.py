"""``riskltl reproduce``: regenerate the paper's figures and table into one folder.

Each part writes its files and a section of ``index.md``; a failing part is reported in the
index and on stderr and the others still run (nothing lost when something fails).

Parts (``PARTS``; names for ``--only``):

* ``risk_lp`` — Fig. risk_lp, occupation measures as a risk field, beside Kolekar's driver risk
  field of the same scene and their correlation;
* ``pedestrian`` — Fig. pedestrian, stopping points for ``r_th = 0.1, 1, 5, 10`` (plain LP), and
  their sensitivity to the creep of ``stay`` (:mod:`riskltl.experiments.figures.pedestrian_sensitivity`);
* ``construction`` — Fig. construction, the minimal-violation trajectory;
* ``intersection`` — Fig. intersection, snapshots of the unprotected turn;
* ``risk_profile`` — Fig. risk_profile, risk curves for ``γ = 0.5`` and ``0.8`` in the turn, split by
  rule (:mod:`riskltl.experiments.figures.risk_profile`);
* ``table`` — the Table (maximal and average risk, state number, LP time) beside the paper's: the
  one-run values of seed 0, and the Table over seeds ``0 … N-1`` (``seeds``, ``--seeds N``) as mean
  ± 95 % interval, for the most likely action and for actions sampled from π
  (:mod:`riskltl.experiments.figures.seeds_table`).

The scenarios are the bundled files (``riskltl/data/*.toml`` = ``scenarios/*.toml``). Runs
are memoised for the length of one :func:`reproduce` call (:func:`scenario_run`), so the
default runs behind the figures are the ones the table reports (the runs, their recorded
solves and the plotting helpers live in :mod:`riskltl.experiments.figures`).

The outcome measures used by the figures and the tests (:func:`stop_clearance`,
:func:`entered_while_crossing`, :func:`body_gap`, :func:`risk_curve`, :func:`rise`) read the
trace of a :class:`~riskltl.worlds.result.SimulationResult`, never pixels.
"""

from __future__ import annotations

import csv
import json
import os
import time
import traceback
from typing import Any, Callable, Iterable

import click
import numpy as np

from riskltl.experiments.figures.common import _PROGRESS, clear_cache, rule_risks, scenario_run
from riskltl.experiments.figures.common import draw_ego as _draw_ego
from riskltl.experiments.figures.common import fig as _fig
from riskltl.experiments.figures.common import fmt as _fmt
from riskltl.experiments.figures.common import save as _save
from riskltl.experiments.figures.common import write_run as _write_run
from riskltl.experiments.figures.measures import (_crossing, _region, _user_column, body_gap, entered_while_crossing,
                                                  rise, risk_curve, stop_clearance)
from riskltl.experiments.figures.pedestrian_sensitivity import sensitivity_part_lines
from riskltl.experiments.figures.risk_profile import RISK_PROFILE_RUNS, RISK_PROFILE_SCENARIO, risk_profile_part
from riskltl.experiments.figures.seeds_table import interval_text, rate_text, seed_overrides, seed_rows
from riskltl.experiments.part_progress import PartProgress

__all__ = [
    "reproduce",
    "PARTS",
    "PAPER_TABLE",
    "PEDESTRIAN_THRESHOLDS",
    "RISK_PROFILE_RUNS",
    "RISK_PROFILE_SCENARIO",
    "scenario_run",
    "clear_cache",
    "stop_clearance",
    "entered_while_crossing",
    "body_gap",
    "risk_curve",
    "rise",
    "rule_risks",
    "table_rows",
    "SEEDS",
    "seed_overrides",
]

#: The paper's Table (Sec. V): per scenario, maximal risk, average risk, state number, LP time [ms].
PAPER_TABLE: dict[str, dict[str, Any]] = {
    "pedestrian": {"risk_max": 0.8, "risk_mean": 0.68, "states": 1440, "lp_ms": "20–30"},
    "construction": {"risk_max": 1.46, "risk_mean": 0.97, "states": 720, "lp_ms": "15–20"},
    "unprotected_turn": {"risk_max": 1.51, "risk_mean": 1.01, "states": 2880, "lp_ms": "50–60"},
}

#: Fig. pedestrian: the risk thresholds of the plain LP (eq. lp).
PEDESTRIAN_THRESHOLDS: tuple[float, ...] = (0.1, 1.0, 5.0, 10.0)

#: Largest product (states at the first decision) whose run is repeated with the textbook LP in HiGHS:
#: one HiGHS solve of the 7620-state turn takes minutes on a 2-core machine (the fast path 0.5 s).
TEXTBOOK_MAX_STATES = 2000

#: Seeds of the Table over seeds by default (``riskltl reproduce --seeds N``; evaluation seeds 0 … N-1).
SEEDS = 3

_OPTIONS: dict[str, Any] = {"seeds": SEEDS}  # set by reproduce() for the parts


# --------------------------------------------------------------------- parts
def _riskfield(out: str, quick: bool) -> list[str]:
    from riskltl.experiments.risk_landscape import risk_landscape

    res = risk_landscape(nx=14 if quick else 20, ny=9 if quick else 12)
    png = os.path.join(out, "fig_risk_lp.png")
    res.plot(png, driver_field=True)
    rho = [res.correlation(i) for i in range(len(res.solutions))]
    with open(os.path.join(out, "risk_lp_correlation.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["r_th", "pearson_occupation_vs_driver_risk_field", "cells", "V", "R"])
        for r, c, s in zip(res.thresholds, rho, res.solutions):
            w.writerow([r, c, res.nx * res.ny, s.value, s.risk])
    lines = ["## Fig. risk_lp — risk field from occupation measures", "",
             f"Grid {res.nx}×{res.ny}, {res.product.num_states} product states, γ = 0.9. Bottom row: Kolekar's driver",
             "risk field summed along the ego's most likely path (same grid, obstacle and path); ρ = Pearson",
             "correlation of the occupation field β (before the goal) and that field over the grid's cells.", "",
             "| r_th | status | V | R | LP ms | ρ (β vs driver risk field) |", "|---|---|---|---|---|---|"]
    for r, s, c in zip(res.thresholds, res.solutions, rho):
        lines.append(f"| {r:g} | {s.status} | {s.value:.4f} | {s.risk:.4f} | {s.solve_ms:.1f} | {c:.3f} |")
    lines += ["", "CSV: [risk_lp_correlation.csv](risk_lp_correlation.csv).", "", "![risk field](fig_risk_lp.png)", ""]
    return lines


def _pedestrian(out: str, quick: bool) -> list[str]:
    from riskltl.vehicle.road_user import Pedestrian

    runs = []
    for r in PEDESTRIAN_THRESHOLDS:
        sc, built, res = scenario_run("pedestrian", (f"synthesis.r_th={r:g}",))
        _write_run(out, f"pedestrian/r_th_{r:g}", sc, res, animate=False)
        runs.append((r, res))
    fig, axes = _fig(len(runs), 1, figsize=(10, 2.3 * len(runs)), sharex=True)
    rows = []
    colours = ["tab:green", "tab:olive", "tab:orange", "tab:red"]
    for ax, (r, res), colour in zip(axes, runs, colours):
        res.semantic_map.plot(ax, show_names=False)
        legend = ax.get_legend()
        if legend is not None:
            legend.remove()
        X = res.states()
        ax.plot(X[:, 0] + 1.35 * np.cos(X[:, 2]), X[:, 1], "-", color=colour, lw=1.5, zorder=5)
        clear = stop_clearance(res)
        entered = entered_while_crossing(res)
        ped, col = _user_column(res, Pedestrian)
        on = _crossing(res)
        fp = res.footprint
        front = X[:, 0] + (fp.ego_length_m - fp.ego_rear_overhang_m) * np.cos(X[:, 2])
        if clear is not None:
            x0 = _region(res, "crosswalk").bounds[0]
            ok = np.flatnonzero(on & (X[:, 3] < 0.3) & (front <= x0))
            k = int(ok[np.flatnonzero(front[ok] >= front[ok].max() - 0.05)[0]])  # when it got there
            what = f"stops {clear:.2f} m before the crosswalk"
        else:
            hit = res.column("collision") == 1
            k = int(np.flatnonzero(hit)[0]) if hit.any() else int(np.flatnonzero(on)[len(np.flatnonzero(on)) // 2])
            what = "drives on" + (" and hits the pedestrian" if hit.any() else "")
        _draw_ego(ax, res, X[k], colour=colour)
        px, py = res.column(f"{col}_x_m")[k], res.column(f"{col}_y_m")[k]
        if np.isfinite(px):
            ax.plot([px], [py], "o", color="tab:purple", mec="black", ms=7, zorder=7)
        ax.set_title(f"r_th = {r:g}: {what} (t = {res.column('time_s')[k]:.1f} s, pedestrian on the crosswalk)", fontsize=9)
        ax.set_xlabel("")
        s = res.summary
        rows.append((r, clear, entered, s["collisions"][ped.name]["collided"], s["risk_max"], s["goal"]["time_s"],
                     s["num_product_states"]))
    axes[-1].set_xlabel("x [m]")
    fig.suptitle("Fig. pedestrian — stopping points for different risk thresholds (plain LP, eq. lp)", fontsize=10)
    _save(fig, os.path.join(out, "fig_pedestrian.png"))
    with open(os.path.join(out, "pedestrian.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["r_th", "stop_clearance_m", "entered_while_crossing", "collision", "risk_max", "goal_time_s", "product_states"])
        for row in rows:
            w.writerow(["" if v is None else v for v in row])
    lines = ["## Fig. pedestrian — stopping points for r_th = 0.1, 1, 5, 10", "",
             "Scenario `pedestrian.toml`, plain LP (eq. lp) with `--set synthesis.r_th=…`. Stopping clearance: the",
             "closest gap between the ego's front bumper and the crosswalk while the ego stands (v < 0.3 m/s) and",
             "the pedestrian is on the crosswalk.", "",
             "| r_th | stopping clearance [m] | entered while crossing | collision | max R | goal at [s] |",
             "|---|---|---|---|---|---|"]
    for r, clear, entered, coll, rmax, gt, _ in rows:
        lines.append(f"| {r:g} | {_fmt(clear, 2)} | {'yes' if entered else 'no'} | {'yes' if coll else 'no'} | "
                     f"{_fmt(rmax)} | {_fmt(gt, 1)} |")
    lines += ["", "Paper: the ego stops closer as r_th grows (0.1, 1, 5); with r_th = 10 it drives on and hits.", "",
              "![pedestrian](fig_pedestrian.png)", ""]
    return lines + sensitivity_part_lines(out)


def _construction(out: str, quick: bool) -> list[str]:
    sc, built, res = scenario_run("construction")
    folder = _write_run(out, "construction", sc, res, animate=not quick)
    fig, ax = _fig(figsize=(11, 3.6))
    res.semantic_map.plot(ax)
    X = res.states()
    P = np.column_stack([res.column("px_m"), res.column("py_m")])
    ax.plot(P[:, 0], P[:, 1], "-", color="tab:blue", lw=1.8, zorder=5, label="ego point")
    for k in range(0, len(X), 10):
        _draw_ego(ax, res, X[k], alpha=0.35 + 0.65 * k / max(1, len(X) - 1))
    s = res.summary
    rules = {r["name"]: r for r in s["rules"]}
    ax.set_title(f"Fig. construction — minimal-violation bypass: goal at {_fmt(s['goal']['time_s'], 1)} s; "
                 + ", ".join(f"{n} {'violated %.1f s' % r['violation_time_s'] if r['violated'] else 'kept'}"
                             for n, r in rules.items()), fontsize=9)
    _save(fig, os.path.join(out, "fig_construction.png"))
    gaps = {n: body_gap(res, n) for n in ("construction", "sidewalk south", "sidewalk north")}
    lines = ["## Fig. construction — the minimal-violation trajectory", "",
             f"Scenario `construction.toml` (improved LP, r_s = 1, r_h = 2, γ = 0.8); run in `{os.path.relpath(folder, out)}/`.", "",
             "| rule | severity | violated | time in violation [s] |", "|---|---|---|---|"]
    for n, r in rules.items():
        lines.append(f"| {n} | {r['severity']:g} | {'yes' if r['violated'] else 'no'} | {r['violation_time_s']:.1f} |")
    lines += ["", "Smallest distance of the ego's body to: " + ", ".join(f"{n} {g:.2f} m" for n, g in gaps.items()) + ".",
              f"Goal reached: {s['goal']['reached']} at {_fmt(s['goal']['time_s'], 1)} s; max R {_fmt(s['risk_max'])}.", "",
              "![construction](fig_construction.png)", ""]
    if not quick:
        lines += [f"Animation: [{os.path.relpath(folder, out)}/animation.gif]({os.path.relpath(folder, out)}/animation.gif)", ""]
    return lines


def _turn_snapshots(res: Any) -> list[tuple[int, str]]:
    """Rows worth showing: start, waiting at red, waiting for the car, entering, turning, goal."""
    from riskltl.vehicle.road_user import OncomingVehicle
    from riskltl.vehicle.traffic_light import TrafficLight

    _, lcol = _user_column(res, TrafficLight)
    light = res.column(f"{lcol}_state")
    labels = res.column("labels")
    v = res.column("v_mps")
    n = len(v)
    inside = np.array(["i" in str(s).split("+") for s in labels])
    picks: list[tuple[int, str]] = [(0, "start")]
    red_wait = np.flatnonzero((light == "red") & (v < 0.3) & ~inside)
    if red_wait.size:
        picks.append((int(red_wait[len(red_wait) // 2]), "waits at the stop line: red"))
    green_wait = np.flatnonzero((light == "green") & (v < 0.3) & ~inside)
    if green_wait.size:
        picks.append((int(green_wait[len(green_wait) // 2]), "green: yields to the oncoming car"))
    enter = np.flatnonzero(inside)
    if enter.size:
        picks.append((int(enter[0]), "enters the intersection"))
        picks.append((int(enter[-1]), "turns left"))
    picks.append((n - 1, "end"))
    seen: set[int] = set()
    out = []
    for k, t in picks:
        if k not in seen:
            seen.add(k)
            out.append((k, t))
    del OncomingVehicle
    return out


def _draw_turn_frame(ax: Any, res: Any, k: int, title: str) -> None:
    from matplotlib.patches import Circle

    from riskltl.vehicle.drawing import draw_vehicle
    from riskltl.vehicle.road_user import OncomingVehicle
    from riskltl.vehicle.traffic_light import TrafficLight

    res.semantic_map.plot(ax, show_names=False)
    legend = ax.get_legend()
    if legend is not None:
        legend.remove()
    X = res.states()
    ax.plot(X[: k + 1, 0], X[: k + 1, 1], "-", color="tab:blue", lw=1.2, zorder=5)
    _draw_ego(ax, res, X[k])
    for u, col in zip(res.users, res.user_columns):
        x, y = res.column(f"{col}_x_m")[k], res.column(f"{col}_y_m")[k]
        if not (np.isfinite(x) and np.isfinite(y)):
            continue
        if isinstance(u, TrafficLight):
            st = str(res.column(f"{col}_state")[k])
            ax.add_patch(Circle((x, y), 1.2, facecolor={"green": "#2ca02c", "yellow": "#ffbf00"}.get(st, "#d62728"),
                                edgecolor="black", zorder=7))
        elif isinstance(u, OncomingVehicle):
            heading = u.path.pose_at(0.0)[2]
            fp = res.footprint
            if y > 40.0:  # still beyond the top of the picture: mark where it comes from
                ax.annotate(f"car at y = {y:.0f} m", xy=(x, 39.0), xytext=(x - 1.0, 33.0), fontsize=7,
                            color="tab:red", ha="right", arrowprops={"arrowstyle": "-|>", "color": "tab:red"})
                continue
            draw_vehicle(ax, [x, y, heading], length_m=fp.vehicle_length_m, width_m=fp.vehicle_width_m,
                         rear_overhang_m=fp.vehicle_length_m / 2, colour="tab:red", arrow=False)
    ax.set_xlim(res.semantic_map.x_min_m, res.semantic_map.x_max_m)
    ax.set_ylim(res.semantic_map.y_min_m, 40.0)
    ax.set_title(f"t = {res.column('time_s')[k]:.1f} s: {title}", fontsize=8)
    ax.set_xlabel("")
    ax.set_ylabel("")


def _intersection(out: str, quick: bool) -> list[str]:
    sc, built, res = scenario_run("unprotected_turn")
    folder = _write_run(out, "unprotected_turn", sc, res, animate=not quick)
    snaps = _turn_snapshots(res)
    ncol = 3
    nrow = (len(snaps) + ncol - 1) // ncol
    fig, axes = _fig(nrow, ncol, figsize=(3.4 * ncol, 5.2 * nrow))
    axes = np.atleast_1d(axes).ravel()
    for ax, (k, title) in zip(axes, snaps):
        _draw_turn_frame(ax, res, k, title)
    for ax in axes[len(snaps):]:
        ax.axis("off")
    fig.suptitle("Fig. intersection — unprotected left turn (ego blue, oncoming car red, light disc)", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    _save(fig, os.path.join(out, "fig_intersection.png"))
    s = res.summary
    rules = {r["name"]: r for r in s["rules"]}
    car = [n for n in s["collisions"] if n != "light"]
    lines = ["## Fig. intersection — snapshots of the unprotected turn", "",
             f"Scenario `unprotected_turn.toml` (improved LP, r_s = 1, r_h = 2, γ = 0.8); run in `{os.path.relpath(folder, out)}/`.", "",
             "| snapshot | t [s] |", "|---|---|"]
    for k, title in snaps:
        lines.append(f"| {title} | {res.column('time_s')[k]:.1f} |")
    lines += ["", "Rules: " + ", ".join(f"{n} {'violated' if r['violated'] else 'kept'}" for n, r in rules.items())
              + "; collisions: " + ", ".join(f"{n} {'yes' if s['collisions'][n]['collided'] else 'no'}" for n in car)
              + f"; smallest gap to the car {_fmt(s['min_distance_m'].get(car[0]) if car else None, 2)} m; "
              f"goal at {_fmt(s['goal']['time_s'], 1)} s.", "", "![intersection](fig_intersection.png)", ""]
    if not quick:
        lines += [f"Animation: [{os.path.relpath(folder, out)}/animation.gif]({os.path.relpath(folder, out)}/animation.gif)", ""]
    return lines


def table_rows() -> list[dict[str, Any]]:
    """One row per scenario of the reproduced Table (default runs), with the paper's values."""
    rows = []
    for name, paper in PAPER_TABLE.items():
        sc, built, res = scenario_run(name)
        s = res.summary
        timing = [float(r["lp_ms"]) for r in res.trace if r.get("lp_ms") is not None]
        rows.append({
            "scenario": name,
            "risk_max": s["risk_max"], "paper_risk_max": paper["risk_max"],
            "risk_mean": s["risk_mean"], "paper_risk_mean": paper["risk_mean"],
            "states": s["num_product_states"], "paper_states": paper["states"],
            "composed_states": built.world.num_states,
            "lp_ms_median": float(np.median(timing)) if timing else None,
            "lp_ms_p10": float(np.percentile(timing, 10)) if timing else None,
            "lp_ms_p90": float(np.percentile(timing, 90)) if timing else None,
            "paper_lp_ms": paper["lp_ms"], "solves": s["solves"], "method": sc.spec.synthesis.method,
            "goal_reached": s["goal"]["reached"],
        })
        # the same run with the textbook LP in HiGHS (the reference; same optimum, other solver)
        if s["num_product_states"] > TEXTBOOK_MAX_STATES:
            rows[-1].update({k: None for k in ("textbook_lp_ms_median", "textbook_lp_ms_p10", "textbook_lp_ms_p90",
                                                "textbook_risk_max", "textbook_risk_mean", "textbook_goal_time_s")})
            rows[-1]["goal_time_s"] = s["goal"]["time_s"]
            continue
        _, _, hres = scenario_run(name, ("synthesis.method=highs",))
        ht = [float(r["lp_ms"]) for r in hres.trace if r.get("lp_ms") is not None]
        rows[-1].update({
            "textbook_lp_ms_median": float(np.median(ht)) if ht else None,
            "textbook_lp_ms_p10": float(np.percentile(ht, 10)) if ht else None,
            "textbook_lp_ms_p90": float(np.percentile(ht, 90)) if ht else None,
            "textbook_risk_max": hres.summary["risk_max"], "textbook_risk_mean": hres.summary["risk_mean"],
            "textbook_goal_time_s": hres.summary["goal"]["time_s"], "goal_time_s": s["goal"]["time_s"],
        })
    return rows


def _table(out: str, quick: bool) -> list[str]:
    rows = table_rows()
    keys = list(rows[0])
    with open(os.path.join(out, "table.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if v is None else v) for k, v in r.items()})
    head = "| | " + " | ".join(r["scenario"] for r in rows) + " |"
    lines = ["## Table — risk value and computation time of the three scenarios", "",
             "Default runs (improved LP, r_s = 1, r_h = 2, γ = 0.8). Risk: R of the solution from the current",
             "product state at each decision; maximal and mean over the run. State number: reachable product",
             "states of the first decision. LP time: median (10th–90th percentile) of the solves of the run on this",
             "machine with the default solver, the exact fast path (`method = \"fast\"`, riskltl.mdp.solvers.fast); the",
             "textbook LP in HiGHS (`method = \"highs\"`, the reference; the paper used Gurobi) is timed in a second",
             f"run of each scenario up to {TEXTBOOK_MAX_STATES} product states (— above). Paper values in parentheses.", "",
             head, "|---|" + "---|" * len(rows)]
    lines.append("| Maximal risk | " + " | ".join(f"{_fmt(r['risk_max'], 2)} ({r['paper_risk_max']})" for r in rows) + " |")
    lines.append("| Average risk | " + " | ".join(f"{_fmt(r['risk_mean'], 2)} ({r['paper_risk_mean']})" for r in rows) + " |")
    lines.append("| State number | " + " | ".join(f"{r['states']} ({r['paper_states']})" for r in rows) + " |")
    lines.append("| Computation time / ms, fast path | " + " | ".join(
        f"{_fmt(r['lp_ms_median'], 2)} [{_fmt(r['lp_ms_p10'], 2)}–{_fmt(r['lp_ms_p90'], 2)}] ({r['paper_lp_ms']})" for r in rows) + " |")
    lines.append("| Computation time / ms, textbook LP (HiGHS) | " + " | ".join(
        f"{_fmt(r['textbook_lp_ms_median'], 1)} [{_fmt(r['textbook_lp_ms_p10'], 0)}–{_fmt(r['textbook_lp_ms_p90'], 0)}]" for r in rows) + " |")
    lines.append("| Max / mean risk with the textbook LP | " + " | ".join(
        f"{_fmt(r['textbook_risk_max'], 2)} / {_fmt(r['textbook_risk_mean'], 2)}" for r in rows) + " |")
    lines.append("| Composed world states | " + " | ".join(str(r["composed_states"]) for r in rows) + " |")
    lines.append("| Goal reached | " + " | ".join("yes" if r["goal_reached"] else "no" for r in rows) + " |")
    lines += ["", "CSV: [table.csv](table.csv).", ""]
    return lines + _seeds_table(out, int(_OPTIONS["seeds"]))


def _seeds_table(out: str, seeds: int) -> list[str]:
    """The Table over seeds 0 … seeds-1, most likely and sampled actions (``table_seeds.csv``)."""
    rows = [r for name in PAPER_TABLE for r in seed_rows(name, seeds)]
    with open(os.path.join(out, "table_seeds.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["scenario", "decision_rule", "seeds", "measure", "mean_or_count", "low", "high", "n"])
        for r in rows:
            for m in ("risk_max", "risk_mean", "goal_time_s"):
                w.writerow([r["scenario"], r["decision_rule"], r["seeds"], m, *r[m], ""])
            for m in ("goal", "collision"):
                k, n, lo, hi = r[m]
                w.writerow([r["scenario"], r["decision_rule"], r["seeds"], m, k, lo, hi, n])
            for rule, (k, n, lo, hi) in r["violated"].items():
                w.writerow([r["scenario"], r["decision_rule"], r["seeds"], f"violated {rule}", k, lo, hi, n])
    lines = [f"### The Table over seeds 0 … {seeds - 1}", "",
             f"Each scenario run with `simulation.seed = 0 … {seeds - 1}` (disturbance, road users and, for",
             "`sample`, the actions drawn from that seed), with the most likely action of π and with actions",
             "sampled from π (`simulation.decision_rule = \"sample\"`). Risks: mean ± half-width of the Student-t",
             "95 % interval over the seeds; rates: count and Wilson 95 % interval. Paper values in parentheses.", "",
             "| scenario | decision | maximal risk | average risk | goal reached | collision | rules violated | goal at [s] |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        paper = PAPER_TABLE[r["scenario"]]
        viol = "; ".join(f"{n} {rate_text(v)}" for n, v in r["violated"].items())
        lines.append(f"| {r['scenario']} | {r['decision_rule']} | {interval_text(r['risk_max'])} ({paper['risk_max']}) | "
                     f"{interval_text(r['risk_mean'])} ({paper['risk_mean']}) | {rate_text(r['goal'])} | "
                     f"{rate_text(r['collision'])} | {viol} | {interval_text(r['goal_time_s'], 1)} |")
    lines += ["", "CSV: [table_seeds.csv](table_seeds.csv).", ""]
    return lines


#: ``(name, part)``: each part writes its files into ``out`` and returns its ``index.md`` lines.
PARTS: list[tuple[str, Callable[[str, bool], list[str]]]] = [
    ("risk_lp", _riskfield),
    ("pedestrian", _pedestrian),
    ("construction", _construction),
    ("intersection", _intersection),
    ("risk_profile", risk_profile_part),
    ("table", _table),
]


def reproduce(out: str, quick: bool = False, only: Iterable[str] | None = None,
              keep_cache: bool = False, progress: bool = True, seeds: int = SEEDS) -> dict[str, str]:
    """Run every part (or those named in ``only``); return ``{part: "ok" | "failed: …"}`` and
    write ``OUT/index.md`` and ``OUT/status.json``. The memoised runs are dropped at the end
    unless ``keep_cache``. ``progress`` shows a row per part (:class:`PartProgress`). ``seeds``:
    the Table over seeds uses seeds ``0 … seeds-1``."""
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        from riskltl.errors import ScenarioError

        raise ScenarioError(f"reproduce: seeds must be a positive integer, got {seeds!r}")
    _OPTIONS["seeds"] = seeds
    os.makedirs(out, exist_ok=True)
    names = [n for n, _ in PARTS]
    wanted = list(names) if only is None else list(only)
    unknown = [n for n in wanted if n not in names]
    if unknown:
        from riskltl.errors import ScenarioError

        raise ScenarioError(f"unknown part(s) {', '.join(map(repr, unknown))}; the parts are {', '.join(names)}")
    parts = [(n, p) for n, p in PARTS if n in wanted]
    index = ["# riskltl — reproduced results", "",
             f"`riskltl reproduce{' --quick' if quick else ''} --seeds {seeds}`; parts: {', '.join(n for n, _ in parts)}.", ""]
    status: dict[str, str] = {}
    t_all = time.perf_counter()
    import logging

    sim_log = logging.getLogger("riskltl.worlds.simulation")
    saved_level = sim_log.level
    sim_log.setLevel(logging.ERROR)  # the runs' events are in their summaries, not on the terminal
    try:
        _run_parts(parts, out, quick, index, status, progress)
    finally:
        sim_log.setLevel(saved_level)
    index += [f"Total {time.perf_counter() - t_all:.0f} s.", ""]
    if not keep_cache:
        clear_cache()
    with open(os.path.join(out, "index.md"), "w", encoding="utf-8") as f:
        f.write("\n".join(index))
    with open(os.path.join(out, "status.json"), "w", encoding="utf-8") as f:
        json.dump(status, f, indent=2)
    click.echo(f"wrote {os.path.join(out, 'index.md')}")
    return status


def _run_parts(parts: list[tuple[str, Callable[[str, bool], list[str]]]], out: str, quick: bool,
               index: list[str], status: dict[str, str], progress: bool = True) -> None:
    with PartProgress([n for n, _ in parts], enabled=progress) as bar:
        _PROGRESS.append(bar)
        try:
            for name, part in parts:
                t0 = time.perf_counter()
                try:
                    with bar.part(name):
                        index += part(out, quick)
                    status[name] = "ok"
                except Exception as exc:  # report, keep going
                    status[name] = f"failed: {exc}"
                    index += [f"## {name}: FAILED", "", "```", traceback.format_exc(), "```", ""]
                    click.echo(f"riskltl: {name} failed: {exc}", err=True)
                status[name + " seconds"] = f"{time.perf_counter() - t0:.1f}"
        finally:
            _PROGRESS.remove(bar)
