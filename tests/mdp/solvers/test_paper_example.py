"""The paper's own 4×4 example (its public code, Miracle-qi/Risk_LTL_Planning), built with
riskltl's API: every method gives the same V and the least R among the optimal policies, and
``riskltl.solve`` with no method equals ``riskltl solve`` on the saved product.

The example, as that code sets it up (our own construction):

* a 4 × 4 grid of 5 m cells, the ego starting in cell (0, 0); nine moves ``(dx, dy) ∈ {-1, 0, 1}²``,
  each axis independently: a move of ±1 succeeds with probability 0.2, else the ego stays on that
  axis (the code's ``action_prob``); mass that would leave the map goes to an absorbing, unlabelled,
  cost-free ``off`` state (the code lets it vanish, which counts neither to V nor to R);
* labels: ``c`` (the intersection) on cells (2, 2), (3, 2), (2, 3); the target ``t`` on (3, 3); the
  oncoming car on (2, 1) (``v``, the code's ``v0``) sweeping (1, 1) and (2, 1) (``v_swept``, ``v1``);
* a traffic light ``g``/``r`` that keeps its phase with probability 0.8, red at the start;
* goal ``F t``; rules ``G(!g -> !c)`` costing 5 and the collision rule ``G !(v | v_swept)`` graded
  10 on the car's cell and 2 on the swept cell (the code's cost map ``{c: 5, v0: 10, v1: 2}``);
* γ = 0.9, and the code's improved LP ``r_s = 0.8, r_h = 5``; its objective weighs the goal twice
  against the slack, i.e. ``K = 0.5`` here.
"""

import json

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.optimize import linprog
from solver_cases import require

import riskltl
from riskltl.cli import cli
from riskltl.mdp.model_file import save_model

N = 4
MOVES = [(dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1)]
GAMMA = 0.9
PAPER_LP = {"r_s": 0.8, "r_h": 5.0, "K": 0.5}
CASES = [{"r_th": 0.1}, {"r_th": 1.0}, {"r_th": 100.0}, PAPER_LP, {"r_s": 0.05, "r_h": 0.2, "K": 2.0}]


def _axis(d, p_move=0.2):
    return {0: 1.0} if d == 0 else {d: p_move, 0: 1.0 - p_move}


def paper_product():
    off = N * N
    T = np.zeros((off + 1, len(MOVES), off + 1))
    for x in range(N):
        for y in range(N):
            for a, (dx, dy) in enumerate(MOVES):
                for ox, px in _axis(dx).items():
                    for oy, py in _axis(dy).items():
                        inside = 0 <= x + ox < N and 0 <= y + oy < N
                        T[x * N + y, a, (x + ox) * N + y + oy if inside else off] += px * py
    T[off, :, off] = 1.0
    labels = [set() for _ in range(off + 1)]
    for x, y in [(2, 2), (3, 2), (2, 3)]:
        labels[x * N + y].add("c")
    labels[3 * N + 3].add("t")
    labels[2 * N + 1] |= {"v", "v_swept"}
    labels[1 * N + 1].add("v_swept")
    ego = riskltl.MDP.from_tensor(T, labels=[sorted(s) for s in labels], initial=0)
    light = riskltl.MarkovChain([[0.8, 0.2], [0.2, 0.8]], labels=[["g"], ["r"]], initial=1, name="light")
    rules = [riskltl.Rule("G(!g -> !c)", 5.0, name="red light"),
             riskltl.Rule("G !(v | v_swept)", {"v": 10, "v_swept": 2}, name="collision")]
    return riskltl.build_product(riskltl.compose(ego, light), "F t", rules)


@pytest.fixture(scope="module")
def prod():
    return paper_product()


def _independent_lp(prod, kw):
    """The LP and its tie-break by scipy's linprog on a dense model written here: ``(J*, R)``."""
    n, A = prod.num_states, prod.num_actions
    T = prod.transitions.toarray().reshape(n, A, n)
    z, a = np.nonzero(prod.available)
    bal = np.zeros((n, z.size))
    bal[z, np.arange(z.size)] += 1.0
    bal -= GAMMA * T[z, a, :].T
    rhs = np.zeros(n)
    rhs[prod.initial] = 1.0
    V, R = prod.goal[z].astype(float), prod.cost[z]
    if "r_th" in kw:
        A_eq, obj, risk, ub, r_ub = bal, V, R, [(0, None)] * z.size, kw["r_th"]
        row = R
    else:  # β, then ξ ∈ [0, r_h − r_s]: R − ξ ≤ r_s
        A_eq = np.hstack([bal, np.zeros((n, 1))])
        obj, risk = np.append(V, -kw["K"]), np.append(R, 0.0)
        ub, r_ub, row = [(0, None)] * z.size + [(0, kw["r_h"] - kw["r_s"])], kw["r_s"], np.append(R, -1.0)
    first = linprog(-obj, A_ub=[row], b_ub=[r_ub], A_eq=A_eq, b_eq=rhs, bounds=ub)
    assert first.status == 0
    best = -first.fun
    second = linprog(risk, A_ub=[row, -obj], b_ub=[r_ub, -(best - 1e-10)], A_eq=A_eq, b_eq=rhs, bounds=ub)
    assert second.status == 0
    return best, second.fun


def _lexicographic(prod):
    """Max V, then the least R among the V-optimal policies, by value iteration (no LP)."""
    n, A = prod.num_states, prod.num_actions
    T = prod.transitions.toarray().reshape(n, A, n)
    avail = prod.available
    g, c = prod.goal.astype(float), prod.cost
    v = np.zeros(n)
    for _ in range(2000):
        v = g + GAMMA * np.where(avail, T @ v, -np.inf).max(axis=1)
    keep = avail & (g[:, None] + GAMMA * (T @ v) >= v[:, None] - 1e-10)
    r = np.zeros(n)
    for _ in range(2000):
        r = c + GAMMA * np.where(keep, T @ r, np.inf).min(axis=1)
    return v[prod.initial], r[prod.initial]


def test_the_example_is_the_papers(prod):
    assert prod.num_actions == 9
    assert prod.num_states * prod.num_actions < 2000  # fits gurobipy's size-limited licence
    assert prod.goal.any() and not prod.goal[prod.initial]
    # per-step costs: 10 on the car's cell, 2 on the swept cell, 5 in the intersection while red
    cell, light = prod.world.components(prod.world_state)
    for z in range(prod.num_states):
        e, red = int(cell[z]), int(light[z]) == 1
        expect = {2 * N + 1: 10.0, 1 * N + 1: 2.0}.get(e, 5.0 if red and e in (2 * N + 2, 3 * N + 2, 2 * N + 3) else 0.0)
        assert prod.cost[z] == expect, (z, e, red)


@pytest.fixture(scope="module")
def independent(prod):
    """The independent answers per case: ``{case: (J*, least R)}`` and the lexicographic optimum."""
    return {str(kw): _independent_lp(prod, kw) for kw in CASES}, _lexicographic(prod)


@pytest.mark.parametrize("method", ["fast", "highs", "gurobi"])
@pytest.mark.parametrize("kw", CASES, ids=[str(k) for k in CASES])
def test_every_method_gives_the_same_answer_with_the_least_risk(prod, independent, kw, method):
    require(method)
    soft = "r_s" in kw
    (best, least_r), (v_star, r_least) = independent[0][str(kw)], independent[1]
    res = riskltl.solve(prod, gamma=GAMMA, method=method, **kw)
    fast = riskltl.solve(prod, gamma=GAMMA, **kw)
    assert res.status == fast.status == "optimal" and res.method == method
    J = res.value - (kw["K"] * res.slack if soft else 0.0)
    assert J == pytest.approx(best, abs=1e-6)
    assert res.risk == pytest.approx(least_r, abs=1e-6)
    assert res.value == pytest.approx(fast.value, abs=1e-6) and res.risk == pytest.approx(fast.risk, abs=1e-6)
    ev = riskltl.evaluate_policy(prod, res.policy, GAMMA)
    assert abs(ev.value - res.value) <= 1e-12 and abs(ev.risk - res.risk) <= 1e-12
    if kw == {"r_th": 100.0}:  # not binding: the lexicographic optimum, computed without an LP
        assert res.value == pytest.approx(v_star, abs=1e-7)
        assert res.risk == pytest.approx(r_least, abs=1e-6) and res.risk < 100.0 - 1.0


@pytest.mark.parametrize("suffix", [".npz", ".json"])
def test_solve_without_method_equals_the_cli(prod, tmp_path, suffix):
    path = tmp_path / f"paper{suffix}"
    save_model(str(path), prod)
    for kw, args in (({"r_th": 1.0}, ["--r-th", "1.0"]),
                     (PAPER_LP, ["--r-soft", "0.8", "--r-hard", "5.0", "--K", "0.5"])):
        # a fresh product, solved cold as the CLI does: the module's product carries the vertices
        # of earlier tests, and where optimal policies tie (equal V and R everywhere) the one
        # policy iteration settles on depends on its warm start
        res = riskltl.solve(paper_product(), gamma=GAMMA, **kw)
        r = CliRunner().invoke(cli, ["solve", str(path), "--gamma", str(GAMMA), *args, "--json"])
        assert r.exit_code == 0, r.output
        d = json.loads(r.output)
        assert d["method"] == res.method == "fast" and d["status"] == res.status
        for key in ("value", "risk", "slack", "min_risk", "objective"):
            assert d[key] == pytest.approx(getattr(res, key), abs=1e-9), key
        mine = {(z, a): p for z, a, p in res.to_json()["policy"]}
        theirs = {(z, a): p for z, a, p in d["policy"]}
        assert mine.keys() == theirs.keys()
        assert all(abs(mine[k] - theirs[k]) <= 1e-9 for k in mine)
