"""Duality-gap certificates of the fast path: upper bounds on ``W*_λ − W^v_λ`` of a vertex
(Bellman and linear-solve residuals over ``1 − γ``), the vertex certifying a multiplier, and the
dual bounds ``d(μ)`` (eq. lp) and ``D(μ)`` (eq. improved_lp) at ``z0``.
"""

from __future__ import annotations

import math

import numpy as np

from riskltl.mdp.solvers.fast.decomposition import Decomposition
from riskltl.mdp.solvers.fast.policy_iteration import _EPS, _EPS_INTERVAL, _tols
from riskltl.mdp.solvers.fast.result import Vertex

_EXACT_ABOVE = 1e-11  # residual(exact=True) recomputes the advantages only where the cheap bound exceeds this


def fixed_err(dec: Decomposition, lam: float) -> float:
    """The fixed part's share of a residual bound at ``lam`` (its advantage and solve residuals)."""
    rf = dec.run_f
    if rf is None:
        return 0.0
    lamf = 0.0 if math.isinf(lam) else lam
    return lamf * dec.adv_f + rf.rv + lamf * rf.rr


def alpha_rho(dec: Decomposition, v: Vertex) -> tuple[np.ndarray, np.ndarray]:
    """Exact advantages ``α`` (of ``V``) and ``ρ`` (of ``R``) of ``v`` over the available pairs."""
    sub, run = dec.sub, v.run
    assert run.q is not None
    n, A, g = sub.n, sub.A, dec.gamma
    av = sub.avail
    alpha = (sub.goal[:, None] + g * run.q[:, 0].reshape(n, A) - run.V[:, None])[av]
    rho = (sub.cost[:, None] + g * run.q[:, 1].reshape(n, A) - run.R[:, None])[av]
    return alpha, rho


def advantage_grid(dec: Decomposition, v: Vertex) -> tuple[np.ndarray, np.ndarray] | None:
    """Exact max advantages ``max(α − λρ)`` at 9 multipliers spanning ``v``'s interval; the
    function is convex, so interpolating them bounds it in between (cheap certificates)."""
    if dec.sub.n == 0:
        return None
    lo = max(v.lo, 0.0)
    hi = v.hi if math.isfinite(v.hi) else 64.0 * lo + 10.0
    if not hi > lo:
        hi = lo
    lams = np.unique(np.concatenate([np.linspace(lo, hi, 9), [v.lam] if math.isfinite(v.lam) else []]))
    alpha, rho = alpha_rho(dec, v)
    vals = np.array([max(float((alpha - x * rho).max()), 0.0) for x in lams])
    return lams, vals


def residual(dec: Decomposition, v: Vertex, lam: float, exact: bool = False) -> float:
    """Upper bound on ``W*_λ − W^v_λ`` (any state) for ``λ`` in ``v``'s interval.

    ``(max advantage + evaluation error)/(1 − γ)``; the advantage is computed exactly from
    the stored Q-values on small models (``exact``: always so; else interpolated on the
    vertex's advantage grid where it has one), else bounded by the optimality tolerance.
    """
    lamf = 0.0 if math.isinf(lam) else lam
    ev = v.residual_v + lamf * v.residual_r
    run = v.run
    grid = v.adv_grid
    if exact:
        cheap = residual(dec, v, lam)
        if cheap <= _EXACT_ABOVE or run.q is None or math.isinf(lam) or not dec.sub.n:
            return cheap
        alpha, rho = alpha_rho(dec, v)
        bell = max(float((alpha - lam * rho).max()), 0.0)
        return min(cheap, (bell + ev + fixed_err(dec, lam)) / (1.0 - dec.gamma))
    if grid is not None and grid[0][0] <= lam <= grid[0][-1]:
        xs, ys = grid
        j = min(int(np.searchsorted(xs, lam, side="right")), xs.size - 1)
        i = max(j - 1, 0)
        if xs[j] > xs[i]:
            bell = float(ys[i] + (ys[j] - ys[i]) * (lam - xs[i]) / (xs[j] - xs[i]))
        else:
            bell = float(max(ys[i], ys[j]))
    elif run.q is not None and not math.isinf(lam) and dec.sub.n:
        alpha, rho = alpha_rho(dec, v)
        bell = max(float((alpha - lam * rho).max()), 0.0)
    else:
        # on the interval the advantages are below the switching tolerance; outside it they
        # grow at most by |ρ| ≤ s_R per unit of λ
        out = max(0.0, v.lo - lamf, lamf - v.hi) if not math.isinf(lam) else 0.0
        # the switching tolerance at the vertex's own multiplier (_tols grows with λ), or the
        # interval test's, whichever is larger, plus the drift outside the interval
        lam_t = max(lamf, v.lam) if math.isfinite(v.lam) else lamf
        tol = max(_tols(lam_t, dec.sV, dec.sR, dec.gamma)[0], _EPS_INTERVAL * (dec.sV + lam_t * dec.sR))
        bell = (tol if not math.isinf(lam) else _EPS * (dec.sV + lamf * dec.sR)) + out * dec.sR
    return (bell + ev + fixed_err(dec, lam)) / (1.0 - dec.gamma)


def risk_residual(dec: Decomposition, v: Vertex) -> float:
    """Upper bound on ``R^v − R*`` for the least-risk vertex (any state)."""
    rr = max(v.residual_r, dec.run_f.rr if dec.run_f is not None else 0.0)
    return (_EPS * dec.sR + rr) / (1.0 - dec.gamma)


def certifier(lam: float, cands: list[Vertex]) -> Vertex | None:
    """The first of ``cands`` whose optimality interval holds ``lam`` (up to rounding), or ``None``."""
    for v in cands:
        slack = 1e-12 * max(1.0, abs(lam)) if math.isfinite(lam) else 0.0
        if v.lo - slack <= lam <= v.hi + slack:
            return v
    return None


def residual_vec(dec: Decomposition, vertices: list[Vertex], cv: np.ndarray, lx: np.ndarray) -> np.ndarray:
    """:func:`residual` by the tolerance bound, for many (vertex, λ) pairs at once."""
    rv = np.array([v.residual_v for v in vertices])[cv]
    rr = np.array([v.residual_r for v in vertices])[cv]
    lo = np.array([v.lo for v in vertices])[cv]
    hi = np.array([v.hi for v in vertices])[cv]
    lamf = np.where(np.isfinite(lx), lx, 0.0)
    out = np.maximum(0.0, np.maximum(lo - lamf, np.where(np.isfinite(hi), lamf - hi, 0.0)))
    fixed = np.array([fixed_err(dec, x) for x in lamf]) if dec.run_f is not None else 0.0
    vl = np.array([v.lam if math.isfinite(v.lam) else 0.0 for v in vertices])[cv]
    lam_t = np.maximum(lamf, vl)
    tol = np.array([_tols(float(x), dec.sV, dec.sR, dec.gamma)[0] for x in lam_t])
    tol = np.maximum(tol, _EPS_INTERVAL * (dec.sV + lam_t * dec.sR))
    tol = np.where(np.isfinite(lx), tol, _EPS * (dec.sV + lamf * dec.sR))
    return (tol + out * dec.sR + rv + lamf * rr + fixed) / (1.0 - dec.gamma)


def dual_bound(dec: Decomposition, cert: Vertex, z0: int, lam: float, r: float,
               soft: tuple[float, float, float] | None = None) -> tuple[float, float]:
    """``(dual bound, μ)`` from the vertex ``cert`` optimal at ``lam``.

    LP: ``d(μ) = W_μ(z0) + μ r``; improved LP: ``D(μ) = W_μ(z0) + μ r_s +
    max(0, μ − K)(r_h − r_s)``; each plus ``cert``'s residual bound. For the least-risk
    vertex every ``μ ≥ lo`` is valid and the best of a few is taken (the interval edge is
    where its advantage bound is loosest).
    """
    lam0 = cert.lo if math.isinf(lam) else lam
    lams = [lam0]
    if math.isinf(cert.lam):
        base = max(lam0, cert.lo, 0.0)
        lams += [base * f + d for f, d in ((1.5, 1e-3), (2.0, 1e-2), (4.0, 0.1), (16.0, 1.0))]
        if soft is not None:
            lams += [x for x in (soft[2], 1.5 * soft[2], 2 * soft[2], 4 * soft[2]) if cert.vertex_lo_ok(x)]
    V0, R0 = float(cert.values[z0]), float(cert.risks[z0])
    best = (math.inf, lam0)
    for mu in lams:
        if soft is None:
            extra = mu * r
        else:
            extra = mu * soft[0] + max(0.0, mu - soft[2]) * (soft[1] - soft[0])
        d = V0 - mu * R0 + extra + residual(dec, cert, mu, exact=True)
        if d < best[0]:
            best = (d, mu)
    return best
