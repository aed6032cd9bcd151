"""The product split for the fast path: the fixed states (the goal set when closed, and the states
that cannot reach it), solved once, and the sub-problem on the others, whose value depends on
the policy.
"""

from __future__ import annotations

import math

import numpy as np

from riskltl.mdp.product import Product
from riskltl.mdp.solvers.fast.graph import _hops_to, _rows_closed
from riskltl.mdp.solvers.fast.linear import _limit_heap_growth, _release_free_heap, _restrict, _Sub
from riskltl.mdp.solvers.fast.policy_iteration import _policy_iteration, _Run


_GS_MAX_PAIRS = 200_000  # Gauss–Seidel improvement layer by layer up to this many variable pairs


class Decomposition:
    """A product at one ``γ``, split into fixed and variable states.

    Parameters
    ----------
    product
        The product MDP (not kept: only its matrices are).
    gamma
        Discount factor, already checked.

    Notes
    -----
    The goal set ``G`` (when closed, as in every built product) and the states that cannot
    reach it are solved once: there ``V`` does not depend on the policy, so the least-risk
    policy is optimal for every ``λ ≥ 0``. :attr:`sub` is the problem on the remaining states,
    with the fixed states' exact values as offsets; ``sV`` and ``sR`` are the value scales of the
    tolerances.
    """

    def __init__(self, product: Product, gamma: float):
        self.gamma = g = gamma
        T = product.transitions
        self.T = T
        self.N = N = product.num_states
        self.A = A = product.num_actions
        self.avail = product.available
        self.goal = np.asarray(product.goal, dtype=float)
        self.cost = np.asarray(product.cost, dtype=float)
        self._goal_ref = np.array(product.goal, copy=True)
        self._cost_ref = self.cost.copy()
        self.sV = 1.0 / (1.0 - g)
        cmax = float(self.cost.max()) if N else 0.0
        self.sR = (cmax if cmax > 0 else 1.0) / (1.0 - g)
        # approximate evaluations: γ^m ≈ 0.17 (8 sweeps at γ = 0.8), at most 20 sweeps (γ near 1:
        # 20 sweeps cost about a tenth of an exact evaluation at 10⁵ states and cut the LUs
        # of a long-horizon strip from 35 to 5)
        m = max(1, math.ceil(math.log(0.17) / math.log(g)))
        self.sweeps = min(m, 20)
        self._heur: _Run | None = None
        if N * A >= 50_000:
            _limit_heap_growth()
            _release_free_heap()
        self._setup()

    @property
    def evaluations(self) -> int:
        """Sparse LU factorisations so far (policy evaluations)."""
        return self.sub.evaluations + (self.sub_f.evaluations if self.sub_f is not None else 0)

    def matches(self, product: Product) -> bool:
        """Whether this split still describes ``product`` (not mutated since)."""
        return (product.transitions is self.T and product.num_states == self.N
                and np.array_equal(product.goal, self._goal_ref) and np.array_equal(product.cost, self._cost_ref))

    # ------------------------------------------------------------------ set-up
    def _setup(self) -> None:
        N, A, T, g = self.N, self.A, self.T, self.gamma
        goal = self.goal > 0
        tg = np.flatnonzero(goal)
        # hop distance to G over the union graph (backward BFS), and whether G is closed
        self._dist = _hops_to(T, A, goal)
        closed = tg.size > 0 and _rows_closed(T, A, goal)
        fixed = ~np.isfinite(self._dist)  # cannot reach G: closed under every action
        if closed:
            fixed |= goal
        self.fixed = fixed
        self.sub_f: _Sub | None = None
        self.run_f: _Run | None = None
        if not fixed.any() or fixed.all():
            self.vi = None
            self.sub = _Sub(T, None, self.goal, self.cost, self.avail, g, blocks=True)
            return
        fi = np.flatnonzero(fixed)
        vi = np.flatnonzero(~fixed)
        self.fi, self.vi = fi, vi
        posv = np.full(N, -1, dtype=np.int64)
        posv[vi] = np.arange(vi.size)
        posf = np.full(N, -1, dtype=np.int64)
        posf[fi] = np.arange(fi.size)
        # the fixed part: closed, V does not depend on the policy; least risk is optimal for all λ
        Tff = _restrict(T, fi, A, posf)[0]
        self.sub_f = sf = _Sub(Tff, None, self.goal[fi], self.cost[fi], self.avail[fi], g, blocks=True)
        act0 = np.argmin(np.where(sf.avail, (Tff @ sf.cost).reshape(fi.size, A), np.inf), axis=1)
        self.run_f = rf = _policy_iteration(sf, math.inf, self._start(sf, act0), self.sV, self.sR, self.sweeps, False)
        # exact Bellman residual of the fixed part for W_λ: λ·max(R − Q_R) (V is policy-free there)
        QR = sf.cost[:, None] + g * (Tff @ rf.R).reshape(fi.size, A)
        self.adv_f = max(0.0, float((rf.R[:, None] - QR)[sf.avail].max()))
        del QR, Tff
        sf.T = None  # type: ignore[assignment]  # its LU (rf.fac) is all that is needed later
        # the variable part, with the fixed states' exact values as offsets
        Tvv, Tvf = _restrict(T, vi, A, posv, posf)
        self.Tvf = Tvf
        off = Tvf @ np.column_stack([self.run_f.V, self.run_f.R])
        self.sub = _Sub(Tvv, off, self.goal[vi], self.cost[vi], self.avail[vi], g, blocks=True)
        if vi.size * A <= _GS_MAX_PAIRS:
            self.sub.gs_dist = self._dist[vi]  # switched on by FastSolver once it has solved (replans)

    def _start(self, sub: _Sub, act: np.ndarray) -> _Run:
        """A warm start: ``act`` evaluated approximately (or exactly when γ is near 1)."""
        if self.sweeps:
            X = sub.sweep(act, np.zeros((sub.n, 2)), 3 * self.sweeps)
            return _Run(act, X[:, 0].copy(), X[:, 1].copy(), None, math.inf, math.inf, False)
        V, R, fac, rv, rr = sub.evaluate(act)
        return _Run(act, V, R, fac, rv, rr, True)

    def heuristic(self) -> _Run:
        """The greedy policy for the expected hop distance to ``G``, approximately evaluated."""
        if self._heur is None:
            N, A = self.N, self.A
            d = self._dist.copy()
            fin = np.isfinite(d)
            d[~fin] = (d[fin].max() + 1.0) if fin.any() else 1.0
            Ed = (self.T @ d).reshape(N, A)
            Ed[~self.avail] = np.inf
            act = np.argmin(Ed, axis=1)
            if self.vi is not None:
                act = act[self.vi]
            self._heur = self._start(self.sub, act)
        return self._heur

    def full(self, x_sub: np.ndarray, x_fixed: np.ndarray) -> np.ndarray:
        """A vector over all product states from its variable and fixed parts."""
        if self.vi is None:
            return x_sub
        out = np.empty(self.N, dtype=x_sub.dtype)
        out[self.vi] = x_sub
        out[self.fi] = x_fixed
        return out
