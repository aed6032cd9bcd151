"""Low-rank (Woodbury) factor updates equal a fresh LU and dense linear algebra; the natural
column order is kept only while its fill is small; the least-risk vertex is computed lazily and
equals the least risk by exact policy iteration."""

import numpy as np
import pytest
from fast_cases import (
    check_against_textbook,
    grid_product,
    random_explicit,
    vehicle_product,
)

import riskltl.mdp.solvers.fast.linear as linear
import riskltl.mdp.solvers.fast.lowrank as lowrank
from riskltl.mdp.solvers.evaluation import min_risk
from riskltl.mdp.solvers.fast import FastSolver, fast_solver, solve_fast


def _dense_m(sub, act):
    """``I − γ P_act`` as a dense matrix, built here from the transition tensor."""
    P = sub.T.toarray()[sub.rows(act)]
    return np.eye(sub.n) - sub.gamma * P


def _switched(sub, act, k, rng):
    """``act`` with ``k`` states switched to another available action."""
    new = act.copy()
    cand = [z for z in range(sub.n) if sub.avail[z].sum() > 1]
    for z in rng.choice(cand, size=min(k, len(cand)), replace=False):
        others = np.flatnonzero(sub.avail[z] & (np.arange(sub.A) != act[z]))
        new[z] = int(rng.choice(others))
    return new


@pytest.mark.parametrize("k", [1, 3, 12])
def test_low_rank_update_solves_like_dense_algebra(k):
    rng = np.random.default_rng(k)
    prod = vehicle_product()
    s = FastSolver(prod, 0.8)
    sub = s.decomposition.sub
    v = s.vertex(0.0)
    base = sub.factor(v.run.act)
    act = _switched(sub, v.run.act, k, rng)
    up = sub.factor(act, base)
    assert isinstance(up, lowrank.LowRankFactor) and up.zs.size == k
    M = _dense_m(sub, act)
    B = rng.standard_normal((sub.n, 2))
    assert np.abs(up.solve(B) - np.linalg.solve(M, B)).max() < 1e-11
    b = rng.standard_normal(sub.n)
    assert np.abs(up.solve_t(b) - np.linalg.solve(M.T, b)).max() < 1e-11
    Minv = np.linalg.inv(M)
    for i in (0, sub.n // 2, sub.n - 1):
        assert up.diag(i) == pytest.approx(Minv[i, i], abs=1e-11)
        assert base.diag(i) == pytest.approx(np.linalg.inv(_dense_m(sub, v.run.act))[i, i], abs=1e-11)
    # a second update from the updated factor is relative to the same base (its LU, cached columns)
    act2 = _switched(sub, act, 2, rng)
    up2 = sub.factor(act2, up)
    assert up2.base is base if isinstance(up2, lowrank.LowRankFactor) else up2.act is not None
    assert np.abs(up2.solve(B) - np.linalg.solve(_dense_m(sub, act2), B)).max() < 1e-11


def test_too_many_switches_give_a_new_lu(monkeypatch):
    rng = np.random.default_rng(5)
    prod = vehicle_product()
    s = FastSolver(prod, 0.8)
    sub = s.decomposition.sub
    v = s.vertex(0.0)
    base = sub.factor(v.run.act)
    monkeypatch.setattr(lowrank, "MAX_NEW_COLUMNS", 2)
    lus = sub.evaluations
    act = _switched(sub, v.run.act, 5, rng)
    fac = sub.factor(act, base)
    assert not isinstance(fac, lowrank.LowRankFactor) and sub.evaluations == lus + 1
    X = fac.solve(sub.rhs(act))
    assert np.abs(X - np.linalg.solve(_dense_m(sub, act), sub.rhs(act))).max() < 1e-11


@pytest.mark.parametrize("seed", range(6))
def test_without_low_rank_updates_the_answer_is_the_same(monkeypatch, seed):
    rng = np.random.default_rng(seed)
    prod = random_explicit(rng, 40, 3)
    z0 = prod.initial
    got = FastSolver(prod, 0.9)
    monkeypatch.setattr(lowrank, "MAX_NEW_COLUMNS", 0)
    monkeypatch.setattr(lowrank, "MAX_RANK", 0)
    ref = FastSolver(prod, 0.9)
    for kw in ({"r_th": 0.3}, {"r_th": 1.5}, {"r_s": 0.2, "r_h": 1.0, "K": 2.0}):
        a, b = got.solve(initial=z0, **kw), ref.solve(initial=z0, **kw)
        assert a.status == b.status
        assert a.value == pytest.approx(b.value, abs=1e-9) and a.risk == pytest.approx(b.risk, abs=1e-9)
        assert a.gap <= 1e-9 or a.status == "infeasible"


def test_column_order_falls_back_to_colamd_when_natural_fill_is_large(monkeypatch):
    prod = grid_product(12, 9)
    assert FastSolver(prod, 0.8).decomposition.sub.n > linear._DENSE_MAX_STATES  # SuperLU, not the dense path
    monkeypatch.setattr(linear, "_NATURAL_FILL", 0.5)  # natural fill is always > 0.5 nnz(M)
    s = FastSolver(prod, 0.8)
    res = s.solve(r_th=0.05)
    assert s.decomposition.sub.permc == "COLAMD"
    monkeypatch.setattr(linear, "_NATURAL_FILL", 1e9)
    t = FastSolver(prod, 0.8)
    again = t.solve(r_th=0.05)
    assert t.decomposition.sub.permc == "NATURAL"
    assert again.value == pytest.approx(res.value, abs=1e-12) and again.risk == pytest.approx(res.risk, abs=1e-12)
    check_against_textbook(prod, 0.8, prod.initial, {"r_th": 0.05})


@pytest.mark.parametrize("seed", range(4))
def test_dense_path_of_tiny_models_equals_superlu(monkeypatch, seed):
    rng = np.random.default_rng(100 + seed)
    prod = random_explicit(rng, 30, 3)
    dense = FastSolver(prod, 0.85)
    assert dense.decomposition.sub.n <= linear._DENSE_MAX_STATES
    monkeypatch.setattr(linear, "_DENSE_MAX_STATES", 0)
    superlu = FastSolver(prod, 0.85)
    for kw in ({"r_th": 0.4}, {"r_s": 0.1, "r_h": 0.8, "K": 1.5}):
        a, b = dense.solve(**kw), superlu.solve(**kw)
        assert a.status == b.status and a.value == pytest.approx(b.value, abs=1e-12)
        assert a.risk == pytest.approx(b.risk, abs=1e-12)
        assert abs(a.occupation - b.occupation).max() < 1e-10


def test_least_risk_vertex_is_computed_on_first_access_only():
    prod = grid_product()
    mr, _ = min_risk(prod, 0.8)  # exact policy iteration, independent of the fast path
    res = solve_fast(prod, 0.8, r_th=0.5 * float(fast_solver(prod, 0.8).vertex(0.0).risks[prod.initial]))
    s = fast_solver(prod, 0.8)
    assert res.status == "optimal" and not any(np.isinf(v.lam) for v in s.vertices)
    assert res.min_risk == pytest.approx(mr[prod.initial], abs=1e-10)
    assert any(np.isinf(v.lam) for v in s.vertices)
    assert res.risk_lower_bound <= res.min_risk + 1e-15 and res.min_risk - res.risk_lower_bound < 1e-9
    assert res.to_json()["min_risk"] == pytest.approx(mr[prod.initial], abs=1e-10)


def test_diagonal_pair_shared_base_and_cache():
    rng = np.random.default_rng(9)
    prod = vehicle_product()
    s = FastSolver(prod, 0.8)
    sub = s.decomposition.sub
    base = sub.factor(s.vertex(0.0).run.act)
    a1 = _switched(sub, base.act, 2, rng)
    a2 = _switched(sub, base.act, 4, rng)
    f1, f2 = sub.factor(a1, base), sub.factor(a2, base)
    other = sub.factor(_switched(sub, base.act, 200, rng))  # a new LU: no shared base
    for i in (0, 5, sub.n - 1):
        for fa, fb, aa, ab in ((f1, f2, a1, a2), (f1, base, a1, base.act), (other, f2, other.act, a2)):
            got = lowrank.diagonal_pair(fa, fb, i)
            ref = (np.linalg.inv(_dense_m(sub, aa))[i, i], np.linalg.inv(_dense_m(sub, ab))[i, i])
            assert got == pytest.approx(ref, abs=1e-11)
            assert lowrank.diagonal_pair(fa, fb, i) == got  # cached
