"""The vertex-cache solver of one product and ``γ``: :class:`FastSolver` solves eq. lp and
eq. improved_lp from any initial state on the vertices computed so far (a replan usually needs
no new policy iteration), and returns the mixture with its duality certificate.
"""

from __future__ import annotations

import math
import time
import weakref

from riskltl.errors import ModelError
from riskltl.mdp.product import Product
from riskltl.mdp.solvers.checks import _FEAS_TOL, _check_args, _check_gamma
from riskltl.mdp.solvers.fast.all_initial import solve_every_state
from riskltl.mdp.solvers.fast.certificate import dual_bound, risk_residual
from riskltl.mdp.solvers.fast.decomposition import Decomposition
from riskltl.mdp.solvers.fast.mixture import assemble
from riskltl.mdp.solvers.fast.multipliers import _GAP_TOL, chord_search
from riskltl.mdp.solvers.fast.result import AllInitialResult, LagrangianResult, Vertex
from riskltl.mdp.solvers.fast.vertices import VertexSet

__all__ = ["FastSolver"]


def _check_working_memory(product: Product, limit: float | None) -> None:
    """Refuse a product whose estimated working memory on the fast path exceeds ``limit``."""
    from riskltl.mdp.solvers.fast.memory import check_memory, solver_working_bytes

    N, A, nnz = product.num_states, product.num_actions, int(product.transitions.nnz)
    check_memory(f"fast solver on a product of {N:,} states", solver_working_bytes(N, A, nnz), limit,
                 f"{N * A:,} state-action pairs, {nnz:,} transition entries, on top of the product itself")


class FastSolver:
    """Vertices of the parametric problem ``max V − λR`` for one product and ``γ``.

    Parameters
    ----------
    product
        The product MDP.
    gamma
        Discount factor ``γ ∈ (0, 1)``.
    memory_limit
        Bytes the solver's working memory may take (default: the memory available now); a
        product whose estimate (:func:`~riskltl.mdp.solvers.fast.memory.solver_working_bytes`)
        exceeds it is refused before anything is allocated
        (:class:`~riskltl.mdp.solvers.fast.memory.MemoryLimitError`, a
        :class:`~riskltl.errors.SolverError`).

    Notes
    -----
    The goal set ``G`` (when closed, as in every built product) and the states that cannot
    reach it are solved once: there ``V`` does not depend on the policy, so the least-risk
    policy is optimal for every ``λ ≥ 0``. The vertices are computed on the remaining states.
    Use :func:`~riskltl.mdp.solvers.fast.api.fast_solver` to get the cached instance for a
    product, then :meth:`solve` from any initial state, or :meth:`solve_all`.

    Attributes
    ----------
    decomposition
        The product split into fixed and variable states
        (:class:`~riskltl.mdp.solvers.fast.decomposition.Decomposition`).
    vertex_set
        The vertices computed so far (:class:`~riskltl.mdp.solvers.fast.vertices.VertexSet`).
    analysis_s
        Wall time of the set-up [s].
    """

    def __init__(self, product: Product, gamma: float, memory_limit: float | None = None):
        t0 = time.perf_counter()
        self.gamma = g = _check_gamma(gamma)
        _check_working_memory(product, memory_limit)
        # a weak reference: the solver is cached per product, and must not keep it alive
        self._product = weakref.ref(product)
        self.decomposition = Decomposition(product, g)
        self.vertex_set = VertexSet(self.decomposition)
        self.analysis_s = time.perf_counter() - t0

    @property
    def product(self) -> Product:
        """The product this solver was built for."""
        p = self._product()
        if p is None:
            raise ModelError("FastSolver: its product no longer exists")
        return p

    @property
    def evaluations(self) -> int:
        """Sparse LU factorisations so far (policy evaluations)."""
        return self.decomposition.evaluations

    @property
    def vertices(self) -> list[Vertex]:
        """The vertices computed so far, by increasing multiplier."""
        return self.vertex_set.vertices

    def matches(self, product: Product) -> bool:
        """Whether this solver still describes ``product`` (not mutated since)."""
        return self.decomposition.matches(product)

    def vertex(self, lam: float) -> Vertex:
        """The vertex at multiplier ``lam`` (computed, warm-started from its neighbour, or cached)."""
        return self.vertex_set.vertex(lam)

    # ------------------------------------------------------------------ public solve
    def solve(self, initial: int | None = None, r_th: float | None = None, r_s: float | None = None,
              r_h: float | None = None, K: float = 1.0, gap_tol: float = _GAP_TOL) -> LagrangianResult:
        """Solve eq. lp (``r_th``) or eq. improved_lp (``r_s, r_h, K``) from ``initial``.

        Arguments as :func:`riskltl.mdp.solvers.synthesis.solve`. The multiplier search stops as soon as the
        certified duality gap is at most ``gap_tol`` (0: only at the exact breakpoint). Vertices
        computed here are kept for later calls (replanning from another state or threshold).
        """
        t0 = time.perf_counter()
        dec, vs = self.decomposition, self.vertex_set
        ev0 = self.evaluations
        nv0 = len(self.vertices)
        z0, soft, bound, params = _check_args(self.product, initial, r_th, r_s, r_h, K)
        tol = _FEAS_TOL * max(1.0, abs(bound))
        if soft is None:
            found = chord_search(vs, z0, bound, gap_tol)
        else:
            rs, rh, Kk = soft
            vK = vs.vertex(Kk)
            RK = float(vK.risks[z0])
            if RK > rh:
                found = chord_search(vs, z0, rh, gap_tol)
            elif RK >= rs:
                found = (vK, vK, 1.0, Kk, vK, None)
            else:
                found = chord_search(vs, z0, rs, gap_tol)
        mr: float | None = None
        rlb: float | None = None
        if found is None:
            # no vertex with R(z0) <= r so far: only the least-risk vertex can decide (computed
            # last, warm-started from the largest multiplier found); otherwise feasibility is
            # proven and the least risk is computed on first access of the result's min_risk
            mr, rlb = self._least(z0)
            vinf = vs.vertex(math.inf)
            if mr > bound + tol:
                out = assemble(vs, z0, vinf, vinf, 1.0)
                xi = max(0.0, bound - soft[0]) if soft is not None else 0.0
                obj = out[0] - (soft[2] * xi if soft is not None else 0.0)
                return self._result("infeasible", z0, out, xi, mr, math.inf, obj, math.nan, vinf, vinf,
                                    params, t0, ev0, nv0, rlb)
            # the threshold is at the least risk (within the tolerance)
            found = (vinf, vinf, 1.0, max(vinf.lo, 0.0), vinf, None)
        vl, vh, th, lam, cert, dual0 = found
        # from now on (replans: warm starts from vertices computed for another state, often far
        # from the new λ*), cascades of switches are improved layer by layer from the goal; the
        # first solve's warm starts are near, and building the layers would only cost it time
        dec.sub.gs_ok = dec.sub.gs_dist is not None
        out = assemble(vs, z0, vl, vh, th)
        if soft is None:
            if dual0 is not None:
                dual = dual0
            else:
                dual, lam = dual_bound(dec, cert, z0, lam, bound)
            return self._result("optimal", z0, out, 0.0, mr, lam, out[0], dual, vl, vh, params, t0,
                                ev0, nv0, rlb)
        rs, rh, Kk = soft
        xi = max(0.0, out[1] - rs)
        obj = out[0] - Kk * xi
        mu = cert.lo if math.isinf(lam) else lam
        dual, mu = dual_bound(dec, cert, z0, mu, 0.0, soft)
        return self._result("optimal", z0, out, xi, mr, mu, obj, dual, vl, vh, params, t0, ev0, nv0, rlb)

    def _least(self, z0: int) -> tuple[float, float]:
        """``(least risk, certified lower bound on it)`` at ``z0`` (the least-risk vertex)."""
        vinf = self.vertex_set.vertex(math.inf)
        mr = float(vinf.risks[z0])
        return mr, mr - risk_residual(self.decomposition, vinf)

    def _result(self, status: str, z0: int, out, xi: float, mr: float | None, mult: float, obj: float,
                dual: float, vl: Vertex, vh: Vertex, params: dict[str, float], t0: float, ev0: int,
                nv0: int, rlb: float | None) -> LagrangianResult:
        V, R, theta, (build, first) = out
        gap = dual - obj if math.isfinite(dual) else math.nan
        return LagrangianResult(
            status=status, value=V, risk=R, slack=float(xi), min_risk=mr, occupation=None, policy=None,  # type: ignore[arg-type]
            solve_s=time.perf_counter() - t0, method="fast", gamma=self.gamma, params=params,
            initial=z0, product=self.product, multiplier=float(mult), objective=float(obj),
            dual_bound=float(dual), gap=float(gap), weight=float(theta), lam_lo=vl.lam, lam_hi=vh.lam,
            risk_lower_bound=rlb, new_vertices=len(self.vertices) - nv0,  # type: ignore[arg-type]
            evaluations=self.evaluations - ev0, _build=build, _first=first,
            _least=(lambda: self._least(z0)) if mr is None else None,
        )

    # ------------------------------------------------------------------ all initial states
    def solve_all(self, r_th: float | None = None, r_s: float | None = None, r_h: float | None = None,
                  K: float = 1.0) -> AllInitialResult:
        """The optimum from every product state at once (see
        :func:`~riskltl.mdp.solvers.fast.api.solve_all_initial`)."""
        return solve_every_state(self.vertex_set, self.product, r_th=r_th, r_s=r_s, r_h=r_h, K=K)
