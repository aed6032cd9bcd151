"""The exact fast path (``method="fast"``): synthesis by Lagrangian duality and parametric policy
iteration. This package re-exports its public names; each module owns one step:
:mod:`~riskltl.mdp.solvers.fast.linear` (sparse LU, block-triangular),
:mod:`~riskltl.mdp.solvers.fast.lowrank` (low-rank updates of a policy's LU),
:mod:`~riskltl.mdp.solvers.fast.graph` (the state graph),
:mod:`~riskltl.mdp.solvers.fast.policy_iteration` (one vertex),
:mod:`~riskltl.mdp.solvers.fast.decomposition` (fixed and variable states),
:mod:`~riskltl.mdp.solvers.fast.vertices` (the vertex cache),
:mod:`~riskltl.mdp.solvers.fast.certificate` (duality-gap bounds),
:mod:`~riskltl.mdp.solvers.fast.multipliers` (the chord search for ``λ*``),
:mod:`~riskltl.mdp.solvers.fast.mixture` (the returned policy),
:mod:`~riskltl.mdp.solvers.fast.solver` (:class:`FastSolver`),
:mod:`~riskltl.mdp.solvers.fast.all_initial` (every initial state at once),
:mod:`~riskltl.mdp.solvers.fast.api` (the cache and the entry points),
:mod:`~riskltl.mdp.solvers.fast.memory` (memory estimates, checked before a large model is
built or solved) and :mod:`~riskltl.mdp.solvers.fast.result` (the result types).

The LP (eq. lp) ``max V s.t. R ≤ r`` over discounted occupation measures is a
single-constraint CMDP. Its Lagrangian dual is

    d(λ) = W_λ(z0) + λ r,   λ ≥ 0,   W_λ = optimal value for the reward 1_G − λ c,

and strong LP duality gives ``max V = min_λ d(λ)``. ``W_λ`` is convex and piecewise linear
in ``λ``; between two breakpoints one deterministic policy is optimal *from every state at
once*, so each such policy (a :class:`Vertex`) serves every initial state. The fast path

* solves ``W_λ`` exactly for a given ``λ`` by policy iteration with sparse LU factorisations
  (SuperLU, block-triangular over the strongly connected components of the product when that
  pays; a policy that differs from a factored one in a few states by a low-rank update of its
  LU), lexicographically: among the ``λ``-optimal policies it takes the one with the least
  ``R`` (the policy optimal at ``λ+``; at ``λ = ∞`` the least-risk policy with the largest
  ``V``);
* records for every vertex the whole interval ``[lo, hi]`` of multipliers on which it is
  optimal (a ratio test on its exact advantages, linear in ``λ``);
* finds ``λ*`` for an initial state ``z0`` by the exact chord (Newton) step on ``d``: the two
  bracketing vertices are lines ``V − λR`` at ``z0``; their intersection ``λx`` is either
  certified (``λx`` lies in one of their optimality intervals, so both are optimal there) or
  a new vertex is computed at ``λx``. ``d`` is piecewise linear, so this terminates after
  finitely many vertices; it also stops as soon as a computed vertex certifies a duality gap
  of at most ``gap_tol`` (default 1e-9, 0 for the exact breakpoint). The first upper bracket
  comes from probes along the chord with the do-nothing line ``V = R = 0``, and the
  least-risk vertex (``min_risk``) is computed only where no vertex proves feasibility (else on
  first access of the result's ``min_risk``), warm-started from the largest multiplier;
* mixes the two vertices adjacent at ``λ*`` with the weight that makes ``R = r`` exactly,
  as occupation measures ``β = θ β_lo + (1 − θ) β_hi`` and as the stationary policy
  ``π(z, a) = β(z, a)/β(z)`` (eq. oc_policy), which generates ``β``;
* reports a duality-gap certificate: ``dual_bound = d(λ*)`` with the certifying vertex's
  Bellman residual and linear-solve residual added (both bounded by ``· / (1 − γ)``), and the
  primal ``V`` of the returned policy; ``gap = dual_bound − V ≥ 0`` up to rounding.

The improved LP (eq. improved_lp) ``max V − Kξ s.t. R ≤ r_s + ξ ≤ r_h, ξ ≥ 0`` is also a
single-constraint problem. With ``φ(ρ) = max{V : R ≤ ρ}`` (concave, slope = the multiplier
``λ(ρ)``) it reads ``max_{ρ ∈ [r_s, r_h]} φ(ρ) − K(ρ − r_s)``. Let ``π_K`` be the vertex at
``λ = K`` (least ``R`` among the ``K``-optimal policies) and ``R_K`` its risk at ``z0``:

* ``R_K > r_h``: the slope of ``φ`` exceeds ``K`` up to ``r_h``, so ``ρ* = r_h``: solve the LP
  with ``r = r_h``, ``λ* ≥ K``, ``ξ = r_h − r_s``;
* ``r_s ≤ R_K ≤ r_h``: ``π_K`` itself is optimal, ``ξ = R_K − r_s`` (any feasible point has
  ``V − Kξ ≤ V − K(R − r_s) ≤ W_K(z0) + K r_s``);
* ``R_K < r_s``: the slope falls below ``K`` before ``r_s``: solve the LP with ``r = r_s``,
  ``λ* ≤ K``, ``ξ = 0``.

Its dual is ``D(μ) = W_μ(z0) + μ r_s + max(0, μ − K)(r_h − r_s)``; the three cases use
``μ = λ*``, ``K``, ``λ*``. Infeasible thresholds (least risk above ``r`` or ``r_h``) give status
``"infeasible"`` with the least-risk vertex (largest ``V`` among least-risk policies), as
:func:`riskltl.mdp.solvers.synthesis.solve` does.

The goal set (when closed, as in every built product) and the states that cannot reach it
have a policy-independent ``V``; there the least-risk policy is optimal for every ``λ``, so they
are solved once and enter every vertex computation as exact offsets.

Replanning from another initial state reuses every vertex, factorisation and optimality
interval already computed (:class:`FastSolver` is cached per product and ``γ``, holding the
product weakly): usually no new policy iteration is needed, and the result's ``(N, A)``
occupation and policy matrices are built on first access (the first action at ``z0`` needs two
sparse triangular solves). See ``docs/performance.md`` for measurements.

Examples
--------
>>> import numpy as np
>>> from riskltl.mdp.model import MDP
>>> from riskltl.mdp.product import build_product
>>> T = np.zeros((3, 2, 3))   # 0 --safe(slow)--> 1 --> 2 (goal); 0 --risky--> 2
>>> T[0, 0, 1] = T[1, 0, 2] = T[1, 1, 2] = T[2, 0, 2] = T[2, 1, 2] = 1.0
>>> T[0, 1, 2] = 1.0
>>> ego = MDP.from_tensor(T, labels=[[], [], ["t"]])
>>> prod = build_product(ego, "F t")
>>> res = solve_fast(prod, gamma=0.5, r_th=1.0)
>>> res.status, round(res.value, 6), res.gap < 1e-9
('optimal', 1.0, True)
"""

from riskltl.mdp.solvers.fast.api import fast_solver, solve_all_initial, solve_fast
from riskltl.mdp.solvers.fast.memory import MemoryEstimate, MemoryLimitError, estimate_memory
from riskltl.mdp.solvers.fast.result import AllInitialResult, LagrangianResult, Vertex
from riskltl.mdp.solvers.fast.solver import FastSolver

__all__ = [
    "Vertex",
    "FastSolver",
    "LagrangianResult",
    "AllInitialResult",
    "fast_solver",
    "solve_fast",
    "solve_all_initial",
    "MemoryEstimate",
    "MemoryLimitError",
    "estimate_memory",
]
