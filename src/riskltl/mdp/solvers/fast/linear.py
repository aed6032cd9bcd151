"""Sparse linear algebra of the fast path: the sub-problem :class:`_Sub` on the states whose
value depends on the policy, LU factors of ``I − γ P_π`` (:class:`_Factor`, one LU or one per
diagonal block of the block-triangular order), and the restriction :func:`_restrict` of the
transition matrix to a set of states.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from riskltl.mdp.solvers.fast.graph import _topological_labels
from riskltl.mdp.solvers.fast.lowrank import ColumnCache, LowRankFactor

_BLOCK_MIN_STATES = 20_000  # below this, one LU of the whole system
_GROUP_MIN_STATES = 1_500  # strongly connected components are merged into groups this large
_GATHER_MAX_NNZ = 200_000  # policy rows gathered by numpy up to this many entries of T, then by SciPy
_SCIPY_RESTRICT_NNZ = 2_000_000  # _restrict by SciPy's fancy indexing up to this many entries
_DENSE_MAX_STATES = 64  # LU by a dense inverse up to this many states
_NATURAL_FILL = 20.0  # natural column order while its LU fill is at most this times nnz(M)


_HEAP_LIMITED = False


def _limit_heap_growth() -> None:
    """On glibc, serve allocations of 256 KiB and more by ``mmap`` (a fixed threshold).

    SuperLU allocates and frees a workspace per factorisation; with glibc's adaptive threshold
    those land on the heap and fragment it, so the resident memory of a long policy iteration
    grows to several times its live data (3× at 10⁴ states with the all-initial map, 2× at
    10⁶). Called once, for products of 50 000 state-action pairs or more; it changes the
    allocator of the whole process (large blocks are then mapped and unmapped: a few percent
    slower); elsewhere (or if it fails) nothing changes.
    """
    global _HEAP_LIMITED
    if _HEAP_LIMITED:
        return
    _HEAP_LIMITED = True
    try:
        import ctypes
        import ctypes.util

        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        libc.mallopt(-3, 256 * 1024)  # M_MMAP_THRESHOLD
    except Exception:  # not glibc: leave the allocator alone
        pass


def _release_free_heap() -> None:
    """On glibc, hand the free parts of the heap back to the system (``malloc_trim``).

    A product build frees many mid-sized arrays (its per-layer temporaries, below glibc's mmap
    threshold) that stay resident in the heap: about 1 GB at 10⁶ states, on which the solver's
    own peak would otherwise stack. Elsewhere (or if it fails) nothing happens.
    """
    try:
        import ctypes
        import ctypes.util

        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        libc.malloc_trim(0)
    except Exception:  # not glibc
        pass


class _DenseLU:
    """SuperLU's interface (``solve(B, trans)``, ``nnz``) for a tiny matrix, by its dense inverse:
    a solve of a model of a few dozen states then needs neither SuperLU nor the import of
    ``scipy.sparse.linalg`` (about a sixth of ``riskltl solve``'s start-up)."""

    def __init__(self, A: sp.csc_array):
        self.inv = np.linalg.inv(A.toarray())
        self.nnz = int(self.inv.size)

    def solve(self, B: np.ndarray, trans: str = "N") -> np.ndarray:
        return (self.inv.T if trans == "T" else self.inv) @ B


def _splu_colamd(A: sp.csc_array) -> Any:
    import scipy.sparse.linalg as spla

    return spla.splu(A)


class _Factor:
    """LU factors of ``M = I − γ P_π`` (one deterministic policy) on a :class:`_Sub` problem.

    ``solve(B)`` returns ``X`` with ``M X = B``; ``solve_t(b)`` returns ``y`` with
    ``Mᵀ y = b`` (occupation measures). Either one LU of the whole matrix, or one per diagonal
    block of the block lower-triangular permutation of ``M`` (groups of strongly connected
    components in topological order, sinks first); each block keeps its actions, so a later
    policy that agrees on a block reuses that block's LU.
    """

    def __init__(self, lus: list[Any], offs: list[sp.csr_array | None], acts: list[np.ndarray] | None,
                 sub: "_Sub", act: np.ndarray | None = None):
        self.lus = lus
        self.offs = offs
        self.acts = acts
        self.sub = sub
        self.act = act  # the policy (one LU only: the base of low-rank updates)
        self.columns: ColumnCache | None = None
        self.nnz = int(sum(lu.nnz for lu in lus))

    def solve(self, B: np.ndarray) -> np.ndarray:
        sub = self.sub
        if sub.groups is None:
            return self.lus[0].solve(B, trans="T")
        Bp = B[sub.order]
        X = np.empty_like(Bp)
        G = sub.groups
        for g, lu in enumerate(self.lus):
            s, e = int(G[g]), int(G[g + 1])
            rhs = Bp[s:e]
            O = self.offs[g]
            if O is not None:
                rhs = rhs - O @ X[:s]
            X[s:e] = lu.solve(np.ascontiguousarray(rhs), trans="T")
        return X[sub.pos]

    def diag(self, i: int) -> float:
        """``(M⁻¹)_ii``: the discounted visits of state ``i`` from ``i`` (one solve)."""
        e = np.zeros(self.sub.n)
        e[i] = 1.0
        return float(self.solve(e)[i])

    def solve_t(self, b: np.ndarray) -> np.ndarray:
        sub = self.sub
        if sub.groups is None:
            return self.lus[0].solve(b)
        rhs = np.array(b[sub.order], dtype=float)
        Y = np.empty_like(rhs)
        G = sub.groups
        for g in range(len(self.lus) - 1, -1, -1):
            s, e = int(G[g]), int(G[g + 1])
            y = self.lus[g].solve(np.ascontiguousarray(rhs[s:e]))
            Y[s:e] = y
            O = self.offs[g]
            if O is not None:
                rhs[:s] -= O.T @ y
        return Y[sub.pos]


class _Sub:
    """An MDP on ``n`` states with state rewards ``[1_G, c]`` and per-pair offsets.

    ``Q(z, a) = [1_G, c](z) + γ (T(z, a)·X + off(z, a))``: ``off`` carries the exact values of
    the states solved once and for all (the goal set and the states that cannot reach it).
    """

    def __init__(self, T: sp.csr_array, off: np.ndarray | None, goal: np.ndarray, cost: np.ndarray,
                 avail: np.ndarray, gamma: float, blocks: bool):
        self.T = T
        self.off = off
        self.n, self.A = avail.shape
        self.goal = goal
        self.cost = cost
        self.avail = avail
        self.gamma = gamma
        self.rhs0 = np.column_stack([goal, cost])
        self.unavail = np.flatnonzero(~avail.ravel())  # flat (n·A) indices of unavailable pairs
        self.ar = np.arange(self.n)
        self.evaluations = 0  # sparse LU factorisations
        self.updates = 0  # low-rank updates of a factor instead of a new LU
        self.permc: str | None = None  # SuperLU column order (chosen on the first LU)
        self.order: np.ndarray | None = None  # states in topological block order (sinks first)
        self.pos: np.ndarray | None = None  # inverse of order
        self.groups: np.ndarray | None = None  # block boundaries in that order
        self.group_start: np.ndarray | None = None
        self.layers: list[tuple[np.ndarray, sp.csr_array, np.ndarray, np.ndarray]] | None = None
        self.gs_ok = False  # Gauss–Seidel improvement steps allowed (policy_iteration)
        self.gs_dist: np.ndarray | None = None  # the hop distances its layers come from
        if blocks and self.n >= _BLOCK_MIN_STATES:
            self._blocks()

    def set_layers(self, dist: np.ndarray) -> None:
        """Gauss–Seidel layers: the states by hop distance to the goal (nearest first), each with
        its rows of ``T``, their flat pair indices and availability (small models only)."""
        order = np.argsort(dist, kind="stable")
        d = dist[order]
        cuts = np.concatenate([[0], np.flatnonzero(np.diff(d)) + 1, [order.size]])
        A = self.A
        flat_all = (order[:, None] * A + np.arange(A)[None, :]).ravel()
        Tp = self.T[flat_all]  # the rows in layer order, gathered once
        ip, ind, dat = Tp.indptr, Tp.indices, Tp.data
        out = []
        for a, b in zip(cuts[:-1], cuts[1:]):
            r0, r1 = int(a) * A, int(b) * A
            e0, e1 = int(ip[r0]), int(ip[r1])
            TL = sp.csr_array((dat[e0:e1], ind[e0:e1], ip[r0:r1 + 1] - e0), shape=(r1 - r0, self.n))
            out.append((order[a:b], TL, flat_all[r0:r1], self.avail[order[a:b]]))
        self.layers = out

    def union_graph(self) -> sp.csr_array:
        """State graph ``z → z'`` for any action, each edge once (float64 data, as SciPy's graph
        routines want it: the duplicates of the ``A`` actions are merged first, so the graph
        holds about a third of ``T``'s entries at 10⁵–10⁶ states and is built and searched
        faster than the raw pattern)."""
        T = self.T
        U = sp.csr_array((np.ones(T.nnz, dtype=np.int8), T.indices.copy(), T.indptr[:: self.A].copy()),
                         shape=(self.n, self.n))
        U.sum_duplicates()
        return sp.csr_array((np.ones(U.nnz), U.indices, U.indptr), shape=(self.n, self.n))

    def _blocks(self) -> None:
        """Groups of strongly connected components in topological order, sinks first."""
        n = self.n
        U = self.union_graph()
        from scipy.sparse import (
            csgraph,  # here: it imports scipy.sparse.linalg (start-up cost)
        )

        ncomp, lab = csgraph.connected_components(U, directed=True, connection="strong")
        if ncomp < 2:
            return
        src = np.repeat(self.ar, np.diff(U.indptr))
        if np.any(lab[src] < lab[U.indices]):  # scipy numbers sinks first; make sure of it
            lab = _topological_labels(U, lab, ncomp)
        order = np.argsort(lab, kind="stable")
        sizes = np.bincount(lab, minlength=ncomp)
        bounds = [0]
        acc = 0
        for s in sizes:
            acc += int(s)
            if acc - bounds[-1] >= _GROUP_MIN_STATES:
                bounds.append(acc)
        if bounds[-1] != n:
            if len(bounds) > 1 and n - bounds[-1] < _GROUP_MIN_STATES // 2:
                bounds[-1] = n
            else:
                bounds.append(n)
        if len(bounds) <= 2:
            return
        self.order = order
        self.pos = np.empty(n, dtype=np.int64)
        self.pos[order] = np.arange(n)
        self.groups = np.array(bounds, dtype=np.int64)
        self.group_start = self.groups[np.repeat(np.arange(len(bounds) - 1), np.diff(self.groups))]

    # ------------------------------------------------------------------ matrices
    def rows(self, act: np.ndarray) -> np.ndarray:
        return self.ar * self.A + act

    def rhs(self, act: np.ndarray) -> np.ndarray:
        if self.off is None:
            return self.rhs0
        return self.rhs0 + self.gamma * self.off[self.rows(act)]

    def q(self, X: np.ndarray) -> np.ndarray:
        Y = self.T @ X
        if self.off is not None:
            Y += self.off
        return Y

    def policy_matrix(self, act: np.ndarray) -> sp.csr_array:
        """``P_act``: the rows of ``T`` the policy ``act`` selects, as an ``(n, n)`` CSR array
        (gathered directly: SciPy's fancy row indexing costs more than the sweeps at 10³ states)."""
        T = self.T
        rows = self.rows(act)
        if T.nnz > _GATHER_MAX_NNZ:  # SciPy's C++ row gather wins once the fixed costs are small
            return sp.csr_array(T[rows])
        st = T.indptr[rows].astype(np.int64)
        ln = T.indptr[rows + 1].astype(np.int64) - st
        ptr = np.zeros(rows.size + 1, dtype=np.int64)
        np.cumsum(ln, out=ptr[1:])
        idx = np.repeat(st - ptr[:-1], ln) + np.arange(int(ptr[-1]), dtype=np.int64)
        it = T.indices.dtype
        return sp.csr_array((T.data[idx], T.indices[idx], ptr.astype(it)), shape=(self.n, T.shape[1]))

    def sweep(self, act: np.ndarray, X: np.ndarray, m: int) -> np.ndarray:
        """``m`` steps of ``X ← rhs + γ P_act X`` (an approximate policy evaluation)."""
        P = self.policy_matrix(act)
        B = self.rhs(act)
        g = self.gamma
        for _ in range(m):
            X = B + g * (P @ X)
        return X

    def _m_rows(self, zs: np.ndarray, act: np.ndarray, perm: bool):
        """CSR arrays (data, cols, ptr) of the rows ``zs`` of ``M = I − γP_act``; columns permuted
        and the diagonal placed at position ``zs`` when ``perm``."""
        T = self.T
        rows = zs * self.A + act[zs]
        st = T.indptr[rows].astype(np.int64)
        ln = (T.indptr[rows + 1] - st).astype(np.int64)
        ln1 = ln + 1
        ptr = np.zeros(zs.size + 1, dtype=np.int64)
        np.cumsum(ln1, out=ptr[1:])
        tot = int(ptr[-1])
        k = np.arange(tot, dtype=np.int64) - np.repeat(ptr[:-1], ln1)
        isdiag = k == np.repeat(ln, ln1)
        src = (np.repeat(st, ln1) + k)[~isdiag]
        cols = np.empty(tot, dtype=np.int64)
        dat = np.empty(tot)
        c = T.indices[src]
        pos = self.pos
        if perm:
            assert pos is not None
        cols[~isdiag] = pos[c] if perm else c  # type: ignore[index]
        dat[~isdiag] = -self.gamma * T.data[src]
        cols[isdiag] = pos[zs] if perm else zs  # type: ignore[index]
        dat[isdiag] = 1.0
        return dat, cols, ptr

    def _update(self, prev: Any, act: np.ndarray) -> LowRankFactor | _Factor | None:
        """``prev``'s base LU updated to ``act`` (Woodbury), or ``None`` when a new LU is cheaper."""
        base = prev.base if isinstance(prev, LowRankFactor) else prev
        if base is None or base.sub is not self or base.act is None:
            return None
        zs = np.flatnonzero(act != base.act)
        if zs.size == 0:
            return base
        if base.columns is None:
            base.columns = ColumnCache(base, self.n)
        Z = base.columns.columns(zs)
        if Z is None:
            return None
        T, A = self.T, self.A
        # M[zs] − M_base[zs] = −γ (P_act[zs] − P_base[zs]) (the identity rows cancel)
        D = (T[zs * A + base.act[zs]] - T[zs * A + act[zs]]) * self.gamma
        self.updates += 1
        return LowRankFactor(base, zs, sp.csr_array(D), Z, act.copy())

    def _splu(self, M: sp.csc_array) -> Any:
        """SuperLU of ``M`` in this problem's column order: the natural one (the product's states
        are numbered by BFS layers, so its fill is low: 0.3–0.7× COLAMD's at 300–5 000 states,
        without COLAMD's ordering cost), unless its fill exceeds :data:`_NATURAL_FILL` times
        ``nnz(M)``: then COLAMD, from then on."""
        if M.shape[0] <= _DENSE_MAX_STATES:
            return _DenseLU(M)
        import scipy.sparse.linalg as spla  # here: a small model's solve does not import it

        if self.permc is None:
            lu = spla.splu(M, permc_spec="NATURAL")
            if lu.nnz <= _NATURAL_FILL * M.nnz:
                self.permc = "NATURAL"
                return lu
            self.permc = "COLAMD"
        return spla.splu(M, permc_spec=self.permc)

    def factor(self, act: np.ndarray, prev: Any = None, P: sp.csr_array | None = None) -> _Factor | LowRankFactor:
        """LU factors of ``I − γ P_act`` (a low-rank update of ``prev``'s when that is cheaper);
        ``P``: ``P_act`` if the caller has it."""
        n = self.n
        if self.groups is None:
            if prev is not None:
                up = self._update(prev, act)
                if up is not None:
                    return up
            self.evaluations += 1
            if P is None:
                P = self.policy_matrix(act)
            M = sp.csr_array(sp.eye_array(n, format="csr") - self.gamma * P)
            # CSR of M = CSC of Mᵀ: SuperLU factors Mᵀ; solves with M use trans="T"
            lu = self._splu(sp.csc_array((M.data, M.indices, M.indptr), shape=(n, n)))
            return _Factor([lu], [None], None, self, act.copy())
        self.evaluations += 1
        G, order = self.groups, self.order
        assert order is not None
        lus: list[Any] = []
        offs: list[sp.csr_array | None] = []
        acts: list[np.ndarray] = []
        reuse = prev is not None and prev.acts is not None and prev.sub is self
        for g in range(G.size - 1):
            s, e = int(G[g]), int(G[g + 1])
            zs = order[s:e]
            ag = act[zs]
            if reuse and np.array_equal(prev.acts[g], ag):  # type: ignore[union-attr,index]
                lus.append(prev.lus[g])  # type: ignore[union-attr]
                offs.append(prev.offs[g])  # type: ignore[union-attr]
                acts.append(prev.acts[g])  # type: ignore[union-attr,index]
                continue
            dat, cols, ptr = self._m_rows(zs, act, perm=True)
            row = np.repeat(np.arange(e - s), np.diff(ptr))
            ind = cols >= s
            pd = np.zeros(e - s + 1, dtype=np.int64)
            np.cumsum(np.bincount(row[ind], minlength=e - s), out=pd[1:])
            m = e - s
            lus.append(_splu_colamd(sp.csc_array((dat[ind], (cols[ind] - s).astype(np.int32), pd.astype(np.int32)),
                                              shape=(m, m))))
            off = ~ind
            if s > 0 and off.any():
                po = np.zeros(m + 1, dtype=np.int64)
                np.cumsum(np.bincount(row[off], minlength=m), out=po[1:])
                offs.append(sp.csr_array((dat[off], cols[off].astype(np.int32), po.astype(np.int32)), shape=(m, s)))
            else:
                offs.append(None)
            acts.append(ag.copy())
        return _Factor(lus, offs, acts, self)

    def evaluate(self, act: np.ndarray, prev: Any = None):
        """Exact ``(V, R, factor, ‖res_V‖∞, ‖res_R‖∞)`` of the deterministic policy ``act``
        (one step of iterative refinement when the residual exceeds 1e-13 of the scale)."""
        P = self.policy_matrix(act)
        fac = self.factor(act, prev, P)
        B = self.rhs(act)
        X = fac.solve(B)
        res = B - (X - self.gamma * (P @ X))
        if self.n and float(np.abs(res).max()) > 1e-13 * max(1.0, float(np.abs(B).max())):
            X = X + fac.solve(res)
            res = B - (X - self.gamma * (P @ X))
        rv = float(np.abs(res[:, 0]).max()) if self.n else 0.0
        rr = float(np.abs(res[:, 1]).max()) if self.n else 0.0
        return np.ascontiguousarray(X[:, 0]), np.ascontiguousarray(X[:, 1]), fac, rv, rr


def _restrict(T: sp.csr_array, states: np.ndarray, A: int, pos_in: np.ndarray,
              pos_out: np.ndarray | None = None) -> tuple[sp.csr_array, sp.csr_array | None]:
    """Rows of ``states`` (all actions); columns split into those with ``pos_in ≥ 0`` (re-indexed)
    and, if given, those with ``pos_out ≥ 0``. Small matrices by SciPy's indexing (faster there,
    and its copies are small); large ones in two passes over chunks of rows — count, then fill
    the final arrays — so the extra memory is the result plus one chunk (at 10⁶ states a
    one-pass copy held the restricted entries twice, 0.6 GB more at the peak)."""
    if T.nnz <= _SCIPY_RESTRICT_NNZ:
        R = T[(states[:, None] * A + np.arange(A)[None, :]).ravel()]
        Tin = sp.csr_array(R[:, np.flatnonzero(pos_in >= 0)])
        return Tin, (sp.csr_array(R[:, np.flatnonzero(pos_out >= 0)]) if pos_out is not None else None)
    pin32 = pos_in.astype(np.int32)
    pout32 = pos_out.astype(np.int32) if pos_out is not None else None
    nrow = states.size * A
    ip = T.indptr
    # row ranges of the selected states (each state's A rows are contiguous in T)
    lo = ip[states * A].astype(np.int64)
    hi = ip[states * A + A].astype(np.int64)
    chunk = max(1, int(4_000_000 // max(1.0, (hi - lo).mean() if states.size else 1.0)))

    def pieces():
        """Per chunk of states: first output row, entries' row ids, columns and data indices."""
        for c0 in range(0, states.size, chunk):
            st = states[c0:c0 + chunk]
            rows = (st[:, None] * A + np.arange(A)[None, :]).ravel()
            a, b = ip[rows].astype(np.int64), ip[rows + 1].astype(np.int64)
            ln = b - a
            idx = np.repeat(a - np.cumsum(ln) + ln, ln) + np.arange(int(ln.sum()), dtype=np.int64)
            yield c0 * A, rows.size, np.repeat(np.arange(rows.size, dtype=np.int32), ln), idx

    cnt_in = np.zeros(nrow, dtype=np.int64)
    cnt_out = np.zeros(nrow, dtype=np.int64) if pout32 is not None else None
    for r0, nr, rid, idx in pieces():  # pass 1: entries per output row
        keep = pin32[T.indices[idx]] >= 0
        cnt_in[r0:r0 + nr] = np.bincount(rid[keep], minlength=nr)
        if cnt_out is not None:
            cnt_out[r0:r0 + nr] = np.bincount(rid[~keep], minlength=nr)

    def empty(cnt: np.ndarray, ncol: int) -> sp.csr_array:
        ptr = np.zeros(nrow + 1, dtype=np.int64)
        np.cumsum(cnt, out=ptr[1:])
        nnz = int(ptr[-1])
        it = np.int32 if nnz < 2**31 and ncol < 2**31 else np.int64
        return sp.csr_array((np.empty(nnz), np.empty(nnz, dtype=it), ptr.astype(it)), shape=(nrow, ncol))

    Tin = empty(cnt_in, int((pos_in >= 0).sum()))
    del cnt_in
    Tout = empty(cnt_out, int((pos_out >= 0).sum())) if pos_out is not None and cnt_out is not None else None
    del cnt_out
    k_in = k_out = 0
    for _, _, _, idx in pieces():  # pass 2: fill in row order
        cols = T.indices[idx]
        pi = pin32[cols]
        keep = pi >= 0
        m = int(keep.sum())
        Tin.data[k_in:k_in + m] = T.data[idx[keep]]
        Tin.indices[k_in:k_in + m] = pi[keep]
        k_in += m
        if Tout is not None and pout32 is not None:
            out = ~keep
            Tout.data[k_out:k_out + idx.size - m] = T.data[idx[out]]
            Tout.indices[k_out:k_out + idx.size - m] = pout32[cols[out]]
            k_out += idx.size - m
    return Tin, Tout
