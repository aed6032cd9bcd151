"""``riskltl bench``: speed of the exact fast path against the textbook LP and Storm.

Instances
---------
``paper-N``
    Grid × traffic light × automata at the paper's sizes (≈ 720, 1440, 2880 product states):
    the 9-move grid of :func:`riskltl.experiments.risk_landscape.grid_mdp` (intended move w.p. 0.8, else a
    neighbouring direction), a two-state light, goal ``F t`` (far column), rules
    ``G(!g -> !i)`` (severity 2: an intersection column while red) and ``G !o`` (severity 1:
    an obstacle).
``scale-N``
    The same plus an oncoming vehicle driving along the middle row (a forward-only chain of
    ``nv`` lane cells and ``gone``) and a collision rule graded by a field (severity 5 on the
    vehicle's cell, 1.5 next to it): ``N`` from 10³ to 10⁷ product states (``scale-10M`` is refused up
    front on a machine without the memory: see :func:`check_instance_memory`).
``strip-N``
    A long corridor: the paper family's model on a grid ``H`` cells long and 40 wide (goal at
    the far end, ``H`` steps from the start, the light's column half-way, the obstacle a quarter
    of the way), ``γ = 0.99`` so that the goal stays in reach (``0.99^H``): ``N ≈ 160 H`` from 10⁴
    to 10⁶ product states, one strongly connected component (no block structure to exploit).

Every instance runs in its own subprocess (so the peak RSS, ``VmHWM``, is per instance), in
this order: model and product build, cold fast solve (a new product each repeat), replans from
other initial states (successors along the closed loop, and random states), the all-initial
map (small instances), then the baselines on the same product in the same process: Storm's
multi-objective check (when ``stormpy`` is installed; discount encoded as a ``1 − γ`` stop
probability, precision 1e-6 absolute; above :data:`STORM_DRN_STATES` states the product reaches
Storm as a DRN file written by :func:`write_drn_fast` and parsed by Storm, so that 10⁶ states
are measured; its write and parse times are recorded, not counted) and the textbook LP in
HiGHS (``method="highs"``),
each only while it finishes within the time budget (the parent kills the child and records
``"timeout"`` otherwise; larger instances of a family are then skipped).

The threshold binds: ``r_th = ½ R₀(z₀)`` with ``R₀`` the risk of the unconstrained optimum.
"""

from __future__ import annotations

import gc
import json
import math
import os
import platform
import subprocess
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

__all__ = ["Instance", "instances", "run_instance", "run_suite", "format_table", "machine", "write_drn_fast",
           "storm_from_drn", "check_instance_memory"]

GAMMA = 0.8
STRIP_GAMMA = 0.99  # the strip family's discount: the goal, H steps away, stays in reach (0.99^H)
STORM_DRN_STATES = 20_000  # above this many states Storm reads the product from a DRN file


@dataclass(frozen=True)
class Instance:
    """One benchmark instance: a family and the parameters of its model."""

    name: str
    family: str
    nx: int
    ny: int
    nv: int = 0  # oncoming-vehicle lane cells (0: no vehicle)
    gamma: float = GAMMA  # discount factor of the instance

    def model(self) -> tuple[Any, str, list[Any]]:
        """``(composed world, goal formula, rules)``."""
        from riskltl.experiments.risk_landscape import grid_mdp
        from riskltl.mdp.model import MarkovChain, compose
        from riskltl.mdp.product import Rule

        nx, ny, nv = self.nx, self.ny, self.nv
        labels = {"t": (nx - 1, 0, nx - 1, ny - 1), "i": (nx // 2, 0, nx // 2, ny - 1),
                  "o": (max(1, nx // 4), 0, max(1, nx // 4), ny // 2)}
        ego = grid_mdp(nx, ny, labels, (0, ny - 1))
        light = MarkovChain([[0.75, 0.25], [1 / 6, 5 / 6]], labels=[["g"], []], name="light")
        rules = [Rule("G(!g -> !i)", 2.0, name="red light"), Rule("G !o", 1.0, name="obstacle")]
        if nv == 0:
            return compose(ego, light), "F t", rules
        P = np.zeros((nv + 1, nv + 1))
        for i in range(nv):
            P[i, i], P[i, i + 1] = 0.3, 0.7
        P[nv, nv] = 1.0
        car = MarkovChain(P, name="car")
        xs = np.round(np.linspace(nx - 1, 0, nv)).astype(np.int64)
        yc = ny // 2

        def collision(e: np.ndarray, light_state: np.ndarray, v: np.ndarray) -> np.ndarray:
            x, y = np.divmod(e, ny)
            on = v < nv
            d = np.maximum(np.abs(x - np.where(on, xs[np.minimum(v, nv - 1)], -10**6)), np.abs(y - yc))
            return np.where(d == 0, 1.0, np.where(d == 1, 0.3, 0.0))

        rules.append(Rule("G true", 5.0, name="collision", field=collision))
        return compose(ego, light, car), "F t", rules

    def sizes(self) -> tuple[int, int, int, int]:
        """``(states, actions, transitions, key space)`` of the product, in closed form, without
        building it (only the ego grid and the chains, a few thousand states, are made).

        Every composed state is reachable; it appears in the product once per automaton code
        it can carry: once in the goal column (``F t`` accepted), twice elsewhere (before and
        after the goal was reached). The automaton codes follow the successor, so a product row
        has as many entries as the composed row: the ego row's times each chain's.
        """
        from riskltl.mdp.product import _automata, _goal_monitor, _rule_monitor

        world, goal, rules = self.model()
        ego = world.ego
        A = ego.num_actions
        T = ego.transitions
        per_cell = np.diff(T.indptr).reshape(ego.num_states, A).sum(axis=1).astype(np.int64)
        copies = np.array([1 if "t" in lab else 2 for lab in ego.labels], dtype=np.int64)
        env_states, env_entries = 1, 1
        for c in world.chains:
            env_states *= c.num_states
            env_entries *= int(c.kernel.nnz)
        gdfa, rdfas, _ = _automata(world, goal, tuple(rules))
        ncode = _goal_monitor(gdfa).size
        for d in rdfas:
            ncode *= _rule_monitor(d, "per-step").size
        states = int(copies.sum()) * env_states
        return states, A, int((copies * per_cell).sum()) * env_entries, world.num_states * ncode

    def memory_estimate(self) -> Any:
        """:class:`~riskltl.mdp.solvers.fast.memory.MemoryEstimate` of building and solving this
        instance, from :meth:`sizes`."""
        from riskltl.mdp.solvers.fast.memory import estimate_memory

        n, a, nnz, keys = self.sizes()
        return estimate_memory(n, a, nnz, key_space=keys)


def instances(max_states: int | None = None) -> list[Instance]:
    """The suite: the paper's sizes, then the scaling family (approximate product sizes)."""
    out = [Instance("paper-720", "paper", 15, 12), Instance("paper-1440", "paper", 20, 18),
           Instance("paper-2880", "paper", 30, 24)]
    # scale: grid nx × 3nx/4, lane of nv = nx cells; about 3 nx³ product states
    for n in (10**3, 3 * 10**3, 10**4, 3 * 10**4, 10**5, 3 * 10**5, 10**6, 10**7):
        nx = max(4, round((n / 2.9) ** (1 / 3)))
        out.append(Instance(f"scale-{_short(n)}", "scale", nx, max(3, (3 * nx) // 4), nx))
    # strip: a long corridor (40 cells wide, H long, the goal at the far end) × the light, the
    # paper's rules: about 160 H product states, the goal H steps away (long horizon)
    for n in (10**4, 3 * 10**4, 10**5, 10**6):
        out.append(Instance(f"strip-{_short(n)}", "strip", max(4, round(n / 160)), 40, gamma=STRIP_GAMMA))
    if max_states is not None:
        out = [i for i in out if _nominal(i) <= max_states]
    return out


def _short(n: int) -> str:
    return f"{n // 10**6}M" if n >= 10**6 and n % 10**6 == 0 else f"{n // 1000}k"


def _nominal(inst: Instance) -> int:
    if inst.family == "paper":
        return int(inst.name.split("-")[1])
    s = inst.name.split("-")[1]
    return int(s[:-1]) * (10**6 if s.endswith("M") else 1000)


def _hwm_kb() -> int:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM"):
                    return int(line.split()[1])
    except OSError:
        pass
    import resource

    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)


def _timed(f: Callable[[], Any]) -> tuple[Any, float]:
    t0 = time.perf_counter()
    r = f()
    return r, time.perf_counter() - t0


def _emit(rec: dict[str, Any]) -> None:
    sys.stdout.write(json.dumps(rec) + "\n")
    sys.stdout.flush()


# ----------------------------------------------------------------------------- storm baseline
def storm_model(product: Any, gamma: float) -> Any:
    """The product as a Storm sparse MDP; discounting as a stop probability ``1 − γ``."""
    import scipy.sparse as sp
    import stormpy  # noqa: F401
    from stormpy.datastructures import SparseMatrixBuilder
    from stormpy.models import (
        SparseMdp,
        SparseModelComponents,
        SparseRewardModel,
        StateLabeling,
    )

    N = product.num_states
    avail = product.available
    rows = np.flatnonzero(avail.ravel())
    sub = product.transitions[rows]
    m = rows.size
    data = np.concatenate([gamma * sub.data, np.full(m, 1 - gamma), [1.0]])
    rr = np.concatenate([np.repeat(np.arange(m), np.diff(sub.indptr)), np.arange(m), [m]])
    cc = np.concatenate([sub.indices, np.full(m, N), [N]])
    M = sp.csr_array((data, (rr, cc)), shape=(m + 1, N + 1))
    M.sum_duplicates()
    C = M.tocoo()
    groups = np.concatenate([[0], np.cumsum(avail.sum(axis=1))]).astype(np.int64)
    b = SparseMatrixBuilder(rows=m + 1, columns=N + 1, entries=M.nnz, has_custom_row_grouping=True, row_groups=N + 1)
    b.add_next_values(C.row.tolist(), C.col.tolist(), C.data.tolist(), groups.tolist())
    labeling = StateLabeling(N + 1)
    labeling.add_label("init")
    labeling.add_label_to_state("init", int(product.initial))
    rew = {"goal": SparseRewardModel(optional_state_reward_vector=np.append(product.goal.astype(float), 0.0).tolist()),
           "risk": SparseRewardModel(optional_state_reward_vector=np.append(product.cost, 0.0).tolist())}
    return SparseMdp(SparseModelComponents(transition_matrix=b.build(), state_labeling=labeling, reward_models=rew))


def _ndigits(x: np.ndarray) -> np.ndarray:
    """Decimal digits of non-negative integers."""
    d = np.ones(x.shape, dtype=np.int64)
    t = x.astype(np.int64)
    while True:
        t = t // 10
        m = t > 0
        if not m.any():
            return d
        d += m


def _put_int(buf: np.ndarray, off: np.ndarray, x: np.ndarray, nd: np.ndarray) -> None:
    """Write the decimal digits of ``x`` (``nd`` of them) into ``buf`` at ``off``."""
    t = x.astype(np.int64)
    for k in range(int(nd.max()) if nd.size else 0):
        m = k < nd
        buf[(off + nd - 1 - k)[m]] = (t[m] % 10 + 48).astype(np.uint8)
        t = t // 10


def _text_table(values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(bytes, lengths, index)``: the distinct values of ``values`` as text (shortest round
    trip), one row each, and each value's row."""
    from riskltl.mdp.interchange.common import format_number

    u, inv = np.unique(values, return_inverse=True)
    texts = [format_number(x).encode() for x in u.tolist()]
    lens = np.array([len(t) for t in texts], dtype=np.int64)
    tab = np.zeros((len(texts), int(lens.max()) if texts else 1), dtype=np.uint8)
    for i, t in enumerate(texts):
        tab[i, :len(t)] = np.frombuffer(t, dtype=np.uint8)
    return tab, lens, inv.ravel()


def _put_text(buf: np.ndarray, off: np.ndarray, tab: np.ndarray, lens: np.ndarray, idx: np.ndarray) -> None:
    """Write row ``idx[i]`` of ``tab`` (its first ``lens[idx[i]]`` bytes) at ``off[i]``."""
    ln = lens[idx]
    tot = int(ln.sum())
    within = np.arange(tot, dtype=np.int64) - np.repeat(np.cumsum(ln) - ln, ln)
    buf[np.repeat(off, ln) + within] = tab.ravel()[np.repeat(idx * tab.shape[1], ln) + within]


def _put_const(buf: np.ndarray, off: np.ndarray, text: bytes) -> None:
    for j, b in enumerate(text):
        buf[off + j] = b


def write_drn_fast(path: str, product: Any, gamma: float, chunk_states: int = 50_000) -> None:
    """The product as Storm's DRN (discounting as stopping, rewards ``goal`` and ``risk``, label
    ``init``), written by whole-array byte arithmetic: the same model as
    :func:`riskltl.mdp.interchange.write_drn` (without its comments and rule labels), in chunks of
    states and without a Python object per transition, so that 10⁶-state products can be fed."""
    from riskltl.mdp.interchange import encode

    ex = encode(product, gamma)
    n, C = ex.num_states, ex.num_choices
    cptr = ex.choice_ptr()
    first = np.searchsorted(ex.choice_state, np.arange(n + 1))
    ptab, plen, pidx = _text_table(ex.tr_prob)
    rtab, rlen, ridx = _text_table(ex.rewards["risk"])
    gtab, glen, gidx = _text_table(ex.rewards["goal"])
    init = np.zeros(n, dtype=bool)
    if ex.initial is not None:
        init[ex.initial] = True
    head = ["@type: MDP", "@value_type: double", "@parameters", "", "@reward_models", "goal risk",
            "@nr_states", str(n), "@nr_choices", str(C), "@model"]
    with open(path, "wb") as f:
        f.write(("\n".join(head) + "\n").encode())
        for s0 in range(0, n, chunk_states):
            s1 = min(n, s0 + chunk_states)
            f.write(_drn_chunk(ex, s0, s1, first, cptr, init, (ptab, plen, pidx), (rtab, rlen, ridx),
                               (gtab, glen, gidx)).tobytes())


def _drn_chunk(ex: Any, s0: int, s1: int, first: np.ndarray, cptr: np.ndarray, init: np.ndarray,
               ptxt: tuple, rtxt: tuple, gtxt: tuple) -> np.ndarray:
    """The DRN text of states ``s0 … s1 − 1`` as bytes (offsets computed in file order)."""
    st = np.arange(s0, s1)
    c0, c1 = int(first[s0]), int(first[s1])
    ch = np.arange(c0, c1)
    t0, t1 = int(cptr[c0]), int(cptr[c1])
    tr = np.arange(t0, t1)
    # line lengths: "state S [g, r]( init)\n", "\taction A\n", "\t\tT : P\n"
    nds = _ndigits(st)
    ls = 6 + nds + 2 + gtxt[1][gtxt[2][st]] + 2 + rtxt[1][rtxt[2][st]] + 1 + 5 * init[st] + 1
    nda = _ndigits(ex.choice_action[ch])
    la = 8 + nda + 1
    ndt = _ndigits(ex.tr_target[tr])
    lt = 2 + ndt + 3 + ptxt[1][ptxt[2][tr]] + 1
    # each choice's block: its action line and transitions; each state's: its line and choices
    cum_t = np.concatenate([[0], np.cumsum(lt)])
    bc = la + cum_t[cptr[ch + 1] - t0] - cum_t[cptr[ch] - t0]
    cum_c = np.concatenate([[0], np.cumsum(bc)])
    cs = ex.choice_state[ch] - s0
    ls_incl = np.cumsum(ls)
    ls_excl = ls_incl - ls
    s_off = ls_excl + cum_c[first[st] - c0]
    c_off = ls_incl[cs] + cum_c[ch - c0]
    tc = ex.tr_choice[tr]
    t_off = c_off[tc - c0] + la[tc - c0] + cum_t[tr - t0] - cum_t[cptr[tc] - t0]
    buf = np.zeros(int(ls.sum() + bc.sum()), dtype=np.uint8)
    _put_const(buf, s_off, b"state ")
    _put_int(buf, s_off + 6, st, nds)
    o = s_off + 6 + nds
    _put_const(buf, o, b" [")
    _put_text(buf, o + 2, *gtxt[:2], gtxt[2][st])
    o = o + 2 + gtxt[1][gtxt[2][st]]
    _put_const(buf, o, b", ")
    _put_text(buf, o + 2, *rtxt[:2], rtxt[2][st])
    o = o + 2 + rtxt[1][rtxt[2][st]]
    _put_const(buf, o, b"]")
    _put_const(buf, o[init[st]] + 1, b" init")
    buf[s_off + ls - 1] = 10
    _put_const(buf, c_off, b"\taction ")
    _put_int(buf, c_off + 8, ex.choice_action[ch], nda)
    buf[c_off + la - 1] = 10
    _put_const(buf, t_off, b"\t\t")
    _put_int(buf, t_off + 2, ex.tr_target[tr], ndt)
    _put_const(buf, t_off + 2 + ndt, b" : ")
    _put_text(buf, t_off + 5 + ndt, *ptxt[:2], ptxt[2][tr])
    buf[t_off + lt - 1] = 10
    return buf


def storm_from_drn(product: Any, gamma: float, folder: str) -> tuple[Any, float, float]:
    """``(Storm model, DRN write [s], Storm's DRN parse and build [s])``."""
    import stormpy

    path = os.path.join(folder, "product.drn")
    _, w = _timed(lambda: write_drn_fast(path, product, gamma))
    model, b = _timed(lambda: stormpy.build_model_from_drn(path))
    os.remove(path)
    return model, w, b


def storm_check(mdp: Any, r_th: float, precision: float = 1e-6) -> float:
    """``max V s.t. R ≤ r_th`` from the initial state by Storm's multi-objective engine."""
    import stormpy
    import stormpy.environments as E

    env = stormpy.Environment()
    mo = env.modelchecker().multi()
    mo.method = E.MultiObjectiveMethod.PCAA
    mo.precision = stormpy.Rational(precision)
    prop = stormpy.parse_properties(f'multi(R{{"goal"}}max=? [C], R{{"risk"}}<={r_th!r} [C])')[0]
    res = stormpy.model_checking(mdp, prop, environment=env)
    i0 = mdp.initial_states[0]
    if hasattr(res, "at"):
        return float(res.at(i0))
    return float(res.get_value(i0)) if hasattr(res, "get_value") else float(res[i0])


def _have_storm() -> bool:
    try:
        import stormpy  # noqa: F401
    except Exception:
        return False
    return True


# ----------------------------------------------------------------------------- one instance
def check_instance_memory(inst: Instance, limit_bytes: float | None = None) -> Any:
    """The instance's :class:`~riskltl.mdp.solvers.fast.memory.MemoryEstimate`, after checking it
    against ``limit_bytes`` (default: the memory available now) before anything is built.

    Raises
    ------
    riskltl.mdp.solvers.fast.memory.MemoryLimitError
        (a :class:`riskltl.errors.SolverError`) when the estimated peak exceeds the limit; the
        message names the instance, its sizes, the estimate and the limit.
    """
    from riskltl.mdp.solvers.fast.memory import check_memory

    est = inst.memory_estimate()
    check_memory(f"bench instance {inst.name!r}", est.peak_bytes, limit_bytes,
                 f"{est.states:,} product states, {est.transitions:,} transition entries; "
                 f"build peak {est.build_bytes / 2**30:.1f} GiB, product {est.product_bytes / 2**30:.1f} GiB "
                 f"+ fast solver {est.solve_bytes / 2**30:.1f} GiB")
    return est


def run_instance(inst: Instance, repeat: int = 3, replans: int = 100, all_initial: bool | None = None,
                 storm: bool = True, highs: bool = True, emit: Callable[[dict[str, Any]], None] = _emit,
                 memory_limit: float | None = None) -> None:
    """Measure one instance in this process; ``emit`` gets one record per phase. The memory
    estimate is checked first (:func:`check_instance_memory`, limit ``memory_limit`` bytes)."""
    from riskltl.mdp.solvers.fast import fast_solver, solve_all_initial

    est = check_instance_memory(inst, memory_limit)
    g = inst.gamma
    rec: dict[str, Any] = {"instance": inst.name, "family": inst.family, "phase": "fast", "gamma": g,
                           "grid": [inst.nx, inst.ny], "vehicle_cells": inst.nv,
                           "memory_estimate_mb": est.peak_bytes / 2**20}
    (world, goal, rules), model_s = _timed(inst.model)
    rec["model_s"] = model_s
    prod, res, r_th = _cold(inst, world, goal, rules, repeat, rec)
    s = fast_solver(prod, g)
    rec.update({"vertices": len(s.vertices), "evaluations": s.evaluations})
    if prod.num_states > 200_000:  # a replan there may need new vertices (seconds each)
        replans = min(replans, 3)
    rec.update(_replans(prod, res, r_th, g, replans))
    # the improved LP on fresh products, cold: binding (r_s = ¼ R₀, r_h = ¾ R₀, K = 1) and the
    # paper's defaults (r_s = 1, r_h = 2, K = 1)
    if prod.num_states <= 120_000:
        for key, kw in (("improved_lp", {"r_s": 0.5 * r_th, "r_h": 1.5 * r_th, "K": 1.0}),
                        ("paper_defaults", {"r_s": 1.0, "r_h": 2.0, "K": 1.0})):
            rec.update(_improved(key, world, goal, rules, g, kw, repeat if prod.num_states <= 30_000 else 1))
    if all_initial is None:
        all_initial = prod.num_states <= 30_000 and inst.family != "strip"
    if all_initial:
        m = solve_all_initial(prod, g, r_th=r_th)
        rec.update({"all_initial_s": m.total_s, "all_initial_per_state_s": m.per_state_s,
                    "all_initial_vertices": m.vertices,
                    "all_initial_max_gap": float(np.nanmax(m.gap)) if np.isfinite(m.gap).any() else None})
    rec["peak_rss_mb"] = _hwm_kb() / 1024
    emit(rec)
    _baselines(inst, prod, res, r_th, storm, highs, emit)


def _cold(inst: Instance, world: Any, goal: Any, rules: Any, repeat: int,
          rec: dict[str, Any]) -> tuple[Any, Any, float]:
    """Build and solve cold ``repeat`` times (a new product each time); medians into ``rec``."""
    from riskltl.mdp.product import build_product
    from riskltl.mdp.solvers.fast import fast_solver
    from riskltl.mdp.solvers.synthesis import solve

    g = inst.gamma
    prod, _ = _timed(lambda: build_product(world, goal, rules))
    # the binding threshold: half the risk of the unconstrained optimum
    r_th = 0.5 * float(fast_solver(prod, g).vertex(0.0).risks[prod.initial])
    prod = None  # free the probe's product and solver before the measured builds
    gc.collect()
    builds, colds, res = [], [], None
    for k in range(max(1, repeat)):
        prod = res = None
        gc.collect()
        prod, b = _timed(lambda: build_product(world, goal, rules))
        res, c = _timed(lambda: solve(prod, gamma=g, r_th=r_th, method="fast"))
        builds.append(b)
        colds.append(c)
        if prod.num_states > 200_000:
            break
    assert prod is not None and res is not None
    rec.update({
        "states": prod.num_states, "actions": prod.num_actions, "transitions_nnz": int(prod.transitions.nnz),
        "r_th": r_th, "build_s": float(np.median(builds)), "cold_s": float(np.median(colds)),
        "cold_min_s": float(np.min(colds)), "value": res.value, "risk": res.risk, "gap": res.gap,
        "multiplier": res.multiplier, "status": res.status, "repeats": len(colds),
    })
    rec["build_plus_cold_s"] = rec["build_s"] + rec["cold_s"]
    return prod, res, r_th


def _replans(prod: Any, res: Any, r_th: float, g: float, replans: int) -> dict[str, Any]:
    """Replans along the closed loop (successors under the returned policy), then from random
    states, the same again (cached), and with the whole ``(N, A)`` matrices."""
    from riskltl.mdp.solvers.synthesis import solve

    rng = np.random.default_rng(0)
    T, A = prod.transitions, prod.num_actions
    z = prod.initial
    loop_t, rand_t, cached_t, full_t = [], [], [], []

    def decide(zz: int) -> Any:
        """A replan as the controller uses it: V, R and the action to take now."""
        r = solve(prod, gamma=g, r_th=r_th, initial=zz, method="fast")
        r.action(zz)
        return r

    cur = res
    for _ in range(replans):
        a = cur.action(z, rng)
        row = T[[z * A + a]]
        z = int(rng.choice(row.indices, p=row.data / row.data.sum()))
        if prod.goal[z]:  # reached: the next episode starts again
            z = prod.initial
        cur, t = _timed(lambda: decide(z))
        loop_t.append(t)
    zs = rng.integers(prod.num_states, size=max(1, replans // 4)).tolist()
    for zz in zs:
        rand_t.append(_timed(lambda: decide(zz))[1])
    for zz in zs:
        cached_t.append(_timed(lambda: decide(zz))[1])
    for zz in zs:
        full_t.append(_timed(lambda: decide(zz).occupation)[1])
    return {"replan_loop_median_s": float(np.median(loop_t)), "replan_loop_max_s": float(np.max(loop_t)),
            "replan_loop_p95_s": float(np.percentile(loop_t, 95)), "replans": len(loop_t),
            "replan_random_median_s": float(np.median(rand_t)), "replan_random_max_s": float(np.max(rand_t)),
            "replan_cached_median_s": float(np.median(cached_t)), "replan_full_median_s": float(np.median(full_t))}


def _improved(key: str, world: Any, goal: Any, rules: Any, g: float, kw: dict[str, float],
              repeat: int) -> dict[str, Any]:
    """The improved LP with ``kw``, cold on fresh products (median of ``repeat``)."""
    from riskltl.mdp.product import build_product
    from riskltl.mdp.solvers.synthesis import solve

    ts, bs, gap = [], [], math.nan
    for _ in range(max(1, repeat)):
        gc.collect()
        p2, b2 = _timed(lambda: build_product(world, goal, rules))
        r2, t2 = _timed(lambda: solve(p2, gamma=g, method="fast", **kw))
        ts.append(t2)
        bs.append(b2)
        gap = r2.gap
        p2 = r2 = None  # free them before the next build
    return {f"{key}_s": float(np.median(ts)), f"{key}_build_plus_cold_s": float(np.median(bs) + np.median(ts)),
            f"{key}_gap": gap}


def _baselines(inst: Instance, prod: Any, res: Any, r_th: float, storm: bool, highs: bool,
               emit: Callable[[dict[str, Any]], None]) -> None:
    """Storm's multi-objective check (the product fed as DRN above :data:`STORM_DRN_STATES`
    states, else through stormpy's matrix builder), then the textbook LP in HiGHS."""
    import tempfile

    from riskltl.mdp.solvers.synthesis import solve

    g = inst.gamma
    if storm and _have_storm():
        try:
            with tempfile.TemporaryDirectory(prefix="riskltl-bench-") as folder:
                if prod.num_states > STORM_DRN_STATES:
                    mdp, w, sb = storm_from_drn(prod, g, folder)
                    feed = {"storm_feed": "drn", "storm_drn_write_s": w}
                else:
                    mdp, sb = _timed(lambda: storm_model(prod, g))
                    feed = {"storm_feed": "matrix builder"}
                v, sc = _timed(lambda: storm_check(mdp, r_th))
            emit({"instance": inst.name, "phase": "storm", "storm_build_s": sb, "storm_s": sc, "storm_value": v,
                  "storm_abs_diff": abs(v - res.value), "peak_rss_mb": _hwm_kb() / 1024, **feed})
            del mdp
        except Exception as exc:  # report, keep going
            emit({"instance": inst.name, "phase": "storm", "storm_error": f"{type(exc).__name__}: {exc}"[:300]})
    if highs:
        ref, hs = _timed(lambda: solve(prod, gamma=g, r_th=r_th, method="highs"))
        emit({"instance": inst.name, "phase": "highs", "highs_s": hs, "highs_value": ref.value,
              "highs_risk": ref.risk, "highs_abs_diff": abs(ref.value - res.value), "highs_status": ref.status,
              "peak_rss_mb": _hwm_kb() / 1024})


# ----------------------------------------------------------------------------- the suite
def machine() -> dict[str, Any]:
    """A short description of this machine."""
    info: dict[str, Any] = {"python": platform.python_version(), "platform": platform.platform(),
                            "nproc": os.cpu_count()}
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    info["cpu"] = line.split(":", 1)[1].strip()
                    break
        with open("/proc/meminfo") as f:
            info["mem_total_gb"] = round(int(f.readline().split()[1]) / 2**20, 1)
    except OSError:
        pass
    try:
        import highspy  # noqa: F401
        import scipy

        info["numpy"] = np.__version__
        info["scipy"] = scipy.__version__
    except Exception:
        pass
    try:
        import stormpy

        info["stormpy"] = stormpy.__version__
    except Exception:
        info["stormpy"] = None
    return info


def run_suite(max_states: int | None = None, highs_budget_s: float = 60.0, storm_budget_s: float = 60.0,
              instance_budget_s: float = 600.0, storm: bool = True, highs: bool = True, repeat: int = 3,
              replans: int = 100, names: tuple[str, ...] = (), progress: Callable[[str], None] | None = None,
              memory_limit: float | None = None) -> dict[str, Any]:
    """Run the suite, one subprocess per instance; returns ``{"machine": …, "results": [...]}``.

    An instance whose estimated peak memory exceeds ``memory_limit`` bytes (default: the memory
    available when it is reached) is not started: its record carries ``"refused"`` (the
    message), ``memory_estimate_mb`` and ``memory_limit_mb``.
    """
    from riskltl.mdp.solvers.fast.memory import MemoryLimitError, available_memory

    results = []
    skip_highs_from: dict[str, bool] = {}
    skip_storm_from: dict[str, bool] = {}
    for inst in instances(max_states):
        if names and inst.name not in names and inst.family not in names:
            continue
        do_highs = highs and not skip_highs_from.get(inst.family, False)
        do_storm = storm and not skip_storm_from.get(inst.family, False)
        limit = float(memory_limit) if memory_limit is not None else float(available_memory())
        try:
            check_instance_memory(inst, limit)
        except MemoryLimitError as exc:
            results.append({"instance": inst.name, "family": inst.family, "refused": str(exc),
                            "memory_estimate_mb": exc.estimate_bytes / 2**20, "memory_limit_mb": limit / 2**20})
            if progress is not None:
                progress(format_row(results[-1]))
            continue
        rec = _run_child(inst, do_highs, do_storm, highs_budget_s, storm_budget_s, instance_budget_s, repeat, replans,
                         limit)
        if rec.get("highs") == "timeout":
            skip_highs_from[inst.family] = True
        if rec.get("storm") == "timeout":
            skip_storm_from[inst.family] = True
        if not do_highs and highs:
            rec["highs"] = "skipped (a smaller instance exceeded the budget)"
        if not do_storm and storm:
            rec.setdefault("storm", "skipped (a smaller instance exceeded the budget)")
        results.append(rec)
        if progress is not None:
            progress(format_row(rec))
    return {"machine": machine(), "gamma": GAMMA, "highs_budget_s": highs_budget_s,
            "storm_budget_s": storm_budget_s, "results": results}


def _run_child(inst: Instance, highs: bool, storm: bool, highs_budget: float, storm_budget: float,
               budget: float, repeat: int, replans: int, memory_limit: float) -> dict[str, Any]:
    args = [sys.executable, "-m", "riskltl.experiments.benchmark", "--one", inst.name, "--repeat", str(repeat),
            "--replans", str(replans), "--memory-limit", repr(float(memory_limit))]
    if not highs:
        args.append("--no-highs")
    if not storm:
        args.append("--no-storm")
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    rec: dict[str, Any] = {"instance": inst.name, "family": inst.family}
    phase_deadline = time.monotonic() + budget
    expecting = "fast"
    import selectors

    sel = selectors.DefaultSelector()
    assert proc.stdout is not None
    sel.register(proc.stdout, selectors.EVENT_READ)
    buf = ""
    while True:
        left = phase_deadline - time.monotonic()
        if left <= 0:
            proc.kill()
            rec[expecting] = "timeout"
            break
        ev = sel.select(timeout=min(left, 1.0))
        if not ev:
            if proc.poll() is not None:
                break
            continue
        chunk = proc.stdout.readline()
        if chunk == "":
            if proc.poll() is not None:
                break
            continue
        buf = chunk.strip()
        if not buf.startswith("{"):
            continue
        r = json.loads(buf)
        ph = r.pop("phase")
        if ph == "fast":
            rec.update(r)
            expecting = "storm" if storm and _have_storm() else "highs"
            phase_deadline = time.monotonic() + (storm_budget if expecting == "storm" else highs_budget)
        elif ph == "storm":
            r["peak_rss_mb_after_baselines"] = r.pop("peak_rss_mb", None)
            rec.update(r)
            expecting = "highs"
            phase_deadline = time.monotonic() + highs_budget
        elif ph == "highs":
            r["peak_rss_mb_after_baselines"] = r.pop("peak_rss_mb", None)
            rec.update(r)
            expecting = "done"
    proc.wait()
    err = proc.stderr.read() if proc.stderr is not None else ""
    if "states" not in rec:
        rec["error"] = (err or "no output")[-2000:]
    if not highs:
        rec.setdefault("highs", "off")
    return rec


def _ms(x: Any) -> str:
    return "—" if not isinstance(x, (int, float)) or x is None or math.isnan(x) else f"{1e3 * x:.1f}"


def format_row(r: dict[str, Any]) -> str:
    if "refused" in r:
        return f"{r['instance']:<11} REFUSED {r['refused']}"
    if "states" not in r:
        return f"{r['instance']:<11} ERROR {r.get('error', '')[:200]}"
    hs = r.get("highs_s")
    st = r.get("storm_s")
    ratio_h = f"{hs / r['cold_s']:.0f}x" if isinstance(hs, float) else str(r.get("highs", "—"))[:8]
    ratio_s = f"{st / r['cold_s']:.1f}x" if isinstance(st, float) else str(r.get("storm", r.get("storm_error", "—")))[:8]
    return (f"{r['instance']:<11} {r['states']:>9} {r['transitions_nnz']:>10} {_ms(r['build_s']):>9} {_ms(r['cold_s']):>9} "
            f"{_ms(r.get('improved_lp_s')):>8} {_ms(r['replan_loop_median_s']):>8} {_ms(r['replan_loop_max_s']):>8} "
            f"{r['peak_rss_mb']:>7.0f} {_ms(hs):>9} {ratio_h:>8} {_ms(st):>9} {ratio_s:>8} {r['gap']:.1e}")


def format_table(out: dict[str, Any]) -> str:
    m = out["machine"]
    lines = [f"machine: {m.get('cpu', '?')}, {m.get('nproc')} cores, {m.get('mem_total_gb')} GB; python {m['python']}, "
             f"scipy {m.get('scipy')}, stormpy {m.get('stormpy')}; gamma = {out['gamma']} (strip: {STRIP_GAMMA})",
             f"{'instance':<11} {'states':>9} {'nnz(T)':>10} {'build ms':>9} {'cold ms':>9} {'ILP ms':>8} {'loop ms':>8} "
             f"{'loop max':>8} {'RSS MB':>7} {'HiGHS ms':>9} {'vs HiGHS':>8} {'Storm ms':>9} {'vs Storm':>8} gap"]
    lines += [format_row(r) for r in out["results"]]
    lines.append("cold = fast LP solve on a fresh product (median of repeats); ILP = the improved LP at binding "
                 "thresholds, cold; loop = median / max replan from a successor along the closed loop; "
                 "vs = baseline time / cold time; RSS = peak of the instance's process")
    return "\n".join(lines)


def _main(argv: list[str]) -> None:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m riskltl.experiments.benchmark")
    ap.add_argument("--one", required=True)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--replans", type=int, default=100)
    ap.add_argument("--no-highs", action="store_true")
    ap.add_argument("--no-storm", action="store_true")
    ap.add_argument("--memory-limit", type=float, default=None, help="bytes (default: the memory available)")
    a = ap.parse_args(argv)
    inst = {i.name: i for i in instances()}[a.one]
    run_instance(inst, repeat=a.repeat, replans=a.replans, storm=not a.no_storm, highs=not a.no_highs,
                 memory_limit=a.memory_limit)


if __name__ == "__main__":  # pragma: no cover
    _main(sys.argv[1:])
