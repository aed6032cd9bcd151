"""The multiplier search at one initial state: ``λ*`` of ``max V s.t. R ≤ r`` from ``z0`` by the
exact chord (Newton) step on the dual ``d(λ) = W_λ(z0) + λ r`` between two bracketing vertices.
"""

from __future__ import annotations

import math

import numpy as np

from riskltl.errors import SolverError
from riskltl.mdp.solvers.fast.certificate import certifier
from riskltl.mdp.solvers.fast.vertices import VertexSet

_MAX_CHORD_STEPS = 200
_GAP_TOL = 1e-9  # stop the multiplier search once the certified gap is this small


def chord_search(vs: VertexSet, z0: int, r: float, gap_tol: float = 0.0):
    """``max V s.t. R ≤ r`` from ``z0``.

    Returns ``(v_lo, v_hi, θ, λ*, certifier, dual)`` (the answer is ``θ v_lo + (1 − θ) v_hi``;
    ``dual`` is an upper bound found on the way, or ``None``), or ``None`` when no vertex
    with ``R(z0) ≤ r`` was found: then only the least-risk vertex can decide.
    """
    if not vs.vertices or not (vs.stacks()[1][:, z0] > r).any():
        # no vertex above r yet: the least multiplier decides whether r binds at all (a vertex
        # above r proves that it does, R being non-increasing in λ)
        v0 = vs.vertex(0.0)
        if v0.risks[z0] <= r:
            return v0, v0, 1.0, 0.0, v0, None
    # an upper bracket: probe along the chord with the do-nothing line (V = R = 0), growing
    for probe in range(4):
        Vm, Rm = vs.stacks()
        if (Rm[:, z0] <= r).any():
            break
        top = vs.vertices[-1]
        if math.isinf(top.lam):
            return None  # even the least risk exceeds r
        if probe == 3:
            vs.vertex(math.inf)
            continue
        Rt, Vt = float(top.risks[z0]), float(top.values[z0])
        lam = max(4.0 * top.lam, Vt / Rt if Rt > 0 else 0.0, top.hi * 1.000001, 1e-12)
        vs.vertex(lam)
    Vm, Rm = vs.stacks()
    if not (Rm[:, z0] <= r).any():
        return None
    # (side of λ* the last new vertex lies on, that of the one before, the last multiplier)
    last: tuple[int, int, float] = (0, 0, 0.0)
    for _ in range(_MAX_CHORD_STEPS):
        Vm, Rm = vs.stacks()
        col = Rm[:, z0]
        k = int(np.argmax(col <= r))  # R is non-increasing along the vertices
        lo_v, hi_v = vs.vertices[k - 1], vs.vertices[k]
        Rl, Rh = col[k - 1], col[k]
        Vl, Vh = Vm[k - 1, z0], Vm[k, z0]
        if Rh >= r:  # exactly on the threshold
            return hi_v, hi_v, 1.0, hi_v.lam if math.isfinite(hi_v.lam) else hi_v.lo, hi_v, None
        theta = (r - Rh) / (Rl - Rh)
        lam_x = max((Vl - Vh) / (Rl - Rh), 0.0)
        cert = certifier(lam_x, [lo_v, hi_v])
        if cert is None and Rl - Rh <= 1e-13 * vs.dec.sR:
            cert = hi_v  # the two lines are parallel at z0: nothing left to mix
            lam_x = hi_v.lam if math.isfinite(hi_v.lam) else hi_v.lo
        if cert is not None:
            return lo_v, hi_v, float(theta), float(lam_x), cert, None
        if gap_tol > 0:
            # stop early once a computed vertex certifies the mixture within gap_tol
            vmix = theta * Vl + (1.0 - theta) * Vh
            lams, res = vs.self_residuals()
            fin = np.isfinite(lams)
            if fin.any():
                d = np.where(fin, Vm[:, z0] - np.where(fin, lams, 0.0) * (Rm[:, z0] - r) + res, np.inf)
                j = int(np.argmin(d))
                if float(d[j]) - vmix <= gap_tol:
                    return lo_v, hi_v, float(theta), vs.vertices[j].lam, vs.vertices[j], float(d[j])
        lam_n = _extrapolated(vs, z0, r, lam_x, lo_v, hi_v, last)
        new = vs.vertex(lam_n)
        if lam_n == lam_x and (new is lo_v or new is hi_v):  # numerical stall: certify with what we have
            return lo_v, hi_v, float(theta), float(lam_x), new, None
        side = 1 if float(new.risks[z0]) <= r else -1
        last = (side, last[0], lam_n) if lam_n == lam_x else (0, 0, 0.0)
    raise SolverError(f"chord search did not terminate in {_MAX_CHORD_STEPS} steps")


def _extrapolated(vs: VertexSet, z0: int, r: float, lam_x: float, lo_v, hi_v, last) -> float:
    """The next multiplier: the chord point ``lam_x``, or, after two chord steps that both
    landed on the same side of ``λ*`` (the far bracket then barely moves the chord: regula
    falsi's one-sided stall), a point past ``lam_x`` by twice its distance from the last
    vertex, meant to land on the far side (at most half-way to the far bracket).

    Any multiplier gives a valid vertex, so the choice affects only how many are computed; an
    overshooting step is followed by plain chord steps, so the search still terminates."""
    side, prev_side, l1 = last[0], last[1], last[2]
    if side == 0 or side != prev_side or not (math.isfinite(lo_v.lam) and math.isfinite(hi_v.lam)):
        return lam_x
    if side < 0:  # both above r: λ* lies beyond lam_x towards hi_v
        far = hi_v.lo
        step = 2.0 * (lam_x - l1)
        return float(lam_x + min(step, 0.5 * (far - lam_x))) if step > 0 and far > lam_x else lam_x
    far = lo_v.hi
    step = 2.0 * (l1 - lam_x)
    return float(lam_x - min(step, 0.5 * (lam_x - far))) if step > 0 and lam_x > far else lam_x
