"""The answer of the fast path as a policy: the mixture ``θ β_lo + (1 − θ) β_hi`` of two vertices'
occupation measures from ``z0``, its stationary policy ``π(z, a) = β(z, a)/β(z)`` (eq. oc_policy),
built lazily, and its first action without building the ``(N, A)`` matrices.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from riskltl.mdp.solvers.fast.lowrank import diagonal_pair
from riskltl.mdp.solvers.fast.result import Vertex
from riskltl.mdp.solvers.fast.vertices import VertexSet


def assemble(vs: VertexSet, z0: int, vl: Vertex, vh: Vertex, theta: float):
    """``(V, R, θ, (build, first))`` of the mixture ``θ vl + (1 − θ) vh`` from ``z0``; ``build()``
    gives ``(occupation, policy)`` and ``first()`` gives ``π(z0, ·)``.

    ``β = θ β_lo + (1 − θ) β_hi`` (``β_v = (I − γP_v)^{-T} e_z0``) and ``π = β(z, a)/β(z)``
    where ``β(z) > 0``; elsewhere the least-risk action, as :func:`riskltl.mdp.solvers.synthesis.solve`.
    """
    if theta >= 1.0 or vl is vh:
        vh, theta = vl, 1.0
    elif theta <= 0.0:
        vl, theta = vh, 1.0
    if vl is vh:
        V, R = float(vl.values[z0]), float(vl.risks[z0])
    else:
        V = float(theta * vl.values[z0] + (1.0 - theta) * vh.values[z0])
        R = float(theta * vl.risks[z0] + (1.0 - theta) * vh.risks[z0])
    cache: dict = {}
    return V, R, theta, ((lambda: _matrices(vs, z0, vl, vh, theta, cache)),
                         (lambda: _first_action(vs, z0, vl, vh, theta, cache)))


def _beta_var(vs: VertexSet, v: Vertex, z0: int, cache: dict | None = None) -> np.ndarray:
    """The occupation measure of vertex ``v`` from ``z0`` on the variable states."""
    dec = vs.dec
    key = (id(v), z0)
    if cache is not None and key in cache:
        return cache[key]
    n = dec.sub.n
    if dec.vi is not None and dec.fixed[z0]:
        bv = np.zeros(n)
    else:
        e = np.zeros(n)
        e[z0 if dec.vi is None else int(np.searchsorted(dec.vi, z0))] = 1.0
        bv = np.maximum(vs.factor(v).solve_t(e), 0.0)
    if cache is not None:
        cache[key] = bv
    return bv


def _beta(vs: VertexSet, v: Vertex, z0: int, cache: dict | None = None) -> np.ndarray:
    """Occupation measure ``β(z) = Σ_t γ^t P(z_t = z)`` of vertex ``v`` from ``z0``."""
    dec = vs.dec
    bv = _beta_var(vs, v, z0, cache)
    if dec.vi is None:
        return bv.copy()
    rf = dec.run_f
    assert rf is not None and rf.fac is not None
    bf_rhs = np.zeros(dec.fi.size)
    if dec.fixed[z0]:
        bf_rhs[np.searchsorted(dec.fi, z0)] = 1.0
    else:
        assert dec.Tvf is not None
        P = dec.Tvf[dec.sub.rows(v.run.act)]
        bf_rhs += dec.gamma * (P.T @ bv)
    bf = np.maximum(rf.fac.solve_t(bf_rhs), 0.0)
    return dec.full(bv, bf)


def _first_action(vs: VertexSet, z0: int, vl: Vertex, vh: Vertex, theta: float, cache: dict) -> dict[int, float]:
    """``π(z0, ·)`` of the mixture, from the two occupation measures at ``z0`` only."""
    dec = vs.dec
    a1, a2 = int(vl.actions[z0]), int(vh.actions[z0])
    if vl is vh or a1 == a2:
        return {a1: 1.0}
    i = z0 if dec.vi is None else int(np.searchsorted(dec.vi, z0))
    if dec.vi is not None and dec.fixed[z0]:
        return {a1: 1.0} if theta > 0 else {a2: 1.0}
    # β_v(z0) at z0 itself is the diagonal entry (I − γP_v)⁻¹[z0, z0]: one solve per vertex
    d1, d2 = diagonal_pair(vs.factor(vl), vs.factor(vh), i)
    b1 = theta * max(d1, 0.0)
    b2 = (1.0 - theta) * max(d2, 0.0)
    out = {a1: b1 / (b1 + b2), a2: b2 / (b1 + b2)}
    return {a: p for a, p in out.items() if p > 0}


def _matrices(vs: VertexSet, z0: int, vl: Vertex, vh: Vertex, theta: float,
              cache: dict | None = None) -> tuple[sp.csr_array, sp.csr_array]:
    """``(occupation, policy)`` of the mixture as ``(N, A)`` ``csr_array``s."""
    dec = vs.dec
    N, A = dec.N, dec.A
    a1 = vl.actions
    b1 = _beta(vs, vl, z0, cache)
    if vl is vh:
        a2, b2 = a1, np.zeros(N)
    else:
        b1 *= theta
        a2 = vh.actions
        b2 = (1.0 - theta) * _beta(vs, vh, z0, cache)
    tot = b1 + b2
    pos = tot > 0
    two = pos & (a1 != a2) & (b1 > 0) & (b2 > 0)
    fb = vs.vertex(math.inf).actions if not pos.all() else a1
    lo_is_1 = a1 < a2
    c_first = np.where(pos, np.where(two, np.where(lo_is_1, a1, a2), np.where(b1 > 0, a1, a2)), fb)
    o_first = np.where(two, np.where(lo_is_1, b1, b2), tot)
    cnt = 1 + two.astype(np.int64)
    ptr = np.zeros(N + 1, dtype=np.int64)
    np.cumsum(cnt, out=ptr[1:])
    first = ptr[:-1]
    nnz = int(ptr[-1])
    cols = np.empty(nnz, dtype=np.int32)
    occ_d = np.empty(nnz)
    cols[first] = c_first
    occ_d[first] = o_first
    t = np.flatnonzero(two)
    if t.size:
        cols[first[t] + 1] = np.where(lo_is_1[t], a2[t], a1[t])
        occ_d[first[t] + 1] = np.where(lo_is_1[t], b2[t], b1[t])
    with np.errstate(divide="ignore", invalid="ignore"):
        pol_d = np.where(np.repeat(pos, cnt), occ_d / np.repeat(tot, cnt), 1.0)
    if nnz < 2**31:
        ptr = ptr.astype(np.int32)
    pol = sp.csr_array((pol_d, cols, ptr), shape=(N, A))
    occ = sp.csr_array((occ_d, cols.copy(), ptr.copy()), shape=(N, A))
    occ.eliminate_zeros()
    return occ, pol
