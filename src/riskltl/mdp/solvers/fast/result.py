"""Result types of the fast path: :class:`Vertex` (one deterministic policy optimal on an interval
of multipliers), :class:`LagrangianResult` (a synthesis with its duality certificate) and
:class:`AllInitialResult` (the optimum from every product state).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp

from riskltl.mdp.solvers.fast.policy_iteration import _Run
from riskltl.mdp.solvers.result import SynthesisResult, json_number

__all__ = ["Vertex", "LagrangianResult", "AllInitialResult"]


@dataclass(eq=False)
class Vertex:
    """A deterministic policy optimal for the reward ``1_G − λ c`` from every state.

    Attributes
    ----------
    lam
        The multiplier it was computed at (``inf``: least risk, then largest ``V``).
    actions
        ``(N,)`` action per product state.
    values, risks
        ``(N,)`` exact ``V`` and ``R`` of the policy from every state.
    lo, hi
        The policy is optimal (Bellman residual ≤ ``ε(s_V + λ s_R)``) for every multiplier in
        ``[lo, hi]``; ``lo ≤ lam ≤ hi``.
    residual_v, residual_r
        ``‖b − M x‖∞`` of the two linear solves (evaluation error ≤ residual/(1 − γ)).
    iterations
        Policy-iteration steps that produced it.
    """

    lam: float
    actions: np.ndarray
    values: np.ndarray
    risks: np.ndarray
    lo: float
    hi: float
    residual_v: float
    residual_r: float
    iterations: int
    run: _Run = field(repr=False)  # the sub-problem solution (warm starts, factors)
    adv_grid: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)  # (λ_i, max advantage)

    def vertex_lo_ok(self, lam: float) -> bool:
        """Whether ``lam`` is at or above the lower end of the interval."""
        return lam >= self.lo - 1e-12 * max(1.0, abs(self.lo))


@dataclass(eq=False)
class LagrangianResult(SynthesisResult):
    """A :class:`~riskltl.mdp.solvers.result.SynthesisResult` with the duality certificate.

    Extra attributes
    ----------------
    multiplier
        ``λ*`` (or ``μ`` for the improved LP); ``inf`` when the least-risk vertex is returned.
    objective
        ``V`` (eq. lp) or ``V − Kξ`` (eq. improved_lp) of the returned policy.
    dual_bound
        An upper bound on the optimum: the dual function at ``multiplier`` plus the certifying
        vertex's Bellman and linear-solve residuals over ``1 − γ``; ``nan`` when infeasible.
    gap
        ``dual_bound − objective`` (≥ 0 up to rounding; ≤ 1e-9 means certified optimal).
    weight
        ``θ``: the returned occupation measure is ``θ β_lo + (1 − θ) β_hi``.
    lam_lo, lam_hi
        Multipliers of the two mixed vertices (equal for a deterministic answer).
    risk_lower_bound
        A certified lower bound on the least achievable risk (proves infeasibility).
    min_risk
        As in the base class; when a vertex with ``R(z0) ≤ r`` already proves feasibility, the
        least-risk vertex (and with it ``min_risk`` and ``risk_lower_bound``) is computed on
        first access only, so a feasible solve does not pay for it.
    new_vertices, evaluations
        Vertices and LU factorisations this call had to compute (0 on a cached replan).
    """

    multiplier: float = 0.0
    objective: float = 0.0
    dual_bound: float = math.nan
    gap: float = math.nan
    weight: float = 1.0
    lam_lo: float = 0.0
    lam_hi: float = 0.0
    risk_lower_bound: float = 0.0
    new_vertices: int = 0
    evaluations: int = 0
    _build: Any = field(default=None, repr=False)  # () -> (occupation, policy), run on first access
    _first: Any = field(default=None, repr=False)  # () -> π(z0, ·) without building the matrices
    _least: Any = field(default=None, repr=False)  # () -> (min_risk, risk_lower_bound), run on first access

    # ``min_risk`` and ``risk_lower_bound`` need the least-risk vertex, which a feasible solve
    # does not: computed on first access
    def _lazy_least(self, key: str) -> float:
        d = self.__dict__
        if d.get(key) is None and d.get("_least") is not None:
            d["_min_risk"], d["_risk_lower_bound"] = d["_least"]()
            d["_least"] = None
        return d[key]

    # ``occupation`` and ``policy`` are built on first access (a replan that only needs V, R and
    # the action at z0 does not pay for the (N, A) matrices of the whole product)
    def _lazy(self, key: str) -> sp.csr_array:
        d = self.__dict__
        if d.get(key) is None and d.get("_build") is not None:
            d["_occupation"], d["_policy"] = d["_build"]()
            d["_build"] = None
        return d[key]

    @property  # type: ignore[override,misc]
    def occupation(self) -> sp.csr_array:
        """``(N, A)`` ``csr_array`` of ``β(z, a)`` (built on first access)."""
        return self._lazy("_occupation")

    @occupation.setter
    def occupation(self, value: sp.csr_array | None) -> None:
        self.__dict__["_occupation"] = value

    @property  # type: ignore[override,misc]
    def policy(self) -> sp.csr_array:
        """``(N, A)`` ``csr_array`` of ``π(z, a)`` (built on first access)."""
        return self._lazy("_policy")

    @policy.setter
    def policy(self, value: sp.csr_array | None) -> None:
        self.__dict__["_policy"] = value

    def action_distribution(self, z: int) -> dict[int, float]:
        """``{a: π(z, a)}``; at the initial state without building the whole policy matrix."""
        if z == self.initial and self.__dict__.get("_policy") is None and self._first is not None:
            return self._first()
        return super().action_distribution(z)

    def to_json(self) -> dict[str, Any]:
        """The base keys plus ``method``, ``multiplier``, ``objective``, ``dual_bound`` and
        ``gap``; valid JSON: ``multiplier`` is ``null`` when it is infinite (``λ = ∞``, the
        least-risk vertex of an ``"infeasible"`` result), ``dual_bound`` and ``gap`` are ``null``
        when undefined (``"infeasible"``)."""
        out = super().to_json()
        out.update({
            "method": self.method,
            "multiplier": json_number(self.multiplier),
            "objective": json_number(self.objective),
            "dual_bound": json_number(self.dual_bound),
            "gap": json_number(self.gap),
        })
        return out


def _lazy_float(key: str, doc: str) -> property:
    """A property over ``__dict__[key]`` computed by ``_least`` on first access (attached after
    the dataclass is made, so that the field keeps its plain default in ``__init__``)."""

    def get(self: LagrangianResult) -> float:
        return self._lazy_least(key)

    def put(self: LagrangianResult, value: float | None) -> None:
        self.__dict__[key] = value

    return property(get, put, doc=doc)


LagrangianResult.min_risk = _lazy_float(  # type: ignore[assignment]
    "_min_risk", "The least risk achievable from the initial state (computed on first access).")
LagrangianResult.risk_lower_bound = _lazy_float(  # type: ignore[assignment]
    "_risk_lower_bound", "A certified lower bound on the least achievable risk (computed on first access).")


@dataclass(eq=False)
class AllInitialResult:
    """:func:`~riskltl.mdp.solvers.fast.api.solve_all_initial`: the optimum from every product state.

    Attributes
    ----------
    values, risks, slack, min_risk, objective, dual_bound, gap, multiplier
        ``(N,)`` arrays, entry ``z`` = the result of solving from initial state ``z``.
    feasible
        ``(N,)`` bool; ``status`` gives ``"optimal"``/``"infeasible"`` per state.
    total_s, per_state_s
        Wall time of the whole map [s] and its share per state [s].
    vertices
        Number of distinct vertices (deterministic policies) used.
    """

    values: np.ndarray
    risks: np.ndarray
    slack: np.ndarray
    min_risk: np.ndarray
    objective: np.ndarray
    dual_bound: np.ndarray
    gap: np.ndarray
    multiplier: np.ndarray
    feasible: np.ndarray
    total_s: float
    per_state_s: float
    vertices: int
    gamma: float
    params: dict[str, float]

    @property
    def status(self) -> np.ndarray:
        """``(N,)`` ``"optimal"`` or ``"infeasible"``."""
        return np.where(self.feasible, "optimal", "infeasible")

    def to_json(self) -> dict[str, Any]:
        """The CLI's ``--all-initial --json`` form; valid JSON (``max_gap`` is ``null`` when no
        state is feasible)."""
        finite_gap = self.gap[np.isfinite(self.gap)]
        return {
            "states": int(self.values.size),
            "total_ms": json_number(1e3 * self.total_s),
            "per_state_us": json_number(1e6 * self.per_state_s),
            "vertices": int(self.vertices),
            "feasible": int(self.feasible.sum()),
            "max_gap": json_number(finite_gap.max()) if finite_gap.size else None,
            "value": [json_number(v) for v in self.values],
            "risk": [json_number(r) for r in self.risks],
            "status": self.status.tolist(),
        }

