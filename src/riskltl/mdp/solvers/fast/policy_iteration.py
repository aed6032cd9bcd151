"""Lexicographic policy iteration at one multiplier ``λ`` on a :class:`~riskltl.mdp.solvers.fast.linear._Sub`,
with the optimality interval ``[lo, hi]`` of the policy it ends with (a ratio test).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from riskltl.errors import SolverError
from riskltl.mdp.solvers.fast.linear import _Factor, _Sub
from riskltl.mdp.solvers.fast.lowrank import MAX_NEW_COLUMNS

_EPS = 1e-12  # switching / optimality tolerance, relative to the value scales
_EPS_INTERVAL = 1e-14  # optimality intervals of vertices (see _interval)
_BELL_TARGET = 1e-10  # phase-1 tolerance at most this × (1 − γ) (see _tols)
_EPS_FLOOR = 2e-15  # ... and at least this × the value scale
_MAX_PI_ITERATIONS = 10_000
_GS_AFTER = 3  # Gauss–Seidel improvement from this step on (a cascade of switches)
_CHEAP_SWITCHES = MAX_NEW_COLUMNS  # at most this many switches: exact (low-rank) evaluation


@dataclass(eq=False)
class _Run:
    """Result of policy iteration on a :class:`_Sub` (sub-problem indices)."""

    act: np.ndarray
    V: np.ndarray
    R: np.ndarray
    fac: _Factor | None
    rv: float
    rr: float
    exact: bool
    q: np.ndarray | None = None
    lo: float = 0.0
    hi: float = math.inf
    it: int = 0


def _tols(lam: float, sV: float, sR: float, gamma: float = 0.0) -> tuple[float, float]:
    """Switching tolerances of the two phases.

    Relative to the value scales (``_EPS``), but for phase 1 at most ``_BELL_TARGET·(1 − γ)``:
    the advantages left below it bound the certificate's Bellman term by ``_BELL_TARGET``, so a
    vertex certifies a gap of 1e-9 also where ``1/(1 − γ)`` is large (γ = 0.99); never below
    ``_EPS_FLOOR`` of the scales (rounding of the Q-values).
    """
    if math.isinf(lam):
        return _EPS * sR, _EPS * sV
    scale = sV + lam * sR
    tol1 = max(min(_EPS * scale, _BELL_TARGET * (1.0 - gamma)), _EPS_FLOOR * scale)
    return tol1, _EPS * sR


def _policy_iteration(sub: _Sub, lam: float, start: _Run, sV: float, sR: float, sweeps: int,
                      keep_q: bool) -> _Run:
    """Lexicographic policy iteration at ``lam`` on ``sub``, in two phases (no cycling on ties).

    Phase 1 maximises ``W_λ = V − λR`` (``−R`` at ``λ = ∞``), working on ``W`` alone; phase 2
    keeps only the actions conserving for phase 1 (``Q ≥ W* − tol``) and minimises ``R`` among
    them (maximises ``V`` at ``λ = ∞``). Each phase switches an action only on an improvement
    above its tolerance, so values increase monotonically. While far from converged, phase 1
    evaluates new policies approximately by ``sweeps`` sweeps from the last values
    ("optimistic" PI); a phase ends, and a vertex is returned, only on an exact evaluation
    (sparse LU), so the vertex is exact either way.
    """
    n, A = sub.n, sub.A
    inf = math.isinf(lam)
    tol1, tol2 = _tols(lam, sV, sR, sub.gamma)
    ar = sub.ar
    g = sub.gamma
    # phase-1 reward and offsets: w = 1_G − λc (or −c)
    cw = np.array([0.0, -1.0]) if inf else np.array([1.0, -lam])
    w = sub.rhs0 @ cw
    offw = sub.off @ cw if sub.off is not None else None
    T = sub.T
    act = start.act.copy()
    V, R = start.V, start.R
    W = V * cw[0] + R * cw[1]
    fac, rv, rr, exact = start.fac, start.rv, start.rr, start.exact
    last = fac
    approx_left = 30 if sweeps else 0
    # a warm start from an exact vertex that still switches after a few steps: a cascade
    gs = sub.gs_ok and start.exact
    gs_base: list[np.ndarray] | None = None
    it = 0

    def qw(Wv: np.ndarray) -> np.ndarray:
        y = T @ Wv
        if offw is not None:
            y += offw
        Q = w[:, None] + g * y.reshape(n, A)
        Q.ravel()[sub.unavail] = -np.inf
        return Q

    def exact_eval(a: np.ndarray):
        nonlocal last
        V_, R_, f_, rv_, rr_ = sub.evaluate(a, last)
        last = f_
        return V_, R_, f_, rv_, rr_

    # ---- phase 1
    while True:
        it += 1
        if it > _MAX_PI_ITERATIONS:
            raise SolverError(f"policy iteration at λ={lam!r} did not converge in {_MAX_PI_ITERATIONS} steps")
        Q = qw(W)
        best = Q.max(axis=1)
        sw = best > Q[ar, act] + tol1
        if not sw.any():
            if exact:
                break
            V, R, fac, rv, rr = exact_eval(act)
            W = V * cw[0] + R * cw[1]
            exact = True
            continue
        if gs and it > _GS_AFTER:
            if sub.layers is None:
                sub.set_layers(sub.gs_dist)
            prev_act = act
            if gs_base is None:
                gs_base = _layer_rewards(sub, w, offw)
            act, W = _gauss_seidel(sub, W, act, gs_base, tol1)
            sw = act != prev_act
        else:
            act = np.where(sw, np.argmax(Q, axis=1), act)
        # few switches from a factored policy: an exact evaluation by a low-rank update of its
        # LU is about as cheap as the sweeps and saves the steps they would not settle
        cheap = last is not None and sub.groups is None and int(sw.sum()) <= _CHEAP_SWITCHES
        if approx_left > 0 and not cheap:
            approx_left -= 1
            rows = sub.rows(act)
            Pw = sub.policy_matrix(act)
            b = w + (g * offw[rows] if offw is not None else 0.0)
            for _ in range(sweeps):
                W = b + g * (Pw @ W)
            exact, fac = False, None
        else:
            V, R, fac, rv, rr = exact_eval(act)
            W = V * cw[0] + R * cw[1]
            exact = True
    allowed = Q >= (best - tol1)[:, None]
    del Q  # the (n, A) arrays of a step are 40 MB each at 10⁶ states: keep few alive at once
    # ---- phase 2: among conserving actions, the least R (largest V at λ = ∞)
    while True:
        Y = sub.q(np.column_stack([V, R]))
        QV = sub.goal[:, None] + g * Y[:, 0].reshape(n, A)
        QR = sub.cost[:, None] + g * Y[:, 1].reshape(n, A)
        Yq = Y if keep_q else None
        del Y
        Q2 = QV.copy() if inf else -QR
        Q2[~allowed] = -np.inf
        best2 = Q2.max(axis=1)
        sw = best2 > Q2[ar, act] + tol2
        if not sw.any():
            break
        it += 1
        if it > _MAX_PI_ITERATIONS:
            raise SolverError(f"policy iteration at λ={lam!r} did not converge in {_MAX_PI_ITERATIONS} steps")
        act = np.where(sw, np.argmax(Q2, axis=1), act)
        del Q2
        V, R, fac, rv, rr = exact_eval(act)
    del Q2
    lo, hi = _interval(sub, QV, QR, V, R, sV, sR)
    if inf:
        hi = math.inf
    else:
        lo, hi = min(lo, lam), max(hi, lam)
    if fac is None:
        fac = sub.factor(act, last)
    return _Run(act, V, R, fac, rv, rr, True, Yq, lo, hi, it)


def _layer_rewards(sub: _Sub, w: np.ndarray, offw: np.ndarray | None) -> list[np.ndarray]:
    """Per Gauss–Seidel layer, the ``(n_L, A)`` part of ``Q`` that does not depend on the values:
    ``w + γ·off``, ``−∞`` at the unavailable pairs."""
    assert sub.layers is not None
    out = []
    for idx, _, flat, av in sub.layers:
        b = np.repeat(w[idx], sub.A).reshape(idx.size, sub.A)
        if offw is not None:
            b = b + sub.gamma * offw[flat].reshape(idx.size, sub.A)
        b[~av] = -np.inf
        out.append(b)
    return out


def _gauss_seidel(sub: _Sub, W: np.ndarray, act: np.ndarray, base: list[np.ndarray],
                  tol: float) -> tuple[np.ndarray, np.ndarray]:
    """One improvement pass layer by layer from the goal: each layer's actions are improved on
    the values the layers before it just received, and its values backed up under them
    (``base``: :func:`_layer_rewards`)."""
    assert sub.layers is not None
    W = W.copy()
    act = act.copy()
    g, A = sub.gamma, sub.A
    for (idx, TL, _, _), b in zip(sub.layers, base):
        Q = b + g * (TL @ W).reshape(idx.size, A)
        ar = np.arange(idx.size)
        a0 = act[idx]
        j = Q.argmax(axis=1)
        cur, best = Q[ar, a0], Q[ar, j]
        s = best > cur + tol
        act[idx] = np.where(s, j, a0)
        W[idx] = np.where(s, best, cur)
    return act, W


def _interval(sub: _Sub, QV: np.ndarray, QR: np.ndarray, V: np.ndarray, R: np.ndarray, sV: float,
              sR: float) -> tuple[float, float]:
    """``[lo, hi]``: multipliers where every advantage ``α − λρ ≤ ε'(s_V + λ s_R)``.

    ``ε' = _EPS_INTERVAL`` (below the switching tolerance) keeps the ends close to the true
    breakpoints, so certificates there stay tight; the caller widens the interval to hold the
    vertex's own ``λ`` (where its advantages are below the switching tolerance).
    """
    lo, hi = -math.inf, math.inf
    n, A = QV.shape
    step = max(1, (1 << 20) // max(A, 1))  # in row chunks: bounded temporaries at 10⁶ states
    for s in range(0, n, step):
        e = min(n, s + step)
        a = (QV[s:e] - V[s:e, None]) - _EPS_INTERVAL * sV
        r = (QR[s:e] - R[s:e, None]) + _EPS_INTERVAL * sR
        av = sub.avail[s:e]
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = a / r
        pos = av & (r > 0)
        neg = av & (r < 0)
        if pos.any():
            lo = max(lo, float(ratio[pos].max()))
        if neg.any():
            hi = min(hi, float(ratio[neg].min()))
    return max(lo, 0.0), hi


def _score(r: _Run, lam: float) -> tuple[float, float]:
    if math.isinf(lam):
        return (-float(r.R.mean()), float(r.V.mean()))
    return (float(r.V.mean() - lam * r.R.mean()), -float(r.R.mean()))
