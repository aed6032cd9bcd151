"""Gauss–Seidel policy improvement (layer by layer from the goal, used when a warm-started policy
iteration is still switching after a few steps): it never makes a policy worse, and replans with it
give the same certified answers as without it."""

import numpy as np
import pytest
from fast_cases import grid_product

from riskltl.experiments.benchmark import Instance
from riskltl.mdp.product import build_product
from riskltl.mdp.solvers.fast import FastSolver
from riskltl.mdp.solvers.fast.policy_iteration import _gauss_seidel, _layer_rewards


@pytest.mark.parametrize("lam", [0.0, 0.3, 5.0])
def test_improvement_from_exact_values_never_worsens(lam):
    s = FastSolver(grid_product(8, 6), 0.8)
    sub = s.decomposition.sub
    sub.set_layers(sub.gs_dist)
    assert sum(idx.size for idx, *_ in sub.layers) == sub.n
    rng = np.random.default_rng(1)
    cw = np.array([1.0, -lam])
    w = sub.rhs0 @ cw
    offw = sub.off @ cw
    for _ in range(5):
        act = np.array([rng.choice(np.flatnonzero(row)) for row in sub.avail])
        V, R, *_ = sub.evaluate(act)
        W = V - lam * R
        act2, W2 = _gauss_seidel(sub, W, act, _layer_rewards(sub, w, offw), 1e-12)
        assert sub.avail[np.arange(sub.n), act2].all()
        V2, R2, *_ = sub.evaluate(act2)
        exact2 = V2 - lam * R2
        assert np.all(exact2 >= W - 1e-10)  # monotone: the improved policy is at least as good
        assert np.all(W2 >= W - 1e-10)  # the backed-up values too
        if np.any(act2 != act):
            assert np.max(exact2 - W) > 1e-9


def test_replans_with_and_without_gauss_seidel_agree():
    world, goal, rules = Instance("p", "paper", 15, 12).model()
    prods = [build_product(world, goal, rules) for _ in range(2)]  # the solvers hold them weakly
    gs, plain = FastSolver(prods[0], 0.8), FastSolver(prods[1], 0.8)
    plain.decomposition.sub.gs_dist = None  # no layers: plain improvement steps only
    r0 = float(plain.vertex(0.0).risks[0])
    rng = np.random.default_rng(0)
    for z in [0] + rng.integers(plain.product.num_states, size=40).tolist():
        for r_th in (0.5 * r0, 0.1 * r0):
            a, b = plain.solve(initial=z, r_th=r_th), gs.solve(initial=z, r_th=r_th)
            assert a.status == b.status
            if a.status == "optimal":
                assert b.value == pytest.approx(a.value, abs=2e-9) and b.risk <= r_th + 1e-12
                assert b.gap <= 1e-9 and a.gap <= 1e-9
    assert gs.decomposition.sub.gs_ok  # switched on after the first solve
    assert gs.decomposition.sub.layers is not None  # the replans did take the Gauss–Seidel steps
    assert plain.decomposition.sub.layers is None
