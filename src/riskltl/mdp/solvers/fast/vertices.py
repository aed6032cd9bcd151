"""The vertices of the parametric problem ``max V − λR`` computed so far for one
:class:`~riskltl.mdp.solvers.fast.decomposition.Decomposition`, sorted by multiplier: each is
computed once (warm-started from its neighbour) and kept for replans, and the LU factors of the
latest are cached within a memory budget.
"""

from __future__ import annotations

import bisect
import math

import numpy as np

from riskltl.errors import ModelError
from riskltl.mdp.solvers.fast.certificate import advantage_grid, residual
from riskltl.mdp.solvers.fast.decomposition import Decomposition
from riskltl.mdp.solvers.fast.linear import _Factor
from riskltl.mdp.solvers.fast.policy_iteration import _policy_iteration, _score
from riskltl.mdp.solvers.fast.result import Vertex

_FACTOR_CACHE_ENTRIES = 12_000_000  # LU nonzeros kept for replans (SuperLU: about 16 B each)


def _distance(v: Vertex, lam: float) -> float:
    """How far ``lam`` lies from ``v``'s optimality interval (relative; 0 inside it)."""
    if math.isinf(lam):
        return 0.0 if math.isinf(v.hi) else 1.0 / (1.0 + v.hi)
    out = max(v.lo - lam, lam - v.hi, 0.0)
    return out / max(lam, 1e-300)


class VertexSet:
    """The vertices of one decomposition, by increasing multiplier.

    Parameters
    ----------
    dec
        The product split the vertices are computed on.
    """

    def __init__(self, dec: Decomposition):
        self.dec = dec
        self.vertices: list[Vertex] = []
        self.lams: list[float] = []
        self._Vm: np.ndarray | None = None
        self._Rm: np.ndarray | None = None
        self._cached: dict[int, Vertex] = {}  # vertices holding LU factors, oldest first
        self._self_res: tuple[np.ndarray, np.ndarray] | None = None

    def vertex(self, lam: float) -> Vertex:
        """The vertex at multiplier ``lam`` (computed, warm-started from its neighbour, or cached)."""
        lam = float(lam)
        if lam < 0 or math.isnan(lam):
            raise ModelError(f"vertex: multiplier must be >= 0, got {lam!r}")
        i = bisect.bisect_left(self.lams, lam)
        if i < len(self.lams) and self.lams[i] == lam:
            return self.vertices[i]
        # warm start: the neighbour whose optimality interval is nearest to lam (it differs
        # from the vertex at lam in the fewest states), or the hop-distance policy at lam = 0
        dec = self.dec
        near = [self.vertices[j] for j in (i - 1, i) if 0 <= j < len(self.vertices)]
        if not near or lam == 0.0:
            cands = [v.run for v in near] + [dec.heuristic()]
            start = max(cands, key=lambda r: _score(r, lam))
        else:
            start = min(near, key=lambda v: _distance(v, lam)).run
        run = _policy_iteration(dec.sub, lam, start, dec.sV, dec.sR, dec.sweeps, dec.sub.n * dec.A <= 2_000_000)
        rf = dec.run_f
        if rf is not None:
            V = dec.full(run.V, rf.V)
            R = dec.full(run.R, rf.R)
            act = dec.full(run.act, rf.act)
        else:
            V, R, act = run.V, run.R, run.act
        v = Vertex(lam, act, V, R, run.lo, run.hi, run.rv, run.rr, run.it, run)
        if run.q is not None:
            v.adv_grid = advantage_grid(dec, v)
        self._insert(v)
        self._remember(v)
        return v

    def _insert(self, v: Vertex) -> None:
        i = bisect.bisect_left(self.lams, v.lam)
        self.lams.insert(i, v.lam)
        self.vertices.insert(i, v)
        self._Vm = self._Rm = None
        self._self_res = None

    def _remember(self, v: Vertex) -> None:
        self._cached.pop(id(v), None)
        self._cached[id(v)] = v
        while len(self._cached) > 1:  # the newest always; older ones within the budget
            tot = sum(x.run.fac.nnz for x in self._cached.values() if x.run.fac is not None)
            if tot <= _FACTOR_CACHE_ENTRIES:
                break
            old = self._cached.pop(next(iter(self._cached)))
            old.run.fac = None

    def factor(self, v: Vertex) -> _Factor:
        """The LU factors of vertex ``v`` (refactored if they were dropped from the cache)."""
        if v.run.fac is None:
            v.run.fac = self.dec.sub.factor(v.run.act)
            self._remember(v)
        elif next(reversed(self._cached), None) != id(v):
            self._cached.pop(id(v), None)
            self._cached[id(v)] = v  # most recently used last; the budget is unchanged
        return v.run.fac

    def self_residuals(self) -> tuple[np.ndarray, np.ndarray]:
        """``(λ_v, residual bound of v at λ_v)`` for every vertex, by multiplier (the bound
        does not depend on the initial state, so a replan reads it from here)."""
        if self._self_res is None:
            lams = np.array([v.lam for v in self.vertices])
            res = np.array([residual(self.dec, v, v.lam) if math.isfinite(v.lam) else math.inf
                            for v in self.vertices])
            self._self_res = (lams, res)
        return self._self_res

    def stacks(self) -> tuple[np.ndarray, np.ndarray]:
        """``(V, R)``: the vertices' values and risks as ``(m, N)`` arrays, rows by multiplier."""
        if self._Vm is None:
            self._Vm = np.vstack([v.values for v in self.vertices])
            self._Rm = np.vstack([v.risks for v in self.vertices])
        assert self._Rm is not None
        return self._Vm, self._Rm
