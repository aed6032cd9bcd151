"""Low-rank updates of a policy's LU factors (Sherman–Morrison–Woodbury): the factors of
``M = I − γ P_π`` for a policy that differs from a factored base policy in ``k`` states, from the
base's factors, ``k`` columns ``M_base⁻¹ e_z`` (cached per base) and a ``k × k`` capacitance matrix.

Two vertices of the parametric problem at nearby multipliers differ in a few states (2–30 at
2 880 product states), and so do the successive policies of a warm-started policy iteration; a
new sparse LU there costs about 30 solves with the base's factors. The update is exact up to
rounding (``M`` is strictly diagonally dominant, so ``I + D M_base⁻¹ S`` is well conditioned),
and every evaluation's residual ``‖b − M x‖∞`` is measured against ``M`` itself and enters the
certificate, as for a fresh LU.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["ColumnCache", "LowRankFactor", "MAX_NEW_COLUMNS", "MAX_RANK", "diagonal_pair"]

MAX_NEW_COLUMNS = 24  # columns M_base⁻¹ e_z solved per update: beyond this a new LU is cheaper
MAX_RANK = 64  # states differing from the base: beyond this a new LU is cheaper than the solves
_MAX_CACHE_ENTRIES = 4_000_000  # n × cached columns per base (8 B each)


class ColumnCache:
    """Columns ``M_base⁻¹ e_z`` of one base factor, computed on demand and kept.

    Parameters
    ----------
    base
        The base factor (``solve(B)`` solves ``M_base X = B``).
    n
        Number of states.
    """

    def __init__(self, base: Any, n: int):
        self.base = base
        self.n = n
        self.pos = np.full(n, -1, dtype=np.int64)
        self.cols = np.empty((n, 0))
        self.cap = max(1, min(512, _MAX_CACHE_ENTRIES // max(n, 1)))

    def columns(self, zs: np.ndarray) -> np.ndarray | None:
        """``M_base⁻¹ [e_z for z in zs]`` as an ``(n, k)`` array, or ``None`` when that would
        need more than :data:`MAX_NEW_COLUMNS` new solves or exceed the cache."""
        if zs.size > MAX_RANK:
            return None
        miss = zs[self.pos[zs] < 0]
        if miss.size > MAX_NEW_COLUMNS or self.cols.shape[1] + miss.size > self.cap:
            return None
        if miss.size:
            E = np.zeros((self.n, miss.size))
            E[miss, np.arange(miss.size)] = 1.0
            new = self.base.solve(E)
            self.pos[miss] = self.cols.shape[1] + np.arange(miss.size)
            self.cols = np.hstack([self.cols, new]) if self.cols.size else np.ascontiguousarray(new)
        return self.cols[:, self.pos[zs]]


class LowRankFactor:
    """Solves with ``M = M_base + S D`` (rows ``zs`` replaced) by the Woodbury identity.

    ``solve(B)`` returns ``X`` with ``M X = B``; ``solve_t(b)`` returns ``y`` with ``Mᵀ y = b``,
    as the base factor does.

    Parameters
    ----------
    base
        The base factor (a plain LU).
    zs
        ``(k,)`` states whose rows differ from the base's.
    D
        ``(k, n)`` sparse ``M[zs] − M_base[zs]``.
    Z
        ``(n, k)`` ``M_base⁻¹ S`` (``S`` the columns ``e_z``, ``z ∈ zs``).
    act
        The policy this factor belongs to.
    """

    def __init__(self, base: Any, zs: np.ndarray, D: Any, Z: np.ndarray, act: np.ndarray):
        self.base = base
        self.zs = zs
        self.D = D
        self.Z = Z
        self.act = act
        self.sub = base.sub
        self.acts = None
        self.lus = base.lus
        self.nnz = int(base.nnz + Z.size // 2)
        # the capacitance matrix (k ≤ MAX_RANK); solved by numpy per call: SciPy's lu_solve goes
        # through threaded LAPACK, which costs milliseconds on a loaded machine for k × 2 systems
        self._C = np.eye(zs.size) + np.asarray(D @ Z)
        self._Ci: np.ndarray | None = None  # its inverse, once a replan asks for a diagonal entry

    def solve(self, B: np.ndarray) -> np.ndarray:
        Y = self.base.solve(B)
        DY = np.asarray(self.D @ Y)
        return Y - self.Z @ np.linalg.solve(self._C, DY)

    def diag(self, i: int) -> float:
        """``(M⁻¹)_ii`` from one solve with the base: ``x_i − Z_i C⁻¹ D x``, ``x = M_base⁻¹ e_i``."""
        e = np.zeros(self.Z.shape[0])
        e[i] = 1.0
        return self.diag_from(self.base.solve(e), i)

    def diag_from(self, x: np.ndarray, i: int) -> float:
        """``(M⁻¹)_ii`` given ``x = M_base⁻¹ e_i``."""
        if self._Ci is None:
            self._Ci = np.linalg.inv(self._C)
        return float(x[i] - self.Z[i] @ (self._Ci @ np.asarray(self.D @ x)))

    def solve_t(self, b: np.ndarray) -> np.ndarray:
        w = self.base.solve_t(b)
        u = np.linalg.solve(self._C.T, w[self.zs])
        return w - self.base.solve_t(np.asarray(self.D.T @ u))


def diagonal_pair(f1: Any, f2: Any, i: int) -> tuple[float, float]:
    """``((M₁⁻¹)_ii, (M₂⁻¹)_ii)`` of two factors; one solve when they share a base LU (two
    vertices at nearby multipliers usually do), else one each."""
    c1, c2 = _diag_cache(f1), _diag_cache(f2)
    if i in c1 and i in c2:  # a replan at a state visited before (the closed loop returns)
        return c1[i], c2[i]
    b1 = f1.base if isinstance(f1, LowRankFactor) else f1
    b2 = f2.base if isinstance(f2, LowRankFactor) else f2
    if b1 is not b2 or getattr(b1, "act", None) is None:
        d1 = c1[i] if i in c1 else f1.diag(i)
        d2 = c2[i] if i in c2 else f2.diag(i)
    else:
        e = np.zeros(b1.sub.n)
        e[i] = 1.0
        x = b1.solve(e)
        d1, d2 = (f.diag_from(x, i) if isinstance(f, LowRankFactor) else float(x[i]) for f in (f1, f2))
    c1[i], c2[i] = d1, d2
    return d1, d2


def _diag_cache(f: Any) -> dict[int, float]:
    c = getattr(f, "_diag", None)
    if c is None:
        c = f._diag = {}
    return c
