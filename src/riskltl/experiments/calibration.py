"""Calibration: road-user chains counted on episodes of a scenario (``riskltl calibrate``).

This module owns :func:`calibrate`. It drives calibration episodes of a scenario — in highway-env
or in our own simulation, with the scenario's planner — records at every decision the chain state
of each conflict zone and pedestrian (what the closed loop perceived, the ``<user>_state`` trace
column) and the ego's cell, and estimates every chain by counts with a stated Dirichlet prior
(:func:`riskltl.vehicle.estimation.estimate_chain`). A zone with ``ego_regions`` gets one kernel per
ego region (``other`` and then its labels; the region of a step is that of the ego's cell at its
start). The result is a ``riskltl-calibration`` file (:func:`~riskltl.vehicle.estimation.calibration_document`):
the counts and per-row counts of every chain, the prior, and where they came from (scenario,
simulator, planner, seeds). A scenario's zone references it with ``chain = "<file>"``.

Calibration seeds must be disjoint from evaluation seeds (``riskltl evaluate`` uses 0–99): the
bundled ``highway_turn_calibration.json`` was counted on seeds 1000–1005 (the ego held at the
stop line) and 1030–1049 (highway-env's IDM driving the ego).

Examples
--------
>>> seeds = parse_seeds("1000-1049")
>>> seeds.start, seeds.stop
(1000, 1050)
"""

from __future__ import annotations

import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from riskltl.errors import ScenarioError

__all__ = ["calibrate", "parse_seeds", "record_sequences", "CalibrationResult"]


#: Who drives the ego in calibration episodes: the risk-aware planner, highway-env's IDM, or nobody
#: (``hold``: the ego stands where the scenario starts it, e.g. at the stop line with ``--set ego.start=...``).
PLANNERS = ("riskltl", "idm", "hold")


class _Hold:
    """A policy that always takes move 0 (``stay``): the calibration ego stands while the traffic is recorded."""

    status = "optimal"
    value = 0.0
    risk = 0.0

    def action(self, z: int, rng: Any = None) -> int:
        return 0


def _hold_solve(product: Any, initial: int | None = None, **_: Any) -> _Hold:
    return _Hold()


def _run_holding(built: Any, world: Any, seed: int) -> Any:
    """A closed loop in ``world`` whose ego holds still (the :class:`_Hold` policy)."""
    from riskltl.worlds.closed_loop import ClosedLoop

    loop = replace(built.loop, seed=int(seed))
    cl = ClosedLoop(built.semantic_map, built.grid, built.ego_mdp, world.users, built.goal, built.rules,
                    built.bicycle, [float(v) for v in built.x0], mpc=built.mpc, synthesis=built.synthesis,
                    loop=loop, footprint=built.footprint, solve_fn=_hold_solve, world=world)
    try:
        return cl.run()
    finally:
        world.close()


def parse_seeds(text: str) -> range:
    """``"A-B"`` (inclusive) or ``"A"`` → the seeds as a range; a :class:`ScenarioError` otherwise."""
    parts = str(text).strip().split("-")
    try:
        nums = [int(p) for p in parts]
    except ValueError:
        nums = []
    if len(nums) not in (1, 2) or any(n < 0 for n in nums) or (len(nums) == 2 and nums[1] < nums[0]):
        raise ScenarioError(f"seeds: expected A-B (0 <= A <= B) or A, got {text!r}")
    return range(nums[0], nums[-1] + 1)


def _prior_overrides(spec: Any) -> list[tuple[str, Any]]:
    """Overrides that drive every zone with its structural prior (no calibration file yet)."""
    out: list[tuple[str, Any]] = []
    for i, u in enumerate(spec.road_users):
        if getattr(u, "kind", None) == "zone":
            out += [(f"road_users.{i}.chain", "prior"), (f"road_users.{i}.ego_regions", [])]
    return out


def _recorded(spec: Any) -> list[tuple[int, str, list[str]]]:
    """``(index, name, ego_regions)`` of the road users whose chains are calibrated: zones and pedestrians."""
    return [(i, u.name, list(getattr(u, "ego_regions", []))) for i, u in enumerate(spec.road_users)
            if getattr(u, "kind", None) in ("zone", "pedestrian")]


def record_sequences(scenario: str, sim: str, seed: int, planner: str = "riskltl",
                     overrides: Sequence[Any] = (), prior: bool = False) -> dict[str, Any]:
    """One calibration episode: per recorded user its state sequences and the ego's cells.

    The trace holds the perceived state at every control step ``dt_s``; a chain step is one
    planning step ``step_s = m·dt_s``, so the episode gives ``m`` sequences sampled every planning
    step, one per phase offset ``k = 0 … m-1`` (the decisions are offset 0).

    Returns ``{"states": {name: [[int, ...] × m]}, "cells": [[int, ...] × m], "status": str}``.
    """
    from riskltl.experiments.episode import resolve_scenario
    from riskltl.experiments.scenario import Scenario

    path = resolve_scenario(scenario)
    sc = Scenario.load(path, overrides=tuple(overrides))
    if prior:
        sc = sc.with_overrides(_prior_overrides(sc.spec))
    built = sc.build()
    if planner not in PLANNERS or (planner == "idm" and sim != "highway"):
        raise ScenarioError(f"calibrate: planner must be one of {', '.join(PLANNERS)} (idm in highway-env only), "
                            f"got {planner!r} with sim {sim!r}")
    hold = _hold_solve if planner == "hold" else None
    if hold is not None and built.grid.move_names[0] != "stay":
        raise ScenarioError(f"calibrate --planner hold takes move 0, which must be 'stay'; the scenario's moves are "
                            f"{list(built.grid.move_names)}")
    if sim == "highway":
        from riskltl.worlds.highway import HighwayWorld, run_highway

        if hold is None:
            res, _ = run_highway(built, int(seed), planner)
        else:
            res = _run_holding(built, HighwayWorld(built), int(seed))
    elif sim == "builtin":
        res = built.simulate(loop=replace(built.loop, seed=int(seed)), solve_fn=hold)
    else:
        raise ScenarioError(f"calibrate: sim must be 'highway' or 'builtin', got {sim!r}")
    rows = list(res.trace)
    every = max(1, round(float(built.loop.decision_period_s) / float(built.bicycle.params.dt_s)))
    names = {u.name: (j, u.chain_data().state_names) for j, u in enumerate(built.users)}
    from riskltl.worlds.scene import _safe_name

    taken: set[str] = set()
    cols = [_safe_name(u.name, taken) for u in built.users]
    states: dict[str, list[int]] = {}
    for _, name, _ in _recorded(sc.spec):
        j, snames = names[name]
        index = {s: k for k, s in enumerate(snames)}
        seq = [index[str(r[f"{cols[j]}_state"])] for r in rows]
        states[name] = [seq[k::every] for k in range(every)]
    cells = [int(r["cell"]) for r in rows]
    return {"states": states, "cells": [cells[k::every] for k in range(every)], "status": res.status}


def _merged(chains: list[Any], path: str | os.PathLike[str], alpha: float) -> tuple[list[Any], list[dict[str, Any]]]:
    """``chains`` with the counts of the calibration file ``path`` added, and that file's provenance."""
    from riskltl.vehicle.estimation import EstimatedChain, load_chains

    old = load_chains(path)
    out = []
    for c in chains:
        o = old.get(c.name)
        if o is None or o.states != c.states or o.regions != c.regions:
            raise ScenarioError(f"calibrate --merge {path}: its chain {c.name!r} "
                                + ("is missing" if o is None else f"has states {list(o.states)} and regions "
                                   f"{list(o.regions)}, this calibration {list(c.states)} and {list(c.regions)}"))
        out.append(EstimatedChain(c.counts + o.counts, alpha=alpha, states=c.states, labels=c.labels,
                                  regions=c.regions, name=c.name))
    doc = json.loads(Path(path).read_text(encoding="utf-8"))
    about = {k: v for k, v in doc.items() if k not in ("chains", "format", "version")} if "chains" in doc else {}
    return out, [about]


class CalibrationResult(dict):
    """The written ``riskltl-calibration`` document (a dict) with the episodes' outcomes in ``statuses``."""

    statuses: dict[str, int]


def _regions_of(rho: np.ndarray, cells: Sequence[int]) -> np.ndarray:
    """The region of each recorded cell (an ego off the grid, cell -1, is in region 0)."""
    c = np.asarray(cells, dtype=np.int64)
    return np.where(c >= 0, rho[np.clip(c, 0, len(rho) - 1)], 0)


def _worker(args: tuple) -> dict[str, Any]:
    return record_sequences(*args)


def calibrate(scenario: str, sim: str, seeds: Sequence[int], out: str | os.PathLike[str], *, planner: str = "riskltl",
              overrides: Sequence[Any] = (), prior: bool = False, alpha: float = 0.5, jobs: int = 1,
              merge: str | os.PathLike[str] | None = None,
              progress: Callable[[str], None] | None = None) -> CalibrationResult:
    """Drive calibration episodes, count the recorded chains, write the calibration file.

    Parameters
    ----------
    scenario
        A bundled scenario name or a scenario file.
    sim
        ``"highway"`` (highway-env holds the truth) or ``"builtin"`` (our simulation).
    seeds
        The episodes' seeds (keep them disjoint from evaluation seeds 0–99).
    out
        The ``riskltl-calibration`` file written.
    planner
        Who drives the ego: ``riskltl`` (default), in highway-env ``idm``, or ``hold`` (nobody: the ego
        stands where the scenario starts it).
    overrides
        ``--set`` overrides of the scenario.
    prior
        Drive with the zones' structural priors (a scenario whose calibration file does not exist yet).
    alpha
        The Dirichlet prior per transition (> 0), stated in the file.
    jobs
        Worker processes.
    merge
        An earlier calibration file whose counts are added (the same chains, states and regions;
        e.g. episodes with another driver); its provenance is kept under ``merged``.
    progress
        Called with one line per finished episode.
    """
    from riskltl.experiments.episode import resolve_scenario
    from riskltl.experiments.scenario import Scenario
    from riskltl.experiments.scenario.build import ego_regions
    from riskltl.vehicle.estimation import calibration_document, estimate_chain

    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ScenarioError("calibrate: no seeds")
    sc = Scenario.load(resolve_scenario(scenario), overrides=tuple(overrides))
    recorded = _recorded(sc.spec)
    if not recorded:
        raise ScenarioError(f"calibrate: scenario {sc.name!r} has no zone or pedestrian road user to calibrate")
    probe = (sc.with_overrides(_prior_overrides(sc.spec)) if prior else sc).build()
    t0 = time.perf_counter()
    args = [(scenario, sim, s, planner, tuple(overrides), prior) for s in seeds]
    runs: list[dict[str, Any]] = []
    if jobs > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            for s, r in zip(seeds, pool.map(_worker, args)):
                runs.append(r)
                if progress:
                    progress(f"seed {s}: {r['status']}, {len(r['cells'][0])} decisions")
    else:
        for s, a in zip(seeds, args):
            runs.append(_worker(a))
            if progress:
                progress(f"seed {s}: {runs[-1]['status']}, {len(runs[-1]['cells'][0])} decisions")
    users = {u.name: u for u in probe.users}
    chains = []
    for _, name, labels in recorded:
        cd = users[name].chain_data()
        seqs = [q for r in runs for q in r["states"][name]]
        kw: dict[str, Any] = {}
        if labels:
            rho = ego_regions(probe.grid, probe.semantic_map, labels)
            kw = {"regions": [_regions_of(rho, c) for r in runs for c in r["cells"]],
                  "num_regions": len(labels) + 1, "region_names": ("other", *labels)}
        chains.append(estimate_chain(seqs, cd.num_states, alpha=alpha, states=cd.state_names,
                                     labels=cd.labels, name=name, **kw))
    merged: list[dict[str, Any]] = []
    if merge is not None:
        chains, merged = _merged(chains, merge, alpha)
    statuses: dict[str, int] = {}
    for r in runs:
        statuses[r["status"]] = statuses.get(r["status"], 0) + 1
    doc = calibration_document(chains, scenario=sc.name, sim=sim, planner=planner, seeds=[seeds[0], seeds[-1]],
                               episodes=len(seeds), prior_drive=bool(prior), overrides=[str(o) for o in overrides],
                               note="counts of the recorded chain states, sampled every planning step at every control-step offset; T = (n + alpha) / (n_row + "
                                    "alpha |S|) per ego region; row_counts = n_row (thin rows are close to uniform)",
                               **({"merged": merged} if merged else {}))
    for c, d in zip(chains, doc["chains"]):
        d["row_counts"] = {reg: c.row_counts[k].tolist() for k, reg in enumerate(c.regions)}
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    Path(out).write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    result = CalibrationResult(doc)
    result.statuses = statuses
    if progress:
        progress(f"{len(seeds)} episodes in {time.perf_counter() - t0:.0f} s ({statuses}); wrote {out}")
    return result
