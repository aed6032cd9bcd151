"""Ties on the LP paths (HiGHS, Gurobi) are broken as on the exact fast path: the least R among the
optimal policies, and the reported V and R are those of the returned policy."""

import functools
import sys
from pathlib import Path

import numpy as np
import pytest
from solver_cases import LP_METHODS, least_risk_at, require

sys.path.insert(0, str(Path(__file__).parent / "fast"))
from fast_cases import grid_product, random_explicit, random_world_product, thresholds  # noqa: E402

from reference import brute_force_cmdp, deterministic_policies  # noqa: E402
from riskltl.mdp.solvers import gurobi, lp  # noqa: E402
from riskltl.mdp.solvers.evaluation import evaluate_policy  # noqa: E402
from riskltl.mdp.solvers.synthesis import solve  # noqa: E402

TOL_V = 1e-6  # V against the fast path
TOL_R = 1e-6  # R against the least risk among optimal policies (the second solve holds J within 1e-10)


def _same_as_fast(prod, gamma, z0, kw, method):
    fast = solve(prod, gamma=gamma, initial=z0, method="fast", **kw)
    got = solve(prod, gamma=gamma, initial=z0, method=method, **kw)
    assert got.method == method and got.status == fast.status, (kw, got.status, fast.status)
    K = kw.get("K", 1.0) if "r_s" in kw else 0.0
    assert got.value - K * got.slack == pytest.approx(fast.value - K * fast.slack, abs=TOL_V)
    assert got.value == pytest.approx(fast.value, abs=TOL_V)
    assert got.risk == pytest.approx(fast.risk, abs=TOL_R)
    # both are exact least risks; policies whose R differs by less than the switching
    # tolerance (1e-12 of the risk scale) tie, and either may be returned
    assert got.min_risk == pytest.approx(fast.min_risk, abs=1e-10)
    if "r_s" in kw:
        assert got.slack == max(0.0, got.risk - kw["r_s"]) or got.status == "infeasible"
    ev = evaluate_policy(prod, got.policy, gamma, initial=z0)
    assert abs(got.value - ev.value) <= 1e-12 and abs(got.risk - ev.risk) <= 1e-12
    return got, fast


def test_least_risk_at_is_the_lower_hull():
    rng = np.random.default_rng(0)
    pts = [tuple(p) for p in rng.random((40, 2))]
    for value in np.linspace(0.05, 0.95, 7):
        brute = min(r2 + (value - v2) / (v1 - v2) * (r1 - r2)
                    for (v1, r1) in pts for (v2, r2) in pts if v2 < value < v1)
        assert least_risk_at(pts, value) == pytest.approx(brute, abs=1e-12)


@pytest.mark.parametrize("method", LP_METHODS)
@pytest.mark.parametrize("seed", range(6))
def test_random_explicit_brute_force_least_risk(seed, method):
    """Tiny random products: V is the brute-force optimum, R the least R among optimal policies."""
    require(method)
    rng = np.random.default_rng(700 + seed)
    prod = random_explicit(rng, 6, 2, p_goal=0.3)
    gamma = 0.8
    n = prod.num_states
    T = prod.transitions.toarray().reshape(n, prod.num_actions, n)
    evals = []
    for d in deterministic_policies(prod.available):
        P = T[np.arange(n), np.array(d)]
        sol = np.linalg.solve(np.eye(n) - gamma * P, np.column_stack([prod.goal.astype(float), prod.cost]))
        evals.append((sol[prod.initial, 0], sol[prod.initial, 1]))
    rmin, rmax = min(r for _, r in evals), max(r for _, r in evals)
    for r in list(np.linspace(rmin, rmax, 4)) + [rmax + 1.0]:
        best = brute_force_cmdp(evals, float(r))
        got, fast = _same_as_fast(prod, gamma, prod.initial, {"r_th": float(r)}, method)
        assert got.value == pytest.approx(best, abs=1e-7)
        assert got.risk == pytest.approx(least_risk_at(evals, best), abs=1e-7)
        assert fast.risk == pytest.approx(least_risk_at(evals, best), abs=1e-9)


@pytest.mark.parametrize("method", LP_METHODS)
@pytest.mark.parametrize("seed", range(4))
def test_random_products_equal_fast(seed, method):
    require(method)
    rng = np.random.default_rng(800 + seed)
    prods = [random_explicit(rng, int(rng.integers(8, 30)), int(rng.integers(2, 5))), random_world_product(rng)]
    for prod in prods:
        for gamma in (0.5, 0.8, 0.99):
            z0 = prod.initial
            for r in thresholds(prod, gamma, z0):
                _same_as_fast(prod, gamma, z0, {"r_th": r}, method)
                _same_as_fast(prod, gamma, z0, {"r_s": r, "r_h": r + 0.3, "K": 0.5}, method)


@pytest.mark.parametrize("method", LP_METHODS)
@pytest.mark.parametrize("gamma", [0.8, 0.9])
def test_grid_equals_fast(gamma, method):
    require(method)
    prod = grid_product(6, 4)
    assert prod.num_states * prod.num_actions < 2000  # within gurobipy's size-limited licence
    for z0 in (prod.initial, prod.num_states // 2):
        for kw in ({"r_th": 0.05}, {"r_th": 1.0}, {"r_th": 1e3}, {"r_s": 0.2, "r_h": 3.0, "K": 1.0},
                   {"r_s": 0.5, "r_h": 0.9, "K": 0.1}):
            _same_as_fast(prod, gamma, z0, kw, method)


@pytest.mark.parametrize("method", LP_METHODS)
def test_non_binding_threshold_is_not_needlessly_risky(method, monkeypatch):
    """With a non-binding threshold one LP solve returns a riskier optimal policy on this grid; the
    second solve removes it (the regression of the issue: same V, far smaller R)."""
    require(method)
    prod = grid_product(6, 4)
    gamma = 0.9
    got = solve(prod, gamma=gamma, r_th=1e3, method=method)
    fast = solve(prod, gamma=gamma, r_th=1e3)
    assert got.value == pytest.approx(fast.value, abs=1e-9)
    assert got.risk == pytest.approx(fast.risk, abs=1e-8)
    # the first solve alone
    if method == "highs":
        monkeypatch.setattr(lp, "solve_lp_highs", functools.partial(lp.solve_lp_highs, tie_break=False))
    else:
        monkeypatch.setattr(gurobi, "solve_lp_gurobi", functools.partial(gurobi.solve_lp_gurobi, tie_break=False))
    one = solve(prod, gamma=gamma, r_th=1e3, method=method)
    assert one.value == pytest.approx(fast.value, abs=1e-8)
    assert one.risk > fast.risk + 0.1  # e.g. 2.91 against 1.51 with HiGHS
