"""Risk-aware synthesis (paper Sec. IV–V): :func:`solve`, the one entry point that knows every
solver — the exact fast path (:mod:`riskltl.mdp.solvers.fast`, ``method="fast"``, the default
everywhere: here, in ``riskltl solve`` and in the closed loop) and the textbook LP in HiGHS
(:mod:`riskltl.mdp.solvers.lp`, ``method="highs"``, the reference) or in Gurobi
(:mod:`riskltl.mdp.solvers.gurobi`, ``method="gurobi"``, the ``gurobi`` extra).

``V = Σ_{z ∈ G} β(z)`` (eq. oc_reward_metric) and ``R = Σ_z c(z) β(z)`` (eq. oc_risk_metric)
over the discounted occupation measures ``β`` of the product.

* :func:`solve` with ``r_th`` — the LP (eq. lp): ``max V s.t. R ≤ r_th``.
* :func:`solve` with ``r_s, r_h, K`` — the improved LP (eq. improved_lp):
  ``max V − K ξ s.t. R ≤ r_s + ξ, r_s + ξ ≤ r_h, ξ ≥ 0``.

Both are solved exactly. Where several policies are optimal, every method returns one with the
least ``R`` among them (the LP paths by a second solve, see :mod:`riskltl.mdp.solvers.lp`), and
reports the exact ``V`` and ``R`` of the policy it returns. When the threshold cannot be met (``min R > r_th`` or ``> r_h``) the
result's status is ``"infeasible"``; it carries the least achievable risk and the minimum-risk
policy (among those, the one with the largest ``V``), so a controller can always act.
:func:`riskltl.mdp.solvers.evaluation.evaluate_policy` gives ``V`` and ``R`` of any stationary
policy by a sparse linear solve.

Examples
--------
>>> import numpy as np
>>> from riskltl.mdp.model import MDP
>>> from riskltl.mdp.product import Rule, build_product
>>> T = np.zeros((3, 2, 3))   # 0 --safe(slow)--> 1 --> 2 (goal); 0 --risky--> 2
>>> T[0, 0, 1] = T[1, 0, 2] = T[1, 1, 2] = T[2, 0, 2] = T[2, 1, 2] = 1.0
>>> T[0, 1, 2] = 1.0
>>> ego = MDP.from_tensor(T, labels=[[], [], ["t"]])
>>> prod = build_product(ego, "F t")
>>> res = solve(prod, gamma=0.5, r_th=1.0)
>>> res.status, round(res.value, 6), res.method
('optimal', 1.0, 'fast')
>>> ref = solve(prod, gamma=0.5, r_th=1.0, method="highs")
>>> ref.status, round(ref.value, 6), ref.method
('optimal', 1.0, 'highs')
"""

from __future__ import annotations

import numpy as np

from riskltl.errors import ModelError
from riskltl.mdp.product import Product
from riskltl.mdp.solvers.checks import _check_gamma
from riskltl.mdp.solvers.fast.api import solve_fast
from riskltl.mdp.solvers.result import SynthesisResult

__all__ = ["solve", "METHODS"]

METHODS = ("fast", "highs", "gurobi")  # the accepted values of ``method``; the first is the default


def solve(
    product: Product,
    gamma: float = 0.8,
    r_th: float | None = None,
    r_s: float | None = None,
    r_h: float | None = None,
    K: float = 1.0,
    initial: int | None = None,
    method: str = "fast",
) -> SynthesisResult:
    """Synthesise a risk-aware policy by the LP (``r_th``) or the improved LP (``r_s, r_h, K``).

    Parameters
    ----------
    product
        The product MDP.
    gamma
        Discount factor ``γ ∈ (0, 1)`` (default 0.8).
    r_th
        Risk threshold of eq. lp. Give either ``r_th`` or ``r_s`` and ``r_h``.
    r_s, r_h
        Soft and hard thresholds of eq. improved_lp (``r_s ≤ r_h``); if neither ``r_th`` nor
        these are given, the defaults ``r_s = 1, r_h = 2`` are used.
    K
        Weight of the slack ``ξ`` (default 1, must be > 0).
    initial
        Product state to solve from (default ``product.initial``).
    method
        ``"fast"`` (default) — the exact fast path (a
        :class:`~riskltl.mdp.solvers.fast.LagrangianResult` with its duality certificate);
        ``"highs"`` — the textbook LP in HiGHS; ``"gurobi"`` — the textbook LP in Gurobi (needs
        ``gurobipy``, :class:`~riskltl.errors.MissingExtraError` without it; its free licence
        takes at most 2000 variables and constraints, :class:`~riskltl.errors.SolverError` above).

    Returns
    -------
    SynthesisResult
    """
    if method not in METHODS:
        raise ModelError(f"solve: unknown method {method!r}; expected one of {', '.join(map(repr, METHODS))}")
    gamma = _check_gamma(gamma)
    z0 = product.initial if initial is None else int(initial)
    if not 0 <= z0 < product.num_states:
        raise ModelError(f"solve: initial must lie in [0, {product.num_states - 1}], got {initial}")
    soft: tuple[float, float, float] | None
    if r_th is not None:
        if r_s is not None or r_h is not None:
            raise ModelError("solve: give either r_th (eq. lp) or r_s and r_h (eq. improved_lp), not both")
        r_th = float(r_th)
        if not np.isfinite(r_th):
            raise ModelError(f"solve: r_th must be finite, got {r_th!r}")
        soft = None
        bound = r_th
        params = {"r_th": r_th}
    else:
        r_s = 1.0 if r_s is None else float(r_s)
        r_h = 2.0 if r_h is None else float(r_h)
        K = float(K)
        if not (np.isfinite(r_s) and np.isfinite(r_h)) or r_h < r_s:
            raise ModelError(f"solve: need finite r_s <= r_h, got r_s={r_s!r}, r_h={r_h!r}")
        if not K > 0:
            raise ModelError(f"solve: K must be > 0, got {K!r}")
        soft = (r_s, r_h, K)
        bound = r_h
        params = {"r_s": r_s, "r_h": r_h, "K": K}
    if method == "fast":  # exact Lagrangian / parametric policy iteration (riskltl.mdp.solvers.fast)
        return solve_fast(product, gamma, r_th=r_th, r_s=r_s, r_h=r_h, K=K, initial=z0)
    # the LP paths are imported here: the default fast path then does not import
    # scipy.sparse.linalg and csgraph (a sixth of ``riskltl solve``'s start-up)
    from riskltl.mdp.solvers.gurobi import solve_lp_gurobi
    from riskltl.mdp.solvers.lp import solve_textbook

    backend = solve_lp_gurobi if method == "gurobi" else None
    return solve_textbook(product, gamma, z0, soft, bound, params, method, backend)
