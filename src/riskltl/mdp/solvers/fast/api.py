"""Entry points of the fast path: the per-product cache of :class:`~riskltl.mdp.solvers.fast.solver.FastSolver`
(:func:`fast_solver`), :func:`solve_fast` and :func:`solve_all_initial`.
"""

from __future__ import annotations

import time
import weakref

from riskltl.mdp.product import Product
from riskltl.mdp.solvers.checks import _check_gamma
from riskltl.mdp.solvers.fast.multipliers import _GAP_TOL
from riskltl.mdp.solvers.fast.result import AllInitialResult, LagrangianResult
from riskltl.mdp.solvers.fast.solver import FastSolver

__all__ = ["fast_solver", "solve_fast", "solve_all_initial"]

_CACHE: "weakref.WeakKeyDictionary[Product, dict[float, FastSolver]]" = weakref.WeakKeyDictionary()


def fast_solver(product: Product, gamma: float = 0.8, memory_limit: float | None = None) -> FastSolver:
    """The cached :class:`~riskltl.mdp.solvers.fast.solver.FastSolver` of ``product`` at ``gamma``
    (rebuilt if the product changed). A new solver checks its estimated working memory against
    ``memory_limit`` bytes (default: the memory available now) first and refuses the product
    (:class:`~riskltl.mdp.solvers.fast.memory.MemoryLimitError`) if it would not fit."""
    g = _check_gamma(gamma)
    per = _CACHE.setdefault(product, {})
    s = per.get(g)
    if s is None or not s.matches(product):
        s = FastSolver(product, g, memory_limit)
        per[g] = s
    return s


def solve_fast(product: Product, gamma: float = 0.8, r_th: float | None = None, r_s: float | None = None,
               r_h: float | None = None, K: float = 1.0, initial: int | None = None,
               gap_tol: float = _GAP_TOL) -> LagrangianResult:
    """:func:`riskltl.mdp.solvers.synthesis.solve` by Lagrangian duality (``method="fast"``); exact.

    Returns a :class:`~riskltl.mdp.solvers.fast.result.LagrangianResult` (a ``SynthesisResult``
    with ``dual_bound`` and ``gap``). The multiplier search stops once the certified gap is at
    most ``gap_tol`` (default 1e-9; 0 for the exact breakpoint). Repeated calls on the same
    product reuse its vertices (replanning).
    """
    t0 = time.perf_counter()
    s = fast_solver(product, gamma)
    res = s.solve(initial=initial, r_th=r_th, r_s=r_s, r_h=r_h, K=K, gap_tol=gap_tol)
    res.solve_s = time.perf_counter() - t0
    return res


def solve_all_initial(product: Product, gamma: float = 0.8, r_th: float | None = None,
                      r_s: float | None = None, r_h: float | None = None, K: float = 1.0) -> AllInitialResult:
    """``V``, ``R`` and status of the optimum from every product state (value/risk map).

    Entry ``z`` equals ``solve(product, gamma, …, initial=z)``. The vertices are shared by all
    states, so the whole map costs a handful of policy iterations.
    """
    t0 = time.perf_counter()
    s = fast_solver(product, gamma)
    res = s.solve_all(r_th=r_th, r_s=r_s, r_h=r_h, K=K)
    res.total_s = time.perf_counter() - t0
    res.per_state_s = res.total_s / max(product.num_states, 1)
    return res
